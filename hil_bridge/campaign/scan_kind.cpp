#include "hil_bridge/campaign/scan_kind.hpp"

#include <stdexcept>
#include <string>

namespace lidar_hil::campaign {
namespace {

using nlohmann::json;

constexpr double kDegree = hazard_eval::kTrialDegree;  // [rad]

[[noreturn]] void fail(const std::string& field, const std::string& why) {
  throw std::invalid_argument("scan trial: " + field + " " + why);
}

double number(const json& j, const std::string& field) {
  if (!j.is_number()) fail(field, "must be a number, got " + j.dump());
  return j.get<double>();
}

int integer(const json& j, const std::string& field) {
  if (!j.is_number_integer()) fail(field, "must be an integer, got " + j.dump());
  const auto v = j.get<std::int64_t>();
  if (v < -1'000'000'000 || v > 1'000'000'000) fail(field, "= " + j.dump() + " does not fit");
  return static_cast<int>(v);
}

hazard::PlaneFitVariant variant(const json& j) {
  for (hazard::PlaneFitVariant v :
       {hazard::PlaneFitVariant::paper_coarse_grid, hazard::PlaneFitVariant::per_cell_robust,
        hazard::PlaneFitVariant::least_squares}) {
    if (j.is_string() && j.get<std::string>() == hazard::to_string(v)) return v;
  }
  fail("variant",
       "= " + j.dump() + " is not one of paper_coarse_grid, per_cell_robust, least_squares");
}

}  // namespace

hazard_eval::ScanTrialConfig scan_config_from_json(const json& config) {
  if (!config.is_object()) fail("(top level)", "must be a JSON object");
  hazard_eval::ScanTrialConfig c;
  for (auto it = config.begin(); it != config.end(); ++it) {
    const std::string& k = it.key();
    const json& v = *it;
    // One field a line:
    // clang-format off
    if (k == "rock_density") c.rock_density = number(v, k);
    else if (k == "altitude_m") c.altitude_m = number(v, k);
    else if (k == "resolution") c.resolution = integer(v, k);
    else if (k == "range_noise_m") c.range_noise_m = number(v, k);
    else if (k == "variant") c.variant = variant(v);
    else if (k == "field_of_view_deg") c.field_of_view_rad = number(v, k) * kDegree;
    else if (k == "range_resolution_m") c.range_resolution_m = number(v, k);
    else if (k == "pointing_error_deg") c.pointing_error_rad = number(v, k) * kDegree;
    else if (k == "pointing_resolution_deg") c.pointing_resolution_rad = number(v, k) * kDegree;
    else if (k == "divergence_deg") c.divergence_rad = number(v, k) * kDegree;
    else if (k == "bundle_rays") c.bundle_rays = integer(v, k);
    else if (k == "lander_diameter_m") c.lander_diameter_m = number(v, k);
    else if (k == "max_roughness_m") c.max_roughness_m = number(v, k);
    else if (k == "max_incidence_deg") c.max_incidence_rad = number(v, k) * kDegree;
    else if (k == "hazard_buffer_m") c.hazard_buffer_m = number(v, k);
    else if (k == "scan_duration_s") c.scan_duration_s = number(v, k);
    else if (k == "descent_rate_mps") c.descent_rate_mps = number(v, k);
    else if (k == "site_offset_m") c.site_offset_m = number(v, k);
    else if (k == "truth_sites") c.truth_sites = integer(v, k);
    else fail(k, "is not a field of the scan trial (scan_kind.hpp lists them)");
    // clang-format on
  }
  try {
    hazard_eval::validate(c);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(std::string("scan trial: ") + e.what());
  }
  return c;
}

json scan_outcome_json(const hazard_eval::ScanTrialResult& r) {
  json j = {{"exit", "ok"},
            {"site_found", r.site_found},
            {"any_truly_safe", r.any_truly_safe},
            {"safe_landing_all_scans", r.site_found && r.selected_truly_safe},
            {"detection_time_ms", r.detection_time_ms},
            {"detection_cpu_ms", r.detection_cpu_ms},
            {"truth_sites", r.truth_sites},
            {"truly_safe_sites", r.truly_safe},
            {"marked_safe_sites", r.marked_safe},
            {"detected_safe_sites", r.detected_safe},
            {"false_safe_sites", r.false_safe},
            {"samples", r.samples},
            {"samples_valid", r.samples_valid},
            {"status", hazard::to_string(r.status)},
            {"cell_size_m", r.cell_size_m}};
  if (r.any_truly_safe) j["safe_site_detection"] = r.safe_site_detection;
  if (r.site_found) {
    j["selected_truly_safe"] = r.selected_truly_safe;
    j["site_slope_deg"] = r.site_truth_slope_rad / kDegree;
    j["site_roughness_m"] = r.site_truth_roughness_m;
  }
  return j;
}

json run_scan(const json& config, std::uint64_t seed) {
  hazard_eval::ScanTrialConfig c = scan_config_from_json(config);
  c.seed = seed;
  return scan_outcome_json(hazard_eval::run_scan_trial(c));
}

}  // namespace lidar_hil::campaign
