#include "fsw_under_test/hazard/plane_fit.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include <gtest/gtest.h>

#include "fsw_under_test/hazard/hazard_config.hpp"

namespace lidar_hil::hazard {
namespace {

// Points of a k x k grid (spacing s) on the plane z = a x + b y + c.
std::vector<Eigen::Vector3d> plane_grid(int k, double s, double a, double b, double c) {
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < k; ++i) {
    for (int j = 0; j < k; ++j) {
      const double x = (j - 0.5 * (k - 1)) * s;
      const double y = (i - 0.5 * (k - 1)) * s;
      pts.emplace_back(x, y, a * x + b * y + c);
    }
  }
  return pts;
}

Eigen::Vector3d normal_of(double a, double b) { return Eigen::Vector3d(-a, -b, 1.0).normalized(); }

TEST(PlaneFit, LeastSquaresRecoversATiltedPlaneExactly) {
  const double a = std::tan(12.0 * M_PI / 180.0);
  const auto pts = plane_grid(7, 0.3, a, -0.05, 4.0);
  Plane p;
  ASSERT_TRUE(fit_plane_least_squares(pts, p));
  EXPECT_LT((p.normal - normal_of(a, -0.05)).norm(), 1e-12);
  // Both x-y eigenvalues of a square grid are equal (a repeated eigenvalue): still exact.
  EXPECT_NEAR(incidence_rad(p), std::acos(normal_of(a, -0.05).z()), 1e-12);
  EXPECT_NEAR(plane_height_m(p, 1.0, 2.0), a * 1.0 - 0.05 * 2.0 + 4.0, 1e-12);
}

TEST(PlaneFit, LeastSquaresHandlesNearVerticalPlanes) {
  // A wall x = 0.001 z + 2 sampled over y and z: normal ~ (1, 0, -0.001) -> oriented up.
  std::vector<Eigen::Vector3d> pts;
  for (int i = 0; i < 6; ++i) {
    for (int j = 0; j < 6; ++j) {
      const double y = i * 0.2;
      const double z = j * 0.5;
      pts.emplace_back(0.001 * z + 2.0, y, z);
    }
  }
  Plane p;
  ASSERT_TRUE(fit_plane_least_squares(pts, p));
  const Eigen::Vector3d expected = Eigen::Vector3d(-1.0, 0.0, 0.001).normalized();
  EXPECT_LT((p.normal - expected).norm(), 1e-12);
  EXPECT_NEAR(incidence_rad(p), std::acos(expected.z()), 1e-9);
  EXPECT_GT(p.normal.z(), 0.0);
  EXPECT_TRUE(std::isfinite(plane_height_m(p, 0.0, 0.0)));
  // An exactly vertical wall: height falls back to the centroid, never inf or NaN.
  for (auto& q : pts) {
    q.x() = 2.0;
  }
  ASSERT_TRUE(fit_plane_least_squares(pts, p));
  EXPECT_NEAR(incidence_rad(p), M_PI / 2, 1e-12);
  EXPECT_TRUE(std::isfinite(plane_height_m(p, 5.0, 5.0)));
}

TEST(PlaneFit, IdenticalAndCollinearPointsHaveNoPlane) {
  const std::vector<Eigen::Vector3d> same(10, Eigen::Vector3d(1, 2, 3));
  Plane p;
  EXPECT_FALSE(fit_plane_least_squares(same, p));
  EXPECT_FALSE(p.valid);
  std::vector<Eigen::Vector3d> line;
  for (int i = 0; i < 10; ++i) {
    line.emplace_back(i * 0.1, i * 0.2, i * 0.05);
  }
  EXPECT_FALSE(fit_plane_least_squares(line, p));
  EXPECT_FALSE(plane_through(line[0], line[3], line[7], p));
  EXPECT_FALSE(plane_through(same[0], same[1], same[2], p));
  const std::vector<Eigen::Vector3d> two(2, Eigen::Vector3d::Zero());
  EXPECT_FALSE(fit_plane_least_squares(two, p));
}

TEST(PlaneFit, PlaneThroughThreePointsIsEq5) {
  Plane p;
  ASSERT_TRUE(plane_through({0, 0, 1}, {1, 0, 1.5}, {0, 1, 1}, p));
  // z = 0.5 x + 1 -> n ~ (-0.5, 0, 1).
  EXPECT_LT((p.normal - normal_of(0.5, 0.0)).norm(), 1e-15);
  EXPECT_NEAR(plane_height_m(p, 2.0, 7.0), 2.0, 1e-14);
}

TEST(PlaneFit, LmedsqRejectsRocksAndKeepsTheGround) {
  // 11 x 11 cells at 0.25 m on a 10 deg slope with 2 cm alternating noise; 20 cells of rock
  // 0.6 m high (17 %). LMedSq must find the slope and flag exactly the rocks.
  const double a = std::tan(10.0 * M_PI / 180.0);
  auto pts = plane_grid(11, 0.25, a, 0.0, 0.0);
  std::vector<bool> rock(pts.size(), false);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    pts[i].z() += (i % 2 == 0 ? 0.01 : -0.01);
    if (i % 6 == 0) {
      pts[i].z() += 0.6;
      rock[i] = true;
    }
  }
  RobustPlaneFit fit;
  fit.allocate(static_cast<int>(pts.size()));
  RobustFitSettings settings;
  settings.triples = 11;
  SplitMix64 rng(42);
  RobustFitResult result;
  std::vector<std::uint8_t> mask(pts.size(), 0U);
  ASSERT_TRUE(fit.fit(pts, settings, rng, result, mask));
  EXPECT_NEAR(incidence_rad(result.plane), 10.0 * M_PI / 180.0, 0.3 * M_PI / 180.0);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    EXPECT_EQ(mask[i] == 1U, !rock[i]) << i;
  }
  EXPECT_EQ(result.inliers, static_cast<int>(std::count(rock.begin(), rock.end(), false)));
  // Least squares on all points is pulled up by the rocks (mean offset 0.6 * 21/121 = 0.10 m).
  Plane lsq;
  ASSERT_TRUE(fit_plane_least_squares(pts, lsq));
  EXPECT_GT(std::abs(plane_height_m(lsq, 0, 0) - plane_height_m(result.plane, 0, 0)), 0.08);
}

TEST(PlaneFit, LmedsqIsDeterministicForASeed) {
  auto pts = plane_grid(9, 0.5, 0.1, 0.2, 0.0);
  for (std::size_t i = 0; i < pts.size(); i += 5) {
    pts[i].z() += 1.0;
  }
  RobustPlaneFit fit;
  fit.allocate(81);
  RobustFitSettings settings;
  RobustFitResult r1;
  RobustFitResult r2;
  SplitMix64 g1(7);
  SplitMix64 g2(7);
  ASSERT_TRUE(fit.fit(pts, settings, g1, r1));
  ASSERT_TRUE(fit.fit(pts, settings, g2, r2));
  EXPECT_EQ(r1.plane.normal, r2.plane.normal);
  EXPECT_EQ(r1.plane.d, r2.plane.d);
  EXPECT_EQ(r1.median_sq_m2, r2.median_sq_m2);
}

TEST(PlaneFit, LmedsqFailsCleanlyOnDegenerateNeighbourhoods) {
  RobustPlaneFit fit;
  fit.allocate(16);
  RobustFitSettings settings;
  SplitMix64 rng(1);
  RobustFitResult result;
  const std::vector<Eigen::Vector3d> same(16, Eigen::Vector3d(0.5, 0.5, 0.5));
  EXPECT_FALSE(fit.fit(same, settings, rng, result));
  std::vector<Eigen::Vector3d> line;
  for (int i = 0; i < 16; ++i) {
    line.emplace_back(i, 0.0, 0.3 * i);
  }
  EXPECT_FALSE(fit.fit(line, settings, rng, result));
  EXPECT_FALSE(result.plane.valid);
}

TEST(PlaneFit, FlatNoiseFreeGroundKeepsEveryPoint) {
  // r_med = 0 would make sigma_r = 0; the floor keeps all points of an exact plane.
  const auto pts = plane_grid(5, 1.0, 0.0, 0.0, 2.0);
  RobustPlaneFit fit;
  fit.allocate(25);
  RobustFitSettings settings;
  settings.least_squares_first = false;  // exercise the LMedSq path itself
  SplitMix64 rng(3);
  RobustFitResult result;
  ASSERT_TRUE(fit.fit(pts, settings, rng, result));
  EXPECT_EQ(result.inliers, 25);
  EXPECT_NEAR(incidence_rad(result.plane), 0.0, 1e-12);
}

TEST(PlaneFit, SumsRegressionAgreesWithTheEigenvectorOnExactPlanes) {
  const auto pts = plane_grid(9, 0.2, -0.3, 0.15, 1.0);
  PlaneSums s;
  for (const auto& p : pts) {
    s.n += 1;
    s.x += p.x();
    s.y += p.y();
    s.z += p.z();
    s.xx += p.x() * p.x();
    s.xy += p.x() * p.y();
    s.yy += p.y() * p.y();
    s.xz += p.x() * p.z();
    s.yz += p.y() * p.z();
  }
  Plane from_sums;
  Plane from_eigen;
  ASSERT_TRUE(fit_plane_from_sums(s, from_sums));
  ASSERT_TRUE(fit_plane_least_squares(pts, from_eigen));
  EXPECT_LT((from_sums.normal - from_eigen.normal).norm(), 1e-12);
  EXPECT_NEAR(plane_height_m(from_sums, 0.3, -0.2), plane_height_m(from_eigen, 0.3, -0.2), 1e-12);
  // Collinear x-y layout (one row): no plane.
  PlaneSums row;
  for (int i = 0; i < 5; ++i) {
    row.n += 1;
    row.x += i;
    row.xx += i * i;
    row.z += 1;
    row.xz += i;
  }
  EXPECT_FALSE(fit_plane_from_sums(row, from_sums));
}

}  // namespace
}  // namespace lidar_hil::hazard

namespace lidar_hil::hazard {
namespace {

TEST(PlaneFit, CleanPatchesSkipTheTriplesAndRockyOnesDoNot) {
  // 7 x 7 at 0.5 m on a 5 deg slope with +-1.5 cm noise: every point within 2.5 x 2 cm of the
  // least-squares plane, so no triple is drawn and the plane is the least-squares one.
  auto pts = plane_grid(7, 0.5, std::tan(5.0 * M_PI / 180.0), 0.0, 1.0);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    pts[i].z() += (i % 3 == 0 ? 0.015 : -0.0075);
  }
  RobustPlaneFit fit;
  fit.allocate(49);
  RobustFitSettings settings;
  SplitMix64 rng(5);
  RobustFitResult result;
  ASSERT_TRUE(fit.fit(pts, settings, rng, result));
  EXPECT_EQ(result.triples_tried, 0);
  EXPECT_EQ(result.inliers, 49);
  Plane lsq;
  ASSERT_TRUE(fit_plane_least_squares(pts, lsq));
  EXPECT_LT((result.plane.normal - lsq.normal).norm(), 1e-15);
  // One 30 cm rock: the fast path refuses, LMedSq runs and rejects exactly the rock.
  pts[24].z() += 0.3;
  std::vector<std::uint8_t> mask(49, 0U);
  ASSERT_TRUE(fit.fit(pts, settings, rng, result, mask));
  EXPECT_GT(result.triples_tried, 0);
  EXPECT_EQ(result.inliers, 48);
  EXPECT_EQ(mask[24], 0U);
  EXPECT_NEAR(incidence_rad(result.plane), 5.0 * M_PI / 180.0, 0.2 * M_PI / 180.0);
}

TEST(PlaneFit, CleanPatchesAtTheLimitStayCleanAndDirtyOnesMatchLmedsqAlone) {
  // The fast path skips the eigen-solve when an eigenvalue bound proves some point lies beyond
  // the limit. Every point at 4.7 cm of the plane (limit 2.5 x 2 cm): the sum of squared
  // residuals is 0.88 m limit^2, just under the bound's threshold, and the patch must stay clean.
  auto pts = plane_grid(7, 0.5, std::tan(5.0 * M_PI / 180.0), 0.02, 1.0);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    pts[i].z() += ((i / 7 + i % 7) % 2 == 0 ? 0.047 : -0.047);
  }
  RobustPlaneFit fit;
  fit.allocate(49);
  RobustFitSettings settings;
  SplitMix64 rng(9);
  RobustFitResult result;
  ASSERT_TRUE(fit.fit(pts, settings, rng, result));
  EXPECT_EQ(result.triples_tried, 0);
  EXPECT_EQ(result.inliers, 49);
  // Three rocks of 0.4-0.6 m: the bound fires, and the result is bit for bit LMedSq without the
  // least-squares fast path (same random triples, same refits).
  pts[10].z() += 0.4;
  pts[24].z() += 0.6;
  pts[40].z() += 0.5;
  SplitMix64 rng_a(21);
  SplitMix64 rng_b(21);
  RobustFitResult with_fast_path;
  RobustFitResult lmedsq_only;
  ASSERT_TRUE(fit.fit(pts, settings, rng_a, with_fast_path));
  settings.least_squares_first = false;
  ASSERT_TRUE(fit.fit(pts, settings, rng_b, lmedsq_only));
  EXPECT_GT(with_fast_path.triples_tried, 0);
  EXPECT_EQ(with_fast_path.plane.normal, lmedsq_only.plane.normal);
  EXPECT_EQ(with_fast_path.plane.d, lmedsq_only.plane.d);
  EXPECT_EQ(with_fast_path.inliers, 46);
}

}  // namespace
}  // namespace lidar_hil::hazard

namespace lidar_hil::hazard {
namespace {

TEST(PlaneFit, IncidenceFromGradientMatchesTheArctangent) {
  // Against std::atan in double over slopes from 0 to near vertical, across both range-reduction
  // boundaries (tan(pi/8), tan(3 pi/8)), in every gradient direction.
  double worst = 0.0;
  for (int i = 0; i <= 20000; ++i) {
    const double g = std::pow(10.0, -6.0 + 10.0 * i / 20000.0);  // |gradient| 1e-6 .. 1e4
    const double dir = 0.37 * i;
    const double a = g * std::cos(dir);
    const double b = g * std::sin(dir);
    const double expected = std::atan(std::hypot(a, b));
    worst =
        std::max(worst, std::abs(static_cast<double>(incidence_from_gradient(a, b)) - expected));
  }
  EXPECT_LT(worst, 1e-7);
  EXPECT_EQ(incidence_from_gradient(0.0, 0.0), 0.0F);
  EXPECT_NEAR(incidence_from_gradient(std::tan(13.0 * kDegree), 0.0), 13.0 * kDegree, 1e-7);
  EXPECT_FLOAT_EQ(incidence_from_gradient(std::numeric_limits<double>::infinity(), 0.0),
                  static_cast<float>(M_PI / 2));
  EXPECT_FLOAT_EQ(incidence_from_gradient(std::numeric_limits<double>::quiet_NaN(), 0.0),
                  static_cast<float>(M_PI / 2));
}

}  // namespace
}  // namespace lidar_hil::hazard
