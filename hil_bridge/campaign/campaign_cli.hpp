#pragma once
// Command-line helpers shared by lidar-hil-campaign and lidar-hil-campaign-mpi.

#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace lidar_hil::campaign {

// "--only scene.rock_density=0.2,fsw.hazard_variant=least_squares": one selector object. A value
// that is not JSON is a string. Throws std::invalid_argument naming the bad selector.
[[nodiscard]] nlohmann::json parse_selector(const std::string& text);
[[nodiscard]] std::vector<nlohmann::json> parse_selectors(const std::vector<std::string>& texts);

}  // namespace lidar_hil::campaign
