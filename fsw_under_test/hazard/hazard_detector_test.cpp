#include "fsw_under_test/hazard/hazard_detector.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>
#include <span>

#include <gtest/gtest.h>

#include "fsw_under_test/hazard/hazard_test_support.hpp"

namespace lidar_hil::hazard {
namespace {

using testing::grid_points;
using testing::HeightFn;

constexpr double kCell = 0.25;  // [m] -> l = 10, windows 11 x 11, buffer 10 cells
constexpr int kCells = 63;      // odd: the median centre falls on a cell centre
constexpr double kDeg = M_PI / 180.0;
constexpr int kBuffer = 10;

const PlaneFitVariant kVariants[] = {PlaneFitVariant::paper_coarse_grid,
                                     PlaneFitVariant::per_cell_robust,
                                     PlaneFitVariant::least_squares};

HazardConfig grid_config(PlaneFitVariant variant) {
  HazardConfig c;
  c.grid_cells = kCells;
  c.max_samples = kCells * kCells;
  c.fixed_cell_size_m = kCell;
  c.variant = variant;
  return c;
}

struct Mapped {
  HazardDetector detector;
  HazardResult result;
  ScanStatus status = ScanStatus::not_initialised;
};

// Maps the kCells x kCells cell-centre points of h (cells line up with map cells exactly).
void run(Mapped& out, PlaneFitVariant variant, const HeightFn& h,
         const SiteXY* previous = nullptr) {
  ASSERT_TRUE(out.detector.initialise(grid_config(variant)).ok());
  const auto pts = grid_points(kCells, kCell, h);
  out.status = out.detector.process_points(pts, kCell, previous, out.result);
}

// Cell (r, c) of the map <-> x, y of grid_points (both centred on 0).
double coord(int index) { return (index - 0.5 * (kCells - 1)) * kCell; }

// A box rock of height h_m over cells [r0, r0 + k) x [c0, c0 + k).
HeightFn box_rock(const HeightFn& ground, int r0, int c0, int k, double h_m) {
  return [=](double x, double y) {
    const double c = x / kCell + 0.5 * (kCells - 1);
    const double r = y / kCell + 0.5 * (kCells - 1);
    const bool on = r > r0 - 0.5 && r < r0 + k - 0.5 && c > c0 - 0.5 && c < c0 + k - 0.5;
    return ground(x, y) + (on ? h_m : 0.0);
  };
}

int chebyshev(const GridCell& a, int r, int c) {
  return std::max(std::abs(a.row - r), std::abs(a.col - c));
}

GridCell site_cell(const Mapped& run) {
  const ElevationMap& m = run.detector.elevation();
  const double half = 0.5 * (m.size() - 1);
  return {static_cast<int>(
              std::lround((run.result.site_m.y() - m.centre_y_m()) / m.cell_size_m() + half)),
          static_cast<int>(
              std::lround((run.result.site_m.x() - m.centre_x_m()) / m.cell_size_m() + half))};
}

TEST(HazardDetector, FlatGroundIsSafeEverywhereAwayFromTheEdge) {
  for (const PlaneFitVariant v : kVariants) {
    Mapped r;
    run(r, v, [](double, double) { return 3.0; });
    ASSERT_EQ(r.status, ScanStatus::ok) << to_string(v);
    EXPECT_TRUE(r.result.any_safe) << to_string(v);
    EXPECT_EQ(r.result.cells_hazard, 0) << to_string(v);
    EXPECT_EQ(r.result.footprint_cells, 10);
    EXPECT_NEAR(r.result.site_cost, 0.0, 1e-9);
    EXPECT_NEAR(r.result.site_m.z(), 3.0, 1e-5);
    // The full-buffer interior is (63 - 2 * 10)^2 = 1849 cells; per-cell variants lose a few
    // near the corners, where a clipped window covers less than half of 11 x 11.
    EXPECT_LE(r.result.cells_safe, 1849) << to_string(v);
    EXPECT_GE(r.result.cells_safe, 1600) << to_string(v);
    const SmoothSurface& s = r.detector.surface();
    for (int row = 0; row < kCells; ++row) {
      for (int col = 0; col < kCells; ++col) {
        if (s.valid().at(row, col) != 0U) {
          ASSERT_LT(s.incidence_rad().at(row, col), 1e-5F);
          ASSERT_LT(s.roughness_m().at(row, col), 1e-5F);
        }
      }
    }
    // The site is at least the buffer away from the map edge.
    const GridCell c = site_cell(r);
    EXPECT_GE(std::min({c.row, c.col, kCells - 1 - c.row, kCells - 1 - c.col}), kBuffer);
  }
}

TEST(HazardDetector, TwelveDegreeSlopeIsSafeFourteenIsNot) {
  for (const PlaneFitVariant v : kVariants) {
    for (const double slope_deg : {12.0, 14.0}) {
      const double a = std::tan(slope_deg * kDeg);
      Mapped r;
      run(r, v, [a](double x, double y) { return a * x + 0.0 * y; });
      ASSERT_EQ(r.status, ScanStatus::ok);
      const SmoothSurface& s = r.detector.surface();
      int valid = 0;
      for (int row = 0; row < kCells; ++row) {
        for (int col = 0; col < kCells; ++col) {
          if (s.valid().at(row, col) != 0U) {
            ++valid;
            ASSERT_NEAR(s.incidence_rad().at(row, col), slope_deg * kDeg, 1e-4)
                << to_string(v) << " " << row << "," << col;
          }
        }
      }
      EXPECT_GT(valid, 3000);
      if (slope_deg < 13.0) {
        EXPECT_TRUE(r.result.any_safe) << to_string(v);
        EXPECT_EQ(r.result.cells_hazard, 0) << to_string(v);
        // Cost R A / (R_max A_max) with R ~ 0 (paper: the product) -> near zero.
        EXPECT_LT(r.result.site_cost, 0.05) << to_string(v);
      } else {
        EXPECT_FALSE(r.result.any_safe) << to_string(v);
        EXPECT_EQ(r.result.cells_hazard, valid) << to_string(v);
        EXPECT_EQ(r.result.cells_safe, 0);
      }
    }
  }
}

TEST(HazardDetector, RockOfSixtyCentimetresIsAHazardFortyIsNot) {
  const HeightFn flat = [](double, double) { return 0.0; };
  for (const PlaneFitVariant v : kVariants) {
    for (const double h : {0.4, 0.6}) {
      Mapped r;
      run(r, v, box_rock(flat, 30, 28, 2, h));
      ASSERT_EQ(r.status, ScanStatus::ok);
      const auto& safe = r.detector.selector().safe_map();
      if (h < 0.5) {
        EXPECT_EQ(r.result.cells_hazard, 0) << to_string(v);
      } else {
        for (int row = 30; row < 32; ++row) {
          for (int col = 28; col < 30; ++col) {
            EXPECT_EQ(safe.at(row, col), SafeClass::hazard) << to_string(v);
          }
        }
        EXPECT_EQ(r.result.cells_hazard, 4) << to_string(v);
        ASSERT_TRUE(r.result.any_safe);
        const GridCell c = site_cell(r);
        // Keep-out: no rock cell within the buffer of the site.
        for (int row = 30; row < 32; ++row) {
          for (int col = 28; col < 30; ++col) {
            EXPECT_GT(chebyshev(c, row, col), kBuffer) << to_string(v);
          }
        }
        EXPECT_EQ(safe.at(c.row, c.col), SafeClass::safe);
      }
    }
  }
}

TEST(HazardDetector, RockOnASlopeTiltsLeastSquaresButNotLmedsq) {
  // 10 deg slope along x with a 3 x 3 rock of 0.45 m (below R_max). For a least-squares plane
  // whose 11 x 11 window has the rock on its +x edge (columns +3..+5), by hand:
  //   slope change = sum(x h) / sum(x^2) = 3 (3 + 4 + 5) 0.45 / (11 * 110) = 0.0134 m/cell
  //                = 0.054 m/m = 3.1 deg, along the slope: A = 13.1 deg > A_max.
  const double a = std::tan(10.0 * kDeg);
  const HeightFn slope = [a](double x, double) { return a * x; };
  for (const PlaneFitVariant v : kVariants) {
    Mapped r;
    run(r, v, box_rock(slope, 30, 30, 3, 0.45));
    ASSERT_EQ(r.status, ScanStatus::ok);
    const SmoothSurface& s = r.detector.surface();
    double worst = 0.0;
    for (int row = 0; row < kCells; ++row) {
      for (int col = 0; col < kCells; ++col) {
        if (s.valid().at(row, col) != 0U) {
          worst = std::max(
              worst, std::abs(static_cast<double>(s.incidence_rad().at(row, col)) - 10.0 * kDeg));
        }
      }
    }
    if (v == PlaneFitVariant::least_squares) {
      EXPECT_GT(worst, 2.5 * kDeg);
      EXPECT_LT(worst, 3.5 * kDeg);
      EXPECT_GT(r.result.cells_hazard, 0);  // tilted planes beside the rock exceed 13 deg
    } else {
      EXPECT_LT(worst, 0.05 * kDeg) << to_string(v);
      EXPECT_EQ(r.result.cells_hazard, 0) << to_string(v);
    }
  }
}

TEST(HazardDetector, EnclosedHoleIsFilledAndLostLinesStayUnknown) {
  for (const PlaneFitVariant v : kVariants) {
    HazardDetector d;
    ASSERT_TRUE(d.initialise(grid_config(v)).ok());
    auto pts = grid_points(kCells, kCell, [](double, double) { return 1.0; });
    // Remove a 3 x 3 block (a hole) and scan lines 45..50 (a lost frame reaching both edges).
    std::vector<Eigen::Vector3d> kept;
    for (int row = 0; row < kCells; ++row) {
      for (int col = 0; col < kCells; ++col) {
        const bool hole = row >= 20 && row < 23 && col >= 30 && col < 33;
        const bool lost = row >= 45 && row <= 50;
        if (!hole && !lost) {
          kept.push_back(pts[static_cast<std::size_t>(row * kCells + col)]);
        }
      }
    }
    // The median centre of the kept points is no longer the grid centre; pin it by keeping the
    // result's own geometry for the checks below.
    HazardResult result;
    ASSERT_EQ(d.process_points(kept, kCell, nullptr, result), ScanStatus::ok);
    EXPECT_EQ(result.cells_filled, 9) << to_string(v);
    const ElevationMap& m = d.elevation();
    const double half = 0.5 * (kCells - 1);
    auto row_of = [&](double y) {
      return static_cast<int>(std::lround((y - m.centre_y_m()) / kCell + half));
    };
    const int lost_lo = row_of(coord(45));
    const int lost_hi = row_of(coord(50));
    for (int row = lost_lo; row <= lost_hi; ++row) {
      for (int col = 0; col < kCells; ++col) {
        ASSERT_FALSE(m.known(row, col)) << row << "," << col;
        ASSERT_EQ(d.selector().safe_map().at(row, col), SafeClass::unknown);
      }
    }
    ASSERT_TRUE(result.any_safe);
    const int site_row = row_of(result.site_m.y());
    EXPECT_TRUE(site_row < lost_lo - kBuffer || site_row > lost_hi + kBuffer) << site_row;
  }
}

TEST(HazardDetector, SiteStaysInsideTheMapWhenTheBestGroundIsAtTheEdge) {
  // Flat for columns < 30, 14 deg beyond: safe cells lie between the edge buffer and the slope.
  const double a = std::tan(14.0 * kDeg);
  const HeightFn h = [a](double x, double) {
    const double x_break = coord(30) - 0.5 * kCell;
    return x > x_break ? a * (x - x_break) : 0.0;
  };
  for (const PlaneFitVariant v : kVariants) {
    Mapped r;
    run(r, v, h);
    ASSERT_EQ(r.status, ScanStatus::ok);
    ASSERT_TRUE(r.result.any_safe) << to_string(v);
    const GridCell c = site_cell(r);
    EXPECT_GE(c.col, kBuffer) << to_string(v);
    EXPECT_LT(c.col, 30 - kBuffer) << to_string(v);
    EXPECT_GE(c.row, kBuffer);
    EXPECT_LE(c.row, kCells - 1 - kBuffer);
  }
}

TEST(HazardDetector, CliffIsAHazardAndItsFootIsAvoided) {
  // A 3 m vertical step between two flat halves (a near-vertical face in the grid).
  const HeightFn cliff = [](double x, double) { return x > 0.1 ? 3.0 : 0.0; };
  for (const PlaneFitVariant v : kVariants) {
    Mapped r;
    run(r, v, cliff);
    ASSERT_EQ(r.status, ScanStatus::ok);
    ASSERT_TRUE(r.result.any_safe);
    EXPECT_GT(r.result.cells_hazard, 0);
    const GridCell c = site_cell(r);
    EXPECT_GT(std::abs(c.col - 31), kBuffer) << to_string(v);
  }
}

TEST(HazardDetector, DegenerateInputsGiveNoSiteAndNoNan) {
  for (const PlaneFitVariant v : kVariants) {
    HazardDetector d;
    ASSERT_TRUE(d.initialise(grid_config(v)).ok());
    HazardResult result;
    // All points identical.
    const std::vector<Eigen::Vector3d> same(500, Eigen::Vector3d(4.0, -2.0, 7.0));
    ASSERT_EQ(d.process_points(same, kCell, nullptr, result), ScanStatus::ok);
    EXPECT_FALSE(result.any_safe);
    EXPECT_EQ(result.cells_measured, 1);
    // Collinear points: a single diagonal line.
    std::vector<Eigen::Vector3d> line;
    for (int i = 0; i < kCells; ++i) {
      line.emplace_back(coord(i), coord(i), 0.1 * i);
    }
    ASSERT_EQ(d.process_points(line, kCell, nullptr, result), ScanStatus::ok);
    EXPECT_FALSE(result.any_safe) << to_string(v);
    // Nothing finite.
    const std::vector<Eigen::Vector3d> nans(10, Eigen::Vector3d::Constant(std::nan("")));
    EXPECT_EQ(d.process_points(nans, kCell, nullptr, result), ScanStatus::no_valid_samples);
    EXPECT_FALSE(result.any_safe);
    EXPECT_EQ(d.process_points(same, 0.0, nullptr, result), ScanStatus::cell_size_out_of_range);
    EXPECT_EQ(d.process_points(same, std::nan(""), nullptr, result),
              ScanStatus::cell_size_out_of_range);
  }
}

TEST(HazardDetector, AnyInputGivesFiniteMapsAndResults) {
  std::mt19937_64 gen(20261213);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  for (const PlaneFitVariant v : kVariants) {
    HazardDetector d;
    ASSERT_TRUE(d.initialise(grid_config(v)).ok());
    for (int trial = 0; trial < 20; ++trial) {
      std::vector<Eigen::Vector3d> pts(kCells * kCells);
      for (auto& p : pts) {
        const double kind = uni(gen);
        const double scale = kind > 0.9 ? 1e12 : (kind > 0.5 ? 1e3 : 8.0);
        p = Eigen::Vector3d(uni(gen) * 8.0, uni(gen) * 8.0, uni(gen) * scale);
        if (kind < -0.95) {
          p.z() = std::numeric_limits<double>::infinity();
        } else if (kind < -0.9) {
          p.x() = std::nan("");
        }
      }
      HazardResult result;
      const SiteXY previous{std::nan(""), 1e300};
      ASSERT_EQ(d.process_points(pts, kCell, &previous, result), ScanStatus::ok);
      EXPECT_TRUE(result.site_m.allFinite());
      EXPECT_TRUE(std::isfinite(result.site_cost) && std::isfinite(result.site_smoothed_cost));
      const SmoothSurface& s = d.surface();
      for (std::size_t i = 0; i < s.roughness_m().values().size(); ++i) {
        ASSERT_TRUE(std::isfinite(s.roughness_m().values()[i]));
        ASSERT_TRUE(std::isfinite(s.incidence_rad().values()[i]));
        ASSERT_TRUE(std::isfinite(s.smooth_height_m().values()[i]));
        ASSERT_TRUE(std::isfinite(d.selector().smoothed_cost().values()[i]));
        ASSERT_TRUE(std::isfinite(d.elevation().heights().values()[i]));
      }
    }
  }
}

TEST(HazardDetector, SameInputSameBytes) {
  const HeightFn rocky = [](double x, double y) {
    return 0.05 * x + 0.6 * (std::sin(3.1 * x) * std::cos(2.3 * y) > 0.8 ? 1.0 : 0.0);
  };
  for (const PlaneFitVariant v : kVariants) {
    Mapped a;
    Mapped b;
    run(a, v, rocky);
    run(b, v, rocky);
    const auto za = a.detector.surface().smooth_height_m().values();
    const auto zb = b.detector.surface().smooth_height_m().values();
    EXPECT_EQ(std::memcmp(za.data(), zb.data(), za.size_bytes()), 0);
    EXPECT_EQ(a.result.site_m, b.result.site_m);
  }
}

TEST(HazardDetector, ReportsWhetherThePreviousSiteIsStillSafe) {
  const HeightFn flat = [](double, double) { return 0.0; };
  const HeightFn rock = box_rock(flat, 31, 31, 1, 0.8);
  const SiteXY centre{coord(31), coord(31)};
  Mapped safe_run;
  run(safe_run, PlaneFitVariant::per_cell_robust, flat, &centre);
  EXPECT_TRUE(safe_run.result.previous_in_map);
  EXPECT_TRUE(safe_run.result.previous_safe);
  // With equal costs the site is the safe cell nearest the previous site: the site itself.
  EXPECT_NEAR(safe_run.result.site_m.x(), centre.x_m, 1e-9);
  EXPECT_NEAR(safe_run.result.site_m.y(), centre.y_m, 1e-9);
  Mapped rock_run;
  run(rock_run, PlaneFitVariant::per_cell_robust, rock, &centre);
  EXPECT_TRUE(rock_run.result.previous_in_map);
  EXPECT_FALSE(rock_run.result.previous_safe);
  const SiteXY far{1e4, 0.0};
  Mapped far_run;
  run(far_run, PlaneFitVariant::per_cell_robust, flat, &far);
  EXPECT_FALSE(far_run.result.previous_in_map);
}

// The executive's further sites (SiteSelector::ranked_sites), checked cell by cell against the
// maps: by cost, the first is the selected site, and no safe cell a spacing away from the cells
// before pick k costs less than it; by nearness, none is nearer the previous site. All are safe
// and a spacing apart; a full map of safe ground gives as many as asked.
TEST(HazardDetector, RankedSitesStartAtTheSiteAndKeepTheirOrderAndSpacing) {
  // A 4 deg slope with a 3 cm ripple: roughness and incidence both vary, so the costs do.
  const HeightFn h = [](double x, double y) {
    return 0.07 * x + 0.03 * std::sin(2.0 * x) * std::cos(1.3 * y);
  };
  const SiteXY previous{coord(20), coord(40)};
  Mapped m;
  run(m, PlaneFitVariant::per_cell_robust, h, &previous);
  ASSERT_EQ(m.status, ScanStatus::ok);
  ASSERT_TRUE(m.result.any_safe);
  const SiteSelector& sel = m.detector.selector();
  constexpr int kSpacing = 10;
  std::array<GridCell, 6> picks{};
  const int by_cost = sel.ranked_sites(SiteOrder::cost, kSpacing, std::span(picks).first(3), 0);
  ASSERT_EQ(by_cost, 3);
  const int all = sel.ranked_sites(SiteOrder::nearness, kSpacing, picks, by_cost);
  ASSERT_EQ(all, 6);
  EXPECT_EQ(picks[0].row, site_cell(m).row);
  EXPECT_EQ(picks[0].col, site_cell(m).col);
  const GridCell prev{static_cast<int>(std::lround(previous.y_m / kCell + 0.5 * (kCells - 1))),
                      static_cast<int>(std::lround(previous.x_m / kCell + 0.5 * (kCells - 1)))};
  const auto distance2 = [&](int r, int c) {
    return (r - prev.row) * (r - prev.row) + (c - prev.col) * (c - prev.col);
  };
  for (int k = 0; k < all; ++k) {
    const GridCell& p = picks[static_cast<std::size_t>(k)];
    EXPECT_EQ(sel.safe_map().at(p.row, p.col), SafeClass::safe) << k;
    const float cost_k = sel.smoothed_cost().at(p.row, p.col);
    for (int r = 0; r < kCells; ++r) {
      for (int c = 0; c < kCells; ++c) {
        if (sel.safe_map().at(r, c) != SafeClass::safe) continue;
        bool apart = true;
        for (int j = 0; j < k; ++j) {
          apart = apart && chebyshev(picks[static_cast<std::size_t>(j)], r, c) >= kSpacing;
        }
        if (!apart) continue;
        if (k < by_cost) {
          EXPECT_GE(sel.smoothed_cost().at(r, c), cost_k - 1e-6F) << k << ": " << r << "," << c;
        } else {
          EXPECT_GE(distance2(r, c), distance2(p.row, p.col)) << k << ": " << r << "," << c;
        }
      }
    }
    for (int j = 0; j < k; ++j) {
      EXPECT_GE(chebyshev(picks[static_cast<std::size_t>(j)], p.row, p.col), kSpacing) << j << k;
    }
  }
  // A 63-cell map has safe cells 10 from its edges only, 43 a side: at most 25 cells 10 apart.
  std::array<GridCell, 40> many{};
  const int n = sel.ranked_sites(SiteOrder::cost, kSpacing, many, 0);
  EXPECT_GT(n, 6);
  EXPECT_LE(n, 25);
  // Nothing safe: nothing ranked.
  Mapped rough;
  run(rough, PlaneFitVariant::per_cell_robust,
      [](double x, double y) { return 0.8 * std::sin(3.0 * x) * std::sin(3.0 * y); });
  ASSERT_EQ(rough.status, ScanStatus::ok);
  ASSERT_FALSE(rough.result.any_safe);
  EXPECT_EQ(rough.detector.selector().ranked_sites(SiteOrder::cost, kSpacing, many, 0), 0);
}

TEST(HazardDetector, RefusesToRunUninitialisedOrMisconfigured) {
  HazardDetector d;
  HazardResult result;
  const std::vector<Eigen::Vector3d> pts(4, Eigen::Vector3d::Zero());
  EXPECT_EQ(d.process_points(pts, kCell, nullptr, result), ScanStatus::not_initialised);
  HazardConfig bad;
  bad.grid_cells = 1;
  EXPECT_EQ(d.initialise(bad).field, "grid_cells");
  EXPECT_EQ(d.process_points(pts, kCell, nullptr, result), ScanStatus::not_initialised);
}

// ---- Whole scans: samples + poses -------------------------------------------------------------

HazardConfig scan_config(int n, int grid, PlaneFitVariant v) {
  HazardConfig c;
  c.samples_across = n;
  c.grid_cells = grid;
  c.max_samples = n * n;
  c.variant = v;
  return c;
}

TEST(HazardDetectorScan, TiltedSensorOverA12DegreePlaneMeasures12Degrees) {
  // Sensor 150 m up, pitched 4 deg off nadir; ground z = tan(12 deg) y (slope facing south).
  const double a = std::tan(12.0 * kDeg);
  const HeightFn h = [a](double, double y) { return a * y; };
  SensorPose pose = testing::nadir_pose(10.0, {5.0, -3.0, 150.0});
  pose.q_ls =
      pose.q_ls * Eigen::Quaterniond(Eigen::AngleAxisd(4.0 * kDeg, Eigen::Vector3d::UnitY()));
  const auto samples = testing::raster_scan(pose, 60, 10.0 * kDeg, h, 0.0);
  PoseHistory poses(2);
  ASSERT_EQ(poses.append(pose), PoseStatus::ok);
  for (const PlaneFitVariant v : kVariants) {
    HazardDetector d;
    ASSERT_TRUE(d.initialise(scan_config(60, 72, v)).ok());
    HazardResult result;
    ASSERT_EQ(d.process_scan(samples, poses, nullptr, result), ScanStatus::ok);
    EXPECT_EQ(result.samples_used, 3600);
    // Eq. (1) with the mean range, that mean taken here from the samples themselves.
    double sum_m = 0.0;
    for (const LidarSample& smp : samples) sum_m += smp.range_m;
    const double mean_m = sum_m / static_cast<double>(samples.size());
    EXPECT_NEAR(result.mean_range_m, mean_m, 1e-6 * mean_m);
    EXPECT_NEAR(result.cell_size_m, 2.0 * mean_m * std::tan(5.0 * kDeg) / 60.0, 1e-6);
    const SmoothSurface& s = d.surface();
    int checked = 0;
    double worst = 0.0;
    for (int row = 0; row < 72; ++row) {
      for (int col = 0; col < 72; ++col) {
        if (s.valid().at(row, col) != 0U &&
            d.selector().safe_map().at(row, col) == SafeClass::safe) {
          ++checked;
          worst = std::max(
              worst, std::abs(static_cast<double>(s.incidence_rad().at(row, col)) - 12.0 * kDeg));
        }
      }
    }
    EXPECT_GT(checked, 2000);
    // Per-cell variants fit at the samples' centroids: exact up to float rounding. The paper's
    // cell-centre reading carries the splatting bias (heights at centroids, read at centres):
    // up to tan(12 deg) s / sqrt(2) = 6.6 cm here (s = 0.44 m), which tilts a 7-cell window by
    // up to ~1 deg; 0.54 deg measured.
    if (v == PlaneFitVariant::paper_coarse_grid) {
      EXPECT_LT(worst, 1.0 * kDeg);
    } else {
      EXPECT_LT(worst, 0.01 * kDeg) << to_string(v);
    }
    EXPECT_TRUE(result.any_safe);
    // The site lies on the plane.
    EXPECT_NEAR(result.site_m.z(), a * result.site_m.y(), 2e-3);
  }
}

TEST(HazardDetectorScan, TwoCentimetreStepSurvivesAt500Metres) {
  // Ground 0 m west of x = 0 and 2 cm east of it, seen from 500 m (Table 1 altitude, range
  // resolution 2 cm): the map keeps the step to 1 mm in cells away from the edge.
  const HeightFn step = [](double x, double) { return x > 0.0 ? 0.02 : 0.0; };
  const SensorPose pose = testing::nadir_pose(0.0, {12.0, 7.0, 500.0});
  const auto samples = testing::raster_scan(pose, 100, 10.0 * kDeg, step, 0.0);
  PoseHistory poses(1);
  ASSERT_EQ(poses.append(pose), PoseStatus::ok);
  HazardDetector d;
  ASSERT_TRUE(d.initialise(scan_config(100, 110, PlaneFitVariant::per_cell_robust)).ok());
  HazardResult result;
  ASSERT_EQ(d.process_scan(samples, poses, nullptr, result), ScanStatus::ok);
  const ElevationMap& m = d.elevation();
  int west = 0;
  int east = 0;
  for (int row = 20; row < 90; ++row) {
    for (int col = 10; col < 100; ++col) {
      if (!m.known(row, col)) {
        continue;
      }
      const double x = m.centre_x_m() + m.local_x_m(col);
      const double z = m.reference_z_m() + static_cast<double>(m.height_m(row, col));
      if (x < -2.0) {
        ++west;
        ASSERT_NEAR(z, 0.0, 1e-3);
      } else if (x > 2.0) {
        ++east;
        ASSERT_NEAR(z, 0.02, 1e-3);
      }
    }
  }
  EXPECT_GT(west, 2000);
  EXPECT_GT(east, 2000);
}

TEST(HazardDetectorScan, LostScanLinesLeaveUnknownCellsAndTheSiteAvoidsThem) {
  const HeightFn flat = [](double, double) { return 0.0; };
  SensorPose first = testing::nadir_pose(0.0, {0.0, 0.0, 100.0});
  SensorPose last = testing::nadir_pose(0.5, {0.0, 0.0, 100.0});
  auto samples = testing::raster_scan(first, 50, 10.0 * kDeg, flat, 0.01);
  PoseHistory poses(2);
  ASSERT_EQ(poses.append(first), PoseStatus::ok);
  ASSERT_EQ(poses.append(last), PoseStatus::ok);
  // Lines 30..34 are lost (one frame); a few samples have bad flags or ranges.
  std::vector<LidarSample> received;
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const int line = static_cast<int>(i / 50);
    if (line < 30 || line > 34) {
      received.push_back(samples[i]);
    }
  }
  received.at(7).flags = 0;
  received.at(8).range_m = std::nanf("");
  received.at(9).flags = kSampleValid | kSampleSaturated;
  received.at(10).pulse_time_s = 5.0;  // no pose
  for (const PlaneFitVariant v : kVariants) {
    HazardDetector d;
    ASSERT_TRUE(d.initialise(scan_config(50, 60, v)).ok());
    HazardResult result;
    ASSERT_EQ(d.process_scan(received, poses, nullptr, result), ScanStatus::ok);
    EXPECT_EQ(result.samples_invalid, 3);
    EXPECT_EQ(result.samples_without_pose, 1);
    EXPECT_EQ(result.samples_used, 45 * 50 - 4);
    ASSERT_TRUE(result.any_safe);
    // phi runs north: the lost lines map to a band of y; the site keeps the buffer from it.
    const double phi_lo = -5.0 * kDeg + 30.0 * 10.0 * kDeg / 50.0;
    const double phi_hi = -5.0 * kDeg + 35.0 * 10.0 * kDeg / 50.0;
    const double y_lo = 100.0 * std::tan(phi_lo);
    const double y_hi = 100.0 * std::tan(phi_hi);
    const double buffer_m = result.cell_size_m * footprint_cells(2.5, result.cell_size_m);
    EXPECT_TRUE(result.site_m.y() < y_lo - buffer_m || result.site_m.y() > y_hi + buffer_m)
        << result.site_m.y() << " band " << y_lo << ".." << y_hi << " " << to_string(v);
    const ElevationMap& m = d.elevation();
    const double half = 0.5 * (m.size() - 1);
    const int band_row = static_cast<int>(
        std::lround((0.5 * (y_lo + y_hi) - m.centre_y_m()) / m.cell_size_m() + half));
    EXPECT_FALSE(m.known(band_row, 30));
    EXPECT_EQ(d.selector().safe_map().at(band_row, 30), SafeClass::unknown);
  }
}

}  // namespace
}  // namespace lidar_hil::hazard
