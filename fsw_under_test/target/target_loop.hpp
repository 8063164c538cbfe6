#pragma once
// The target's main loop: messages from the channel into the executive, its replies back out,
// until told to stop or the link goes away. Whenever the channel has refused input, or counted
// messages lost, since the last report, the loop says so in a Status message (docs/protocol.md,
// "Status codes": kStatusRxRejected with the count since the last report, kStatusRxLoss), both
// carrying the totals in rx_bad and rx_lost, so that a conformance checker can see that every bad
// input was counted exactly once. The same loop runs in the target executable
// (target_main.cpp) and, for the in-process loopback, in a thread of the bridge's process.
//
// The loop owns the clock (the executive is a state machine of the messages alone):
// - Heartbeat echoes (docs/protocol.md, "Heartbeat") carry the wall-clock time the peer's
//   Heartbeat arrived and the time the echo leaves, so that the peer can measure the round trip
//   and this machine's clock offset;
// - the emulator's Heartbeats echo this loop's last echo, so they give this side the round trip
//   and the emulator clock's offset too; the echo with the shortest round trip bounds the offset
//   to within half of it, and an offset beyond clock_offset_limit on every split of the round
//   trip is reported once: Status kStatusClockUnsynced, detail |offset| in us (ICD "Heartbeat
//   rules", as the emulator does);
// - a peer silent for peer_timeout while a session is open (from the first message received to
//   the closing Status) is reported once per silence: Status kStatusPeerSilent, detail the
//   silence in ms (ICD "Status codes"; 3 s by default, as the ICD says).

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <optional>

#include "drivers/channel/message_channel.hpp"
#include "fsw_under_test/target/executive.hpp"

namespace lidar_hil::target {

enum class LoopExit : std::uint8_t { session_ended, stopped, link_closed, send_failed };
[[nodiscard]] const char* to_string(LoopExit exit);

struct LoopCounters {
  std::uint64_t messages_in = 0;
  std::uint64_t messages_out = 0;
  std::uint64_t rejected_in = 0;  // frames the channel could not decode
  std::uint64_t send_timeouts = 0;
  std::uint64_t status_reports = 0;
  std::uint64_t peer_silences = 0;   // kStatusPeerSilent reports sent
  std::uint64_t peer_gone = 0;       // calls the link answered peer_closed (the loop went on)
  std::uint64_t clock_unsynced = 0;  // kStatusClockUnsynced reports sent (at most one)
  // From the emulator's Heartbeats that echo ours: how many, and the one with the shortest round
  // trip (valid once clock_measurements > 0): the emulator clock's offset from ours [ns] (> 0: it
  // is ahead) and that round trip [ns].
  std::uint64_t clock_measurements = 0;
  std::int64_t peer_clock_offset_ns = 0;
  std::int64_t best_round_trip_ns = 0;
};

struct TargetLoopOptions {
  std::chrono::milliseconds send_timeout{2000};
  std::chrono::milliseconds peer_timeout{3000};  // ICD "Status codes", 0x0302; 0: never reported
  std::chrono::nanoseconds clock_offset_limit{
      1'000'000};  // ICD "Heartbeat rules", 0x0301; 0: never
  std::function<std::uint64_t()> wall_clock_ns =
      drivers::realtime_ns;  // stamps Heartbeat echoes [ns]
};

// Sets the loop's two limits from seconds (lidar-hil-target's --peer-timeout and
// --clock-offset-limit, a landing's peer_timeout_s and clock_offset_limit_s), so that a target
// thread and the target program round them alike: the peer timeout to ms, the offset limit to ns.
void set_time_limits(TargetLoopOptions& options, double peer_timeout_s,
                     double clock_offset_limit_s);

class TargetLoop {
 public:
  TargetLoop(drivers::MessageChannel& channel, Executive& executive, TargetLoopOptions options = {})
      : channel_(channel), executive_(executive), options_(std::move(options)) {}

  // Runs until the emulator ends the session, `stop` is set (checked at least every poll
  // period) or the link fails (closed at this end, an I/O error). A peer that is gone
  // (peer_closed: its UDP port unreachable, a USB disconnect) does not end it: the loop keeps
  // listening for it, as the ICD's "Peer silence" says.
  [[nodiscard]] LoopExit run(const std::atomic<bool>& stop,
                             std::chrono::milliseconds poll = std::chrono::milliseconds(20));
  [[nodiscard]] const LoopCounters& counters() const { return counters_; }

 private:
  using Clock = std::chrono::steady_clock;
  void report_counters();
  void report_silence(Clock::time_point now);
  // An emulator Heartbeat that arrived at received_ns: a clock measurement when it echoes one of
  // ours, and the report of an offset beyond the limit.
  void measure_clock(const protocols::Heartbeat& hb, std::uint64_t received_ns);
  [[nodiscard]] drivers::ChannelStatus send(const protocols::MessageBody& body);

  drivers::MessageChannel& channel_;
  Executive& executive_;
  TargetLoopOptions options_;
  std::optional<Clock::time_point> last_heard_;  // the session is open once set
  bool silence_reported_ = false;
  bool clock_unsynced_reported_ = false;
  protocols::SentHeartbeats echoes_sent_;  // our echoes (the emulator echoes the last it got)
  Outbox outbox_;
  protocols::Message in_{};
  LoopCounters counters_{};
  std::uint64_t reported_rejected_ = 0;
  std::uint64_t reported_lost_ = 0;
};

}  // namespace lidar_hil::target
