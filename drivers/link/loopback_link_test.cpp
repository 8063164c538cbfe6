#include "drivers/link/loopback_link.hpp"

#include <thread>

#include <gtest/gtest.h>

#include "drivers/link/testing/link_suite.hpp"

namespace lidar_hil::drivers {
namespace {

using testing::LinkPairUnderTest;
using testing::LinkSuite;
using testing::LinkSuiteParam;

LinkSuiteParam loopback_param(std::string name, LoopbackConfig config, std::uint32_t id,
                              std::uint32_t flags, std::size_t payload, double rate_fps) {
  LinkSuiteParam p;
  p.name = std::move(name);
  p.id = id;
  p.flags = flags;
  p.payload_bytes = payload;
  p.rated_frames_per_s = rate_fps;
  p.rated_frames = 2'000;
  p.flood_frames = config.capacity * 4;
  p.a_status_after_sever = LinkStatus::peer_closed;
  p.make = [config] {
    LoopbackPair lp = make_loopback_pair(config);
    LinkPairUnderTest t;
    LoopbackLink* b = lp.b.get();
    t.a = std::move(lp.a);
    t.b = std::move(lp.b);
    t.sever_b = [b] { b->close(); };
    return t;
  };
  return p;
}

LoopbackConfig config_of(BusModel bus, std::size_t max_payload, double nominal_bps,
                         double data_bps) {
  LoopbackConfig c;
  c.capacity = 256;
  c.max_payload_bytes = max_payload;
  c.bus = bus;
  c.rates = CanBitRates{nominal_bps, data_bps};
  return c;
}

// Rated loads: 10 000 samples/s. Classic CAN at 1 Mbit/s carries one 8-byte sample frame in at
// most 135 bits (0.135 ms), so 5 000 frames/s of 8 bytes (two 4-byte samples each) is 68% of the
// bus.
INSTANTIATE_TEST_SUITE_P(
    Loopback, LinkSuite,
    ::testing::Values(loopback_param("Unmodelled", config_of(BusModel::none, 1024, 1.0, 1.0), 0, 0,
                                     512, 20'000.0),
                      loopback_param("ClassicCan1Mbps",
                                     config_of(BusModel::classic_can, 8, 1.0e6, 1.0e6), 0x123, 0, 8,
                                     5'000.0),
                      loopback_param("CanFd1And5Mbps",
                                     config_of(BusModel::can_fd, 64, 1.0e6, 5.0e6), 0x456,
                                     kFrameCanFd | kFrameBitRateSwitch, 64, 5'000.0)),
    testing::link_suite_name);

TEST(LoopbackLink, RejectsBadConfigurationNamingTheField) {
  LoopbackConfig c;
  c.capacity = 0;
  try {
    static_cast<void>(make_loopback_pair(c));
    FAIL() << "capacity 0 accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("capacity"), std::string::npos) << e.what();
  }
  c = LoopbackConfig{};
  c.bus = BusModel::classic_can;
  c.max_payload_bytes = 9;
  EXPECT_THROW(static_cast<void>(make_loopback_pair(c)), std::invalid_argument);
  c.max_payload_bytes = 8;
  c.rates.nominal_bit_rate_bps = 0.0;
  EXPECT_THROW(static_cast<void>(make_loopback_pair(c)), std::invalid_argument);
}

TEST(LoopbackLink, ClassicCanModelRefusesFdFrames) {
  LoopbackPair p = make_loopback_pair(config_of(BusModel::classic_can, 8, 1.0e6, 1.0e6));
  const std::uint8_t data[4] = {1, 2, 3, 4};
  EXPECT_EQ(p.a->send(Frame{0x10, kFrameCanFd, data}), LinkStatus::malformed);
}

// The bit-rate model holds each frame for its bit time on a bus shared by both directions:
// N frames sent at once are delivered no earlier than N frame times after the first send.
TEST(LoopbackLink, BitRateModelDeliversNoFasterThanTheBus) {
  constexpr double kBitRate = 125'000.0;  // [bit/s] slow, so that the spacing is well above jitter
  LoopbackPair p = make_loopback_pair(config_of(BusModel::classic_can, 8, kBitRate, kBitRate));
  const std::uint8_t data[8] = {0, 0, 0, 0, 0, 0, 0, 0};
  const Frame f{0x000, 0, data};
  const std::int64_t frame_ns =
      loopback_frame_time_ns(config_of(BusModel::classic_can, 8, kBitRate, kBitRate), f);
  // 8 zero bytes with id 0: heavily stuffed; the exact count is checked in loopback_bus_test.
  ASSERT_GT(frame_ns, static_cast<std::int64_t>(111.0 / kBitRate * 1e9));
  constexpr int kFrames = 20;
  const std::int64_t t0 = realtime_now_ns();
  for (int i = 0; i < kFrames / 2; ++i) {
    ASSERT_EQ(p.a->send(f), LinkStatus::ok);
    ASSERT_EQ(p.b->send(f), LinkStatus::ok);  // the other direction shares the bus
  }
  std::uint8_t buf[8];
  ReceivedFrame rx;
  std::int64_t last_a = 0;
  std::int64_t last_b = 0;
  for (int got = 0; got < kFrames;) {
    if (p.b->receive(buf, rx) == LinkStatus::ok) {
      last_b = rx.rx_time_ns;
      ++got;
    } else if (p.a->receive(buf, rx) == LinkStatus::ok) {
      last_a = rx.rx_time_ns;
      ++got;
    } else {
      static_cast<void>(p.b->wait_readable(std::chrono::microseconds(200)));
    }
  }
  const std::int64_t t_end = std::max(last_a, last_b);
  EXPECT_GE(t_end - t0, kFrames * frame_ns)
      << "delivered faster than a " << kBitRate << " bit/s bus";
  EXPECT_EQ(p.a->bus_stats().frames, static_cast<std::uint64_t>(kFrames));
  EXPECT_EQ(p.a->bus_stats().busy_ns, kFrames * frame_ns);
}

TEST(LoopbackLink, ReceiverDrainsQueuedFramesBeforeReportingTheClosedPeer) {
  LoopbackPair p = make_loopback_pair(config_of(BusModel::none, 16, 1.0, 1.0));
  const std::uint8_t data[2] = {7, 8};
  ASSERT_EQ(p.a->send(Frame{0, 0, data}), LinkStatus::ok);
  p.a->close();
  std::uint8_t buf[16];
  ReceivedFrame rx;
  EXPECT_EQ(p.b->receive(buf, rx), LinkStatus::ok);
  EXPECT_EQ(p.b->receive(buf, rx), LinkStatus::peer_closed);
  EXPECT_EQ(p.b->send(Frame{0, 0, data}), LinkStatus::peer_closed);
}

TEST(LoopbackLink, WaitReadableWakesOnArrivalFromAnotherThread) {
  LoopbackPair p = make_loopback_pair(config_of(BusModel::none, 16, 1.0, 1.0));
  std::thread t([&] {
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
    const std::uint8_t data[1] = {1};
    static_cast<void>(p.a->send(Frame{0, 0, data}));
  });
  EXPECT_TRUE(p.b->wait_readable(std::chrono::seconds(5)));
  t.join();
  EXPECT_FALSE(p.a->wait_readable(std::chrono::milliseconds(1)));
}

}  // namespace
}  // namespace lidar_hil::drivers
