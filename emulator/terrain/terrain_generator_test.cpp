#include "emulator/terrain/terrain_generator.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <vector>

#include <gtest/gtest.h>

namespace lidar_hil::terrain {
namespace {

TerrainConfig scene() {
  TerrainConfig c = default_scene();
  c.size_x_m = 60.0;
  c.size_y_m = 60.0;
  c.tile_cells = 100;
  c.rocks.rock_density = 0.2;
  return c;
}

TEST(TerrainGenerator, TilesAreExactlyTheGlobalFieldSoThereAreNoSeams) {
  // A block straddling four tiles, generated in one piece, equals the tiles node for node: the
  // field does not know where tiles begin, so no discontinuity can appear at a border.
  const TerrainGenerator gen(scene());
  std::vector<float> smooth;
  std::vector<float> surface;
  gen.generate_block(50, 50, 101, 101, &smooth, &surface);  // nodes 50..150 in x and y
  for (std::int32_t ty = 0; ty <= 1; ++ty) {
    for (std::int32_t tx = 0; tx <= 1; ++tx) {
      const TileHeights t = gen.generate({tx, ty});
      for (int j = 0; j <= 100; ++j) {
        for (int i = 0; i <= 100; ++i) {
          const int gi = tx * 100 + i - 50;
          const int gj = ty * 100 + j - 50;
          if (gi < 0 || gj < 0 || gi > 100 || gj > 100) {
            continue;
          }
          const auto k = static_cast<std::size_t>(gj * 101 + gi);
          ASSERT_EQ(
              std::memcmp(&surface[k], &t.surface_m[static_cast<std::size_t>(j * 101 + i)], 4), 0);
          ASSERT_EQ(std::memcmp(&smooth[k], &t.smooth_m[static_cast<std::size_t>(j * 101 + i)], 4),
                    0);
        }
      }
    }
  }
}

TEST(TerrainGenerator, SmoothLayerIsContinuousAcrossTileBorders) {
  // Second check, independent of how tiles are made: the height step between the border column
  // and its neighbours is of the same size as steps elsewhere (the smooth layer has slopes of a
  // few tenths at most at 0.1 m, crater walls included).
  const TerrainGenerator gen(scene());
  const TileHeights a = gen.generate({0, 0});
  const TileHeights b = gen.generate({1, 0});
  double worst = 0.0;
  for (int j = 0; j <= 100; ++j) {
    const double step =
        static_cast<double>(b.smooth_at(1, j)) - static_cast<double>(a.smooth_at(99, j));
    worst = std::max(worst, std::abs(step));
  }
  EXPECT_LT(worst, 0.2);  // two cells at a slope below 1
}

TEST(TerrainGenerator, BoundsHoldOverTheMapAndRocksSitOnTheSmoothLayer) {
  const TerrainGenerator gen(scene());
  for (std::int32_t ty = 0; ty <= gen.tile_max().y; ++ty) {
    for (std::int32_t tx = 0; tx <= gen.tile_max().x; ++tx) {
      const TileHeights t = gen.generate({tx, ty});
      EXPECT_GE(t.min_m, gen.min_height_m());
      EXPECT_LE(t.max_m, gen.max_height_m());
      for (std::size_t n = 0; n < t.surface_m.size(); ++n) {
        ASSERT_GE(t.surface_m[n] - t.smooth_m[n], -1e-6F);
        ASSERT_LE(t.surface_m[n] - t.smooth_m[n], 0.5F * 1.2F * 3.0F + 1e-3F);
      }
    }
  }
}

TEST(TerrainGenerator, RocksOfEveryGenerationSpanningATileBorderHaveNoSeam) {
  // Tiles (0, ty) and (1, ty) meet at x = 10 m (node column 100 of the first, 0 of the second),
  // over the map's 60 m. Rocks of each generation straddle it; on the columns either side of the
  // border the rock layer (surface - smooth) from the two tiles must be the same bits on the
  // shared column and equal, on all three columns, the highest rock evaluated directly from the
  // rock list.
  const TerrainGenerator gen(scene());
  ASSERT_GE(gen.config().rocks.cycles, 3);
  const double cell = 0.1;
  const auto rocks = gen.rocks().touching({9.8, 0.0, 10.2, 60.0});
  std::vector<int> straddling(3, 0);
  for (const Rock& r : rocks) {
    if (r.generation < 3 && std::abs(r.x_m - 10.0) < 0.8 * r.semi_minor_m && r.y_m > 0.5 &&
        r.y_m < 59.5 && r.height_m > 0.01) {
      ++straddling[static_cast<std::size_t>(r.generation)];
    }
  }
  for (int g = 0; g < 3; ++g) {
    EXPECT_GE(straddling[static_cast<std::size_t>(g)], 1) << "generation " << g;
  }
  const auto direct = [&](double x, double y) {
    double h = 0.0;
    for (const Rock& r : rocks) {
      h = std::max(h, RockField::height_above_m(r, x - r.x_m, y - r.y_m));
    }
    return h;
  };
  int rocky = 0;
  for (std::int32_t ty = 0; ty <= 5; ++ty) {
    const TileHeights a = gen.generate({0, ty});
    const TileHeights b = gen.generate({1, ty});
    for (int j = 0; j <= 100; ++j) {
      ASSERT_EQ(a.surface_at(100, j), b.surface_at(0, j)) << ty << " " << j;
      ASSERT_EQ(a.smooth_at(100, j), b.smooth_at(0, j)) << ty << " " << j;
      const double y = (ty * 100 + j) * cell;
      const auto layer = [](const TileHeights& t, int i, int jj) {
        return static_cast<double>(t.surface_at(i, jj)) - static_cast<double>(t.smooth_at(i, jj));
      };
      const double layer_a99 = layer(a, 99, j);
      const double layer_border = layer(a, 100, j);
      const double layer_b1 = layer(b, 1, j);
      // float heights of a few metres: rounding below 1e-5 m.
      EXPECT_NEAR(layer_a99, direct(9.9, y), 1e-5) << ty << " " << j;
      EXPECT_NEAR(layer_border, direct(10.0, y), 1e-5) << ty << " " << j;
      EXPECT_NEAR(layer_b1, direct(10.1, y), 1e-5) << ty << " " << j;
      rocky += layer_border > 0.01 ? 1 : 0;
    }
  }
  EXPECT_GT(rocky, 20);
}

TEST(TerrainGenerator, SeedChangesTheTerrainAndTheSameSeedDoesNot) {
  TerrainConfig c = scene();
  const TileHeights a = TerrainGenerator(c).generate({0, 0});
  const TileHeights b = TerrainGenerator(c).generate({0, 0});
  c.seed += 1;
  const TileHeights other = TerrainGenerator(c).generate({0, 0});
  EXPECT_EQ(std::memcmp(a.surface_m.data(), b.surface_m.data(), a.surface_m.size() * 4), 0);
  EXPECT_NE(std::memcmp(a.surface_m.data(), other.surface_m.data(), a.surface_m.size() * 4), 0);
}

}  // namespace
}  // namespace lidar_hil::terrain

namespace lidar_hil::terrain {
namespace {

TEST(TerrainGenerator, WithOtherProcessesOffTheSmoothLayerIsTheRefinedDem) {
  TerrainConfig c = default_scene();
  c.size_x_m = 30.0;
  c.size_y_m = 30.0;
  c.tile_cells = 64;
  c.fractal.rms_slope = 0.0;
  c.craters.enabled = false;
  c.rocks.rock_density = 0.0;
  const TerrainGenerator gen(c);
  const DemSurface dem(*c.dem);
  const TileHeights t = gen.generate({2, 3});
  for (int j = 0; j <= 64; j += 7) {
    for (int i = 0; i <= 64; i += 5) {
      const double x = (2 * 64 + i) * 0.1;
      const double y = (3 * 64 + j) * 0.1;
      EXPECT_EQ(t.smooth_at(i, j), static_cast<float>(dem.height_m(x, y)));
      EXPECT_EQ(t.surface_at(i, j), t.smooth_at(i, j));
    }
  }
}

}  // namespace
}  // namespace lidar_hil::terrain
