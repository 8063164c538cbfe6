// The conformance checker must fail a target that breaks the ICD, check by check, and pass ours:
// run against our target over the loopback with one duty switched off at a time, exactly the
// check for that duty fails.

#include <gtest/gtest.h>

#include <atomic>
#include <thread>

#include "drivers/link/loopback_link.hpp"
#include "fsw_under_test/target/executive.hpp"
#include "fsw_under_test/target/target_loop.hpp"
#include "hil_bridge/conformance.hpp"

namespace lidar_hil::bridge {
namespace {

ConformanceReport check_our_target(drivers::Framing framing, target::TargetLoopOptions loop,
                                   const ConformanceOptions& options) {
  drivers::LoopbackPair pair = drivers::make_loopback_pair(drivers::LoopbackConfig{});
  drivers::MessageChannel channel(*pair.b, framing, protocols::Node::kTarget);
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
  const ConformanceReport r = check_our_target(drivers::Framing::ccsds_datagram,
                                               loop_with_timeout(std::chrono::milliseconds(300)),
                                               quick());
  EXPECT_EQ(r.failed(), 0) << r.text();
  EXPECT_EQ(r.checks.size(), 19U) << r.text();
}

TEST(ConformanceChecker, FailsATargetThatNeverReportsASilentPeer) {
  const ConformanceReport r = check_our_target(drivers::Framing::ccsds_datagram,
                                               loop_with_timeout(std::chrono::milliseconds(0)),
                                               quick());
  EXPECT_EQ(failed(r), std::vector<std::string>{"silence for 0.3 s reported once"}) << r.text();
}

TEST(ConformanceChecker, FailsATargetThatReportsSilenceTooEarly) {
  const ConformanceReport r = check_our_target(drivers::Framing::ccsds_datagram,
                                               loop_with_timeout(std::chrono::milliseconds(100)),
                                               quick());
  EXPECT_EQ(failed(r), std::vector<std::string>{"silence for 0.3 s reported once"}) << r.text();
}

TEST(ConformanceChecker, FailsATargetWhoseEchoCarriesNoClock) {
  target::TargetLoopOptions loop = loop_with_timeout(std::chrono::milliseconds(300));
  loop.wall_clock_ns = [] { return std::uint64_t{0}; };
  const ConformanceReport r = check_our_target(drivers::Framing::ccsds_datagram, loop, quick());
  EXPECT_EQ(failed(r),
            std::vector<std::string>{"heartbeat echoed with the target's receive and transmit times"})
      << r.text();
}

// A clock that runs backwards between the echo's receive and transmit stamps.
TEST(ConformanceChecker, FailsATargetWhoseEchoLeavesBeforeItArrived) {
  target::TargetLoopOptions loop = loop_with_timeout(std::chrono::milliseconds(300));
  auto calls = std::make_shared<std::uint64_t>(0);
  loop.wall_clock_ns = [calls] { return std::uint64_t{2'000'000'000'000} - ++*calls * 1'000'000; };
  const ConformanceReport r = check_our_target(drivers::Framing::ccsds_datagram, loop, quick());
  EXPECT_EQ(failed(r),
            std::vector<std::string>{"heartbeat echoed with the target's receive and transmit times"})
      << r.text();
}

// Classic CAN: the ISO-TP sender checks run (and pass) only there.
TEST(ConformanceChecker, ChecksTheIsoTpSenderOnClassicCan) {
  const ConformanceReport r = check_our_target(drivers::Framing::can_classic,
                                               loop_with_timeout(std::chrono::milliseconds(300)),
                                               quick());
  EXPECT_EQ(r.failed(), 0) << r.text();
  int isotp = 0;
  for (const ConformanceCheck& c : r.checks) isotp += c.name.rfind("ISO-TP sender", 0) == 0;
  EXPECT_EQ(isotp, 4) << r.text();
}

}  // namespace
}  // namespace lidar_hil::bridge
