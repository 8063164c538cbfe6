#include "fsw_under_test/hazard/smooth_surface.hpp"

#include <algorithm>
#include <cmath>

namespace lidar_hil::hazard {

namespace {

[[nodiscard]] int required_cells(int half, double coverage) {
  const int full = (2 * half + 1) * (2 * half + 1);
  return std::max(3, static_cast<int>(std::ceil(coverage * static_cast<double>(full))));
}

[[nodiscard]] PlaneSums add(const PlaneSums& a, const PlaneSums& b) {
  return {a.n + b.n,   a.x + b.x,   a.y + b.y,   a.z + b.z,   a.xx + b.xx,
          a.xy + b.xy, a.yy + b.yy, a.xz + b.xz, a.yz + b.yz, a.cells + b.cells};
}

[[nodiscard]] PlaneSums sub(const PlaneSums& a, const PlaneSums& b) {
  return {a.n - b.n,   a.x - b.x,   a.y - b.y,   a.z - b.z,   a.xx - b.xx,
          a.xy - b.xy, a.yy - b.yy, a.xz - b.xz, a.yz - b.yz, a.cells - b.cells};
}

}  // namespace

int window_half_width(int footprint_cells) { return std::max(footprint_cells / 2, 1); }

void SmoothSurface::allocate(int cells_per_side, int max_footprint_cells) {
  n_ = cells_per_side;
  valid_.allocate(n_, n_, 0U);
  smooth_m_.allocate(n_, n_, 0.0F);
  incidence_rad_.allocate(n_, n_, 0.0F);
  roughness_m_.allocate(n_, n_, 0.0F);
  inlier_.allocate(n_, n_, 0U);
  nodes_.allocate(n_, n_, Plane{});  // l = 1 gives one node per cell
  node_limit_m_.allocate(n_, n_, 0.0F);
  node_height_m_.allocate(n_, n_, 0.0F);
  node_incidence_rad_.allocate(n_, n_, 0.0F);
  column_sums_.assign(static_cast<std::size_t>(n_), PlaneSums{});
  const int half = window_half_width(max_footprint_cells);
  const int window = (2 * half + 1) * (2 * half + 1);
  robust_.allocate(window);
  patch_points_.assign(static_cast<std::size_t>(window), Eigen::Vector3d::Zero());
  lower_node_.assign(static_cast<std::size_t>(n_), 0);
  upper_weight_.assign(static_cast<std::size_t>(n_), 0.0F);
}

void SmoothSurface::compute(const ElevationMap& map, const SurfaceSettings& settings,
                            SplitMix64& rng) {
  l_ = std::clamp(settings.footprint_cells, 1, n_);
  half_ = window_half_width(l_);
  planes_fitted_ = 0;
  planes_failed_ = 0;
  switch (settings.variant) {
    case PlaneFitVariant::paper_coarse_grid:
      // fit_per_cell writes every cell; interpolate_coarse only the known ones.
      valid_.fill(0U);
      smooth_m_.fill(0.0F);
      incidence_rad_.fill(0.0F);
      roughness_m_.fill(0.0F);
      fit_coarse(map, settings, rng);
      interpolate_coarse(map);
      break;
    case PlaneFitVariant::per_cell_robust:
      fit_coarse(map, settings, rng);
      fit_per_cell(map, settings, true);
      break;
    case PlaneFitVariant::least_squares:
      nodes_per_side_ = 0;
      fit_per_cell(map, settings, false);
      break;
  }
}

void SmoothSurface::fit_coarse(const ElevationMap& map, const SurfaceSettings& settings,
                               SplitMix64& rng) {
  nodes_per_side_ = (n_ + l_ - 1) / l_;
  const int needed = required_cells(half_, settings.min_window_coverage);
  const bool classify = settings.variant == PlaneFitVariant::per_cell_robust;
  // The paper's variant reads heights at cell centres; the others at the samples' centroids.
  const bool centroids = settings.variant != PlaneFitVariant::paper_coarse_grid;
  const auto x_of = [&](int r, int c) {
    return centroids ? map.sample_x_m(r, c) : map.local_x_m(c);
  };
  const auto y_of = [&](int r, int c) {
    return centroids ? map.sample_y_m(r, c) : map.local_y_m(r);
  };
  if (classify) {
    inlier_.fill(0U);
  }
  for (int kr = 0; kr < nodes_per_side_; ++kr) {
    for (int kc = 0; kc < nodes_per_side_; ++kc) {
      const int cr = std::min(kr * l_ + l_ / 2, n_ - 1);
      const int cc = std::min(kc * l_ + l_ / 2, n_ - 1);
      const CellWindow w = centred_window(cr, cc, half_, n_, n_);
      int count = 0;
      for (int r = w.r0; r < w.r1; ++r) {
        for (int c = w.c0; c < w.c1; ++c) {
          if (map.known(r, c)) {
            patch_points_[static_cast<std::size_t>(count++)] =
                Eigen::Vector3d(x_of(r, c), y_of(r, c), static_cast<double>(map.height_m(r, c)));
          }
        }
      }
      Plane& node = nodes_.at(kr, kc);
      node = Plane{};
      RobustFitResult fit;
      if (count >= needed && robust_.fit(std::span<const Eigen::Vector3d>(
                                             patch_points_.data(), static_cast<std::size_t>(count)),
                                         settings.robust, rng, fit)) {
        node = fit.plane;
        node_limit_m_.at(kr, kc) =
            static_cast<float>(settings.robust.outlier_threshold_sigma * fit.sigma_m);
        ++planes_fitted_;
      } else {
        ++planes_failed_;
      }
      if (!classify || !node.valid) {
        continue;
      }
      // The cells of this node's patch take their inlier flag from its plane.
      const int r_end = std::min(kr * l_ + l_, n_);
      const int c_end = std::min(kc * l_ + l_, n_);
      const double limit = static_cast<double>(node_limit_m_.at(kr, kc));
      for (int r = kr * l_; r < r_end; ++r) {
        for (int c = kc * l_; c < c_end; ++c) {
          if (map.known(r, c)) {
            const Eigen::Vector3d p(x_of(r, c), y_of(r, c),
                                    static_cast<double>(map.height_m(r, c)));
            inlier_.at(r, c) = std::abs(plane_distance_m(node, p)) <= limit ? 1U : 0U;
          }
        }
      }
    }
  }
}

void SmoothSurface::interpolate_coarse(const ElevationMap& map) {
  const int last = nodes_per_side_ - 1;
  // z_s and alpha at each node centre (the paper interpolates these values).
  for (int kr = 0; kr <= last; ++kr) {
    for (int kc = 0; kc <= last; ++kc) {
      const Plane& node = nodes_.at(kr, kc);
      if (node.valid) {
        const int cr = std::min(kr * l_ + l_ / 2, n_ - 1);
        const int cc = std::min(kc * l_ + l_ / 2, n_ - 1);
        node_height_m_.at(kr, kc) =
            static_cast<float>(plane_height_m(node, map.local_x_m(cc), map.local_y_m(cr)));
        node_incidence_rad_.at(kr, kc) = static_cast<float>(hazard::incidence_rad(node));
      }
    }
  }
  // Each row's (and column's) bracketing pair of node centres.
  for (int i = 0; i < n_; ++i) {
    // The last node at or before i (the first one for cells before it).
    const int k0 = std::clamp((i - l_ / 2) / l_, 0, last);
    const int k1 = std::min(k0 + 1, last);
    const int c0 = std::min(k0 * l_ + l_ / 2, n_ - 1);
    const int c1 = std::min(k1 * l_ + l_ / 2, n_ - 1);
    float u = 0.0F;
    if (c1 > c0) {
      u = std::clamp(static_cast<float>(i - c0) / static_cast<float>(c1 - c0), 0.0F, 1.0F);
    }
    lower_node_[static_cast<std::size_t>(i)] = k0;
    upper_weight_[static_cast<std::size_t>(i)] = u;
  }
  for (int r = 0; r < n_; ++r) {
    const int kr0 = lower_node_[static_cast<std::size_t>(r)];
    const int kr1 = std::min(kr0 + 1, last);
    const double v = static_cast<double>(upper_weight_[static_cast<std::size_t>(r)]);
    for (int c = 0; c < n_; ++c) {
      if (!map.known(r, c)) {
        continue;
      }
      const int kc0 = lower_node_[static_cast<std::size_t>(c)];
      const int kc1 = std::min(kc0 + 1, last);
      const double u = static_cast<double>(upper_weight_[static_cast<std::size_t>(c)]);
      const int node_r[4] = {kr0, kr0, kr1, kr1};
      const int node_c[4] = {kc0, kc1, kc0, kc1};
      const double weight[4] = {(1.0 - v) * (1.0 - u), (1.0 - v) * u, v * (1.0 - u), v * u};
      double z_sum = 0.0;
      double a_sum = 0.0;
      double w_sum = 0.0;
      for (int k = 0; k < 4; ++k) {
        if (!nodes_.at(node_r[k], node_c[k]).valid || weight[k] <= 0.0) {
          continue;
        }
        z_sum += weight[k] * static_cast<double>(node_height_m_.at(node_r[k], node_c[k]));
        a_sum += weight[k] * static_cast<double>(node_incidence_rad_.at(node_r[k], node_c[k]));
        w_sum += weight[k];
      }
      if (!(w_sum > 0.0)) {
        continue;
      }
      const double zs = z_sum / w_sum;
      smooth_m_.at(r, c) = static_cast<float>(zs);
      incidence_rad_.at(r, c) = static_cast<float>(a_sum / w_sum);
      roughness_m_.at(r, c) =
          static_cast<float>(std::abs(static_cast<double>(map.height_m(r, c)) - zs));
      valid_.at(r, c) = 1U;
    }
  }
}

void SmoothSurface::fit_per_cell(const ElevationMap& map, const SurfaceSettings& settings,
                                 bool robust) {
  // Window sums of the moments (n, x, y, z, xx, xy, yy, xz, yz, cells) as a separable running
  // box sum: column_sums_[c] holds column c's sum over the window's rows, updated by one row in
  // and one row out per map row; each row then slides its window along the columns. Counted
  // cells: the known ones (least_squares) or the known inliers (per_cell_robust); `cells`
  // counts every known cell (coverage). O(1) per cell, O(N) memory, one pass over the map.
  const int n = n_;
  const int h = half_;
  const auto un = static_cast<std::size_t>(n);
  const CellState* state = map.states().values().data();
  const float* height = map.heights().values().data();
  const float* offset_x = map.offsets_x_m().values().data();
  const float* offset_y = map.offsets_y_m().values().data();
  const std::uint8_t* inlier = inlier_.values().data();
  // Cell (r, c)'s moments into or out of s (sign +1 or -1; exact: the sign flips no digit).
  const auto accumulate = [&](int r, int c, double sign, PlaneSums& s) {
    const std::size_t i = static_cast<std::size_t>(r) * un + static_cast<std::size_t>(c);
    if (state[i] == CellState::unknown) {
      return;
    }
    s.cells += sign;
    if (robust && inlier[i] == 0U) {
      return;
    }
    const double x = map.local_x_m(c) + static_cast<double>(offset_x[i]);
    const double y = map.local_y_m(r) + static_cast<double>(offset_y[i]);
    const double z = static_cast<double>(height[i]);
    const double sx = sign * x;
    const double sy = sign * y;
    s.n += sign;
    s.x += sx;
    s.y += sy;
    s.z += sign * z;
    s.xx += sx * x;
    s.xy += sx * y;
    s.yy += sy * y;
    s.xz += sx * z;
    s.yz += sy * z;
  };
  const auto add_cell = [&](int r, int c, PlaneSums& s) { accumulate(r, c, 1.0, s); };
  const auto remove_cell = [&](int r, int c, PlaneSums& s) { accumulate(r, c, -1.0, s); };
  for (int c = 0; c < n; ++c) {
    PlaneSums& col = column_sums_[static_cast<std::size_t>(c)];
    col = PlaneSums{};
    for (int r = 0; r <= std::min(h, n - 1); ++r) {
      add_cell(r, c, col);
    }
  }
  const int needed = required_cells(half_, settings.min_window_coverage);
  for (int r = 0; r < n; ++r) {
    if (r > 0) {
      for (int c = 0; c < n; ++c) {
        PlaneSums& col = column_sums_[static_cast<std::size_t>(c)];
        if (r + h < n) {
          add_cell(r + h, c, col);
        }
        if (r - h - 1 >= 0) {
          remove_cell(r - h - 1, c, col);
        }
      }
    }
    PlaneSums s{};
    for (int c = 0; c <= std::min(h, n - 1); ++c) {
      s = add(s, column_sums_[static_cast<std::size_t>(c)]);
    }
    for (int c = 0; c < n; ++c) {
      if (c > 0) {
        if (c + h < n) {
          s = add(s, column_sums_[static_cast<std::size_t>(c + h)]);
        }
        if (c - h - 1 >= 0) {
          s = sub(s, column_sums_[static_cast<std::size_t>(c - h - 1)]);
        }
      }
      smooth_m_.at(r, c) = 0.0F;
      incidence_rad_.at(r, c) = 0.0F;
      roughness_m_.at(r, c) = 0.0F;
      valid_.at(r, c) = 0U;
      if (!map.known(r, c)) {
        continue;
      }
      // Coverage counts known cells. If LMedSq left too few inliers for a plane of the cell's
      // own (a window over a rock field), the cell takes its patch's robust plane instead.
      if (s.cells + 0.5 < static_cast<double>(needed)) {
        ++planes_failed_;
        continue;
      }
      const double xs = map.sample_x_m(r, c);
      const double ys = map.sample_y_m(r, c);
      double smooth = 0.0;
      double zs = 0.0;
      float incidence = 0.0F;
      RegressionFit fit;
      if (solve_regression(s, fit)) {
        // Z_s at the cell centre (the map); R where Z was measured, at the samples' centroid.
        smooth = fit.height_m(map.local_x_m(c), map.local_y_m(r));
        zs = fit.height_m(xs, ys);
        incidence = incidence_from_gradient(fit.a, fit.b);  // acos(n_z) = atan(|gradient|)
      } else {
        const Plane* patch = robust ? &nodes_.at(std::min(r / l_, nodes_per_side_ - 1),
                                                 std::min(c / l_, nodes_per_side_ - 1))
                                    : nullptr;
        if (patch == nullptr || !patch->valid) {
          ++planes_failed_;
          continue;
        }
        smooth = plane_height_m(*patch, map.local_x_m(c), map.local_y_m(r));
        zs = plane_height_m(*patch, xs, ys);
        incidence = std::acos(std::clamp(static_cast<float>(patch->normal.z()), -1.0F, 1.0F));
      }
      ++planes_fitted_;
      smooth_m_.at(r, c) = static_cast<float>(smooth);
      incidence_rad_.at(r, c) = incidence;
      roughness_m_.at(r, c) =
          static_cast<float>(std::abs(static_cast<double>(map.height_m(r, c)) - zs));
      valid_.at(r, c) = 1U;
    }
  }
}

}  // namespace lidar_hil::hazard
