#include "hil_bridge/campaign/campaign_cli.hpp"

#include <stdexcept>

namespace lidar_hil::campaign {

nlohmann::json parse_selector(const std::string& text) {
  nlohmann::json selector = nlohmann::json::object();
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t comma = text.find(',', start);
    const std::string item = text.substr(start, comma == std::string::npos ? comma : comma - start);
    const std::size_t eq = item.find('=');
    if (eq == std::string::npos || eq == 0 || eq + 1 == item.size()) {
      throw std::invalid_argument("--only " + text + ": expected field=value[,field=value...]");
    }
    const std::string value = item.substr(eq + 1);
    try {
      selector[item.substr(0, eq)] = nlohmann::json::parse(value);
    } catch (const nlohmann::json::parse_error&) {
      selector[item.substr(0, eq)] = value;
    }
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return selector;
}

std::vector<nlohmann::json> parse_selectors(const std::vector<std::string>& texts) {
  std::vector<nlohmann::json> out;
  for (const std::string& t : texts) out.push_back(parse_selector(t));
  return out;
}

}  // namespace lidar_hil::campaign
