#pragma once
// The adaptive mode's plane model, ray by ray (internal to emulator/lidar; the formulas are
// ScanningLidar::adaptive_from_plane's, scanning_lidar.hpp states them): for each bundle ray, its
// range on the footprint plane (clamped to its interval), the interval [lo, hi] the true range
// lies in, and the energies at those three ranges. Nothing is carried from one ray to the next
// (the sums, extremes and sorts come after, in ray order), so the compiler vectorizes the loop
// in plane_model_avx512.cpp, eight rays a vector; that build is compiled for AVX-512 and chosen
// at run time where the CPU has it. The x86-64 baseline build (scanning_lidar.cpp) stays scalar
// (GCC 12 does not vectorize it for SSE2). Both are compiled without fused multiply-adds
// (-ffp-contract=off there; the baseline has none), so they give the same bits: every operation
// is an IEEE one of the same operands in the same order, lane by lane.
//
// The loop is defined here, in an unnamed namespace, so that each translation unit that includes
// this header has its own copy built for its own instruction set (an inline function with
// external linkage would be one definition, which the linker could take from the AVX-512 unit
// for every caller).

#include <algorithm>
#include <cstddef>
#include <cstdint>

namespace lidar_hil::lidar::detail {

struct PlaneModelInput {
  const double* dirs = nullptr;       // ray k's unit direction at dirs[3k .. 3k + 2] (x, y, z)
  const double* link_J_m2 = nullptr;  // ray k's weight times the link constant [J m^2]
  std::size_t count = 0;
  double slope_x = 0.0;  // the plane's dz/dx, dz/dy
  double slope_y = 0.0;
  double plane_offset_m = 0.0;  // the plane's height under the origin minus the origin's, < 0
  double deviation_m = 0.0;     // the terrain lies within +-deviation_m of the plane
  double top_gap_m = 0.0;       // the bound's top and low heights minus the origin's
  double low_gap_m = 0.0;
  double inv_plane_norm = 0.0;  // 1 / sqrt(1 + slope^2)
  double inv_norm_hi = 0.0;     // 1 / the largest and smallest sqrt(1 + |gradient|^2)
  double inv_norm_lo = 0.0;
  double grad_x_lo = 0.0;  // the box of surface gradients over the footprint
  double grad_x_hi = 0.0;
  double grad_y_lo = 0.0;
  double grad_y_hi = 0.0;
  double max_range_m = 0.0;
  double min_range_m = 0.0;  // a range must exceed it (the 1 / R^2 guard)
};

// Ray k's results at index k of each array (count entries each).
struct PlaneModelOutput {
  double* t_model_m;  // the plane's range, clamped to [lo, hi]
  double* e_model_J;  // the energy there (the plane's normal)
  double* lo_m;       // the interval the true range lies in
  double* hi_m;
  double* e_early_J;   // the largest energy, at lo
  double* e_late_J;    // the smallest energy, at hi
  std::int64_t* fits;  // 1 where the ray meets the plane and its interval is a usable range
};

namespace {

// The loop, on restrict-qualified parameters: every array is its own (GCC honours restrict on
// parameters; on local pointers it would compare every pair of arrays at run time, and with seven
// outputs that is past its limit of checks, so the loop would not be vectorized).
inline void plane_model_rays_loop(const PlaneModelInput p, const double* __restrict d,
                                  const double* __restrict w_k, double* __restrict t_model_m,
                                  double* __restrict e_model_J, double* __restrict lo_m,
                                  double* __restrict hi_m, double* __restrict e_early_J,
                                  double* __restrict e_late_J, std::int64_t* __restrict fits) {
  for (std::size_t k = 0; k < p.count; ++k) {
    const double dx = d[3 * k];
    const double dy = d[3 * k + 1];
    const double dz = d[3 * k + 2];
    // Ray against the plane: a_z + t b_z = z_c + s_x (a_x + t b_x - x_c) + s_y (...).
    const double denom = dz - p.slope_x * dx - p.slope_y * dy;
    const double inv_denom = 1.0 / denom;
    const double t_plane = p.plane_offset_m * inv_denom;
    const double e = -p.deviation_m * inv_denom;  // the terrain is within +-deviation of it
    const double inv_dz = 1.0 / dz;
    const double lo = std::max(t_plane - e, p.top_gap_m * inv_dz);
    const double hi = std::min(t_plane + e, p.low_gap_m * inv_dz);
    // The ray fits where it meets the plane going down (not grazing, not leaving it) and its
    // interval is a usable range; & rather than &&: no branch in the loop (which would keep it
    // from being vectorized).
    const std::int64_t ok = std::int64_t{denom < -1e-6} & std::int64_t{lo <= hi} &
                            std::int64_t{hi <= p.max_range_m} & std::int64_t{lo > p.min_range_m};
    const double w = w_k[k];
    const double num_plane = p.slope_x * dx + p.slope_y * dy - dz;
    const double cos_plane = std::max(0.0, num_plane * p.inv_plane_norm);
    // cos(incidence) over the gradient box: the numerator is linear in the gradient, so its
    // extremes are at the box's corners.
    const double v00 = p.grad_x_lo * dx + p.grad_y_lo * dy - dz;
    const double v01 = p.grad_x_lo * dx + p.grad_y_hi * dy - dz;
    const double v10 = p.grad_x_hi * dx + p.grad_y_lo * dy - dz;
    const double v11 = p.grad_x_hi * dx + p.grad_y_hi * dy - dz;
    const double num_lo = std::min(std::min(v00, v01), std::min(v10, v11));
    const double num_hi = std::max(std::max(v00, v01), std::max(v10, v11));
    const double cos_lo = std::max(0.0, num_lo) * p.inv_norm_hi;
    const double cos_hi = std::max(0.0, num_hi) * p.inv_norm_lo;
    const double t_model = std::min(std::max(t_plane, lo), hi);
    // 1 / R^2 of the three ranges from one division.
    const double m2 = t_model * t_model;
    const double lo2 = lo * lo;
    const double hi2 = hi * hi;
    const double inv_all = 1.0 / (m2 * lo2 * hi2);
    t_model_m[k] = t_model;
    e_model_J[k] = w * cos_plane * (inv_all * lo2 * hi2);
    lo_m[k] = lo;
    hi_m[k] = hi;
    e_early_J[k] = w * cos_hi * (inv_all * m2 * hi2);
    e_late_J[k] = w * cos_lo * (inv_all * m2 * lo2);
    fits[k] = ok;
  }
}

inline void plane_model_rays_body(const PlaneModelInput& in, const PlaneModelOutput& out) {
  plane_model_rays_loop(in, in.dirs, in.link_J_m2, out.t_model_m, out.e_model_J, out.lo_m, out.hi_m,
                        out.e_early_J, out.e_late_J, out.fits);
}

}  // namespace

// The AVX-512 build (plane_model_avx512.cpp); call only where cpu_has_avx512().
void plane_model_rays_avx512(const PlaneModelInput& in, const PlaneModelOutput& out);

}  // namespace lidar_hil::lidar::detail
