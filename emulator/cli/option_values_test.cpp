#include "emulator/cli/option_values.hpp"

#include <cstdint>
#include <limits>
#include <string>

#include <gtest/gtest.h>

namespace lidar_hil::emulator_cli {
namespace {

// The message of the UsageError that f throws, or "" when it throws none.
template <class F>
std::string refusal(F&& f) {
  try {
    f();
  } catch (const UsageError& e) {
    return e.what();
  }
  return "";
}

TEST(OptionValues, NumbersReadWholeTextInRange) {
  EXPECT_EQ(number("--x", "2.5", 0.0, 10.0), 2.5);
  EXPECT_EQ(number("--x", "-1e3", -1e6, 1e6), -1000.0);
  EXPECT_EQ(number("--x", "10", 0.0, 10.0), 10.0);  // the range is closed
  EXPECT_EQ(number("--x", "0", 0.0, 10.0), 0.0);
}

TEST(OptionValues, NumbersRefuseJunkNaNInfinityAndHexByName) {
  for (const char* bad : {"", "abc", "2.5m", " 2.5", "nan", "inf", "-inf", "0x10", "1e999"}) {
    EXPECT_EQ(refusal([&] { number("--altitude", bad, -1e300, 1e300); }),
              std::string("--altitude = '") + bad + "' is not a number")
        << bad;
  }
  EXPECT_EQ(refusal([] { number("--fov", "90.5", 0.01, 90.0); }),
            "--fov = 90.5 is outside [0.01, 90]");
  EXPECT_EQ(refusal([] { number("--fov", "-0.0001", 0.0, 90.0); }),
            "--fov = -0.0001 is outside [0, 90]");
}

TEST(OptionValues, WholeNumbersAreDecimalDigitsOnly) {
  constexpr auto kMax = std::numeric_limits<std::uint64_t>::max();
  EXPECT_EQ(whole("--seed", "0", 0, kMax), 0U);
  EXPECT_EQ(whole("--seed", "18446744073709551615", 0, kMax), kMax);
  EXPECT_EQ(whole("--lines", "4000", 1, 4000), 4000U);
  for (const char* bad : {"", "10.7", "-1", "+5", "0x10", "1e3", " 7", "7 "}) {
    EXPECT_EQ(refusal([&] { whole("--lines", bad, 1, 4000); }),
              std::string("--lines = '") + bad + "' is not a whole number in decimal digits")
        << bad;
  }
  EXPECT_EQ(refusal([] { whole("--lines", "4001", 1, 4000); }),
            "--lines = 4001 is outside [1, 4000]");
  EXPECT_EQ(refusal([] { whole("--lines", "0", 1, 4000); }), "--lines = 0 is outside [1, 4000]");
  // One past 2^64 - 1 is out of range, not wrapped.
  EXPECT_EQ(refusal([&] { whole("--seed", "18446744073709551616", 0, kMax); }),
            "--seed = 18446744073709551616 is outside [0, 18446744073709551615]");
}

TEST(OptionValues, AnOptionNotGivenTakesItsFallbackAndAGivenOneIsChecked) {
  const OptionValues given{{"--lines", "40"}, {"--fov", "91"}};
  EXPECT_EQ(whole_or(given, "--lines", 100, 1, 4000), 40U);
  EXPECT_EQ(whole_or(given, "--samples", 100, 1, 4000), 100U);
  EXPECT_EQ(number_or(given, "--rate", 1e4, 1.0, 1e7), 1e4);
  EXPECT_EQ(refusal([&] { number_or(given, "--fov", 10.0, 0.01, 90.0); }),
            "--fov = 91 is outside [0.01, 90]");
}

TEST(OptionValues, ShortestTextReadsBack) {
  EXPECT_EQ(shortest(1.0), "1");
  EXPECT_EQ(shortest(0.01), "0.01");
  EXPECT_EQ(shortest(0.4), "0.4");
  EXPECT_EQ(shortest(1e6), "1e+06");
}

}  // namespace
}  // namespace lidar_hil::emulator_cli
