#include "hil_bridge/campaign/executor.hpp"

#include <chrono>
#include <cmath>
#include <exception>
#include <numbers>

#include "hil_bridge/campaign/scan_kind.hpp"

namespace lidar_hil::campaign {
namespace {

using nlohmann::json;

constexpr double kDegreesPerRadian = 180.0 / std::numbers::pi;

}  // namespace

json landing_outcome_json(const bridge::LandingOutcome& o) {
  json j = json::object();
  if (!o.session.error.empty()) {
    j["exit"] = "session: " + o.session.error;
  } else {
    j["exit"] = o.landed ? "touchdown" : "no touchdown";
  }
  j["landed"] = o.landed;
  j["truly_safe"] = o.landed && o.judgement.truly_safe;
  j["redesignations"] = o.session.redesignations;
  j["scans"] = static_cast<std::int64_t>(o.session.scans.size());
  j["propellant_kg"] = o.propellant_used_kg;
  j["sim_time_s"] = o.session.sim_time_s;
  j["target_exit"] = o.target_exit;
  if (o.landed) {
    const auto& td = o.touchdown;
    j["touchdown_x_m"] = td.footpad_centroid_m.x();
    j["touchdown_y_m"] = td.footpad_centroid_m.y();
    j["miss_distance_m"] = o.judgement.miss_distance_m;
    j["planned_offset_m"] = std::hypot(td.footpad_centroid_m.x() - o.planned_site_m.x(),
                                       td.footpad_centroid_m.y() - o.planned_site_m.y());
    j["slope_deg"] = o.judgement.site_truth.slope_rad * kDegreesPerRadian;
    j["roughness_m"] = o.judgement.site_truth.roughness_m;
    j["on_map"] = o.judgement.site_truth.on_map;
    if (o.judgement.truly_safe) j["nearest_hazard_m"] = o.judgement.distance_to_nearest_hazard_m;
    j["vertical_speed_mps"] = td.vertical_speed_mps;
    j["horizontal_speed_mps"] = td.horizontal_speed_mps;
    j["tilt_deg"] = td.tilt_rad * kDegreesPerRadian;
  }
  return j;
}

RunExecutor make_executor(const CampaignDefinition& definition) {
  if (definition.kind == RunKind::landing) {
    return [&definition](const RunSpec& spec) {
      const bridge::LandingConfig config =
          landing_config_for(definition, definition.points().at(spec.point), spec.seed);
      return landing_outcome_json(bridge::run_landing(config));
    };
  }
  return [&definition](const RunSpec& spec) {
    return run_scan(point_config_json(definition, definition.points().at(spec.point)), spec.seed);
  };
}

json execute_run(const CampaignDefinition& definition, const RunExecutor& executor,
                 const RunSpec& spec) {
  const auto start = std::chrono::steady_clock::now();
  json outcome;
  try {
    outcome = executor(spec);
  } catch (const std::exception& e) {
    outcome = {{"exit", std::string("error: ") + e.what()}};
    if (definition.kind == RunKind::landing) {
      outcome["landed"] = false;
      outcome["truly_safe"] = false;
    }
  }
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return {{"type", "run"},
          {"point", spec.point},
          {"run", spec.run},
          {"seed", spec.seed},
          {"params", definition.points().at(spec.point).params()},
          {"wall_s", wall_s},
          {"outcome", outcome}};
}

}  // namespace lidar_hil::campaign
