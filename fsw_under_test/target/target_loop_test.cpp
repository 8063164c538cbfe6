// The target loop's clock duties (target_loop.hpp): Heartbeat echoes stamped with its wall clock,
// and a peer silent for the timeout reported once per silence. A real thread runs the loop over
// the in-process loopback; the test plays the emulator on the other channel.

#include "fsw_under_test/target/target_loop.hpp"

#include <atomic>
#include <memory>
#include <thread>
#include <variant>
#include <vector>

#include <gtest/gtest.h>

#include "drivers/link/loopback_link.hpp"
#include "drivers/udp/udp_link.hpp"
#include "protocols/quantization.hpp"
#include "protocols/status_codes.hpp"

namespace lidar_hil::target {
namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

class LoopRig {
 public:
  explicit LoopRig(TargetLoopOptions options)
      : pair_(drivers::make_loopback_pair(drivers::LoopbackConfig{})),
        emulator_(*pair_.a, drivers::Framing::ccsds_datagram, protocols::Node::kEmulator),
        target_(*pair_.b, drivers::Framing::ccsds_datagram, protocols::Node::kTarget),
        loop_(target_, executive_, std::move(options)),
        thread_([this] { exit_ = loop_.run(stop_, 5ms); }) {}
  ~LoopRig() {
    stop_ = true;
    thread_.join();
  }
  LoopRig(const LoopRig&) = delete;
  LoopRig& operator=(const LoopRig&) = delete;

  [[nodiscard]] bool initialised() const { return initialised_; }
  drivers::MessageChannel& emulator() { return emulator_; }
  const TargetLoop& loop() const { return loop_; }

  // Everything the target sends within `for_how_long`.
  std::vector<protocols::Message> collect(Clock::duration for_how_long) {
    std::vector<protocols::Message> got;
    const auto until = Clock::now() + for_how_long;
    protocols::Message m;
    while (Clock::now() < until) {
      if (emulator_.receive_blocking(m, until - Clock::now()) == drivers::ChannelStatus::ok) {
        got.push_back(m);
      }
    }
    return got;
  }

 private:
  drivers::LoopbackPair pair_;
  drivers::MessageChannel emulator_;
  drivers::MessageChannel target_;
  Executive executive_;
  bool initialised_ = executive_.initialise(ExecutiveConfig{}).ok();  // before the loop runs
  TargetLoop loop_;
  std::atomic<bool> stop_{false};
  LoopExit exit_ = LoopExit::stopped;
  std::thread thread_;
};

std::vector<protocols::Status> silences(const std::vector<protocols::Message>& ms) {
  std::vector<protocols::Status> out;
  for (const protocols::Message& m : ms) {
    if (const auto* s = std::get_if<protocols::Status>(&m.body);
        s != nullptr && s->code == protocols::kStatusPeerSilent) {
      out.push_back(*s);
    }
  }
  return out;
}

// The echo carries the target's clock: with that clock 5 ms ahead of ours, the time transfer of
// docs/protocol.md measures +5 ms to within half the round trip (an independent bound: the true
// offset lies within half the round trip of the estimate on any split of the delays), and the
// target's receive time is not after its transmit time.
TEST(TargetLoop, HeartbeatEchoesCarryTheLoopsWallClock) {
  constexpr std::int64_t kAhead_ns = 5'000'000;
  TargetLoopOptions options;
  options.wall_clock_ns = [] { return drivers::realtime_ns() + kAhead_ns; };
  LoopRig rig(std::move(options));
  ASSERT_TRUE(rig.initialised());
  for (int i = 0; i < 5; ++i) {
    protocols::Heartbeat hb;
    hb.transmit_time_ns = drivers::realtime_ns();
    hb.mode = 1;
    ASSERT_EQ(rig.emulator().send(hb), drivers::ChannelStatus::ok);
    protocols::Message m;
    ASSERT_EQ(rig.emulator().receive_blocking(m, 2s), drivers::ChannelStatus::ok);
    const std::uint64_t t4 = drivers::realtime_ns();
    const auto* echo = std::get_if<protocols::Heartbeat>(&m.body);
    ASSERT_NE(echo, nullptr);
    EXPECT_EQ(echo->echo_origin_time_ns, hb.transmit_time_ns);
    EXPECT_LE(echo->echo_receive_time_ns, echo->transmit_time_ns);
    const protocols::TimeTransfer tt = protocols::heartbeat_time_transfer(*echo, t4);
    ASSERT_TRUE(tt.valid);
    EXPECT_GE(tt.round_trip_ns, 0);
    EXPECT_NEAR(static_cast<double>(tt.offset_ns), static_cast<double>(kAhead_ns),
                0.5 * static_cast<double>(tt.round_trip_ns) + 1.0)
        << "round trip " << tt.round_trip_ns << " ns";
  }
}

// The emulator's Heartbeats echo the target's last echo, so the target measures the emulator's
// clock too: with its own clock 5 ms ahead, the emulator's is -5 ms from it to within half the
// shortest round trip, and that is reported once (Status clock unsynced, detail |offset| in us),
// not again on later Heartbeats; within a 20 ms limit, or with the check off, never. A Heartbeat
// echoing a time the target never sent is no measurement.
TEST(TargetLoop, EmulatorHeartbeatsEchoingOursMeasureItsClockAndAnOffsetIsReportedOnce) {
  constexpr std::int64_t kAhead_ns = 5'000'000;
  for (const std::chrono::nanoseconds limit :
       {std::chrono::nanoseconds(1ms), std::chrono::nanoseconds(20ms),
        std::chrono::nanoseconds(0)}) {
    SCOPED_TRACE("limit " + std::to_string(limit.count()) + " ns");
    TargetLoopOptions options;
    options.wall_clock_ns = [] { return drivers::realtime_ns() + kAhead_ns; };
    options.clock_offset_limit = limit;
    LoopRig rig(std::move(options));
    ASSERT_TRUE(rig.initialised());
    protocols::Heartbeat hb;
    hb.mode = 1;
    hb.echo_origin_time_ns = 123;  // not a time the target sent: no measurement
    std::vector<protocols::Status> unsynced;
    for (int i = 0; i < 6; ++i) {
      hb.transmit_time_ns = drivers::realtime_ns();
      ASSERT_EQ(rig.emulator().send(hb), drivers::ChannelStatus::ok);
      protocols::Message m;
      const protocols::Heartbeat* echo = nullptr;
      while (echo == nullptr) {
        ASSERT_EQ(rig.emulator().receive_blocking(m, 2s), drivers::ChannelStatus::ok);
        echo = std::get_if<protocols::Heartbeat>(&m.body);
        if (const auto* st = std::get_if<protocols::Status>(&m.body);
            st != nullptr && st->code == protocols::kStatusClockUnsynced) {
          unsynced.push_back(*st);
        }
      }
      // The next Heartbeat echoes this echo, as the emulator's do.
      hb.echo_origin_time_ns = echo->transmit_time_ns;
      hb.echo_receive_time_ns = drivers::realtime_ns();
    }
    for (const protocols::Message& m : rig.collect(100ms)) {
      if (const auto* st = std::get_if<protocols::Status>(&m.body);
          st != nullptr && st->code == protocols::kStatusClockUnsynced) {
        unsynced.push_back(*st);
      }
    }
    const LoopCounters& c = rig.loop().counters();
    EXPECT_EQ(c.clock_measurements, 5U);  // every Heartbeat but the first
    ASSERT_GT(c.clock_measurements, 0U);
    EXPECT_GE(c.best_round_trip_ns, 0);
    EXPECT_NEAR(static_cast<double>(c.peer_clock_offset_ns), -static_cast<double>(kAhead_ns),
                0.5 * static_cast<double>(c.best_round_trip_ns) + 1.0);
    if (limit == std::chrono::nanoseconds(1ms)) {
      ASSERT_EQ(unsynced.size(), 1U);
      EXPECT_EQ(c.clock_unsynced, 1U);
      EXPECT_EQ(unsynced[0].severity, protocols::Severity::kWarning);
      // Within half the round trip of the best echo at the time of the report (the first
      // measurement: an offset beyond the limit is reported at once); loopback round trips are
      // tens of us.
      EXPECT_NEAR(static_cast<double>(unsynced[0].detail), 5000.0, 500.0);
    } else {
      EXPECT_TRUE(unsynced.empty());
      EXPECT_EQ(c.clock_unsynced, 0U);
    }
  }
}

// Silence before the first message is no silence (the emulator may not have started); after it,
// one report per silence, its detail the silence in ms (at least the timeout, at most the timeout
// and the loop's poll period late, with a margin for a loaded machine); a message ends the silence.
TEST(TargetLoop, APeerSilentForTheTimeoutIsReportedOncePerSilence) {
  TargetLoopOptions options;
  options.peer_timeout = 150ms;
  LoopRig rig(std::move(options));
  ASSERT_TRUE(rig.initialised());
  EXPECT_TRUE(silences(rig.collect(400ms)).empty());  // nothing heard yet

  ASSERT_EQ(rig.emulator().send(protocols::Heartbeat{}), drivers::ChannelStatus::ok);
  const auto first = silences(rig.collect(600ms));  // four timeouts long: still one report
  ASSERT_EQ(first.size(), 1U);
  EXPECT_GE(first[0].detail, 150U);
  EXPECT_LE(first[0].detail, 400U);
  EXPECT_EQ(first[0].severity, protocols::Severity::kWarning);
  EXPECT_EQ(rig.loop().counters().peer_silences, 1U);

  ASSERT_EQ(rig.emulator().send(protocols::Heartbeat{}), drivers::ChannelStatus::ok);
  EXPECT_EQ(silences(rig.collect(400ms)).size(), 1U);  // the next silence
  EXPECT_EQ(rig.loop().counters().peer_silences, 2U);

  // Stamped with the time of the last NavState the target took, as its other reports are.
  protocols::NavState nav;
  nav.time_ns = 1'500'000'000;
  nav.attitude = protocols::quat_to_code(1.0, 0.0, 0.0, 0.0);
  nav.mass_g = 1'000'000;
  ASSERT_EQ(rig.emulator().send(nav), drivers::ChannelStatus::ok);
  const auto third = silences(rig.collect(400ms));
  ASSERT_EQ(third.size(), 1U);
  EXPECT_EQ(third[0].time_ns, nav.time_ns);
}

TEST(TargetLoop, APeerTimeoutOfZeroNeverReports) {
  TargetLoopOptions options;
  options.peer_timeout = 0ms;
  LoopRig rig(std::move(options));
  ASSERT_EQ(rig.emulator().send(protocols::Heartbeat{}), drivers::ChannelStatus::ok);
  EXPECT_TRUE(silences(rig.collect(300ms)).empty());
  EXPECT_EQ(rig.loop().counters().peer_silences, 0U);
}

// A peer that is gone is not the end: the emulator's UDP port closes mid-session (the target's
// silence report then comes back as ICMP port unreachable, peer_closed), and the target keeps
// listening (ICD "Peer silence"), answering an emulator that comes back on that port. Before,
// the loop ended with "link closed" at the first report.
TEST(TargetLoop, KeepsListeningWhenThePeersUdpPortGoesAway) {
  drivers::UdpLinkConfig tc;
  drivers::UdpLink target_link(tc);
  drivers::UdpLinkConfig ec;
  ec.peer_port = target_link.local_port();
  auto emulator_link = std::make_unique<drivers::UdpLink>(ec);
  const std::uint16_t emulator_port = emulator_link->local_port();
  target_link.set_peer_port(emulator_port);
  drivers::MessageChannel target(target_link, drivers::Framing::ccsds_datagram,
                                 protocols::Node::kTarget);
  Executive executive;
  ASSERT_TRUE(executive.initialise(ExecutiveConfig{}).ok());
  TargetLoopOptions options;
  options.peer_timeout = 100ms;
  TargetLoop loop(target, executive, options);
  std::atomic<bool> stop{false};
  std::atomic<bool> exited{false};
  LoopExit exit = LoopExit::stopped;
  std::thread thread([&] {
    exit = loop.run(stop, 5ms);
    exited = true;
  });
  const auto echo_from = [](drivers::MessageChannel& emulator) {
    protocols::Heartbeat hb;
    hb.transmit_time_ns = drivers::realtime_ns();
    EXPECT_EQ(emulator.send(hb), drivers::ChannelStatus::ok);
    protocols::Message m;
    for (int i = 0; i < 20; ++i) {
      if (emulator.receive_blocking(m, 100ms) == drivers::ChannelStatus::ok &&
          std::holds_alternative<protocols::Heartbeat>(m.body)) {
        return std::get<protocols::Heartbeat>(m.body).echo_origin_time_ns == hb.transmit_time_ns;
      }
    }
    return false;
  };
  {
    drivers::MessageChannel emulator(*emulator_link, drivers::Framing::ccsds_datagram,
                                     protocols::Node::kEmulator);
    EXPECT_TRUE(echo_from(emulator));
  }
  emulator_link.reset();               // the port closes
  std::this_thread::sleep_for(400ms);  // a silence report, refused by ICMP
  EXPECT_FALSE(exited.load());
  EXPECT_GT(loop.counters().peer_gone, 0U);
  EXPECT_EQ(loop.counters().peer_silences, 1U);
  ec.bind_port = emulator_port;  // the emulator again, on its port
  drivers::UdpLink back(ec);
  drivers::MessageChannel emulator(back, drivers::Framing::ccsds_datagram,
                                   protocols::Node::kEmulator);
  EXPECT_TRUE(echo_from(emulator));
  EXPECT_FALSE(exited.load());
  stop = true;
  thread.join();
  EXPECT_EQ(exit, LoopExit::stopped);
}

}  // namespace
}  // namespace lidar_hil::target
