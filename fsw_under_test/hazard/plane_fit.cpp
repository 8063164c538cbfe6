#include "fsw_under_test/hazard/plane_fit.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Eigenvalues>

namespace lidar_hil::hazard {

namespace {

// Below this sine of the angle between two triple edges the triple counts as collinear.
constexpr double kMinTripleSine = 1e-6;
// A scatter matrix whose middle eigenvalue is below this fraction of the largest is a line.
constexpr double kMinEigenRatio = 1e-12;
// Eigen's closed-form 3 x 3 solver is exact enough when the smallest eigenvalue stands this
// far (relative to the largest) from the next; closer, the iterative solver decides.
constexpr double kDirectSolverGap = 1e-3;
// Consistency factor of the median absolute deviation for Gaussian errors (Rousseeuw & Leroy).
constexpr double kMadConsistency = 1.4826;
constexpr double kSmallSampleCorrection = 5.0;
// Draws per wanted triple before giving up on finding non-collinear ones.
constexpr int kDrawsPerTriple = 4;
// Reject-and-refit passes after LMedSq (the first around the triple's plane).
constexpr int kClassificationPasses = 2;
// Safety factor on the eigenvalue bound that proves a patch is not clean (rounding of det).
constexpr double kCleanBoundMargin = 1.01;

void orient_up(Plane& plane) {
  if (plane.normal.z() < 0.0) {
    plane.normal = -plane.normal;
  }
  plane.d = -plane.normal.dot(plane.centroid);
}

}  // namespace

double incidence_rad(const Plane& plane) {
  return std::acos(std::clamp(plane.normal.z(), -1.0, 1.0));
}

namespace {

// The centroid and the centred scatter matrix of >= 3 points; false if fewer or not finite.
[[nodiscard]] bool scatter_of(std::span<const Eigen::Vector3d> points, Eigen::Vector3d& centroid,
                              Eigen::Matrix3d& scatter) {
  if (points.size() < 3) {
    return false;
  }
  centroid = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : points) {
    centroid += p;
  }
  centroid /= static_cast<double>(points.size());
  scatter = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3d& p : points) {
    const Eigen::Vector3d q = p - centroid;
    scatter.noalias() += q * q.transpose();
  }
  return scatter.allFinite();
}

// The least-squares plane from a scatter matrix: the eigenvector of its smallest eigenvalue.
[[nodiscard]] bool plane_from_scatter(const Eigen::Vector3d& centroid,
                                      const Eigen::Matrix3d& scatter, Plane& plane) {
  plane.valid = false;
  // The closed-form solver first (a few hundred ns cheaper per plane); near-repeated smallest
  // eigenvalues, where its eigenvector loses accuracy, go to the iterative QL solver.
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver;
  solver.computeDirect(scatter);
  Eigen::Vector3d eigenvalues = solver.eigenvalues();  // ascending
  if (!(eigenvalues(2) > 0.0) ||
      !(eigenvalues(1) - eigenvalues(0) > kDirectSolverGap * eigenvalues(2))) {
    solver.compute(scatter);
    if (solver.info() != Eigen::Success) {
      return false;
    }
    eigenvalues = solver.eigenvalues();
  }
  if (!(eigenvalues(2) > 0.0) || eigenvalues(1) <= kMinEigenRatio * eigenvalues(2)) {
    return false;  // identical or collinear points
  }
  plane.normal = solver.eigenvectors().col(0).normalized();
  plane.centroid = centroid;
  orient_up(plane);
  plane.valid = true;
  return true;
}

}  // namespace

bool fit_plane_least_squares(std::span<const Eigen::Vector3d> points, Plane& plane) {
  plane.valid = false;
  Eigen::Vector3d centroid;
  Eigen::Matrix3d scatter;
  return scatter_of(points, centroid, scatter) && plane_from_scatter(centroid, scatter, plane);
}

bool plane_through(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c,
                   Plane& plane) {
  const Eigen::Vector3d ab = b - a;
  const Eigen::Vector3d ac = c - a;
  const Eigen::Vector3d n = ab.cross(ac);
  // |ab x ac| = |ab| |ac| sin(angle): compared squared, one square root per triple.
  const double scale_sq = ab.squaredNorm() * ac.squaredNorm();
  const double n_sq = n.squaredNorm();
  if (!(scale_sq > 0.0) || !(n_sq > kMinTripleSine * kMinTripleSine * scale_sq)) {
    plane.valid = false;
    return false;
  }
  plane.normal = n / std::sqrt(n_sq);
  plane.centroid = (a + b + c) / 3.0;
  orient_up(plane);
  plane.valid = true;
  return true;
}

void RobustPlaneFit::allocate(int max_points) {
  residuals_.assign(static_cast<std::size_t>(max_points), 0.0);
  inliers_.assign(static_cast<std::size_t>(max_points), Eigen::Vector3d::Zero());
  flags_.assign(static_cast<std::size_t>(max_points), 0U);
  scored_x_.assign(static_cast<std::size_t>(max_points), 0.0);
  scored_y_.assign(static_cast<std::size_t>(max_points), 0.0);
  scored_z_.assign(static_cast<std::size_t>(max_points), 0.0);
}

bool RobustPlaneFit::fit(std::span<const Eigen::Vector3d> points, const RobustFitSettings& settings,
                         SplitMix64& rng, RobustFitResult& result,
                         std::span<std::uint8_t> inlier_mask) {
  result = RobustFitResult{};
  const int m = static_cast<int>(std::min(points.size(), residuals_.size()));
  if (m < 3) {
    return false;
  }
  // Clean neighbourhoods first: when the least-squares plane of all points leaves every point
  // within the rejection limit at the noise floor (k * min_sigma_m), there is no outlier for
  // LMedSq to find at that resolution, and its refit of all points would be this same plane.
  // Most patches of smooth ground end here; any rock or step sends the patch on to LMedSq.
  Plane lsq;  // least squares of all points, when defined
  Eigen::Vector3d centroid;
  Eigen::Matrix3d scatter;
  const double clean_limit = settings.outlier_threshold_sigma * settings.min_sigma_m;
  if (settings.least_squares_first &&
      scatter_of(points.first(static_cast<std::size_t>(m)), centroid, scatter)) {
    // The least-squares plane leaves sum r_i^2 = lambda_0 (the smallest eigenvalue), and
    // lambda_0 >= 4 det / trace^2 (det = l0 l1 l2 with l1 l2 <= (trace / 2)^2). Above
    // m limit^2 some point lies beyond the limit: the patch is not clean, and the eigen-solve is
    // skipped (kCleanBoundMargin covers rounding). Skipping changes nothing: below, the plane
    // is used only when every point is an inlier, and the refit of those same points in the
    // same order gives it bit for bit.
    const double trace = scatter.trace();
    const double bound = 4.0 * scatter.determinant();
    const bool surely_dirty =
        trace > 0.0 && bound > kCleanBoundMargin * m * clean_limit * clean_limit * trace * trace;
    if (!surely_dirty && plane_from_scatter(centroid, scatter, lsq)) {
      const double limit = clean_limit;
      bool clean = true;
      for (int i = 0; i < m && clean; ++i) {
        clean = !(std::abs(plane_distance_m(lsq, points[static_cast<std::size_t>(i)])) > limit);
      }
      if (clean) {
        result.plane = lsq;
        result.sigma_m = settings.min_sigma_m;
        result.inliers = m;
        for (std::size_t i = 0; i < inlier_mask.size(); ++i) {
          inlier_mask[i] = 1U;
        }
        return true;
      }
    }
  }
  // Triples come from all m points; the median is scored on every stride-th point (at most
  // max_scored_points of them, spread evenly over the neighbourhood), which ranks planes almost as
  // well at a fraction of the cost on large neighbourhoods. Rejection and refit use all points.
  const int max_scored = std::max(settings.max_scored_points, 3);
  const int stride = (m + max_scored - 1) / max_scored;
  const int scored = (m + stride - 1) / stride;
  const auto median_index = static_cast<std::ptrdiff_t>(scored / 2);
  for (int k = 0; k < scored; ++k) {
    const Eigen::Vector3d& p =
        points[static_cast<std::size_t>(k) * static_cast<std::size_t>(stride)];
    scored_x_[static_cast<std::size_t>(k)] = p.x();
    scored_y_[static_cast<std::size_t>(k)] = p.y();
    scored_z_[static_cast<std::size_t>(k)] = p.z();
  }
  double best_median = std::numeric_limits<double>::infinity();
  Plane best;
  Plane candidate;
  const int max_draws = kDrawsPerTriple * settings.triples;
  for (int draw = 0; draw < max_draws && result.triples_tried < settings.triples; ++draw) {
    const int ia = rng.below(m);
    int ib = rng.below(m - 1);
    ib += ib >= ia ? 1 : 0;
    int ic = rng.below(m - 2);
    const int lo = std::min(ia, ib);
    const int hi = std::max(ia, ib);
    ic += ic >= lo ? 1 : 0;
    ic += ic >= hi ? 1 : 0;
    if (!plane_through(points[static_cast<std::size_t>(ia)], points[static_cast<std::size_t>(ib)],
                       points[static_cast<std::size_t>(ic)], candidate)) {
      continue;
    }
    ++result.triples_tried;
    // The candidate's median beats the best only if more than m / 2 squared residuals lie below
    // the best median: count them (all of them, branch-free over the scored points' separate
    // coordinate arrays, which the compiler vectorises), and select the median only then. The
    // residual is n . p + d summed in Eigen's order for a 3-vector dot product, so it is the
    // same number plane_distance_m gives.
    const int needed = static_cast<int>(median_index) + 1;
    const double nx = candidate.normal.x();
    const double ny = candidate.normal.y();
    const double nz = candidate.normal.z();
    const double d = candidate.d;
    int below = 0;
    for (int k = 0; k < scored; ++k) {
      const auto uk = static_cast<std::size_t>(k);
      const double r = ((nx * scored_x_[uk] + ny * scored_y_[uk]) + nz * scored_z_[uk]) + d;
      const double r2 = r * r;
      residuals_[uk] = r2;
      below += r2 < best_median ? 1 : 0;
    }
    if (below < needed) {
      continue;
    }
    std::nth_element(residuals_.begin(), residuals_.begin() + median_index,
                     residuals_.begin() + scored);
    const double median = residuals_[static_cast<std::size_t>(median_index)];
    if (median < best_median) {
      best_median = median;
      best = candidate;
    }
  }
  if (!best.valid) {
    return false;
  }
  const double correction = scored > 3
                                ? 1.0 + kSmallSampleCorrection / static_cast<double>(scored - 3)
                                : std::numeric_limits<double>::infinity();
  const double sigma =
      std::max(kMadConsistency * correction * std::sqrt(best_median), settings.min_sigma_m);
  const double limit = settings.outlier_threshold_sigma * sigma;
  // Reject around the best triple's plane, refit the inliers; then classify once more around the
  // refit and refit again. The second pass matters: a triple's plane carries the noise of three
  // points, and a slab around it clips the noise of a patch's far side asymmetrically.
  Plane reference = best;
  int count = 0;
  for (int pass = 0; pass < kClassificationPasses; ++pass) {
    count = 0;
    bool changed = pass == 0;
    for (int i = 0; i < m; ++i) {
      const Eigen::Vector3d& p = points[static_cast<std::size_t>(i)];
      const bool inlier = !(std::abs(plane_distance_m(reference, p)) > limit);
      if (inlier) {
        inliers_[static_cast<std::size_t>(count++)] = p;
      }
      const std::uint8_t flag = inlier ? 1U : 0U;
      changed = changed || flags_[static_cast<std::size_t>(i)] != flag;
      flags_[static_cast<std::size_t>(i)] = flag;
    }
    if (!changed) {
      break;  // same inliers as the last refit: the same plane
    }
    if (count == m && lsq.valid) {
      reference = lsq;  // every point an inlier: the refit is the least-squares plane above
      continue;
    }
    Plane refit;
    if (!fit_plane_least_squares(
            std::span<const Eigen::Vector3d>(inliers_.data(), static_cast<std::size_t>(count)),
            refit)) {
      break;  // keep the last good plane (the triple's, on the first pass)
    }
    reference = refit;
  }
  result.plane = reference;
  for (std::size_t i = 0; i < inlier_mask.size() && i < static_cast<std::size_t>(m); ++i) {
    inlier_mask[i] = flags_[i];
  }
  result.median_sq_m2 = best_median;
  result.sigma_m = std::isfinite(sigma) ? sigma : 0.0;
  result.inliers = count;
  return true;
}

bool fit_plane_from_sums(const PlaneSums& s, Plane& plane) {
  plane.valid = false;
  RegressionFit fit;
  if (!solve_regression(s, fit)) {
    return false;
  }
  const Eigen::Vector3d n(-fit.a, -fit.b, 1.0);
  plane.normal = n.normalized();
  plane.centroid = Eigen::Vector3d(fit.mx, fit.my, fit.mz);
  plane.d = -plane.normal.dot(plane.centroid);
  plane.valid = plane.normal.allFinite();
  return plane.valid;
}

}  // namespace lidar_hil::hazard
