#include "hil_bridge/campaign/progress.hpp"

#include <cmath>
#include <cstdio>
#include <string>

#include <gtest/gtest.h>

namespace lidar_hil::campaign {
namespace {

TEST(Progress, FormatsDurations) {
  EXPECT_EQ(format_duration(42.4), "42s");
  EXPECT_EQ(format_duration(372.0), "6m12s");
  EXPECT_EQ(format_duration(3780.0), "1h03m");
  EXPECT_EQ(format_duration(-1.0), "?");
  EXPECT_EQ(format_duration(std::nan("")), "?");
}

TEST(Progress, LineShowsBarCountsRateAndEtaFromThisSessionOnly) {
  ProgressState s;
  s.total = 1000;
  s.done = 600;
  s.done_before = 500;  // resumed: 100 runs in this session
  s.successes = 590;
  s.errors = 2;
  s.elapsed_s = 50.0;  // 2 runs/s -> 400 remaining in 200 s
  const std::string line = progress_line(s, 10);
  EXPECT_NE(line.find("[######----]"), std::string::npos) << line;
  EXPECT_NE(line.find(" 600/1000"), std::string::npos) << line;
  EXPECT_NE(line.find("60.0%"), std::string::npos) << line;
  EXPECT_NE(line.find("2.00 runs/s"), std::string::npos) << line;
  EXPECT_NE(line.find("ETA 3m20s"), std::string::npos) << line;
  EXPECT_NE(line.find("safe 590/600"), std::string::npos) << line;
  EXPECT_NE(line.find("errors 2"), std::string::npos) << line;
  s.elapsed_s = 0.0;
  EXPECT_NE(progress_line(s, 10).find("ETA ?"), std::string::npos);
  s.done = 1000;
  EXPECT_NE(progress_line(s, 10).find("[##########]"), std::string::npos);
  EXPECT_NE(progress_line(s, 10).find("ETA 0s"), std::string::npos);
}

TEST(Progress, PlainOutputIsRateLimitedAndEndsWithAFinalLine) {
  std::FILE* f = std::tmpfile();
  ASSERT_NE(f, nullptr);
  ProgressBar bar(f, false, 10.0);
  ProgressState s;
  s.total = 10;
  for (int i = 0; i < 10; ++i) {
    s.done = static_cast<std::uint64_t>(i);
    s.elapsed_s = i * 3.0;  // 0, 3, ..., 27 s: lines at 0, 12, 24
    bar.update(s);
  }
  s.done = 10;
  bar.finish(s);
  std::rewind(f);
  int lines = 0;
  char buffer[512];
  while (std::fgets(buffer, sizeof buffer, f) != nullptr) {
    ++lines;
    EXPECT_EQ(std::string(buffer).find('\r'), std::string::npos);
  }
  EXPECT_EQ(lines, 4);
  std::fclose(f);
}

}  // namespace
}  // namespace lidar_hil::campaign
