#pragma once
// The `scan` run kind: one hazard-detection scan judged against the terrain truth (the paper's
// Fig. 11 experiment), through hil_bridge/hazard_eval's run_scan_trial.

#include <cstdint>

#include <nlohmann/json.hpp>

namespace lidar_hil::campaign {

// Checks a scan-trial configuration (JSON object of its fields); throws std::invalid_argument
// naming a bad field. Returns the configuration with every field filled in.
[[nodiscard]] nlohmann::json scan_config_from_json(const nlohmann::json& config);

// One scan trial with `seed`; the outcome object of a result line.
[[nodiscard]] nlohmann::json run_scan(const nlohmann::json& config, std::uint64_t seed);

}  // namespace lidar_hil::campaign
