#pragma once
// Hazard maps from the elevation map: the smooth surface Z_s, the landing incidence angle A and
// the roughness R = |Z - Z_s| (paper, "Hazard Map Generation").
//
// Plane neighbourhoods are square windows of 2w + 1 cells, w = max(floor(l / 2), 1), around the
// cell (l = ceil(L / s), the lander footprint in cells): exactly l for odd l, l + 1 for even l,
// and never fewer than 3 x 3 so that a plane is defined even when a cell is larger than the lander.
// A window needs min_window_coverage of its full (2w + 1)^2 cells known (cells beyond the map
// edge count as missing), else its plane is invalid and the cell unknown.
//
// Variants (HazardConfig::variant):
//  - paper_coarse_grid: LMedSq planes at coarse nodes spaced l apart (node k at k l + floor(l/2),
//    window as above, so each node's window covers its l x l patch); z_s and alpha at the nodes,
//    bilinear interpolation between node centres (clamped beyond the outermost nodes; invalid
//    nodes drop out and the weights of the others are renormalised).
//  - per_cell_robust: the same coarse LMedSq fits classify every cell of a patch as inlier or
//    rock; each cell then gets its own least-squares plane over the inliers of its own window
//    (or, when fewer than three non-collinear inliers remain, its patch's LMedSq plane).
//    Window sums of the moments (n, x, y, z, xx, xy, yy, xz, yz) are separable running box sums
//    (one row in, one row out per map row; one column in, one out per cell), so a cell costs
//    O(1) whatever l is, with O(N) scratch.
//  - least_squares: per-cell least squares over every known cell of the window (no rejection).
// The per-cell variants place each cell's height at its samples' centroid (ElevationMap::
// sample_x_m), so planar ground gives exact planes and zero roughness; paper_coarse_grid uses
// cell centres, as the paper does.
//
// No allocation after allocate(); no exceptions; every loop bounded by the map size.

#include <cstdint>
#include <vector>

#include "fsw_under_test/hazard/elevation_map.hpp"
#include "fsw_under_test/hazard/grid.hpp"
#include "fsw_under_test/hazard/hazard_config.hpp"
#include "fsw_under_test/hazard/plane_fit.hpp"

namespace lidar_hil::hazard {

struct SurfaceSettings {
  PlaneFitVariant variant = PlaneFitVariant::per_cell_robust;
  int footprint_cells = 3;  // l
  RobustFitSettings robust;
  double min_window_coverage = 0.5;
};

// Plane-neighbourhood half width w for footprint l.
[[nodiscard]] int window_half_width(int footprint_cells);

class SmoothSurface {
 public:
  // Initialisation: maps of N x N cells, footprints up to max_footprint_cells.
  void allocate(int cells_per_side, int max_footprint_cells);

  void compute(const ElevationMap& map, const SurfaceSettings& settings, SplitMix64& rng);

  // 1 where Z, Z_s and A are all defined.
  [[nodiscard]] const Grid<std::uint8_t>& valid() const { return valid_; }
  [[nodiscard]] const Grid<float>& smooth_height_m() const { return smooth_m_; }  // rel. z_ref
  [[nodiscard]] const Grid<float>& incidence_rad() const { return incidence_rad_; }
  [[nodiscard]] const Grid<float>& roughness_m() const { return roughness_m_; }
  // Coarse-node LMedSq planes (paper_coarse_grid and per_cell_robust), in map-local metres.
  [[nodiscard]] const Grid<Plane>& coarse_planes() const { return nodes_; }
  [[nodiscard]] int coarse_nodes_per_side() const { return nodes_per_side_; }
  [[nodiscard]] int planes_fitted() const { return planes_fitted_; }
  [[nodiscard]] int planes_failed() const { return planes_failed_; }

 private:
  void fit_coarse(const ElevationMap& map, const SurfaceSettings& settings, SplitMix64& rng);
  void interpolate_coarse(const ElevationMap& map);
  void fit_per_cell(const ElevationMap& map, const SurfaceSettings& settings, bool robust);

  int n_ = 0;
  int l_ = 1;
  int half_ = 1;
  int nodes_per_side_ = 0;
  int planes_fitted_ = 0;
  int planes_failed_ = 0;
  Grid<std::uint8_t> valid_;
  Grid<float> smooth_m_;
  Grid<float> incidence_rad_;
  Grid<float> roughness_m_;
  Grid<std::uint8_t> inlier_;  // per_cell_robust: the cell's patch plane accepts it
  Grid<Plane> nodes_;
  Grid<float> node_limit_m_;            // rejection distance k sigma_r of each node's fit [m]
  Grid<float> node_height_m_;           // z_s of each node's plane at the node centre [m]
  Grid<float> node_incidence_rad_;      // [rad]
  std::vector<PlaneSums> column_sums_;  // per column: moments over the window's rows
  RobustPlaneFit robust_;
  std::vector<Eigen::Vector3d> patch_points_;
  // Bilinear interpolation between node centres, per row (and, the map being square, column).
  std::vector<int> lower_node_;
  std::vector<float> upper_weight_;
};

}  // namespace lidar_hil::hazard
