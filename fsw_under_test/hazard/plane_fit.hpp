#pragma once
// Plane fitting for the smooth surface: least squares from the scatter matrix, least-median-of-
// squares (LMedSq) with outlier rejection, and least squares from window sums.
//
// A plane is n . x + d = 0 with |n| = 1 and n_z >= 0 (the normal points up, towards the
// geodetic normal z_L). Its height at (x, y) is z_s = -(n_x x + n_y y + d) / n_z (Eq. 6 with
// ERRATA item 2) and its incidence angle alpha = acos(n . n_g) (Eq. 7, n_g = z_L).
//
// LMedSq (paper, "Robust Plane Fitting"; Rousseeuw & Leroy): t random non-collinear triples,
// each defining a plane (Eq. 5); keep the plane with the least median squared distance r_med.
// Robust scale (ERRATA item 4) sigma_r = 1.4826 (1 + 5 / (m - 3)) sqrt(r_med), m points; a point
// is an outlier when its distance exceeds k sigma_r (k = 2.5 by default; m counts the points the
// median is scored on, see max_scored_points), with sigma_r floored
// at the range resolution so that flat, noise-free ground keeps its points. The inliers are
// refitted by least squares. A neighbourhood whose plain least-squares plane already leaves
// every point within k * (sigma floor) skips the triples (least_squares_first).
//
// Least squares from points: the normal is the eigenvector of the smallest eigenvalue of the
// centred scatter matrix (double, Eigen's iterative symmetric solver: exact for near-vertical
// planes and stable for repeated eigenvalues). Collinear or identical points have no plane.
//
// Least squares from window sums (per-cell variants): on the elevation grid x and y are exact
// cell centres and only z carries error, so the fit is the regression z = a x + b y + c, solved
// from the centred second moments; the 2 x 2 system is as well conditioned as the window's cell
// layout. For noise-free points it gives the same plane as the eigenvector method.
//
// Deterministic: randomness comes from a SplitMix64 the caller seeds. No allocation after
// allocate(), no exceptions.

#include <cmath>
#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>

namespace lidar_hil::hazard {

// Steele, Lea & Flood's SplitMix64: small, fast, and the same sequence on every platform.
class SplitMix64 {
 public:
  explicit SplitMix64(std::uint64_t seed) : state_(seed) {}
  [[nodiscard]] std::uint64_t next() {
    std::uint64_t z = (state_ += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30U)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27U)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31U);
  }
  // Uniform in [0, n), 1 <= n < 2^31 (Lemire's multiply-shift on the top 32 bits; bias
  // below n / 2^32, irrelevant for neighbourhoods of a few thousand points).
  [[nodiscard]] int below(int n) {
    return static_cast<int>(((next() >> 32U) * static_cast<std::uint64_t>(n)) >> 32U);
  }

 private:
  std::uint64_t state_;
};

struct Plane {
  Eigen::Vector3d normal{0.0, 0.0, 1.0};               // unit, n_z >= 0
  double d = 0.0;                                      // [m]
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();  // [m] a point on the plane
  bool valid = false;
};

// Incidence angle [rad] of the plane's normal against the geodetic normal (0, 0, 1).
[[nodiscard]] double incidence_rad(const Plane& plane);

// n_z below this: the plane is vertical for all practical purposes.
inline constexpr double kMinNormalZ = 1e-9;

// z_s at (x, y) [m]. For a plane within 1e-9 of vertical it returns the centroid's height.
[[nodiscard]] inline double plane_height_m(const Plane& plane, double x_m, double y_m) {
  const Eigen::Vector3d& n = plane.normal;
  if (n.z() < kMinNormalZ) {
    return plane.centroid.z();
  }
  return -(n.x() * x_m + n.y() * y_m + plane.d) / n.z();
}

// Signed distance of a point from the plane [m].
[[nodiscard]] inline double plane_distance_m(const Plane& plane, const Eigen::Vector3d& point) {
  return plane.normal.dot(point) + plane.d;
}

// Least squares through >= 3 non-collinear points. Returns false (plane invalid) otherwise.
[[nodiscard]] bool fit_plane_least_squares(std::span<const Eigen::Vector3d> points, Plane& plane);

// The plane through three points (Eq. 5), or false if they are collinear or coincide.
[[nodiscard]] bool plane_through(const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                 const Eigen::Vector3d& c, Plane& plane);

struct RobustFitSettings {
  int triples = 11;                      // t
  double outlier_threshold_sigma = 2.5;  // k
  double min_sigma_m = 0.02;             // [m] floor on sigma_r
  int max_scored_points = 64;  // median scored on at most this many (evenly strided) points
  // Try least squares on all points first and keep it when no point lies beyond
  // outlier_threshold_sigma * min_sigma_m of it (no triples drawn, triples_tried = 0).
  bool least_squares_first = true;
};

struct RobustFitResult {
  Plane plane;                // final plane (least-squares refit of the inliers)
  double median_sq_m2 = 0.0;  // [m^2] r_med of the best triple
  double sigma_m = 0.0;       // [m] robust scale used for rejection (after the floor)
  int inliers = 0;
  int triples_tried = 0;  // non-collinear triples evaluated (<= settings.triples)
};

class RobustPlaneFit {
 public:
  // Initialisation: room for up to max_points points per fit.
  void allocate(int max_points);

  // LMedSq + refit of points (at most max_points). inlier_mask, if not empty, has one entry
  // per point and receives 1 for inliers. Returns false if no non-collinear triple was found.
  [[nodiscard]] bool fit(std::span<const Eigen::Vector3d> points, const RobustFitSettings& settings,
                         SplitMix64& rng, RobustFitResult& result,
                         std::span<std::uint8_t> inlier_mask = {});

 private:
  std::vector<double> residuals_;
  std::vector<Eigen::Vector3d> inliers_;
  std::vector<std::uint8_t> flags_;  // inlier flags of the last classification pass
  std::vector<double> scored_x_;     // the scored points, coordinate by coordinate [m]
  std::vector<double> scored_y_;
  std::vector<double> scored_z_;
};

// Sums over a set of points (x, y, z), for window fits from integral images.
struct PlaneSums {
  double n = 0.0;
  double x = 0.0;
  double y = 0.0;
  double z = 0.0;
  double xx = 0.0;
  double xy = 0.0;
  double yy = 0.0;
  double xz = 0.0;
  double yz = 0.0;
  double cells = 0.0;  // known cells of the window (coverage); not used by the fit
};

// The regression z = mz + a (x - mx) + b (y - my) of summed points, from the centred second
// moments: (mx, my, mz) the centroid, (a, b) the gradient.
struct RegressionFit {
  double mx = 0.0;  // [m]
  double my = 0.0;  // [m]
  double mz = 0.0;  // [m]
  double a = 0.0;   // dz/dx
  double b = 0.0;   // dz/dy
  [[nodiscard]] double height_m(double x_m, double y_m) const {
    return mz + a * (x_m - mx) + b * (y_m - my);
  }
};

// A scatter whose smaller principal value is below this fraction of the trace is a line.
inline constexpr double kMinRegressionDet = 1e-12;

// False if fewer than 3 points, their (x, y) are collinear, or the gradient is not finite.
// Inline: the per-cell variants call it once per cell.
[[nodiscard]] inline bool solve_regression(const PlaneSums& s, RegressionFit& fit) {
  if (s.n < 3.0) {
    return false;
  }
  const double inv_n = 1.0 / s.n;
  const double mx = s.x * inv_n;
  const double my = s.y * inv_n;
  const double mz = s.z * inv_n;
  const double cxx = s.xx - s.x * mx;
  const double cxy = s.xy - s.x * my;
  const double cyy = s.yy - s.y * my;
  const double cxz = s.xz - s.x * mz;
  const double cyz = s.yz - s.y * mz;
  const double det = cxx * cyy - cxy * cxy;
  const double trace = cxx + cyy;
  if (!(det > kMinRegressionDet * trace * trace) || !std::isfinite(det)) {
    return false;
  }
  const double inv_det = 1.0 / det;
  fit.mx = mx;
  fit.my = my;
  fit.mz = mz;
  fit.a = (cxz * cyy - cyz * cxy) * inv_det;
  fit.b = (cyz * cxx - cxz * cxy) * inv_det;
  return std::isfinite(fit.a) && std::isfinite(fit.b) && std::isfinite(mz);
}

// The incidence angle atan(|gradient|) [rad] of a plane with gradient (a, b), i.e. acos(n_z):
// Cephes' single-precision arctangent (range reduction at tan(pi/8) and tan(3 pi/8), a degree-9
// odd polynomial), within 1e-7 rad of std::atan and several times faster; inlined because the
// per-cell variants need one per cell. (acos(n_z) in float, the obvious alternative, loses
// ~3e-4 rad near vertical normals: its argument's spacing near 1 is 6e-8.)
[[nodiscard]] inline float incidence_from_gradient(double a, double b) {
  constexpr double kTan3PiOver8 = 2.414213562373095;
  constexpr double kTanPiOver8 = 0.41421356237309503;
  constexpr double kPiOver2 = 1.5707963267948966;
  constexpr double kPiOver4 = 0.7853981633974483;
  double x = std::sqrt(a * a + b * b);
  if (!(x <= 1e300)) {
    return static_cast<float>(kPiOver2);  // infinite (or NaN) gradient: vertical
  }
  double offset = 0.0;
  if (x > kTan3PiOver8) {
    offset = kPiOver2;
    x = -1.0 / x;
  } else if (x > kTanPiOver8) {
    offset = kPiOver4;
    x = (x - 1.0) / (x + 1.0);
  }
  const double z = x * x;
  const double p =
      (((8.05374449538e-2 * z - 1.38776856032e-1) * z + 1.99777106478e-1) * z - 3.33329491539e-1) *
          z * x +
      x;
  return static_cast<float>(offset + p);
}

// The same regression as a Plane (unit normal (-a, -b, 1) / |.|, through the centroid).
[[nodiscard]] bool fit_plane_from_sums(const PlaneSums& sums, Plane& plane);

}  // namespace lidar_hil::hazard
