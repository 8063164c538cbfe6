// Conformance mode over the real kernel stacks, run inside the VM rig: lidar-hil-conformance's
// checks (hil_bridge/conformance.hpp) against our own target over vcan0 with CAN FD and with
// classic CAN frames (ISO-TP through the kernel's raw sockets), and over USB (the checker the
// lidar's FunctionFS gadget, the target the libusb host, through dummy_hcd). Every check must pass
// on every link, as it does over the loopback (tests/conformance).

#include <atomic>
#include <iostream>
#include <thread>

#include <gtest/gtest.h>

#include "drivers/channel/message_channel.hpp"
#include "fsw_under_test/target/executive.hpp"
#include "fsw_under_test/target/target_loop.hpp"
#include "hil_bridge/conformance.hpp"
#include "hil_bridge/landing.hpp"

namespace lidar_hil::bridge {
namespace {

class ConformanceVm : public ::testing::TestWithParam<LinkKind> {};

TEST_P(ConformanceVm, EveryCheckPassesAgainstOurTarget) {
  LandingConfig c;
  c.link = GetParam();
  LinkPair links = open_link_pair(c);
  const drivers::Framing framing = framing_of(c.link);
  drivers::MessageChannel channel(*links.target, framing, protocols::Node::kTarget);
  target::Executive executive;
  ASSERT_TRUE(executive.initialise(target::ExecutiveConfig{}).ok());
  target::TargetLoop loop(channel, executive);
  std::atomic<bool> stop{false};
  std::thread t([&] { (void)loop.run(stop); });
  ConformanceOptions options;
  options.deadline_s = 5.0;  // software emulation under qemu is slow; a hang still ends
  const ConformanceReport report = run_conformance(*links.emulator, framing, options);
  stop = true;
  t.join();
  std::cout << to_string(c.link) << ":\n" << report.text();
  EXPECT_EQ(report.failed(), 0) << report.text();
  EXPECT_GE(report.checks.size(), 16U);
  // The well-formed scan and the one without a return (complete, its CRC checked; then unmapped).
  EXPECT_EQ(executive.assembly().scans_complete, 2U);
}

INSTANTIATE_TEST_SUITE_P(Links, ConformanceVm,
                         ::testing::Values(LinkKind::canfd, LinkKind::can, LinkKind::usb),
                         [](const ::testing::TestParamInfo<LinkKind>& i) {
                           return to_string(i.param);
                         });

}  // namespace
}  // namespace lidar_hil::bridge
