#pragma once
// Option values of the emulator's own programs (lidar-hil-scan, lidar-hil-terrain), which parse
// their command lines by hand: the emulator uses nothing outside it but Eigen (DESIGN.md), so not
// the link programs' CLI11 checks (drivers/channel/cli_checks.hpp). The same rules: a number is
// finite and inside its range, a whole number is decimal digits only ("10.7", "-1", "0x10" and
// "1e3" are refused, not read as 10, 2^64 - 1, 16 or 1000), and a message names the option.

#include <cstdint>
#include <map>
#include <stdexcept>
#include <string>

namespace lidar_hil::emulator_cli {

// A command line the program refuses (a value its option does not take, an unknown option, a
// missing one); what() says which. The programs exit 2 on it, with their usage.
class UsageError : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

// The values given on a command line, by option ("--seed" -> "7").
using OptionValues = std::map<std::string, std::string>;

// The whole of `text` as a finite decimal number in [lo, hi].
double number(const std::string& option, const std::string& text, double lo, double hi);

// The whole of `text` as decimal digits, a value in [lo, hi].
std::uint64_t whole(const std::string& option, const std::string& text, std::uint64_t lo,
                    std::uint64_t hi);

// number() and whole() of `option`'s value in `given`, or `fallback` where it is not given.
double number_or(const OptionValues& given, const std::string& option, double fallback, double lo,
                 double hi);
std::uint64_t whole_or(const OptionValues& given, const std::string& option, std::uint64_t fallback,
                       std::uint64_t lo, std::uint64_t hi);

// The shortest text that reads back as x ("1", "0.01", "1e+06"): std::to_string would print
// 1.000000.
std::string shortest(double x);

}  // namespace lidar_hil::emulator_cli
