#include "protocols/messages.hpp"

#include <algorithm>
#include <array>
#include <limits>

#include <gtest/gtest.h>

#include "protocols/status_codes.hpp"

namespace lidar_hil::protocols {
namespace {

TEST(Messages, KindsMatchTheVariantAndTheStreamByte) {
  EXPECT_EQ(kind_of(MessageBody{ScanRequest{}}), MessageKind::kScanRequest);
  EXPECT_EQ(kind_of(MessageBody{Status{}}), MessageKind::kStatus);
  EXPECT_EQ(std::variant_size_v<MessageBody>, static_cast<std::size_t>(kMaxKind));
  EXPECT_EQ(stream_byte({Node::kTarget, MessageKind::kThrustCommand}), 0x86);
  EXPECT_EQ(stream_byte({Node::kEmulator, MessageKind::kScanHeader}), 0x02);
  EXPECT_FALSE(kind_allowed_from(MessageKind::kThrustCommand, Node::kEmulator));
  EXPECT_FALSE(kind_allowed_from(MessageKind::kSampleBlock, Node::kTarget));
  EXPECT_TRUE(kind_allowed_from(MessageKind::kHeartbeat, Node::kTarget));
  EXPECT_FALSE(is_known_kind(0));
  EXPECT_FALSE(is_known_kind(10));
}

// NTP-style time transfer, by hand: the peer's clock is 5 ms ahead, each way takes 1 ms and the
// peer holds our heartbeat 2 ms before answering.
TEST(Messages, HeartbeatTimeTransferByHand) {
  const std::uint64_t t1 = 1'000'000'000;                           // we send (our clock)
  const std::uint64_t t2 = t1 + 1'000'000 + 5'000'000;              // peer receives (its clock)
  const std::uint64_t t3 = t2 + 2'000'000;                          // peer answers (its clock)
  const std::uint64_t t4 = t1 + 1'000'000 + 2'000'000 + 1'000'000;  // we receive (our clock)
  Heartbeat h;
  h.echo_origin_time_ns = t1;
  h.echo_receive_time_ns = t2;
  h.transmit_time_ns = t3;
  const TimeTransfer t = heartbeat_time_transfer(h, t4);
  ASSERT_TRUE(t.valid);
  EXPECT_EQ(t.offset_ns, 5'000'000);
  EXPECT_EQ(t.round_trip_ns, 2'000'000);
  EXPECT_FALSE(heartbeat_time_transfer(Heartbeat{}, t4).valid);
}

// The same exchange: 5 ms ahead, within 1 ms (half the 2 ms round trip) on any split, so beyond
// every limit under 4 ms and not beyond 4 ms; ahead or behind alike; never when not valid.
TEST(Messages, ClockOffsetBeyondTheLimitOnEverySplit) {
  EXPECT_TRUE(clock_offset_beyond({5'000'000, 2'000'000, true}, 3'999'999));
  EXPECT_FALSE(clock_offset_beyond({5'000'000, 2'000'000, true}, 4'000'000));
  EXPECT_TRUE(clock_offset_beyond({-5'000'000, 2'000'000, true}, 3'999'999));
  EXPECT_FALSE(clock_offset_beyond({5'000'000, 2'000'000, false}, 0));
}

// A peer's times are anyone's bytes: the extremes give some transfer, never undefined behaviour
// (evaluated at compile time, where signed overflow would not compile, and at run time, where
// the sanitizer build would trap), and a comparison that does not overflow either.
TEST(Messages, HeartbeatTimesAtTheExtremesAreDefined) {
  constexpr std::uint64_t kTop = std::numeric_limits<std::uint64_t>::max();
  constexpr Heartbeat kWorst{kTop, 0x8000'0000'0000'0000ULL, 0x7FFF'FFFF'FFFF'FFFFULL, 1};
  constexpr TimeTransfer kAtCompileTime = heartbeat_time_transfer(kWorst, 0);
  static_assert(kAtCompileTime.valid);
  volatile std::uint64_t at_run_time = kTop;  // not a constant: evaluated when the test runs
  const TimeTransfer t = heartbeat_time_transfer(kWorst, at_run_time);
  EXPECT_TRUE(t.valid);
  // |INT64_MIN| is beyond every limit; so is any offset with a negative round trip larger than
  // twice the limit; the largest limit and round trip do not overflow the bound.
  constexpr std::int64_t kMin = std::numeric_limits<std::int64_t>::min();
  constexpr std::int64_t kMax = std::numeric_limits<std::int64_t>::max();
  static_assert(clock_offset_beyond({kMin, 0, true}, 1'000'000));
  EXPECT_TRUE(clock_offset_beyond({kMin, kMax, true}, 1'000'000));
  EXPECT_TRUE(clock_offset_beyond({0, kMin, true}, 1'000'000));
  EXPECT_FALSE(clock_offset_beyond({kMax, kMax, true}, std::int64_t{1} << 62));
}

// Echoes of the last 8 Heartbeats sent measure the clocks; of the 9th before, or none, not.
TEST(Messages, SentHeartbeatsKnowTheirLastEight) {
  SentHeartbeats sent;
  Heartbeat echo;
  EXPECT_FALSE(sent.echoed_by(echo));  // echo_origin 0: echoes nothing
  for (std::uint64_t t = 1; t <= 9; ++t) sent.add(t * 100);
  echo.echo_origin_time_ns = 100;
  EXPECT_FALSE(sent.echoed_by(echo));
  for (std::uint64_t t = 2; t <= 9; ++t) {
    echo.echo_origin_time_ns = t * 100;
    EXPECT_TRUE(sent.echoed_by(echo)) << t;
  }
  echo.echo_origin_time_ns = 150;
  EXPECT_FALSE(sent.echoed_by(echo));
}

TEST(Messages, StatusCodesAreDistinctAndSessionEventsBelow0x100) {
  std::array<std::uint16_t, 14> codes{
      kStatusNominal,         kStatusSessionStart,  kStatusSessionEnd,    kStatusCounters,
      kStatusDecodeFault,     kStatusRxLoss,        kStatusRxRejected,    kStatusScanIncomplete,
      kStatusScanCrcMismatch, kStatusScanStretched, kStatusClockUnsynced, kStatusPeerSilent,
      kStatusGuidanceFault,   kStatusHazardFault};
  std::sort(codes.begin(), codes.end());
  EXPECT_EQ(std::adjacent_find(codes.begin(), codes.end()), codes.end());
  EXPECT_LT(kStatusSessionEnd, 0x100);
  EXPECT_GE(kStatusDecodeFault, 0x100);
}

}  // namespace
}  // namespace lidar_hil::protocols
