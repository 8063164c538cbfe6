#include "emulator/dynamics/terrain_height.hpp"

#include <cmath>

#include <gtest/gtest.h>

#include "emulator/terrain/function_height_source.hpp"

namespace lidar_hil::dynamics {
namespace {

TEST(TerrainHeight, ReproducesAPlaneAcrossTilesAndNegativeCoordinates) {
  // A plane is bilinear, so the patch reproduces it exactly (to float storage of the nodes).
  const auto plane = [](double x, double y) { return 0.1 * x - 0.2 * y + 3.0; };
  terrain::FunctionHeightSource src(plane, 0.5, 8, {-2, -2}, {1, 1}, -10.0F, 10.0F);
  TerrainHeight h(src);
  for (double x : {-7.9, -4.0, -0.01, 0.0, 0.26, 3.99, 4.0, 7.75}) {
    for (double y : {-7.99, -3.2, 0.0, 1.1, 7.99}) {
      const auto z = h.surface_m(x, y);
      ASSERT_TRUE(z.has_value()) << x << " " << y;
      EXPECT_NEAR(*z, plane(x, y), 2e-6) << x << " " << y;
    }
  }
}

TEST(TerrainHeight, BilinearBetweenNodesByHand) {
  // Nodes z = x * y (cell 1 m): at (0.25, 0.5) the patch gives p q z11 = 0.25 * 0.5 * 1.
  terrain::FunctionHeightSource src([](double x, double y) { return x * y; }, 1.0, 4, {0, 0},
                                    {0, 0}, 0.0F, 16.0F);
  TerrainHeight h(src);
  EXPECT_NEAR(*h.surface_m(0.25, 0.5), 0.125, 1e-12);
  // x*y is itself bilinear, so the patch is exact everywhere on the map.
  EXPECT_NEAR(*h.surface_m(2.7, 3.3), 2.7 * 3.3, 1e-5);
  // A non-bilinear surface: z = x^2 between nodes 1 and 2 at x = 1.5 gives (1 + 4) / 2.
  terrain::FunctionHeightSource sq([](double x, double) { return x * x; }, 1.0, 4, {0, 0}, {0, 0},
                                   0.0F, 16.0F);
  TerrainHeight hs(sq);
  EXPECT_NEAR(*hs.surface_m(1.5, 2.0), 2.5, 1e-12);
}

TEST(TerrainHeight, OutsideTheMapHasNoSurfaceAndTheFarEdgeHasOne) {
  terrain::FunctionHeightSource src([](double, double) { return 1.0; }, 0.5, 8, {0, 0}, {1, 1},
                                    1.0F, 1.0F);
  TerrainHeight h(src);
  EXPECT_FALSE(h.surface_m(-0.01, 1.0).has_value());
  EXPECT_FALSE(h.surface_m(1.0, 8.01).has_value());
  EXPECT_FALSE(h.surface_m(std::nan(""), 1.0).has_value());
  ASSERT_TRUE(h.surface_m(8.0, 8.0).has_value());  // the last node
  EXPECT_DOUBLE_EQ(*h.surface_m(8.0, 8.0), 1.0);
}

TEST(FunctionHeightSource, NeighbouringTilesShareBorderNodesBitForBit) {
  terrain::FunctionHeightSource src(
      [](double x, double y) { return std::sin(x) * std::cos(0.7 * y); }, 0.1, 16, {-1, -1}, {1, 1},
      -1.0F, 1.0F);
  const auto a = src.tile({0, 0});
  const auto b = src.tile({1, 0});
  const auto c = src.tile({0, 1});
  for (int k = 0; k <= 16; ++k) {
    EXPECT_EQ(a->surface_at(16, k), b->surface_at(0, k));
    EXPECT_EQ(a->surface_at(k, 16), c->surface_at(k, 0));
  }
  EXPECT_EQ(src.tile({0, 0}).get(), a.get());  // cached
  EXPECT_THROW((void)src.tile({2, 0}), std::out_of_range);
}

}  // namespace
}  // namespace lidar_hil::dynamics
