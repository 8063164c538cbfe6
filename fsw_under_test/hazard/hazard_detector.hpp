#pragma once
// Hazard detection and safe-site selection for one lidar scan: the flight software's per-scan
// entry point (paper, "Hazard Avoidance Algorithms").
//
//   samples (rho, theta, phi, t) + sensor poses ──georeference──▶ points in L
//   ──splat (Eqs. 1-4)──▶ elevation map Z ──planes (LMedSq / per cell / LSq)──▶ Z_s, A, R
//   ──Eq. 8, buffers, cost, smoothing──▶ safe map and the selected site
//
// Flight-software discipline: initialise() sizes every buffer from the configuration (and is
// the only call that allocates); process_scan() and process_points() never allocate, never
// throw, run bounded loops (samples <= max_samples, cells = grid_cells^2), one thread, and give
// the same result for the same inputs: LMedSq sampling is seeded from the configured seed and
// the scan's index. A partial scan (lost frames) simply leaves unknown cells, which count as
// hazards.
//
// The map is centred on the median (x, y) of the scan's points and stores heights relative to
// their median z (robust to stray ranges; local coordinates keep float precision). The cell size
// is Eq. (1) with R the mean valid range, unless HazardConfig::fixed_cell_size_m is set.

#include <cstdint>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "fsw_under_test/hazard/elevation_map.hpp"
#include "fsw_under_test/hazard/georeference.hpp"
#include "fsw_under_test/hazard/hazard_config.hpp"
#include "fsw_under_test/hazard/site_selection.hpp"
#include "fsw_under_test/hazard/smooth_surface.hpp"

namespace lidar_hil::hazard {

enum class ScanStatus : std::uint8_t {
  ok,
  not_initialised,
  no_valid_samples,        // nothing to map: the result says no safe site
  cell_size_out_of_range,  // s below min_cell_size_m or not finite: nothing mapped
  truncated,               // more than max_samples given; the first max_samples were used
};

[[nodiscard]] const char* to_string(ScanStatus status);

// A horizontal position in the landing frame [m].
struct SiteXY {
  double x_m = 0.0;
  double y_m = 0.0;
};

struct HazardResult {
  ScanStatus status = ScanStatus::not_initialised;
  std::uint32_t scan_index = 0;
  bool any_safe = false;
  Eigen::Vector3d site_m = Eigen::Vector3d::Zero();  // [m] in L, on the smooth surface
  double site_smoothed_cost = 1.0;
  double site_cost = 1.0;
  bool previous_in_map = false;
  bool previous_safe = false;
  bool previous_near_hazard = false;  // SiteChoice::previous_near_hazard
  // Accounting.
  int samples_given = 0;
  int samples_used = 0;
  int samples_invalid = 0;  // flags, range or angles out of bounds
  int samples_without_pose = 0;
  int samples_outside_map = 0;
  int cells_measured = 0;
  int cells_filled = 0;
  int cells_unknown = 0;
  int cells_hazard = 0;
  int cells_safe = 0;
  int planes_failed = 0;
  double cell_size_m = 0.0;   // [m] s
  int footprint_cells = 0;    // l
  double mean_range_m = 0.0;  // [m]
};

class HazardDetector {
 public:
  // Checks the configuration and sizes every buffer. The only call that allocates.
  [[nodiscard]] ConfigError initialise(const HazardConfig& config);

  // One scan of lidar samples with the sensor's pose history.
  [[nodiscard]] ScanStatus process_scan(std::span<const LidarSample> samples,
                                        const PoseHistory& poses, const SiteXY* previous_site,
                                        HazardResult& result);

  // Points already in the landing frame [m], mapped with cell size cell_size_m.
  [[nodiscard]] ScanStatus process_points(std::span<const Eigen::Vector3d> points_m,
                                          double cell_size_m, const SiteXY* previous_site,
                                          HazardResult& result);

  // The point in L of cell `cell` of the last map, on its smooth surface (HazardResult::site_m
  // is the selected cell's): for the selector's other sites (SiteSelector::ranked_sites).
  [[nodiscard]] Eigen::Vector3d site_at(GridCell cell) const;

  // Run-time switch between plane-fit variants (no reallocation).
  void set_variant(PlaneFitVariant variant) { config_.variant = variant; }
  [[nodiscard]] const HazardConfig& config() const { return config_; }

  // The maps of the last scan, for telemetry and ground rendering.
  [[nodiscard]] const ElevationMap& elevation() const { return map_; }
  [[nodiscard]] const SmoothSurface& surface() const { return surface_; }
  [[nodiscard]] const SiteSelector& selector() const { return selector_; }

 private:
  [[nodiscard]] ScanStatus map_points(int count, double cell_size_m, const SiteXY* previous_site,
                                      HazardResult& result);

  bool initialised_ = false;
  HazardConfig config_;
  int triples_ = 1;
  std::uint32_t scans_ = 0;
  std::vector<Eigen::Vector3d> points_;
  std::vector<double> scratch_;
  // sin and cos of the fast-axis angles seen so far, keyed by the angle's bits: a raster scan
  // repeats the same n values of theta on every line. Direct-mapped; a miss recomputes, so the
  // values are exactly std::sin and std::cos of the sample's angle either way.
  struct ThetaTrig {
    std::uint32_t bits = 0;
    bool valid = false;
    double sin = 0.0;
    double cos = 1.0;
  };
  std::vector<ThetaTrig> theta_trig_;
  ElevationMap map_;
  SmoothSurface surface_;
  SiteSelector selector_;
};

}  // namespace lidar_hil::hazard
