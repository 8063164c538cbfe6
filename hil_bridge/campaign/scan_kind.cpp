#include "hil_bridge/campaign/scan_kind.hpp"

#include <stdexcept>

namespace lidar_hil::campaign {

// The single-scan trial (hil_bridge/hazard_eval/scan_trial.hpp, issue 6) is not in this build
// yet; until it is, a scan campaign is refused when its definition is read.
nlohmann::json scan_config_from_json(const nlohmann::json&) {
  throw std::invalid_argument(
      "kind = 'scan' needs hil_bridge/hazard_eval/scan_trial.hpp (run_scan_trial), which this "
      "build does not have yet");
}

nlohmann::json run_scan(const nlohmann::json& config, std::uint64_t) {
  return scan_config_from_json(config);
}

}  // namespace lidar_hil::campaign
