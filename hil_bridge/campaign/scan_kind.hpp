#pragma once
// The `scan` run kind: one hazard-detection scan judged against the terrain truth (the paper's
// Fig. 11 experiment), through hil_bridge/hazard_eval's run_scan_trial (scan_trial.hpp says what
// a trial is and how detection and selection are defined).
//
// The configuration is a JSON object of ScanTrialConfig's fields with angles in degrees at this
// edge, like the landing configuration:
//   rock_density, altitude_m, resolution, range_noise_m, variant ("paper_coarse_grid",
//   "per_cell_robust", "least_squares"), field_of_view_deg, range_resolution_m,
//   pointing_error_deg, pointing_resolution_deg, divergence_deg, bundle_rays,
//   lander_diameter_m, max_roughness_m, max_incidence_deg, hazard_buffer_m, scan_duration_s,
//   descent_rate_mps, site_offset_m, truth_sites
// Fields left out keep the Table 1 values of ScanTrialConfig; the seed comes from the campaign.
//
// The outcome: exit "ok"; site_found, any_truly_safe (every scan); safe_site_detection only
// for a scan whose window holds a truly safe site and selected_truly_safe only for a scan with
// a site (so their campaign means are the paper's detection and safe-landing probabilities, as
// in bench/hazard); safe_landing_all_scans (a site found and truly safe, over every scan);
// detection time, counts, samples and the selected site's truth.

#include <cstdint>

#include <nlohmann/json.hpp>

#include "hil_bridge/hazard_eval/scan_trial.hpp"

namespace lidar_hil::campaign {

// Reads a scan-trial configuration; throws std::invalid_argument naming a bad field (unknown
// fields, wrong types, values outside ScanTrialConfig's ranges).
[[nodiscard]] hazard_eval::ScanTrialConfig scan_config_from_json(const nlohmann::json& config);

// The outcome object of a trial result.
[[nodiscard]] nlohmann::json scan_outcome_json(const hazard_eval::ScanTrialResult& result);

// One scan trial with `seed`; the outcome object of a result line.
[[nodiscard]] nlohmann::json run_scan(const nlohmann::json& config, std::uint64_t seed);

}  // namespace lidar_hil::campaign
