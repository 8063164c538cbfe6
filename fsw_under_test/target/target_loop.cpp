#include "fsw_under_test/target/target_loop.hpp"

#include <algorithm>
#include <limits>
#include <variant>

#include "protocols/status_codes.hpp"

namespace lidar_hil::target {

const char* to_string(LoopExit exit) {
  switch (exit) {
    case LoopExit::session_ended: return "session ended";
    case LoopExit::stopped: return "stopped";
    case LoopExit::link_closed: return "link closed";
    case LoopExit::send_failed: return "send failed";
  }
  return "?";
}

namespace {

std::uint32_t clamp32(std::uint64_t v) {
  return static_cast<std::uint32_t>(
      std::min<std::uint64_t>(v, std::numeric_limits<std::uint32_t>::max()));
}

}  // namespace

void TargetLoop::report_counters() {
  const std::uint64_t rejected = channel_.counters().decode.rejected();
  const std::uint64_t lost = channel_.total_counts().lost;
  if (rejected == reported_rejected_ && lost == reported_lost_) return;
  protocols::Status s;
  s.severity = protocols::Severity::kWarning;
  s.code = rejected != reported_rejected_ ? protocols::kStatusRxRejected : protocols::kStatusRxLoss;
  s.detail = clamp32(rejected != reported_rejected_ ? rejected - reported_rejected_ : lost);
  s.rx_bad = clamp32(rejected);
  s.rx_lost = clamp32(lost);
  if (channel_.send_blocking(s, send_timeout_) == drivers::ChannelStatus::ok) {
    ++counters_.status_reports;
    reported_rejected_ = rejected;
    reported_lost_ = lost;
  }
}

LoopExit TargetLoop::run(const std::atomic<bool>& stop, std::chrono::milliseconds poll) {
  while (!stop.load(std::memory_order_relaxed)) {
    const drivers::ChannelStatus s = channel_.receive_blocking(in_, poll);
    if (s == drivers::ChannelStatus::timed_out) {
      continue;
    }
    if (s == drivers::ChannelStatus::link_error) {
      return LoopExit::link_closed;
    }
    if (s != drivers::ChannelStatus::ok) {
      ++counters_.rejected_in;  // counted by the channel too; the loop keeps working
      report_counters();
      continue;
    }
    ++counters_.messages_in;
    executive_.handle(in_, outbox_);
    for (int i = 0; i < outbox_.size(); ++i) {
      if (auto* status = std::get_if<protocols::Status>(&outbox_[i].body)) {
        // Every Status carries the sender's receive counters (ICD "Status").
        status->rx_bad = clamp32(channel_.counters().decode.rejected());
        status->rx_lost = clamp32(channel_.total_counts().lost);
      }
      const drivers::ChannelStatus o = channel_.send_blocking(outbox_[i].body, send_timeout_);
      if (o == drivers::ChannelStatus::ok) {
        ++counters_.messages_out;
      } else if (o == drivers::ChannelStatus::timed_out) {
        ++counters_.send_timeouts;
      } else if (o == drivers::ChannelStatus::link_error) {
        return LoopExit::send_failed;
      }
    }
    report_counters();
    if (executive_.session_ended()) {
      return LoopExit::session_ended;
    }
  }
  return LoopExit::stopped;
}

}  // namespace lidar_hil::target
