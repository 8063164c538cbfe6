#include "fsw_under_test/hazard/hazard_detector.hpp"

#include <algorithm>
#include <bit>
#include <cmath>
#include <limits>

namespace lidar_hil::hazard {

namespace {

constexpr std::uint64_t kScanSeedStride = 0x9e3779b97f4a7c15ULL;
constexpr unsigned kThetaTrigBits = 11;  // 2048 slots: at most 1000 distinct angles per line
constexpr std::uint32_t kFibonacciHash = 0x9e3779b1U;

[[nodiscard]] bool angle_ok(float angle_rad) {
  constexpr float kHalfTurn = 3.14159265F;
  return std::isfinite(angle_rad) && std::abs(angle_rad) < kHalfTurn;
}

// Median of values[0, count) (upper median for even counts); reorders the values.
[[nodiscard]] double median(std::vector<double>& values, int count) {
  const auto mid = values.begin() + count / 2;
  std::nth_element(values.begin(), mid, values.begin() + count);
  return *mid;
}

}  // namespace

const char* to_string(ScanStatus status) {
  switch (status) {
    case ScanStatus::ok:
      return "ok";
    case ScanStatus::not_initialised:
      return "not_initialised";
    case ScanStatus::no_valid_samples:
      return "no_valid_samples";
    case ScanStatus::cell_size_out_of_range:
      return "cell_size_out_of_range";
    case ScanStatus::truncated:
      return "truncated";
  }
  return "unknown";
}

ConfigError HazardDetector::initialise(const HazardConfig& config) {
  const ConfigError error = check_config(config);
  if (!error.ok()) {
    initialised_ = false;
    return error;
  }
  config_ = config;
  triples_ =
      lmedsq_triple_count(config.success_probability, config.outlier_fraction, config.max_triples);
  scans_ = 0;
  points_.assign(static_cast<std::size_t>(config.max_samples), Eigen::Vector3d::Zero());
  scratch_.assign(static_cast<std::size_t>(config.max_samples), 0.0);
  theta_trig_.assign(std::size_t{1} << kThetaTrigBits, ThetaTrig{});
  map_.allocate(config.grid_cells);
  surface_.allocate(config.grid_cells,
                    footprint_cells(config.lander_diameter_m, config.min_cell_size_m));
  selector_.allocate(config.grid_cells);
  initialised_ = true;
  return error;
}

// The sample loop inlines georeference() (georeference.hpp) with a per-line cache of phi's sine
// and cosine; georeference_test checks the formula, hazard_detector_test the result.
ScanStatus HazardDetector::process_scan(std::span<const LidarSample> samples,
                                        const PoseHistory& poses, const SiteXY* previous_site,
                                        HazardResult& result) {
  result = HazardResult{};
  result.scan_index = scans_;
  if (!initialised_) {
    return result.status = ScanStatus::not_initialised;
  }
  result.samples_given = static_cast<int>(std::min<std::size_t>(samples.size(), 0x7fffffffU));
  const bool truncated = samples.size() > points_.size();
  const std::size_t n = std::min(samples.size(), points_.size());
  const auto min_range = static_cast<float>(config_.min_range_m);
  const auto max_range = static_cast<float>(config_.max_range_m);
  int count = 0;
  double range_sum = 0.0;
  SensorPose pose;
  // Raster scans keep phi along a line: its sine and cosine are computed once per line.
  float last_phi = std::numeric_limits<float>::quiet_NaN();
  double sin_phi = 0.0;
  double cos_phi = 1.0;
  for (std::size_t i = 0; i < n; ++i) {
    const LidarSample& s = samples[i];
    const bool valid = (s.flags & kSampleValid) != 0U && (s.flags & kSampleSaturated) == 0U &&
                       std::isfinite(s.range_m) && s.range_m >= min_range &&
                       s.range_m <= max_range && angle_ok(s.theta_rad) && angle_ok(s.phi_rad);
    if (!valid) {
      ++result.samples_invalid;
      continue;
    }
    if (poses.interpolate(s.pulse_time_s, config_.pose_time_tolerance_s, pose) != PoseStatus::ok) {
      ++result.samples_without_pose;
      continue;
    }
    if (!(s.phi_rad == last_phi)) {
      last_phi = s.phi_rad;
      sin_phi = std::sin(static_cast<double>(s.phi_rad));
      cos_phi = std::cos(static_cast<double>(s.phi_rad));
    }
    const auto theta_bits = std::bit_cast<std::uint32_t>(s.theta_rad);
    ThetaTrig& trig = theta_trig_[(theta_bits * kFibonacciHash) >> (32U - kThetaTrigBits)];
    if (!trig.valid || trig.bits != theta_bits) {
      const double theta = static_cast<double>(s.theta_rad);
      trig = {theta_bits, true, std::sin(theta), std::cos(theta)};
    }
    const double sin_theta = trig.sin;
    const double cos_theta = trig.cos;
    const Eigen::Vector3d d_s(sin_theta, -sin_phi * cos_theta, cos_phi * cos_theta);
    const Eigen::Vector3d p = pose.position_m + static_cast<double>(s.range_m) * (pose.q_ls * d_s);
    if (!p.allFinite()) {
      ++result.samples_invalid;
      continue;
    }
    points_[static_cast<std::size_t>(count++)] = p;
    range_sum += static_cast<double>(s.range_m);
  }
  if (count == 0) {
    return result.status = ScanStatus::no_valid_samples;
  }
  result.mean_range_m = range_sum / count;
  double cell_m = config_.fixed_cell_size_m;
  if (!(cell_m > 0.0)) {
    // Eq. (1): h = 2 R tan(f / 2), s = h / n.
    cell_m = 2.0 * result.mean_range_m * std::tan(0.5 * config_.field_of_view_rad) /
             config_.samples_across;
  }
  const ScanStatus status = map_points(count, cell_m, previous_site, result);
  if (status == ScanStatus::ok && truncated) {
    return result.status = ScanStatus::truncated;
  }
  return status;
}

ScanStatus HazardDetector::process_points(std::span<const Eigen::Vector3d> points_m,
                                          double cell_size_m, const SiteXY* previous_site,
                                          HazardResult& result) {
  result = HazardResult{};
  result.scan_index = scans_;
  if (!initialised_) {
    return result.status = ScanStatus::not_initialised;
  }
  result.samples_given = static_cast<int>(std::min<std::size_t>(points_m.size(), 0x7fffffffU));
  const bool truncated = points_m.size() > points_.size();
  const std::size_t n = std::min(points_m.size(), points_.size());
  int count = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if (points_m[i].allFinite()) {
      points_[static_cast<std::size_t>(count++)] = points_m[i];
    } else {
      ++result.samples_invalid;
    }
  }
  if (count == 0) {
    return result.status = ScanStatus::no_valid_samples;
  }
  const ScanStatus status = map_points(count, cell_size_m, previous_site, result);
  if (status == ScanStatus::ok && truncated) {
    return result.status = ScanStatus::truncated;
  }
  return status;
}

ScanStatus HazardDetector::map_points(int count, double cell_size_m, const SiteXY* previous_site,
                                      HazardResult& result) {
  ++scans_;
  result.cell_size_m = cell_size_m;
  if (!std::isfinite(cell_size_m) || cell_size_m < config_.min_cell_size_m || cell_size_m > 1e3) {
    return result.status = ScanStatus::cell_size_out_of_range;
  }
  const auto pts =
      std::span<const Eigen::Vector3d>(points_.data(), static_cast<std::size_t>(count));
  // Robust local origin: medians of the points' coordinates.
  for (int i = 0; i < count; ++i) {
    scratch_[static_cast<std::size_t>(i)] = pts[static_cast<std::size_t>(i)].x();
  }
  const double x0 = median(scratch_, count);
  for (int i = 0; i < count; ++i) {
    scratch_[static_cast<std::size_t>(i)] = pts[static_cast<std::size_t>(i)].y();
  }
  const double y0 = median(scratch_, count);
  for (int i = 0; i < count; ++i) {
    scratch_[static_cast<std::size_t>(i)] = pts[static_cast<std::size_t>(i)].z();
  }
  const double z0 = median(scratch_, count);

  map_.begin(cell_size_m, x0, y0, z0);
  for (const Eigen::Vector3d& p : pts) {
    if (map_.splat(p.x() - x0, p.y() - y0, p.z() - z0)) {
      ++result.samples_used;
    } else {
      ++result.samples_outside_map;
    }
  }
  result.cells_filled = map_.finish(config_.max_hole_cells);
  result.cells_measured = map_.measured_cells();

  const int l = footprint_cells(config_.lander_diameter_m, cell_size_m);
  result.footprint_cells = l;
  SurfaceSettings surface;
  surface.variant = config_.variant;
  surface.footprint_cells = l;
  surface.robust.triples = triples_;
  surface.robust.outlier_threshold_sigma = config_.outlier_threshold_sigma;
  surface.robust.min_sigma_m = config_.min_robust_sigma_m;
  surface.robust.max_scored_points = config_.lmedsq_scored_points;
  surface.min_window_coverage = config_.min_window_coverage;
  SplitMix64 rng(config_.seed ^
                 (kScanSeedStride * (static_cast<std::uint64_t>(result.scan_index) + 1U)));
  surface_.compute(map_, surface, rng);
  result.planes_failed = surface_.planes_failed();

  SiteSettings site;
  site.max_roughness_m = config_.max_roughness_m;
  site.max_incidence_rad = config_.max_incidence_rad;
  site.buffer_cells = footprint_cells(config_.hazard_buffer_m, cell_size_m);
  if (!(config_.hazard_buffer_m > 0.0)) {
    site.buffer_cells = 0;
  }
  site.smoothing_half_width = window_half_width(l);
  const double half = 0.5 * static_cast<double>(map_.size() - 1);
  GridCell previous_cell;
  const GridCell* previous = nullptr;
  if (previous_site != nullptr && std::isfinite(previous_site->x_m) &&
      std::isfinite(previous_site->y_m)) {
    const double c = std::round((previous_site->x_m - x0) / cell_size_m + half);
    const double r = std::round((previous_site->y_m - y0) / cell_size_m + half);
    // Far outside the map: keep it outside without overflowing int.
    constexpr double kFar = 1e6;
    previous_cell = {static_cast<int>(std::clamp(r, -kFar, kFar)),
                     static_cast<int>(std::clamp(c, -kFar, kFar))};
    previous = &previous_cell;
  }
  SiteChoice choice;
  selector_.select(surface_.valid(), surface_.roughness_m(), surface_.incidence_rad(), site,
                   previous, choice);
  result.any_safe = choice.any_safe;
  result.cells_unknown = choice.unknown_cells;
  result.cells_hazard = choice.hazard_cells;
  result.cells_safe = choice.safe_cells;
  result.previous_in_map = choice.previous_in_map;
  result.previous_safe = choice.previous_safe;
  result.previous_near_hazard = choice.previous_near_hazard;
  if (choice.any_safe) {
    result.site_m = site_at(choice.cell);
    result.site_smoothed_cost = choice.smoothed_cost;
    result.site_cost = choice.cost;
  }
  return result.status = ScanStatus::ok;
}

Eigen::Vector3d HazardDetector::site_at(GridCell cell) const {
  return {map_.centre_x_m() + map_.local_x_m(cell.col),
          map_.centre_y_m() + map_.local_y_m(cell.row),
          map_.reference_z_m() +
              static_cast<double>(surface_.smooth_height_m().at(cell.row, cell.col))};
}

}  // namespace lidar_hil::hazard
