#pragma once
// What the link programs' command lines share (lidar-hil-land, -target, -conformance, -replay,
// -campaign): CLI11 (header only) checks and parsing with the programs' exit codes.

#include <cmath>
#include <optional>
#include <sstream>
#include <string>

#include <CLI/CLI.hpp>

namespace lidar_hil::drivers {

// A number in [lo, hi]. CLI::Range lets NaN through (every comparison with it is false); this
// refuses it, and infinities outside the range, by name.
class FiniteRange : public CLI::Validator {
 public:
  FiniteRange(double lo, double hi) {
    std::ostringstream d;
    d << "in [" << lo << ", " << hi << "]";
    description(d.str());
    func_ = [lo, hi](std::string& input) -> std::string {
      double v = 0.0;
      if (!CLI::detail::lexical_cast(input, v) || !(v >= lo && v <= hi)) {
        std::ostringstream m;
        m << input << " is not a number in [" << lo << ", " << hi << "]";
        return m.str();
      }
      return {};
    };
  }
};

// A whole number written in decimal digits only: CLI11 reads "-1" into an unsigned option as its
// largest value, and "10.7" as 10.
class DecimalDigits : public CLI::Validator {
 public:
  DecimalDigits() {
    description("decimal digits");
    func_ = [](std::string& input) -> std::string {
      if (input.empty() || input.find_first_not_of("0123456789") != std::string::npos) {
        return input + " is not a whole number in decimal digits";
      }
      return {};
    };
  }
};

// app.parse(): nullopt when the program goes on, else its exit status (CLI11 has printed the
// help or the error): 0 after --help, `bad_arguments` for anything else.
[[nodiscard]] inline std::optional<int> parse_command_line(CLI::App& app, int argc, char** argv,
                                                           int bad_arguments) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : bad_arguments;
  }
  return std::nullopt;
}

}  // namespace lidar_hil::drivers
