#include "emulator/cli/option_values.hpp"

#include <array>
#include <charconv>
#include <cmath>

#include <system_error>

namespace lidar_hil::emulator_cli {

std::string shortest(double x) {
  std::array<char, 32> buf{};
  const auto r = std::to_chars(buf.data(), buf.data() + buf.size(), x);
  return {buf.data(), r.ptr};
}

double number(const std::string& option, const std::string& text, double lo, double hi) {
  // from_chars, not stod: no leading blanks, no hexadecimal, no locale.
  double v = 0.0;
  const char* end = text.data() + text.size();
  const auto r = std::from_chars(text.data(), end, v, std::chars_format::general);
  if (text.empty() || r.ec != std::errc{} || r.ptr != end || !std::isfinite(v)) {
    throw UsageError(option + " = '" + text + "' is not a number");
  }
  if (!(v >= lo && v <= hi)) {
    throw UsageError(option + " = " + text + " is outside [" + shortest(lo) + ", " + shortest(hi) +
                     "]");
  }
  return v;
}

std::uint64_t whole(const std::string& option, const std::string& text, std::uint64_t lo,
                    std::uint64_t hi) {
  if (text.empty() || text.find_first_not_of("0123456789") != std::string::npos) {
    throw UsageError(option + " = '" + text + "' is not a whole number in decimal digits");
  }
  std::uint64_t v = 0;
  const char* end = text.data() + text.size();
  const auto r = std::from_chars(text.data(), end, v, 10);
  if (r.ec == std::errc::result_out_of_range || v < lo || v > hi) {
    throw UsageError(option + " = " + text + " is outside [" + std::to_string(lo) + ", " +
                     std::to_string(hi) + "]");
  }
  return v;
}

double number_or(const OptionValues& given, const std::string& option, double fallback, double lo,
                 double hi) {
  const auto it = given.find(option);
  return it == given.end() ? fallback : number(option, it->second, lo, hi);
}

std::uint64_t whole_or(const OptionValues& given, const std::string& option, std::uint64_t fallback,
                       std::uint64_t lo, std::uint64_t hi) {
  const auto it = given.find(option);
  return it == given.end() ? fallback : whole(option, it->second, lo, hi);
}

}  // namespace lidar_hil::emulator_cli
