// The conformance checker must fail a target that breaks the ICD, check by check, and pass ours:
// run against our target over the loopback with one duty switched off at a time, exactly the
// check for that duty fails.

#include <atomic>
#include <functional>
#include <set>
#include <thread>

#include <gtest/gtest.h>

#include "drivers/channel/message_channel.hpp"
#include "drivers/link/loopback_link.hpp"
#include "fsw_under_test/target/executive.hpp"
#include "fsw_under_test/target/target_loop.hpp"
#include "hil_bridge/conformance.hpp"
#include "protocols/ccsds.hpp"
#include "protocols/status_codes.hpp"

namespace lidar_hil::bridge {
namespace {

// The target's end of a CCSDS link that leaves out the messages `drop` picks: a duty switched
// off on the way out.
class DroppingLink final : public drivers::Link {
 public:
  DroppingLink(drivers::Link& inner, std::function<bool(const protocols::Message&)> drop)
      : inner_(inner), drop_(std::move(drop)) {}
  [[nodiscard]] drivers::LinkStatus send(const drivers::Frame& frame) override {
    protocols::Message m;
    if (protocols::decode_datagram(frame.payload, m) == protocols::DecodeStatus::kOk && drop_(m)) {
      return drivers::LinkStatus::ok;
    }
    return inner_.send(frame);
  }
  [[nodiscard]] drivers::LinkStatus receive(std::span<std::uint8_t> buffer,
                                            drivers::ReceivedFrame& out) override {
    return inner_.receive(buffer, out);
  }
  [[nodiscard]] bool wait_readable(std::chrono::nanoseconds timeout) override {
    return inner_.wait_readable(timeout);
  }
  [[nodiscard]] drivers::LinkCounters counters() const override { return inner_.counters(); }
  [[nodiscard]] std::size_t max_payload_bytes() const override {
    return inner_.max_payload_bytes();
  }
  void close() override { inner_.close(); }

 private:
  drivers::Link& inner_;
  std::function<bool(const protocols::Message&)> drop_;
};

ConformanceReport check_our_target(drivers::Framing framing, target::TargetLoopOptions loop,
                                   const ConformanceOptions& options,
                                   std::function<bool(const protocols::Message&)> drop = {}) {
  drivers::LoopbackPair pair = drivers::make_loopback_pair(drivers::LoopbackConfig{});
  DroppingLink out(
      *pair.b, drop ? std::move(drop) : [](const protocols::Message&) { return false; });
  drivers::MessageChannel channel(out, framing, protocols::Node::kTarget);
  target::Executive executive;
  EXPECT_TRUE(executive.initialise(target::ExecutiveConfig{}).ok());
  target::TargetLoop target_loop(channel, executive, std::move(loop));
  std::atomic<bool> stop{false};
  std::thread t([&] { (void)target_loop.run(stop); });
  ConformanceReport report = run_conformance(*pair.a, framing, options);
  stop = true;
  t.join();
  return report;
}

std::vector<std::string> failed(const ConformanceReport& r) {
  std::vector<std::string> names;
  for (const ConformanceCheck& c : r.checks) {
    if (!c.passed) names.push_back(c.name);
  }
  return names;
}

ConformanceOptions quick() {
  ConformanceOptions o;
  o.peer_timeout_s = 0.3;
  return o;
}

target::TargetLoopOptions loop_with_timeout(std::chrono::milliseconds peer_timeout) {
  target::TargetLoopOptions l;
  l.peer_timeout = peer_timeout;
  return l;
}

TEST(ConformanceChecker, PassesOurTarget) {
  const ConformanceReport r = check_our_target(
      drivers::Framing::ccsds_datagram, loop_with_timeout(std::chrono::milliseconds(300)), quick());
  EXPECT_EQ(r.failed(), 0) << r.text();
  EXPECT_EQ(r.checks.size(), 25U) << r.text();
}

// The clock checks present offsets relative to the target's clock as the handshake measured it:
// a target whose clock is 30 ms behind ours (far beyond the limit, but not what is checked)
// passes them too.
TEST(ConformanceChecker, PassesOurTargetWithItsClockBehindOurs) {
  target::TargetLoopOptions loop = loop_with_timeout(std::chrono::milliseconds(300));
  loop.wall_clock_ns = [] { return drivers::realtime_ns() - 30'000'000; };
  const ConformanceReport r = check_our_target(drivers::Framing::ccsds_datagram, loop, quick());
  EXPECT_EQ(r.failed(), 0) << r.text();
}

TEST(ConformanceChecker, FailsATargetThatNeverReportsOurClock) {
  target::TargetLoopOptions loop = loop_with_timeout(std::chrono::milliseconds(300));
  loop.clock_offset_limit = std::chrono::nanoseconds(0);
  const ConformanceReport r = check_our_target(drivers::Framing::ccsds_datagram, loop, quick());
  EXPECT_EQ(failed(r),
            std::vector<std::string>{"clock offset beyond the limit reported once, with its size"})
      << r.text();
}

// A target whose limit is 40 ms misses the 30 ms the checker puts on its 1 ms limit; one whose
// limit is 0.1 ms is told of 21 ms and reports it.
TEST(ConformanceChecker, FailsATargetWhoseClockLimitIsLooserThanTheIcd) {
  target::TargetLoopOptions loop = loop_with_timeout(std::chrono::milliseconds(300));
  loop.clock_offset_limit = std::chrono::milliseconds(40);
  const ConformanceReport r = check_our_target(drivers::Framing::ccsds_datagram, loop, quick());
  EXPECT_EQ(failed(r),
            std::vector<std::string>{"clock offset beyond the limit reported once, with its size"})
      << r.text();
  ConformanceOptions tight = quick();
  tight.clock_offset_limit_s = 1e-4;
  loop.clock_offset_limit = std::chrono::microseconds(100);
  EXPECT_EQ(check_our_target(drivers::Framing::ccsds_datagram, loop, tight).failed(), 0);
}

// A target that answers each NavState time once only (as ours did before the ICD said to answer
// a retransmission).
TEST(ConformanceChecker, FailsATargetThatDoesNotAnswerANavStateSentAgain) {
  std::set<std::uint64_t> answered;
  const ConformanceReport r = check_our_target(
      drivers::Framing::ccsds_datagram, loop_with_timeout(std::chrono::milliseconds(300)), quick(),
      [&](const protocols::Message& m) {
        const auto* c = std::get_if<protocols::ThrustCommand>(&m.body);
        return c != nullptr && !answered.insert(c->time_ns).second;
      });
  EXPECT_EQ(failed(r),
            std::vector<std::string>{"NavState sent again answered again, with the same command"})
      << r.text();
}

// A target that refuses NavStates without saying so.
TEST(ConformanceChecker, FailsATargetThatRefusesANavStateSilently) {
  const ConformanceReport r = check_our_target(
      drivers::Framing::ccsds_datagram, loop_with_timeout(std::chrono::milliseconds(300)), quick(),
      [](const protocols::Message& m) {
        const auto* st = std::get_if<protocols::Status>(&m.body);
        return st != nullptr && st->code == protocols::kStatusGuidanceFault;
      });
  EXPECT_EQ(failed(r), (std::vector<std::string>{
                           "NavState without mass refused with its reason",
                           "NavState older than the last answered refused with its reason"}))
      << r.text();
}

TEST(ConformanceChecker, FailsATargetThatNeverReportsASilentPeer) {
  const ConformanceReport r = check_our_target(
      drivers::Framing::ccsds_datagram, loop_with_timeout(std::chrono::milliseconds(0)), quick());
  EXPECT_EQ(failed(r), std::vector<std::string>{"silence for 0.3 s reported once"}) << r.text();
}

TEST(ConformanceChecker, FailsATargetThatReportsSilenceTooEarly) {
  const ConformanceReport r = check_our_target(
      drivers::Framing::ccsds_datagram, loop_with_timeout(std::chrono::milliseconds(100)), quick());
  EXPECT_EQ(failed(r), std::vector<std::string>{"silence for 0.3 s reported once"}) << r.text();
}

// A target whose clock stamps are wrong cannot measure ours either.
const std::vector<std::string> kBadClockFails{
    "heartbeat echoed with the target's receive and transmit times",
    "clock offset beyond the limit reported once, with its size"};

TEST(ConformanceChecker, FailsATargetWhoseEchoCarriesNoClock) {
  target::TargetLoopOptions loop = loop_with_timeout(std::chrono::milliseconds(300));
  loop.wall_clock_ns = [] { return std::uint64_t{0}; };
  const ConformanceReport r = check_our_target(drivers::Framing::ccsds_datagram, loop, quick());
  EXPECT_EQ(failed(r), kBadClockFails) << r.text();
}

// A clock that runs backwards between the echo's receive and transmit stamps.
TEST(ConformanceChecker, FailsATargetWhoseEchoLeavesBeforeItArrived) {
  target::TargetLoopOptions loop = loop_with_timeout(std::chrono::milliseconds(300));
  auto calls = std::make_shared<std::uint64_t>(0);
  loop.wall_clock_ns = [calls] { return std::uint64_t{2'000'000'000'000} - ++*calls * 1'000'000; };
  const ConformanceReport r = check_our_target(drivers::Framing::ccsds_datagram, loop, quick());
  EXPECT_EQ(failed(r), kBadClockFails) << r.text();
}

// Classic CAN: the ISO-TP sender checks run (and pass) only there.
TEST(ConformanceChecker, ChecksTheIsoTpSenderOnClassicCan) {
  const ConformanceReport r = check_our_target(
      drivers::Framing::can_classic, loop_with_timeout(std::chrono::milliseconds(300)), quick());
  EXPECT_EQ(r.failed(), 0) << r.text();
  int isotp = 0;
  for (const ConformanceCheck& c : r.checks) isotp += c.name.rfind("ISO-TP sender", 0) == 0;
  EXPECT_EQ(isotp, 4) << r.text();
}

}  // namespace
}  // namespace lidar_hil::bridge
