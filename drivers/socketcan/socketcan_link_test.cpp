// Runs inside the VM rig (tests/vm), where vcan0 (mtu 72) exists: the common link suite on
// classic CAN and CAN FD, filters, can-utils (cansend, candump) as independent peers, error
// frames written onto vcan0 by a raw socket of the test's own, and a full transmit queue
// (ENOBUFS) made by a plug qdisc (tc, sch_plug) that holds every frame until released.
#include "drivers/socketcan/socketcan_link.hpp"

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <set>
#include <string>
#include <unistd.h>

#include <gtest/gtest.h>
#include <linux/can.h>
#include <linux/can/error.h>
#include <net/if.h>
#include <sys/socket.h>

#include "drivers/link/testing/link_suite.hpp"
#include "drivers/recording/capture.hpp"

namespace lidar_hil::drivers {
namespace {

using testing::LinkPairUnderTest;
using testing::LinkStrangerSuite;
using testing::LinkSuite;
using testing::LinkSuiteParam;

constexpr char kInterface[] = "vcan0";
constexpr std::uint32_t kSuiteId = 0x321;
constexpr std::uint32_t kStrayId = 0x322;

SocketCanConfig config(bool fd, bool filter) {
  SocketCanConfig c;
  c.interface = kInterface;
  c.fd = fd;
  if (filter) c.filters.push_back(CanFilter{kSuiteId, 0x7FF, false});
  // 4 MB of receive buffer (a few thousand frames): under emulation on a loaded host the reader
  // was seen descheduled for more than the ~200 frames the default buffer holds at 5 000
  // frames/s (32 kB and the default both dropped at the rated load). The flood test still
  // overflows it (20 000 frames).
  c.receive_buffer_bytes = 4 * 1024 * 1024;
  return c;
}

LinkSuiteParam vcan_param(std::string name, bool fd) {
  LinkSuiteParam p;
  p.name = std::move(name);
  p.id = kSuiteId;
  p.flags = fd ? (kFrameCanFd | kFrameBitRateSwitch) : 0U;
  p.payload_bytes = fd ? 64 : 8;
  p.rated_frames_per_s =
      fd ? 2'500.0 : 5'000.0;  // 10 000 samples/s: 8 per FD frame (64 B), 2 per classic
  p.rated_frames = 1'000;
  p.flood_frames = 40'000;
  p.a_status_after_sever =
      LinkStatus::closed;  // a CAN bus has no peer to lose: the medium goes down
  p.make = [fd] {
    LinkPairUnderTest t;
    t.a = std::make_unique<SocketCanLink>(config(fd, true));
    t.b = std::make_unique<SocketCanLink>(config(fd, true));
    t.sever_b = [] { set_interface_up(kInterface, false); };
    t.cleanup = [] { set_interface_up(kInterface, true); };
    t.inject_stray = [fd] {
      SocketCanLink stranger(config(fd, false));
      const std::uint8_t data[8] = {0xEE, 0xEE, 0xEE, 0xEE, 0xEE, 0xEE, 0xEE, 0xEE};
      EXPECT_EQ(stranger.send(Frame{kStrayId, 0, data}), LinkStatus::ok);
      return std::uint64_t{0};  // the kernel filter refuses it before b can count it
    };
    return t;
  };
  return p;
}

INSTANTIATE_TEST_SUITE_P(Vcan, LinkSuite,
                         ::testing::Values(vcan_param("Classic", false), vcan_param("Fd", true)),
                         testing::link_suite_name);
INSTANTIATE_TEST_SUITE_P(Vcan, LinkStrangerSuite,
                         ::testing::Values(vcan_param("Classic", false), vcan_param("Fd", true)),
                         testing::link_suite_name);

bool receive_within(Link& link, std::span<std::uint8_t> buf, ReceivedFrame& rx,
                    std::chrono::milliseconds t) {
  const auto deadline = std::chrono::steady_clock::now() + t;
  while (std::chrono::steady_clock::now() < deadline) {
    if (link.receive(buf, rx) == LinkStatus::ok) return true;
    static_cast<void>(link.wait_readable(std::chrono::milliseconds(20)));
  }
  return false;
}

TEST(SocketCanInterop, CansendClassicFrameArrivesIntact) {
  SocketCanLink link(config(true, false));
  ASSERT_EQ(std::system("cansend vcan0 123#DEADBEEF0102"), 0);
  std::uint8_t buf[64];
  ReceivedFrame rx;
  ASSERT_TRUE(receive_within(link, buf, rx, std::chrono::milliseconds(2000)));
  EXPECT_EQ(rx.id, 0x123U);
  EXPECT_EQ(rx.flags, 0U);
  ASSERT_EQ(rx.size, 6U);
  const std::uint8_t expected[6] = {0xDE, 0xAD, 0xBE, 0xEF, 0x01, 0x02};
  EXPECT_TRUE(std::equal(expected, expected + 6, buf));
  EXPECT_TRUE(rx.kernel_timestamp);
}

TEST(SocketCanInterop, CansendFdFrameWithBrsAndExtendedIdArrivesIntact) {
  SocketCanLink link(config(true, false));
  // 29-bit id, CAN FD with BRS (flags nibble 1), 16 bytes.
  ASSERT_EQ(std::system("cansend vcan0 12345678##1000102030405060708090A0B0C0D0E0F"), 0);
  std::uint8_t buf[64];
  ReceivedFrame rx;
  ASSERT_TRUE(receive_within(link, buf, rx, std::chrono::milliseconds(2000)));
  EXPECT_EQ(rx.id, 0x12345678U);
  EXPECT_EQ(rx.flags, kFrameCanFd | kFrameBitRateSwitch | kFrameExtendedId);
  ASSERT_EQ(rx.size, 16U);
  for (std::size_t i = 0; i < 16; ++i) EXPECT_EQ(buf[i], i);
}

TEST(SocketCanInterop, CandumpSeesOurFramesAsWeSentThem) {
  SocketCanLink link(config(true, false));
  // candump prints the first two frames it sees in its log format and exits.
  FILE* dump = popen("candump -L -n 2 vcan0", "r");
  ASSERT_NE(dump, nullptr);
  std::this_thread::sleep_for(
      std::chrono::milliseconds(500));  // let candump bind; then frames flow
  const std::uint8_t classic[3] = {0xAB, 0xCD, 0xEF};
  std::uint8_t fd[12];
  for (std::uint8_t i = 0; i < 12; ++i) fd[i] = static_cast<std::uint8_t>(0xF0 + i);
  ASSERT_EQ(link.send(Frame{0x7A5, 0, classic}), LinkStatus::ok);
  ASSERT_EQ(link.send(Frame{0x1ABCDE, kFrameCanFd | kFrameExtendedId, fd}), LinkStatus::ok);
  std::string out;
  char line[512];
  while (fgets(line, sizeof line, dump) != nullptr) out += line;
  EXPECT_EQ(pclose(dump), 0);
  EXPECT_NE(out.find(" vcan0 7A5#ABCDEF\n"), std::string::npos) << out;
  // CAN FD in the log format: "##", one hex digit of flags (the kernel adds CANFD_FDF, 0x4;
  // BRS, 0x1, must be clear as we did not ask for it), then the data.
  const std::size_t fd_at = out.find(" vcan0 001ABCDE##");
  ASSERT_NE(fd_at, std::string::npos) << out;
  const std::string fd_flags_and_data = out.substr(fd_at + 17, 1 + 24 + 1);
  const int flags = std::stoi(fd_flags_and_data.substr(0, 1), nullptr, 16);
  EXPECT_EQ(flags & 0x1, 0) << out;
  EXPECT_EQ(fd_flags_and_data.substr(1), "F0F1F2F3F4F5F6F7F8F9FAFB\n") << out;
}

// canplayer replays a log we wrote (our candump format) onto vcan0; our link receives it.
TEST(SocketCanInterop, CanplayerReplaysOurLogOntoTheBus) {
  const std::string path = "/tmp/ours.log";
  std::vector<CapturedFrame> frames;
  {
    std::ofstream log(path);
    for (std::uint32_t i = 0; i < 20; ++i) {
      CapturedFrame f;
      f.time_ns = 1'700'000'000'000'000'000LL + i * 1'000'000LL;
      f.id = 0x200 + i;
      f.flags = (i % 2 == 0) ? 0U : (kFrameCanFd | kFrameBitRateSwitch);
      f.payload.assign(i % 2 == 0 ? 8 : 16, static_cast<std::uint8_t>(i));
      log << candump_line(f, "can0") << '\n';
      frames.push_back(f);
    }
  }
  SocketCanLink link(config(true, false));
  ASSERT_EQ(std::system(("canplayer -I " + path + " vcan0=can0").c_str()), 0);
  std::uint8_t buf[64];
  ReceivedFrame rx;
  for (const CapturedFrame& f : frames) {
    ASSERT_TRUE(receive_within(link, buf, rx, std::chrono::milliseconds(2000))) << "frame " << f.id;
    EXPECT_EQ(rx.id, f.id);
    EXPECT_EQ(rx.flags, f.flags);
    ASSERT_EQ(rx.size, f.payload.size());
    EXPECT_TRUE(std::equal(f.payload.begin(), f.payload.end(), buf));
  }
}

// candump -l writes a log of frames we sent; our reader parses it back to the same frames.
TEST(SocketCanInterop, OurReaderParsesCandumpLogs) {
  SocketCanLink link(config(true, false));
  FILE* dump = popen("cd /tmp && candump -L -n 3 vcan0 > /tmp/theirs.log; echo done", "r");
  ASSERT_NE(dump, nullptr);
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const std::uint8_t a[2] = {0x11, 0x22};
  std::uint8_t b[20];
  for (std::uint8_t i = 0; i < 20; ++i) b[i] = i;
  const std::uint8_t c[1] = {0xFF};
  ASSERT_EQ(link.send(Frame{0x0AB, 0, a}), LinkStatus::ok);
  ASSERT_EQ(link.send(Frame{0x0CD, kFrameCanFd | kFrameBitRateSwitch, {b, 20}}), LinkStatus::ok);
  ASSERT_EQ(link.send(Frame{0x1234567, kFrameExtendedId, c}), LinkStatus::ok);
  char line[64];
  while (fgets(line, sizeof line, dump) != nullptr) {
  }
  pclose(dump);
  const auto frames = read_candump_log("/tmp/theirs.log");
  ASSERT_EQ(frames.size(), 3U);
  EXPECT_EQ(frames[0].id, 0x0ABU);
  EXPECT_EQ(frames[0].payload, (std::vector<std::uint8_t>{0x11, 0x22}));
  EXPECT_EQ(frames[1].flags, kFrameCanFd | kFrameBitRateSwitch);
  EXPECT_EQ(frames[1].payload.size(), 20U);
  EXPECT_EQ(frames[2].id, 0x1234567U);
  EXPECT_EQ(frames[2].flags, kFrameExtendedId);
  EXPECT_GT(frames[2].time_ns, 0);
}

TEST(SocketCanLink, KernelFilterPassesOnlyTheConfiguredIds) {
  SocketCanConfig c = config(false, false);
  c.filters = {CanFilter{0x100, 0x7F0, false}};  // 0x100..0x10F
  SocketCanLink rx_link(c);
  SocketCanLink tx_link(config(false, false));
  const std::uint8_t d[1] = {1};
  for (std::uint32_t id : {0x0FFU, 0x100U, 0x10FU, 0x110U, 0x200U}) {
    ASSERT_EQ(tx_link.send(Frame{id, 0, d}), LinkStatus::ok);
  }
  std::uint8_t buf[8];
  ReceivedFrame rx;
  ASSERT_TRUE(receive_within(rx_link, buf, rx, std::chrono::milliseconds(2000)));
  EXPECT_EQ(rx.id, 0x100U);
  ASSERT_TRUE(receive_within(rx_link, buf, rx, std::chrono::milliseconds(2000)));
  EXPECT_EQ(rx.id, 0x10FU);
  EXPECT_FALSE(receive_within(rx_link, buf, rx, std::chrono::milliseconds(100)));
}

TEST(SocketCanLink, ClassicSocketRefusesFdFramesAndIllegalFdLengths) {
  SocketCanLink classic(config(false, false));
  SocketCanLink fd(config(true, false));
  const std::uint8_t d[9] = {};
  EXPECT_EQ(classic.send(Frame{0x10, kFrameCanFd, {d, 8}}), LinkStatus::malformed);
  EXPECT_EQ(classic.send(Frame{0x10, 0, {d, 9}}), LinkStatus::oversized);
  EXPECT_EQ(fd.send(Frame{0x10, kFrameCanFd, {d, 9}}),
            LinkStatus::malformed);                                   // 9 is not a CAN FD length
  EXPECT_EQ(fd.send(Frame{0x10, 0, {d, 9}}), LinkStatus::oversized);  // a classic frame of 9 bytes
  EXPECT_EQ(fd.send(Frame{0x800, 0, {d, 1}}),
            LinkStatus::malformed);  // 12-bit id without the extended flag
}

TEST(SocketCanLink, MissingInterfaceIsNamed) {
  SocketCanConfig c = config(false, false);
  c.interface = "nocan7";
  try {
    SocketCanLink l(c);
    FAIL() << "bound to a missing interface";
  } catch (const std::system_error& e) {
    EXPECT_NE(std::string(e.what()).find("nocan7"), std::string::npos) << e.what();
  }
}

// ---- Error frames, bus-off, a full transmit queue ------------------------------------------

// Writes one error frame onto vcan0 the way a CAN controller's driver reports one: can_id =
// CAN_ERR_FLAG | class, 8 data bytes (linux/can/error.h). vcan passes it to every raw socket whose
// CAN_RAW_ERR_FILTER has that class; it is written with a plain socket, not our link.
void inject_error_frame(std::uint32_t error_class, std::uint8_t controller_status = 0) {
  const int s = socket(PF_CAN, SOCK_RAW | SOCK_CLOEXEC, CAN_RAW);
  ASSERT_GE(s, 0) << std::strerror(errno);
  sockaddr_can addr{};
  addr.can_family = AF_CAN;
  addr.can_ifindex = static_cast<int>(if_nametoindex(kInterface));
  ASSERT_EQ(bind(s, reinterpret_cast<const sockaddr*>(&addr), sizeof addr), 0);
  can_frame f{};
  f.can_id = CAN_ERR_FLAG | error_class;
  f.len = CAN_ERR_DLC;
  f.data[1] = controller_status;
  ASSERT_EQ(write(s, &f, sizeof f), static_cast<ssize_t>(sizeof f)) << std::strerror(errno);
  close(s);
}

// Reads until `done` holds or `patience` passes (error frames not delivered make receive()
// answer would_block while the link counts them).
template <typename Done>
bool read_until(SocketCanLink& link, Done done,
                std::chrono::milliseconds patience = std::chrono::milliseconds(2000)) {
  std::uint8_t buf[64];
  ReceivedFrame rx;
  const auto deadline = std::chrono::steady_clock::now() + patience;
  while (!done() && std::chrono::steady_clock::now() < deadline) {
    if (link.receive(buf, rx) != LinkStatus::ok) {
      static_cast<void>(link.wait_readable(std::chrono::milliseconds(20)));
    }
  }
  return done();
}

TEST(SocketCanErrors, ErrorFrameIsReportedWithItsClassAndBytesAndCounted) {
  SocketCanConfig c = config(false, false);
  c.deliver_error_frames = true;
  SocketCanLink link(c);
  inject_error_frame(CAN_ERR_CRTL, CAN_ERR_CRTL_RX_WARNING);
  std::uint8_t buf[8];
  ReceivedFrame rx;
  ASSERT_TRUE(receive_within(link, buf, rx, std::chrono::milliseconds(2000)));
  EXPECT_EQ(rx.flags, kFrameErrorReport);
  EXPECT_EQ(rx.id, CAN_ERR_CRTL);
  ASSERT_EQ(rx.size, static_cast<std::size_t>(CAN_ERR_DLC));
  EXPECT_EQ(buf[1], CAN_ERR_CRTL_RX_WARNING);
  EXPECT_EQ(link.counters().errors, 1U);
  EXPECT_EQ(link.counters().received, 1U);
  EXPECT_EQ(link.last_error_class(), CAN_ERR_CRTL);
  EXPECT_EQ(link.stats().error_frames, 1U);
  EXPECT_FALSE(link.stats().bus_off);
}

TEST(SocketCanErrors, ErrorMaskPassesOnlyItsClassesAndUndeliveredOnesAreStillCounted) {
  SocketCanConfig only_bus_off = config(false, false);
  only_bus_off.error_mask = CAN_ERR_BUSOFF;  // not delivered: counted, receive() skips them
  SocketCanLink bus_off_link(only_bus_off);
  SocketCanConfig none = config(false, false);
  none.error_mask = 0;
  SocketCanLink deaf(none);
  SocketCanLink all(config(false, false));
  inject_error_frame(CAN_ERR_CRTL, CAN_ERR_CRTL_RX_WARNING);
  inject_error_frame(CAN_ERR_BUSOFF);
  ASSERT_TRUE(read_until(all, [&] { return all.stats().error_frames == 2; }));
  // can_rcv() hands a frame to every matching socket in one pass: once `all` has both, the
  // others have whatever they were going to get.
  ASSERT_TRUE(read_until(bus_off_link, [&] { return bus_off_link.stats().error_frames >= 1; }));
  const auto a_little = std::chrono::milliseconds(100);
  static_cast<void>(read_until(
      deaf, [] { return false; }, a_little));
  static_cast<void>(read_until(
      bus_off_link, [] { return false; }, a_little));
  EXPECT_EQ(bus_off_link.stats().error_frames, 1U);
  EXPECT_EQ(bus_off_link.last_error_class(), CAN_ERR_BUSOFF);
  EXPECT_EQ(bus_off_link.counters().errors, 1U);
  EXPECT_EQ(bus_off_link.counters().received, 0U);  // not delivered
  EXPECT_EQ(all.counters().errors, 2U);
  EXPECT_EQ(all.last_error_class(), CAN_ERR_BUSOFF);
  EXPECT_EQ(deaf.stats().error_frames, 0U);
  EXPECT_EQ(deaf.counters().errors, 0U);
}

// vcan has no controller state machine (it does not use can-dev), so no kernel path puts it in
// bus-off; the link is driven by the error frames that report it, as a real driver sends them
// (can_bus_off(): CAN_ERR_BUSOFF; can_restart(): CAN_ERR_RESTARTED).
TEST(SocketCanErrors, BusOffHoldsSendsWithoutSystemCallsUntilRestarted) {
  SocketCanConfig c = config(false, false);
  c.bus_off_backoff = std::chrono::seconds(30);  // far beyond the test: only a restart ends it
  SocketCanLink link(c);
  SocketCanLink listener(config(false, false));
  const std::uint8_t d[2] = {0xB0, 0x0F};
  ASSERT_EQ(link.send(Frame{0x101, 0, d}), LinkStatus::ok);
  inject_error_frame(CAN_ERR_BUSOFF);
  ASSERT_TRUE(read_until(link, [&] { return link.stats().bus_off; }));
  const SocketCanStats before = link.stats();
  EXPECT_EQ(before.bus_off_reports, 1U);
  constexpr int kTries = 10'000;
  for (int i = 0; i < kTries; ++i) {
    ASSERT_EQ(link.send(Frame{0x102, 0, d}), LinkStatus::would_block);
  }
  const SocketCanStats held = link.stats();
  EXPECT_EQ(held.send_calls, before.send_calls) << "a send during bus-off reached the kernel";
  EXPECT_EQ(held.tx_held, before.tx_held + kTries);
  EXPECT_EQ(link.counters().backpressure, static_cast<std::uint64_t>(kTries));
  EXPECT_EQ(link.counters().sent, 1U);

  inject_error_frame(CAN_ERR_RESTARTED);
  ASSERT_TRUE(read_until(link, [&] { return !link.stats().bus_off; }));
  EXPECT_EQ(link.stats().restarted_reports, 1U);
  ASSERT_EQ(link.send(Frame{0x103, 0, d}), LinkStatus::ok);
  std::uint8_t buf[8];
  ReceivedFrame rx;
  ASSERT_TRUE(receive_within(listener, buf, rx, std::chrono::milliseconds(2000)));
  EXPECT_EQ(rx.id, 0x101U);
  ASSERT_TRUE(receive_within(listener, buf, rx, std::chrono::milliseconds(2000)));
  EXPECT_EQ(rx.id, 0x103U) << "a frame refused during bus-off reached the bus";
}

TEST(SocketCanErrors, BusOffIsLeftWhenADataFrameArrives) {
  SocketCanConfig c = config(false, false);
  c.bus_off_backoff = std::chrono::seconds(30);
  SocketCanLink link(c);
  SocketCanLink other(config(false, false));
  inject_error_frame(CAN_ERR_BUSOFF);
  ASSERT_TRUE(read_until(link, [&] { return link.stats().bus_off; }));
  const std::uint8_t d[1] = {7};
  EXPECT_EQ(link.send(Frame{0x104, 0, d}), LinkStatus::would_block);
  ASSERT_EQ(other.send(Frame{0x105, 0, d}), LinkStatus::ok);  // another node is heard
  ASSERT_TRUE(read_until(link, [&] { return !link.stats().bus_off; }));
  EXPECT_EQ(link.send(Frame{0x104, 0, d}), LinkStatus::ok);
}

// A transmit queue that fills: vcanq gets a plug qdisc of 10 classic frames (16 bytes each in
// the kernel) that holds them until released, as a controller's queue holds frames it cannot
// send (no ACK, bus-off, a busy bus). The eleventh send meets ENOBUFS.
class PluggedQueue : public ::testing::Test {
 protected:
  // iproute2's tc by its path: busybox's sh runs its own applets before PATH (its tc has no
  // plug qdisc). The VM rig puts iproute2's in /usr/local/bin.
  static std::string tc() {
    for (const char* p : {"/usr/local/bin/tc", "/usr/sbin/tc", "/sbin/tc"}) {
      if (access(p, X_OK) == 0) return p;
    }
    return "tc";
  }
  static constexpr char kPlugged[] = "vcanq";
  static constexpr int kQueueFrames = 10;
  void SetUp() override {
    const std::string setup = std::string("ip link add dev ") + kPlugged +
                              " type vcan && ip link set " + kPlugged + " up && " + tc() +
                              " qdisc add dev " + kPlugged + " root plug limit " +
                              std::to_string(16 * kQueueFrames);
    ASSERT_EQ(std::system(setup.c_str()), 0) << setup << " (needs tc and sch_plug)";
  }
  void TearDown() override {
    static_cast<void>(std::system((std::string("ip link del dev ") + kPlugged).c_str()));
  }
  static void release() {
    const std::string cmd =
        tc() + " qdisc change dev " + kPlugged + " root plug release_indefinite";
    ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  }
  static SocketCanConfig plugged_config() {
    SocketCanConfig c = config(false, false);
    c.interface = kPlugged;
    c.backoff = std::chrono::microseconds(500);
    c.max_backoff = std::chrono::microseconds(16'000);
    return c;
  }
};

TEST_F(PluggedQueue, FullQueueAnswersWouldBlockBacksOffDoublingAndNeverSpins) {
  SocketCanLink link(plugged_config());
  SocketCanLink listener(plugged_config());
  std::uint8_t d[8] = {};
  std::uint32_t seq = 0;
  auto send_next = [&] {
    std::memcpy(d, &seq, sizeof seq);
    const LinkStatus s = link.send(Frame{0x200, 0, d});
    if (s == LinkStatus::ok) ++seq;
    return s;
  };
  for (int i = 0; i < kQueueFrames; ++i) ASSERT_EQ(send_next(), LinkStatus::ok) << i;
  EXPECT_EQ(send_next(), LinkStatus::would_block);
  SocketCanStats st = link.stats();
  EXPECT_EQ(st.tx_no_buffer, 1U);
  EXPECT_EQ(st.send_calls, static_cast<std::uint64_t>(kQueueFrames) + 1);
  EXPECT_EQ(st.next_backoff, std::chrono::microseconds(1'000));  // 500 us armed, next doubled

  // A sender retrying in a tight loop for 200 ms: every call inside a back-off is answered
  // without a system call. Probes at 0, 0.5, 1.5, 3.5, 7.5, 15.5 ms, then every 16 ms: at most
  // 6 + 200/16 + 1 = 19 within 200 ms, however slow the clock runs.
  const auto t0 = std::chrono::steady_clock::now();
  std::uint64_t tries = 0;
  while (std::chrono::steady_clock::now() - t0 < std::chrono::milliseconds(200)) {
    ASSERT_EQ(send_next(), LinkStatus::would_block);
    ++tries;
  }
  st = link.stats();
  EXPECT_LE(st.send_calls - (kQueueFrames + 1), 19U) << "the link spun on the kernel";
  EXPECT_GE(st.send_calls - (kQueueFrames + 1), 5U) << "the link stopped probing";
  EXPECT_EQ(st.tx_no_buffer, st.send_calls - kQueueFrames);
  EXPECT_EQ(st.tx_held + st.tx_no_buffer, tries + 1);
  EXPECT_EQ(st.next_backoff, std::chrono::microseconds(16'000));  // capped at max_backoff
  EXPECT_EQ(link.counters().backpressure, tries + 1);
  EXPECT_EQ(link.counters().sent, static_cast<std::uint64_t>(kQueueFrames));

  // Released, the queue drains; the first send after the back-off goes through and resets it.
  release();
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(2);
  while (send_next() != LinkStatus::ok && std::chrono::steady_clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  ASSERT_EQ(seq, static_cast<std::uint32_t>(kQueueFrames) + 1);
  EXPECT_EQ(link.stats().next_backoff, std::chrono::microseconds(500));
  for (int i = 0; i < 50; ++i) ASSERT_EQ(send_next(), LinkStatus::ok) << i;

  // The other node heard exactly the frames send() took, in order: none of the refused ones.
  std::uint8_t buf[8];
  ReceivedFrame rx;
  for (std::uint32_t expect = 0; expect < seq; ++expect) {
    ASSERT_TRUE(receive_within(listener, buf, rx, std::chrono::milliseconds(2000))) << expect;
    std::uint32_t got = 0;
    std::memcpy(&got, buf, sizeof got);
    ASSERT_EQ(got, expect);
  }
  EXPECT_FALSE(receive_within(listener, buf, rx, std::chrono::milliseconds(100)));
  EXPECT_EQ(listener.counters().dropped, 0U);
}

// 40 frames waiting are read with ceil(40 / 16) = 3 recvmmsg calls (and one more that finds the
// queue empty), handed out one per receive() in order, each with its own kernel timestamp; with
// receive_batch 1 the same takes one call per frame.
TEST(SocketCanLink, BatchedReceiveTakesFramesSixteenAtATimeInOrderWithTheirOwnStamps) {
  for (const std::size_t batch : {std::size_t{16}, std::size_t{1}}) {
    SocketCanConfig c = config(false, false);
    c.receive_batch = batch;
    SocketCanLink rx_link(c);
    SocketCanLink tx_link(config(false, false));
    constexpr std::uint32_t kFrames = 40;
    for (std::uint32_t i = 0; i < kFrames; ++i) {
      std::uint8_t d[4];
      std::memcpy(d, &i, sizeof i);
      ASSERT_EQ(tx_link.send(Frame{0x300, 0, d}), LinkStatus::ok);
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    std::uint8_t buf[8];
    ReceivedFrame rx;
    // Each frame keeps its own kernel stamp: frames 1 ms apart give ~40 distinct stamps, and at
    // least 10 even with a 4 ms clock, where a batch sharing one control buffer would give at
    // most 3. Not checked: that stamps never decrease. Under emulation the guest's
    // CLOCK_REALTIME was seen to step back 14 ms between two frames on a loaded host.
    std::set<std::int64_t> stamps;
    for (std::uint32_t i = 0; i < kFrames; ++i) {
      ASSERT_EQ(rx_link.receive(buf, rx), LinkStatus::ok) << "batch " << batch << " frame " << i;
      std::uint32_t got = 0;
      std::memcpy(&got, buf, sizeof got);
      EXPECT_EQ(got, i) << "batch " << batch;
      EXPECT_TRUE(rx.kernel_timestamp);
      stamps.insert(rx.rx_time_ns);
    }
    EXPECT_GE(stamps.size(), 8U) << "batch " << batch << ": frames share stamps";
    EXPECT_EQ(rx_link.receive(buf, rx), LinkStatus::would_block);
    const std::uint64_t calls = rx_link.stats().receive_calls;
    EXPECT_EQ(calls, batch == 16 ? 4U : kFrames + 1) << "batch " << batch;
  }
}

TEST(SocketCanLink, BadBackOffAndErrorMaskAreNamed) {
  SocketCanConfig c = config(false, false);
  c.max_backoff = std::chrono::microseconds(100);  // below backoff (500)
  EXPECT_THROW(
      {
        try {
          SocketCanLink l(c);
        } catch (const std::invalid_argument& e) {
          EXPECT_NE(std::string(e.what()).find("max_backoff"), std::string::npos) << e.what();
          throw;
        }
      },
      std::invalid_argument);
  c = config(false, false);
  c.error_mask = 0x20000000U;  // CAN_ERR_FLAG itself is not a class
  EXPECT_THROW(
      {
        try {
          SocketCanLink l(c);
        } catch (const std::invalid_argument& e) {
          EXPECT_NE(std::string(e.what()).find("error_mask"), std::string::npos) << e.what();
          throw;
        }
      },
      std::invalid_argument);
}

}  // namespace
}  // namespace lidar_hil::drivers
