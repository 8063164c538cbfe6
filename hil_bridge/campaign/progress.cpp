#include "hil_bridge/campaign/progress.hpp"

#include <algorithm>
#include <cmath>

namespace lidar_hil::campaign {

std::string format_duration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0.0) return "?";
  const auto s = static_cast<long long>(std::llround(seconds));
  char buffer[32];
  if (s >= 3600) {
    std::snprintf(buffer, sizeof buffer, "%lldh%02lldm", s / 3600, (s % 3600) / 60);
  } else if (s >= 60) {
    std::snprintf(buffer, sizeof buffer, "%lldm%02llds", s / 60, s % 60);
  } else {
    std::snprintf(buffer, sizeof buffer, "%llds", s);
  }
  return buffer;
}

std::string progress_line(const ProgressState& st, int bar_width) {
  const double fraction =
      st.total == 0 ? 1.0 : static_cast<double>(st.done) / static_cast<double>(st.total);
  const int filled = std::clamp(static_cast<int>(std::floor(fraction * bar_width)), 0, bar_width);
  std::string bar;
  bar.reserve(static_cast<std::size_t>(bar_width) + 2);
  bar.push_back('[');
  bar.append(static_cast<std::size_t>(filled), '#');
  bar.append(static_cast<std::size_t>(bar_width - filled), '-');
  bar.push_back(']');
  const std::uint64_t this_session = st.done - std::min(st.done, st.done_before);
  const double rate = st.elapsed_s > 0.0 ? static_cast<double>(this_session) / st.elapsed_s : 0.0;
  const std::uint64_t remaining = st.total - std::min(st.total, st.done);
  const std::string eta = remaining == 0 ? "0s"
                          : rate > 0.0   ? format_duration(static_cast<double>(remaining) / rate)
                                         : "?";
  char buffer[256];
  std::snprintf(
      buffer, sizeof buffer,
      "%s %*llu/%llu %5.1f%%  %.2f runs/s  ETA %s  %s %llu/%llu  errors %llu", bar.c_str(),
      static_cast<int>(std::to_string(st.total).size()), static_cast<unsigned long long>(st.done),
      static_cast<unsigned long long>(st.total), 100.0 * fraction, rate, eta.c_str(),
      st.success_name.c_str(), static_cast<unsigned long long>(st.successes),
      static_cast<unsigned long long>(st.done), static_cast<unsigned long long>(st.errors));
  return buffer;
}

ProgressBar::ProgressBar(std::FILE* out, bool tty, double plain_interval_s)
    : out_(out), tty_(tty), plain_interval_s_(plain_interval_s) {}

void ProgressBar::update(const ProgressState& state) {
  if (out_ == nullptr) return;
  if (tty_) {
    const auto now = std::chrono::steady_clock::now();
    if (now - last_draw_ < std::chrono::milliseconds(200)) return;
    last_draw_ = now;
    // \r, the line, then clear to the end of the line (a shorter line leaves no residue).
    std::fprintf(out_, "\r%s\033[K", progress_line(state).c_str());
    std::fflush(out_);
    return;
  }
  if (state.elapsed_s - last_plain_s_ < plain_interval_s_) return;
  last_plain_s_ = state.elapsed_s;
  std::fprintf(out_, "progress: %s\n", progress_line(state).c_str());
  std::fflush(out_);
}

void ProgressBar::finish(const ProgressState& state) {
  if (out_ == nullptr) return;
  if (tty_) {
    std::fprintf(out_, "\r%s\033[K\n", progress_line(state).c_str());
  } else {
    std::fprintf(out_, "progress: %s\n", progress_line(state).c_str());
  }
  std::fflush(out_);
}

}  // namespace lidar_hil::campaign
