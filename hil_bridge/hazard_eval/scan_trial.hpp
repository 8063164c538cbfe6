#pragma once
// One single-scan trial of hazard detection against ground truth: the paper's Fig. 11
// experiment ("Simulation Results", "Hazard Avoidance"), on the emulator's real lidar model.
//
// A trial: the Table 1 Mars scene (terrain::default_scene, 500 m at 0.1 m) with the trial's seed
// and rock density; the sensor looks straight down from altitude_m above a ground point drawn
// uniformly within +-site_offset_m of the map centre, descending at descent_rate_mps during the
// scan; emulator/lidar/scanning_lidar.hpp fires an n x n raster over scan_duration_s (19-ray
// divergence bundle, pointing noise, range noise, range and encoder quantisation, per-pulse
// times and poses); the samples go to the flight software as the target receives them (float
// range and angles, pulse times, valid flag) with the sensor's poses at the scan's start and
// end; HazardDetector (fsw_under_test/hazard) maps and selects a site.
//
// Truth: terrain::TruthEvaluator (square footprint L, slope <= A_max, roughness <= R_max over
// the rock-free plane) at the detector's cell centres on a stride keeping about truth_sites
// sites, only where the detector's elevation map has data and the footprint is on the map.
//   safe_site_detection  truly safe sites marked safe / truly safe sites (the paper's "safe site
//                        detection probability")
//   selected_truly_safe  the detector found a site and the truth calls it safe (the paper's
//                        "safe landing probability" per scan, counted over scans with a site)
// The same config (with any variant) gives the same terrain, scan and truth sites: variants
// compare on identical input. Everything random derives from `seed`.
//
// Simulation side: throws std::invalid_argument naming a bad field and its allowed range.
// Deterministic and thread-safe: a trial builds its own terrain, tracer and detector.

#include <cstdint>
#include <numbers>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "fsw_under_test/hazard/hazard_config.hpp"
#include "fsw_under_test/hazard/hazard_detector.hpp"

namespace lidar_hil::hazard_eval {

inline constexpr double kTrialDegree = std::numbers::pi / 180.0;  // [rad]

struct ScanTrialConfig {
  double rock_density = 0.1;    // Golombek-Rapp k (ERRATA item 6), [0, 0.5]
  double altitude_m = 500.0;    // [m] lidar altitude above the ground point, nadir looking
  int resolution = 100;         // n x n samples, [10, 1000]
  double range_noise_m = 0.02;  // [m] sigma_rho, [0, 1]
  hazard::PlaneFitVariant variant = hazard::PlaneFitVariant::per_cell_robust;
  std::uint64_t seed = 1;  // terrain, ground point, lidar noise and LMedSq sampling

  // The other Table 1 parameters, with their Table 1 values.
  double field_of_view_rad = 10.0 * kTrialDegree;         // [rad]
  double range_resolution_m = 0.02;                       // [m]
  double pointing_error_rad = 0.001 * kTrialDegree;       // [rad] sigma per axis
  double pointing_resolution_rad = 0.001 * kTrialDegree;  // [rad] encoder step
  double divergence_rad = 0.1 * kTrialDegree;             // [rad] full 1/e^2 angle
  int bundle_rays = 19;                                   // rays per beam (1 = central ray only)
  double lander_diameter_m = 2.5;                         // [m] L
  double max_roughness_m = 0.5;                           // [m] R_max
  double max_incidence_rad = 13.0 * kTrialDegree;         // [rad] A_max

  // Trial geometry and evaluation (not in Table 1).
  double hazard_buffer_m = 2.5;    // [m] keep-out around hazards (the paper: l cells, = L)
  double scan_duration_s = 1.0;    // [s] one scan per second (the paper's HAM loop)
  double descent_rate_mps = -1.0;  // [m/s] during the scan; < 0: min(20, 0.05 altitude) /s
  double site_offset_m = 100.0;    // [m] ground point within +-this of the map centre
  int truth_sites = 2500;          // about this many truth sites per scan, [1, 1e6]
};

struct ScanTrialResult {
  double safe_site_detection = 0;    // fraction of truly safe sites marked safe (0 if none)
  bool any_truly_safe = false;       // the examined window holds a truly safe site
  bool site_found = false;           // the detector reported a safe site
  bool selected_truly_safe = false;  // the selected site is truly safe (truth evaluator)
  double detection_time_ms = 0;      // [ms] hazard detection wall time, one core
  double detection_cpu_ms = 0;       // [ms] the same call's thread CPU time
  // Counts over the examined truth sites.
  int truth_sites = 0;    // sites examined (detector map known, footprint on the map)
  int truly_safe = 0;     // ... truly safe
  int marked_safe = 0;    // ... marked safe by the detector
  int detected_safe = 0;  // ... truly safe and marked safe
  int false_safe = 0;     // ... marked safe but truly unsafe
  // The scan and the detector.
  int samples = 0;        // pulses fired
  int samples_valid = 0;  // pulses with a return the flight software accepted
  hazard::ScanStatus status = hazard::ScanStatus::not_initialised;
  double cell_size_m = 0;                            // [m] s of the detector's map
  int footprint_cells = 0;                           // l
  Eigen::Vector3d site_m = Eigen::Vector3d::Zero();  // [m] the selected site in L
  double site_truth_slope_rad = 0;                   // [rad] truth at the selected site
  double site_truth_roughness_m = 0;                 // [m]
};

// Throws std::invalid_argument naming the first bad field and its allowed range.
void validate(const ScanTrialConfig& config);

// One trial with config.variant.
[[nodiscard]] ScanTrialResult run_scan_trial(const ScanTrialConfig& config);

// The same trial (same terrain, scan and truth sites) for each of `variants` (config.variant is
// ignored); one result per variant, in order. Cheaper than one run_scan_trial per variant: the
// terrain, the scan and the truth are computed once.
[[nodiscard]] std::vector<ScanTrialResult> run_scan_trial_variants(
    const ScanTrialConfig& config, std::span<const hazard::PlaneFitVariant> variants);

}  // namespace lidar_hil::hazard_eval
