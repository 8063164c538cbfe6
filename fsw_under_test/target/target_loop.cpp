#include "fsw_under_test/target/target_loop.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <thread>
#include <variant>

#include "protocols/quantization.hpp"
#include "protocols/status_codes.hpp"

namespace lidar_hil::target {

const char* to_string(LoopExit exit) {
  switch (exit) {
    case LoopExit::session_ended:
      return "session ended";
    case LoopExit::stopped:
      return "stopped";
    case LoopExit::link_closed:
      return "link closed";
    case LoopExit::send_failed:
      return "send failed";
  }
  return "?";
}

namespace {

std::uint32_t clamp32(std::uint64_t v) {
  return static_cast<std::uint32_t>(
      std::min<std::uint64_t>(v, std::numeric_limits<std::uint32_t>::max()));
}

}  // namespace

void set_time_limits(TargetLoopOptions& options, double peer_timeout_s,
                     double clock_offset_limit_s) {
  options.peer_timeout = std::chrono::milliseconds(std::llround(peer_timeout_s * 1e3));
  options.clock_offset_limit = std::chrono::nanoseconds(std::llround(clock_offset_limit_s * 1e9));
}

drivers::ChannelStatus TargetLoop::send(const protocols::MessageBody& body) {
  return channel_.send_blocking(body, options_.send_timeout);
}

void TargetLoop::report_silence(Clock::time_point now) {
  if (!last_heard_ || silence_reported_ || options_.peer_timeout.count() <= 0 ||
      now - *last_heard_ < options_.peer_timeout) {
    return;
  }
  protocols::Status s;
  s.time_ns = protocols::time_to_ns(executive_.time_s());
  s.severity = protocols::Severity::kWarning;
  s.code = protocols::kStatusPeerSilent;
  s.detail = clamp32(static_cast<std::uint64_t>(
      std::chrono::duration_cast<std::chrono::milliseconds>(now - *last_heard_).count()));
  channel_.stamp_receive_counters(s);
  silence_reported_ = true;  // once per silence, sent or not (a link that is down stays so)
  if (send(s) == drivers::ChannelStatus::ok) ++counters_.peer_silences;
}

void TargetLoop::measure_clock(const protocols::Heartbeat& hb, std::uint64_t received_ns) {
  const protocols::TimeTransfer tt = protocols::heartbeat_time_transfer(hb, received_ns);
  if (!echoes_sent_.echoed_by(hb) || !tt.valid || tt.round_trip_ns < 0) return;
  if (counters_.clock_measurements == 0 || tt.round_trip_ns < counters_.best_round_trip_ns) {
    counters_.peer_clock_offset_ns = tt.offset_ns;
    counters_.best_round_trip_ns = tt.round_trip_ns;
  }
  ++counters_.clock_measurements;
  const std::int64_t offset = counters_.peer_clock_offset_ns;
  if (clock_unsynced_reported_ || options_.clock_offset_limit.count() <= 0 ||
      !protocols::clock_offset_beyond({offset, counters_.best_round_trip_ns, true},
                                      options_.clock_offset_limit.count())) {
    return;
  }
  protocols::Status s;
  s.time_ns = protocols::time_to_ns(executive_.time_s());
  s.severity = protocols::Severity::kWarning;
  s.code = protocols::kStatusClockUnsynced;
  s.detail = clamp32(
      (offset < 0 ? 0 - static_cast<std::uint64_t>(offset) : static_cast<std::uint64_t>(offset)) /
      1000);
  channel_.stamp_receive_counters(s);
  clock_unsynced_reported_ = true;
  if (send(s) == drivers::ChannelStatus::ok) ++counters_.clock_unsynced;
}

void TargetLoop::report_counters() {
  const std::uint64_t rejected = channel_.counters().decode.rejected();
  const std::uint64_t lost = channel_.total_counts().lost;
  if (rejected == reported_rejected_ && lost == reported_lost_) return;
  protocols::Status s;
  s.time_ns = protocols::time_to_ns(executive_.time_s());
  s.severity = protocols::Severity::kWarning;
  s.code = rejected != reported_rejected_ ? protocols::kStatusRxRejected : protocols::kStatusRxLoss;
  s.detail = clamp32(rejected != reported_rejected_ ? rejected - reported_rejected_ : lost);
  channel_.stamp_receive_counters(s);
  if (send(s) == drivers::ChannelStatus::ok) {
    ++counters_.status_reports;
    reported_rejected_ = rejected;
    reported_lost_ = lost;
  }
}

LoopExit TargetLoop::run(const std::atomic<bool>& stop, std::chrono::milliseconds poll) {
  while (!stop.load(std::memory_order_relaxed)) {
    const drivers::ChannelStatus s = channel_.receive_blocking(in_, poll);
    const Clock::time_point now = Clock::now();
    if (s == drivers::ChannelStatus::timed_out) {
      report_silence(now);
      continue;
    }
    const std::uint64_t received_ns = options_.wall_clock_ns();
    if (s == drivers::ChannelStatus::link_error) {
      if (channel_.last_link_status() != drivers::LinkStatus::peer_closed) {
        return LoopExit::link_closed;
      }
      // The peer is gone (its UDP port unreachable, the USB cable out): the target keeps
      // listening (ICD "Peer silence") for it to come back, a poll period at a time (such a link
      // answers at once), and reports the silence as it would any other.
      ++counters_.peer_gone;
      report_silence(now);
      std::this_thread::sleep_for(poll);
      continue;
    }
    last_heard_ = now;  // anything from the peer, even a frame it got wrong, is not silence
    silence_reported_ = false;
    if (s != drivers::ChannelStatus::ok) {
      ++counters_.rejected_in;  // counted by the channel too; the loop keeps working
      report_counters();
      continue;
    }
    ++counters_.messages_in;
    if (const auto* hb = std::get_if<protocols::Heartbeat>(&in_.body)) {
      measure_clock(*hb, received_ns);
    }
    executive_.handle(in_, outbox_);
    for (int i = 0; i < outbox_.size(); ++i) {
      if (auto* status = std::get_if<protocols::Status>(&outbox_[i].body)) {
        channel_.stamp_receive_counters(*status);
      } else if (auto* echo = std::get_if<protocols::Heartbeat>(&outbox_[i].body)) {
        echo->echo_receive_time_ns = received_ns;
        echo->transmit_time_ns = options_.wall_clock_ns();
        echoes_sent_.add(echo->transmit_time_ns);
      }
      const drivers::ChannelStatus o = send(outbox_[i].body);
      if (o == drivers::ChannelStatus::ok) {
        ++counters_.messages_out;
      } else if (o == drivers::ChannelStatus::timed_out) {
        ++counters_.send_timeouts;
      } else if (o == drivers::ChannelStatus::link_error) {
        if (channel_.last_link_status() != drivers::LinkStatus::peer_closed) {
          return LoopExit::send_failed;
        }
        ++counters_.peer_gone;  // the answer is lost with the peer; go on listening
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
