#include "hil_bridge/simulator.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <string>

namespace lidar_hil::bridge {
namespace {

constexpr double kDegree = std::numbers::pi / 180.0;

terrain::TerrainConfig terrain_config(const LandingConfig& c) {
  terrain::TerrainConfig t = terrain::default_scene();
  t.seed = c.scene.seed;
  t.rocks.rock_density = c.scene.rock_density;
  t.craters.enabled = c.scene.craters;
  if (c.scene.map_size_m != t.size_x_m) {
    // The built-in DEM covers the default map; another size flies over the fractal alone.
    t.size_x_m = c.scene.map_size_m;
    t.size_y_m = c.scene.map_size_m;
    t.dem.reset();
  }
  terrain::validate(t);
  return t;
}

}  // namespace

Simulator::Simulator(const LandingConfig& config) : config_(config) {
  validate(config_);
  terrain_ = std::make_shared<terrain::TiledTerrain>(terrain_config(config_));
  tracer_ = std::make_shared<lidar::HeightfieldTracer>(terrain_);
  truth_ = std::make_unique<terrain::TruthEvaluator>(*terrain_, terrain::TruthLimits{});

  const double centre_m = 0.5 * config_.scene.map_size_m;
  const double ground_m = tracer_->height_at(centre_m, centre_m);
  if (!std::isfinite(ground_m)) {
    throw std::invalid_argument("scene: no terrain under the map centre");
  }
  planned_site_m_ = Vec3(centre_m, centre_m, ground_m);

  dynamics::FootpadGeometry pads;  // 2.5 m base, pads 1 m below the centre of mass
  touchdown_ = std::make_unique<dynamics::Touchdown>(*terrain_, pads);

  dynamics::VehicleParameters p;
  p.dry_mass_kg = config_.vehicle.dry_mass_kg;
  p.max_thrust_n = config_.vehicle.max_thrust_n;
  p.isp_s = config_.vehicle.isp_s;
  p.integrator_step_s = config_.vehicle.integrator_step_s;
  dynamics::VehicleState s;
  s.position_m =
      planned_site_m_ + Vec3(0.0, 0.0, config_.vehicle.altitude_m + pads.height_below_com_m);
  s.velocity_mps = Vec3(0.0, 0.0, -config_.vehicle.descent_rate_mps);
  s.mass_kg = config_.vehicle.mass_kg;
  vehicle_ = std::make_unique<dynamics::VehicleDynamics>(p, s);
  record();
}

void Simulator::command(bool engine_on, const Vec3& thrust_n) {
  vehicle_->command(dynamics::ThrustCommand{engine_on, thrust_n});
}

bool Simulator::advance_to(double time_s) {
  const double step_s = config_.vehicle.integrator_step_s;
  const dynamics::GapFunction gap = touchdown_->gap_function();
  while (!landed() && vehicle_->state().time_s < time_s - 1e-12) {
    const double next_s = std::min(time_s, vehicle_->state().time_s + step_s);
    (void)vehicle_->advance_to(next_s, gap);
    record();
  }
  return landed();
}

void Simulator::record() {
  const dynamics::VehicleState& s = vehicle_->state();
  if (!trajectory_.empty() && s.time_s <= trajectory_.back().time_s) {
    trajectory_.back() = {s.time_s,  s.position_m, s.velocity_mps, s.attitude,
                          s.mass_kg, s.thrust_n,   s.engine_on};
    return;
  }
  trajectory_.push_back(
      {s.time_s, s.position_m, s.velocity_mps, s.attitude, s.mass_kg, s.thrust_n, s.engine_on});
}

dynamics::TouchdownReport Simulator::touchdown() const { return touchdown_->report(state()); }

lidar::SensorPose Simulator::sensor_pose(double time_s) const {
  const auto after =
      std::lower_bound(trajectory_.begin(), trajectory_.end(), time_s,
                       [](const TrajectoryPoint& p, double t) { return p.time_s < t; });
  const TrajectoryPoint* a = nullptr;
  const TrajectoryPoint* b = nullptr;
  if (after == trajectory_.begin()) {
    a = b = &trajectory_.front();
  } else if (after == trajectory_.end()) {
    a = b = &trajectory_.back();
  } else {
    a = &*(after - 1);
    b = &*after;
  }
  Vec3 position_m = a->position_m;
  Eigen::Quaterniond q_lb = a->attitude;
  const double h = b->time_s - a->time_s;
  if (h > 0.0) {
    // Cubic Hermite between the recorded states, with their velocities as tangents.
    const double u = std::clamp((time_s - a->time_s) / h, 0.0, 1.0);
    const double h00 = 2 * u * u * u - 3 * u * u + 1;
    const double h10 = u * u * u - 2 * u * u + u;
    const double h01 = -2 * u * u * u + 3 * u * u;
    const double h11 = u * u * u - u * u;
    position_m = h00 * a->position_m + h10 * h * a->velocity_mps + h01 * b->position_m +
                 h11 * h * b->velocity_mps;
    q_lb = a->attitude.slerp(u, b->attitude);
  }
  lidar::SensorPose pose;
  pose.position_m = position_m;
  pose.q_LS = (q_lb * kSensorMount).normalized();
  return pose;
}

lidar::LidarConfig Simulator::lidar_config(int samples_per_line, int lines, double fov_rad) const {
  const LidarSettings& l = config_.lidar;
  lidar::LidarConfig c;
  c.pattern.fov_rad = fov_rad;
  c.pattern.samples_per_line = samples_per_line;
  c.pattern.lines = lines;
  c.pattern.sample_rate_hz = l.sample_rate_hz;
  c.pointing_sigma_theta_rad = l.pointing_error_deg * kDegree;
  c.pointing_sigma_phi_rad = l.pointing_error_deg * kDegree;
  c.encoder_step_theta_rad = l.pointing_resolution_deg * kDegree;
  c.encoder_step_phi_rad = l.pointing_resolution_deg * kDegree;
  c.divergence_rad = l.divergence_deg * kDegree;
  c.bundle_rays = l.bundle_rays;
  c.bundle_layout = lidar::is_hexagonal_count(l.bundle_rays) ? lidar::BundleLayout::kHexagonal
                                                             : lidar::BundleLayout::kSunflower;
  c.range_noise_sigma_m = l.range_noise_m;
  c.range_resolution_m = l.range_resolution_m;
  c.max_range_m = l.max_range_m;
  c.seed = config_.scene.seed * 0x9E3779B97F4A7C15ULL + 0x11D4ULL;
  lidar::validate(c);
  return c;
}

double Simulator::scan_duration_s(int samples_per_line, int lines) const {
  return static_cast<double>(samples_per_line) * lines / config_.lidar.sample_rate_hz;
}

lidar::Scan Simulator::begin_scan(std::uint64_t scan_id, double start_time_s, int samples_per_line,
                                  int lines, double fov_rad) {
  const lidar::LidarConfig wanted = lidar_config(samples_per_line, lines, fov_rad);
  if (!lidar_ || lidar_config_.pattern.samples_per_line != samples_per_line ||
      lidar_config_.pattern.lines != lines || lidar_config_.pattern.fov_rad != fov_rad) {
    lidar_ = std::make_unique<lidar::ScanningLidar>(tracer_, wanted);
    lidar_config_ = wanted;
  }
  return lidar_->begin_scan(start_time_s, scan_id);
}

std::size_t Simulator::trace_flown(lidar::Scan& scan) {
  const std::vector<lidar::PatternPoint>& pattern = lidar_->pattern();
  const double flown_s = trajectory_.back().time_s;
  std::size_t end = scan.samples.size();
  while (end < pattern.size() && scan.start_time_s + pattern[end].time_offset_s <= flown_s) {
    ++end;
  }
  const std::size_t first = scan.samples.size();
  lidar_->scan_pulses([this](double t) { return sensor_pose(t); }, first, end - first, scan);
  return end - first;
}

}  // namespace lidar_hil::bridge
