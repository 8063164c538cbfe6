#pragma once
// A campaign progress display on stderr: on a terminal one line redrawn in place,
//
//   [##########----------]  512/1000  51.2%  1.31 runs/s  ETA 6m12s  safe 509/512  errors 0
//
// elsewhere (a log file, CI) a plain line at most every `plain_interval_s` and at the end.
// The ETA is the remaining runs over this session's rate (runs done before a resume excluded).

#include <chrono>
#include <cstdint>
#include <cstdio>
#include <string>

namespace lidar_hil::campaign {

struct ProgressState {
  std::uint64_t total = 0;        // runs in the campaign (or the selection)
  std::uint64_t done = 0;         // finished, including those from earlier sessions
  std::uint64_t done_before = 0;  // finished before this session
  std::uint64_t successes = 0;    // e.g. truly safe landings, among `done`
  std::uint64_t errors = 0;
  double elapsed_s = 0.0;  // [s] this session
  std::string success_name = "safe";
};

// "6m12s", "1h03m", "42s"; "?" for a negative or non-finite time.
[[nodiscard]] std::string format_duration(double seconds);
// The progress line without a line ending, bar `bar_width` characters wide.
[[nodiscard]] std::string progress_line(const ProgressState& state, int bar_width = 20);

class ProgressBar {
 public:
  // `tty`: redraw in place; otherwise plain lines.
  ProgressBar(std::FILE* out, bool tty, double plain_interval_s = 10.0);
  void update(const ProgressState& state);
  // The last line, and a newline on a terminal.
  void finish(const ProgressState& state);

 private:
  std::FILE* out_;
  bool tty_;
  double plain_interval_s_;
  double last_plain_s_ = -1e300;
  std::chrono::steady_clock::time_point last_draw_{};
};

}  // namespace lidar_hil::campaign
