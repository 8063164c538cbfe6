#include "hil_bridge/hazard_eval/scan_trial.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <memory>
#include <stdexcept>
#include <string>

#include "emulator/lidar/heightfield_tracer.hpp"
#include "emulator/lidar/scanning_lidar.hpp"
#include "emulator/terrain/terrain_config.hpp"
#include "emulator/terrain/tiled_terrain.hpp"
#include "emulator/terrain/truth_evaluator.hpp"
#include "fsw_under_test/hazard/plane_fit.hpp"
#include "protocols/quantization.hpp"

namespace lidar_hil::hazard_eval {

namespace {

// Independent streams from the one trial seed (SplitMix64 of seed ^ stream constant).
constexpr std::uint64_t kOffsetStream = 0x6f66'6673'6574ULL;    // ground point
constexpr std::uint64_t kLidarStream = 0x6c69'6461'72ULL;       // pulses
constexpr std::uint64_t kDetectorStream = 0x6c6d'6564'7371ULL;  // LMedSq sampling
constexpr std::size_t kTerrainCacheBytes = std::size_t{192} << 20U;
// The target's scans carry 7-bit intensity against this full scale (as the session sends).
constexpr double kIntensityFullScaleJ = 1e-11;  // [J]

std::uint64_t stream_seed(std::uint64_t seed, std::uint64_t stream) {
  hazard::SplitMix64 mix(seed ^ stream);
  return mix.next();
}

void require(bool ok, const char* field, const char* allowed) {
  if (!ok) {
    throw std::invalid_argument(std::string("ScanTrialConfig.") + field + " must be in " + allowed);
  }
}

double thread_cpu_ms() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return 1e3 * static_cast<double>(ts.tv_sec) + 1e-6 * static_cast<double>(ts.tv_nsec);
}

bool known_variant(hazard::PlaneFitVariant v) {
  return v == hazard::PlaneFitVariant::paper_coarse_grid ||
         v == hazard::PlaneFitVariant::per_cell_robust ||
         v == hazard::PlaneFitVariant::least_squares;
}

}  // namespace

void validate(const ScanTrialConfig& c) {
  require(c.rock_density >= 0.0 && c.rock_density <= 0.5, "rock_density", "[0, 0.5]");
  require(c.altitude_m >= 20.0 && c.altitude_m <= 1500.0, "altitude_m", "[20, 1500] m");
  require(c.resolution >= 10 && c.resolution <= 1000, "resolution", "[10, 1000]");
  require(c.range_noise_m >= 0.0 && c.range_noise_m <= 1.0, "range_noise_m", "[0, 1] m");
  require(known_variant(c.variant), "variant",
          "{paper_coarse_grid, per_cell_robust, least_squares}");
  require(c.field_of_view_rad > 0.0 && c.field_of_view_rad <= 30.0 * kTrialDegree,
          "field_of_view_rad", "(0, 30 deg]");
  // The wire carries 20-bit ranges and 17-bit signed angles in these LSBs.
  require(c.range_resolution_m >= 0.005 && c.range_resolution_m <= 1.0, "range_resolution_m",
          "[0.005, 1] m");
  require(c.pointing_resolution_rad >= 4e-6 && c.pointing_resolution_rad <= 1e-3,
          "pointing_resolution_rad", "[4e-6, 1e-3] rad");
  require(c.pointing_error_rad >= 0.0 && c.pointing_error_rad <= 1e-2, "pointing_error_rad",
          "[0, 0.01] rad");
  require(c.divergence_rad >= 0.0 && c.divergence_rad <= 1e-2, "divergence_rad", "[0, 0.01] rad");
  require(c.bundle_rays >= 1 && c.bundle_rays <= 1000, "bundle_rays", "[1, 1000]");
  require(c.lander_diameter_m > 0.0 && c.lander_diameter_m <= 20.0, "lander_diameter_m",
          "(0, 20] m");
  require(c.max_roughness_m > 0.0 && c.max_roughness_m <= 10.0, "max_roughness_m", "(0, 10] m");
  require(c.max_incidence_rad > 0.0 && c.max_incidence_rad < 90.0 * kTrialDegree,
          "max_incidence_rad", "(0, 90 deg)");
  require(c.hazard_buffer_m >= 0.0 && c.hazard_buffer_m <= 20.0, "hazard_buffer_m", "[0, 20] m");
  require(c.scan_duration_s > 0.0 && c.scan_duration_s <= 100.0, "scan_duration_s", "(0, 100] s");
  require(std::isfinite(c.descent_rate_mps) && c.descent_rate_mps <= 200.0, "descent_rate_mps",
          "[0, 200] m/s, or < 0 for the default");
  require(c.site_offset_m >= 0.0 && c.site_offset_m <= 150.0, "site_offset_m", "[0, 150] m");
  require(c.truth_sites >= 1 && c.truth_sites <= 1'000'000, "truth_sites", "[1, 1e6]");
}

ScanTrialResult run_scan_trial(const ScanTrialConfig& config) {
  const hazard::PlaneFitVariant variants[] = {config.variant};
  return run_scan_trial_variants(config, variants).front();
}

std::vector<ScanTrialResult> run_scan_trial_variants(
    const ScanTrialConfig& config, std::span<const hazard::PlaneFitVariant> variants) {
  validate(config);
  for (const hazard::PlaneFitVariant v : variants) {
    if (!known_variant(v)) {
      throw std::invalid_argument("run_scan_trial_variants: variants holds an unknown variant");
    }
  }

  // Terrain: the Table 1 scene with the trial's seed and rock density.
  terrain::TerrainConfig terrain_config = terrain::default_scene();
  terrain_config.seed = config.seed;
  terrain_config.rocks.rock_density = config.rock_density;
  terrain_config.cache_bytes = kTerrainCacheBytes;
  terrain::validate(terrain_config);
  const auto source = std::make_shared<terrain::TiledTerrain>(terrain_config);
  const auto tracer = std::make_shared<lidar::HeightfieldTracer>(source);
  terrain::TruthLimits limits;
  limits.footprint_m = config.lander_diameter_m;
  limits.max_roughness_m = config.max_roughness_m;
  limits.max_slope_rad = config.max_incidence_rad;
  const terrain::TruthEvaluator truth(*source, limits);

  // Geometry: a ground point near the map centre, the sensor above it looking straight down.
  hazard::SplitMix64 offsets(stream_seed(config.seed, kOffsetStream));
  const auto uniform = [&offsets]() {
    return static_cast<double>(offsets.next() >> 11U) * 0x1.0p-53;  // [0, 1)
  };
  const double x0 = 0.5 * terrain_config.size_x_m + config.site_offset_m * (2.0 * uniform() - 1.0);
  const double y0 = 0.5 * terrain_config.size_y_m + config.site_offset_m * (2.0 * uniform() - 1.0);
  const double ground_m = tracer->height_at(x0, y0);
  const double descent_mps = config.descent_rate_mps >= 0.0
                                 ? config.descent_rate_mps
                                 : std::min(20.0, 0.05 * config.altitude_m) / 1.0;
  const Eigen::Vector3d start_m(x0, y0, ground_m + config.altitude_m);
  const Eigen::Vector3d velocity_mps(0.0, 0.0, -descent_mps);
  const Eigen::Quaterniond q_ls(0.0, 1.0, 0.0, 0.0);  // nadir: 180 deg about x

  // The real lidar model (Table 1 sensor, 19-ray divergence bundle).
  const int n = config.resolution;
  lidar::LidarConfig lc;
  lc.pattern.fov_rad = config.field_of_view_rad;
  lc.pattern.samples_per_line = n;
  lc.pattern.lines = n;
  lc.pattern.sample_rate_hz = static_cast<double>(n) * n / config.scan_duration_s;
  lc.pointing_sigma_theta_rad = config.pointing_error_rad;
  lc.pointing_sigma_phi_rad = config.pointing_error_rad;
  lc.encoder_step_theta_rad = config.pointing_resolution_rad;
  lc.encoder_step_phi_rad = config.pointing_resolution_rad;
  lc.divergence_rad = config.divergence_rad;
  lc.bundle_rays = config.bundle_rays;
  lc.bundle_layout = lidar::is_hexagonal_count(config.bundle_rays)
                         ? lidar::BundleLayout::kHexagonal
                         : lidar::BundleLayout::kSunflower;
  lc.range_noise_sigma_m = config.range_noise_m;
  lc.range_resolution_m = config.range_resolution_m;
  lc.seed = stream_seed(config.seed, kLidarStream);
  const lidar::ScanningLidar lidar(tracer, lc);
  const lidar::Scan scan = lidar.scan(
      [&](double t) {
        lidar::SensorPose p;
        p.position_m = start_m + t * velocity_mps;
        p.q_LS = q_ls;
        return p;
      },
      0.0, 1);

  // What the target receives: wire codes decoded with the scan's quantization (as the session
  // encodes and the target's scan assembler decodes), and the sensor's poses at the scan's ends.
  protocols::SampleQuantization quantization;
  quantization.range_lsb_m = config.range_resolution_m;
  quantization.angle_lsb_rad = config.pointing_resolution_rad;
  std::vector<hazard::LidarSample> samples(scan.samples.size());
  int accepted = 0;
  for (std::size_t k = 0; k < scan.samples.size(); ++k) {
    const lidar::LidarSample& s = scan.samples[k];
    std::uint8_t flags = 0;
    if ((s.flags & lidar::kSampleValid) == 0) flags |= protocols::kFlagNoReturn;
    if ((s.flags & lidar::kSampleMultipleReturns) != 0) flags |= protocols::kFlagMultipleReturn;
    const protocols::SampleValue v = protocols::code_to_sample(
        protocols::sample_to_code(s.range_m, s.theta_rad, s.phi_rad,
                                  std::min(1.0, s.intensity_J / kIntensityFullScaleJ), flags,
                                  quantization),
        quantization);
    hazard::LidarSample& out = samples[k];
    out.pulse_time_s = s.time_s;
    out.range_m = static_cast<float>(v.range_m);
    out.theta_rad = static_cast<float>(v.theta_rad);
    out.phi_rad = static_cast<float>(v.phi_rad);
    out.flags = 0;
    if ((v.flags & protocols::kFlagNoReturn) == 0) out.flags |= hazard::kSampleValid;
    if ((v.flags & protocols::kFlagMultipleReturn) != 0) {
      out.flags |= hazard::kSampleMultipleReturns;
    }
    accepted += (out.flags & hazard::kSampleValid) != 0 ? 1 : 0;
  }
  hazard::PoseHistory poses(2);
  hazard::SensorPose pose_start;
  pose_start.time_s = 0.0;
  pose_start.position_m = start_m;
  pose_start.q_ls = q_ls;
  hazard::SensorPose pose_end = pose_start;
  pose_end.time_s = config.scan_duration_s;
  pose_end.position_m = start_m + config.scan_duration_s * velocity_mps;
  if (poses.append(pose_start) != hazard::PoseStatus::ok ||
      poses.append(pose_end) != hazard::PoseStatus::ok) {
    throw std::runtime_error("run_scan_trial: the pose history rejected the scan's poses");
  }
  const hazard::SiteXY previous{x0, y0};

  hazard::HazardConfig hc;
  hc.lander_diameter_m = config.lander_diameter_m;
  hc.max_roughness_m = config.max_roughness_m;
  hc.max_incidence_rad = config.max_incidence_rad;
  hc.hazard_buffer_m = config.hazard_buffer_m;
  hc.field_of_view_rad = config.field_of_view_rad;
  hc.samples_across = n;
  hc.grid_cells = n + n / 10;  // margin for the descent during the scan
  hc.max_samples = n * n;
  hc.pose_time_tolerance_s = 0.05 * config.scan_duration_s;
  hc.seed = stream_seed(config.seed, kDetectorStream);

  std::vector<ScanTrialResult> results;
  results.reserve(variants.size());
  // Truth at the examined sites: the same for every variant (the map geometry depends only on
  // the samples), computed with the first.
  std::vector<int> site_r;
  std::vector<int> site_c;
  std::vector<char> site_safe;
  bool truth_done = false;
  for (const hazard::PlaneFitVariant variant : variants) {
    hc.variant = variant;
    hazard::HazardDetector detector;
    const hazard::ConfigError error = detector.initialise(hc);
    if (!error.ok()) {
      throw std::invalid_argument("run_scan_trial: detector configuration field " +
                                  std::string(error.field) + " must be in " +
                                  std::string(error.allowed));
    }
    ScanTrialResult r;
    r.samples = static_cast<int>(samples.size());
    r.samples_valid = accepted;
    hazard::HazardResult hr;
    const double cpu0 = thread_cpu_ms();
    const auto wall0 = std::chrono::steady_clock::now();
    r.status = detector.process_scan(samples, poses, &previous, hr);
    const auto wall1 = std::chrono::steady_clock::now();
    const double cpu1 = thread_cpu_ms();
    r.detection_time_ms = std::chrono::duration<double, std::milli>(wall1 - wall0).count();
    r.detection_cpu_ms = cpu1 - cpu0;
    r.cell_size_m = hr.cell_size_m;
    r.footprint_cells = hr.footprint_cells;
    if (r.status != hazard::ScanStatus::ok && r.status != hazard::ScanStatus::truncated) {
      results.push_back(r);
      continue;
    }
    const hazard::ElevationMap& map = detector.elevation();
    const int cells = map.size();
    if (!truth_done) {
      truth_done = true;
      const int stride = std::max(
          1,
          static_cast<int>(std::ceil(cells / std::sqrt(static_cast<double>(config.truth_sites)))));
      for (int row = stride / 2; row < cells; row += stride) {
        for (int col = stride / 2; col < cells; col += stride) {
          if (!map.known(row, col)) {
            continue;
          }
          const terrain::SiteTruth t = truth.at(map.centre_x_m() + map.local_x_m(col),
                                                map.centre_y_m() + map.local_y_m(row));
          if (!t.on_map) {
            continue;
          }
          site_r.push_back(row);
          site_c.push_back(col);
          site_safe.push_back(t.safe ? 1 : 0);
        }
      }
    }
    const auto& safe_map = detector.selector().safe_map();
    for (std::size_t i = 0; i < site_r.size(); ++i) {
      const bool marked = safe_map.at(site_r[i], site_c[i]) == hazard::SafeClass::safe;
      const bool truly = site_safe[i] != 0;
      ++r.truth_sites;
      r.truly_safe += truly ? 1 : 0;
      r.marked_safe += marked ? 1 : 0;
      r.detected_safe += (truly && marked) ? 1 : 0;
      r.false_safe += (marked && !truly) ? 1 : 0;
    }
    r.any_truly_safe = r.truly_safe > 0;
    r.safe_site_detection =
        r.truly_safe > 0 ? static_cast<double>(r.detected_safe) / r.truly_safe : 0.0;
    r.site_found = hr.any_safe;
    if (hr.any_safe) {
      r.site_m = hr.site_m;
      const terrain::SiteTruth t = truth.at(hr.site_m.x(), hr.site_m.y());
      r.selected_truly_safe = t.safe;
      r.site_truth_slope_rad = t.slope_rad;
      r.site_truth_roughness_m = t.roughness_m;
    }
    results.push_back(r);
  }
  return results;
}

}  // namespace lidar_hil::hazard_eval
