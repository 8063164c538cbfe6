#pragma once
// Numbers in the bridge's messages, written alike everywhere (internal to hil_bridge/).

#include <sstream>
#include <string>

namespace lidar_hil::bridge {

// "5 s", "0.25 s", "1e-05 s": a duration in seconds in the fewest digits (6 significant at
// most), where std::to_string would write "5.000000".
[[nodiscard]] inline std::string seconds(double s) {
  std::ostringstream o;
  o << s << " s";
  return o.str();
}

}  // namespace lidar_hil::bridge
