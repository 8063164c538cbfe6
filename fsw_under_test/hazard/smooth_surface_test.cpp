// SmoothSurface per-cell planes (running window sums) against a second method: each cell's
// least-squares regression solved independently by QR on its window's points.

#include "fsw_under_test/hazard/smooth_surface.hpp"

#include <algorithm>
#include <cmath>
#include <random>

#include <Eigen/Dense>
#include <gtest/gtest.h>

namespace lidar_hil::hazard {
namespace {

// A 60 x 60 map of rough ground (a tilted plane, a bump and 5 cm noise), one point per cell
// off its centre (so the centroids matter), every 7th point and a 6 x 6 block of them missing;
// holes are not filled, so the block leaves unknown cells.
struct TestMap {
  ElevationMap map;
  static constexpr int kN = 60;
  static constexpr double kCell = 0.3;  // [m]
};

void build(TestMap& t, std::uint64_t seed) {
  t.map.allocate(TestMap::kN);
  t.map.begin(TestMap::kCell, 0.0, 0.0, 0.0);
  std::mt19937_64 gen(seed);
  std::uniform_real_distribution<double> offset(-0.3, 0.3);
  std::normal_distribution<double> noise(0.0, 0.05);
  const double half = 0.5 * (TestMap::kN - 1);
  for (int r = 0; r < TestMap::kN; ++r) {
    for (int c = 0; c < TestMap::kN; ++c) {
      if ((r * TestMap::kN + c) % 7 == 3 || (r >= 20 && r < 26 && c >= 30 && c < 36)) {
        continue;
      }
      // Off the cell centre, so that splatting spreads it over four cells and the centroids
      // differ from the centres; kept on the grid. The test reads the resulting map back.
      const double x = std::clamp(c - half + offset(gen), -half, half) * TestMap::kCell;
      const double y = std::clamp(r - half + offset(gen), -half, half) * TestMap::kCell;
      const double z = 0.12 * x - 0.05 * y + 0.4 * std::exp(-(x * x + y * y) / 4.0) + noise(gen);
      ASSERT_TRUE(t.map.splat(x, y, z));
    }
  }
  (void)t.map.finish(0);
}

TEST(SmoothSurface, PerCellLeastSquaresEqualsAQrFitOfEachWindow) {
  TestMap t;
  build(t, 11);
  const int n = TestMap::kN;
  for (const int l : {3, 6, 9}) {
    SmoothSurface surface;
    surface.allocate(n, 9);
    SurfaceSettings settings;
    settings.variant = PlaneFitVariant::least_squares;
    settings.footprint_cells = l;
    settings.min_window_coverage = 0.5;
    SplitMix64 rng(1);
    surface.compute(t.map, settings, rng);
    const int w = window_half_width(l);
    const int full = (2 * w + 1) * (2 * w + 1);
    int checked = 0;
    for (int r = 0; r < n; ++r) {
      for (int c = 0; c < n; ++c) {
        if (!t.map.known(r, c)) {
          EXPECT_EQ(surface.valid().at(r, c), 0U);
          continue;
        }
        // The window's known cells at their samples' centroids.
        std::vector<Eigen::Vector3d> pts;
        for (int i = std::max(r - w, 0); i <= std::min(r + w, n - 1); ++i) {
          for (int j = std::max(c - w, 0); j <= std::min(c + w, n - 1); ++j) {
            if (t.map.known(i, j)) {
              pts.emplace_back(t.map.sample_x_m(i, j), t.map.sample_y_m(i, j),
                               static_cast<double>(t.map.height_m(i, j)));
            }
          }
        }
        const bool enough = static_cast<double>(pts.size()) >= std::ceil(0.5 * full);
        ASSERT_EQ(surface.valid().at(r, c) != 0U, enough) << r << " " << c << " l " << l;
        if (!enough) {
          continue;
        }
        Eigen::MatrixXd design(static_cast<Eigen::Index>(pts.size()), 3);
        Eigen::VectorXd z(static_cast<Eigen::Index>(pts.size()));
        for (std::size_t k = 0; k < pts.size(); ++k) {
          const auto i = static_cast<Eigen::Index>(k);
          design(i, 0) = pts[k].x();
          design(i, 1) = pts[k].y();
          design(i, 2) = 1.0;
          z(i) = pts[k].z();
        }
        const Eigen::Vector3d abc = design.colPivHouseholderQr().solve(z);
        const double smooth = abc(0) * t.map.local_x_m(c) + abc(1) * t.map.local_y_m(r) + abc(2);
        const double at_sample =
            abc(0) * t.map.sample_x_m(r, c) + abc(1) * t.map.sample_y_m(r, c) + abc(2);
        const double incidence = std::atan(std::hypot(abc(0), abc(1)));
        // Float maps: 1e-5 m is 100 float ulps at these heights; the angle to 2e-7 rad.
        EXPECT_NEAR(surface.smooth_height_m().at(r, c), smooth, 1e-5);
        EXPECT_NEAR(surface.roughness_m().at(r, c),
                    std::abs(static_cast<double>(t.map.height_m(r, c)) - at_sample), 1e-5);
        EXPECT_NEAR(surface.incidence_rad().at(r, c), incidence, 2e-7);
        ++checked;
      }
    }
    EXPECT_GT(checked, 3000) << l;
  }
}

}  // namespace
}  // namespace lidar_hil::hazard
