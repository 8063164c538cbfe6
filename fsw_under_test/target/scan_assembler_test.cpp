#include "fsw_under_test/target/scan_assembler.hpp"

#include <cmath>

#include <gtest/gtest.h>

#include "protocols/body_codec.hpp"
#include "protocols/quantization.hpp"

namespace lidar_hil::target {
namespace {

using protocols::SampleBlock;
using protocols::SampleCode;
using protocols::ScanEnd;
using protocols::ScanHeader;

constexpr std::uint16_t kPerLine = 10;
constexpr std::uint16_t kLines = 6;
constexpr int kSamples = kPerLine * kLines;  // 60
constexpr std::uint16_t kBlock = 8;          // 7.5 blocks: the last one is short

ScanHeader header(std::uint32_t id) {
  ScanHeader h;
  h.scan_id = id;
  h.start_time_ns = 2'000'000'000ULL;  // 2 s
  h.pulse_period_ns = 100'000;         // 10 000 samples/s
  h.samples_per_line = kPerLine;
  h.lines = kLines;
  h.sensor_position_mm = {1000, -2000, 500'000};
  h.sensor_attitude = {0, 1 << 30, 0, 0};  // 180 deg about x: looking down
  return h;
}

// Sample k has range code 1000 + k, theta code k, phi code -k; sample 7 reports no return.
SampleCode code(int k) {
  SampleCode c;
  c.range = static_cast<std::uint32_t>(1000 + k);
  c.theta = k;
  c.phi = -k;
  c.intensity = 100;
  c.flags = k == 7 ? protocols::kFlagNoReturn : std::uint8_t{0};
  return c;
}

SampleBlock block(std::uint32_t id, int first) {
  SampleBlock b;
  b.scan_id = id;
  b.first_sample_index = static_cast<std::uint32_t>(first);
  b.count = static_cast<std::uint16_t>(std::min<int>(kBlock, kSamples - first));
  for (int i = 0; i < b.count; ++i) {
    b.samples[static_cast<std::size_t>(i)] = code(first + i);
  }
  return b;
}

ScanEnd end_of(std::uint32_t id) {
  protocols::ScanCrc crc;
  for (int k = 0; k < kSamples; ++k) {
    const SampleCode c = code(k);
    crc.add(std::span<const SampleCode>(&c, 1));
  }
  ScanEnd e;
  e.scan_id = id;
  e.sample_count = kSamples;
  e.samples_crc32c = crc.value();
  e.end_time_ns = 2'000'000'000ULL + (kSamples - 1) * 100'000ULL;
  return e;
}

class ScanAssemblerTest : public ::testing::Test {
 protected:
  void SetUp() override { a.initialise(100); }
  ScanAssembler a;
};

TEST_F(ScanAssemblerTest, CompleteScanInOrderConvertsEverySampleAndChecksTheCrc) {
  ASSERT_EQ(a.on_header(header(5)), AssemblyEvent::started);
  for (int first = 0; first < kSamples; first += kBlock) {
    ASSERT_EQ(a.on_block(block(5, first)), AssemblyEvent::accepted);
  }
  ASSERT_EQ(a.on_end(end_of(5)), AssemblyEvent::completed);
  const CompletedScan& s = a.completed();
  EXPECT_EQ(s.scan_id, 5U);
  EXPECT_EQ(s.received_samples, kSamples);
  ASSERT_EQ(s.samples.size(), static_cast<std::size_t>(kSamples));
  EXPECT_TRUE(s.crc_checked);
  EXPECT_TRUE(s.crc_ok);
  EXPECT_EQ(a.counters().scans_complete, 1U);
  // Sample 13: range (1000 + 13) * 0.02 m, theta 13 * LSB, time 2 s + 13 * 100 us.
  const hazard::LidarSample& x = s.samples[13];
  const double lsb = protocols::SampleQuantization{}.angle_lsb_rad;
  EXPECT_NEAR(x.range_m, 1013 * 0.02, 1e-4);
  EXPECT_NEAR(x.theta_rad, 13 * lsb, 1e-9);
  EXPECT_NEAR(x.phi_rad, -13 * lsb, 1e-9);
  EXPECT_NEAR(x.pulse_time_s, 2.0013, 1e-12);
  EXPECT_EQ(x.flags, hazard::kSampleValid);
  EXPECT_EQ(s.samples[7].flags & hazard::kSampleValid, 0);  // no return
  // The header's pose: 500 m up, quaternion (0, 1, 0, 0).
  EXPECT_NEAR(s.first_pulse_pose.position_m.z(), 500.0, 1e-9);
  EXPECT_NEAR(std::abs(s.first_pulse_pose.q_ls.x()), 1.0, 1e-9);
  EXPECT_NEAR(s.end_time_s - s.start_time_s, 59 * 1e-4, 1e-12);
}

TEST_F(ScanAssemblerTest, LostBlockLeavesAHoleNotAMadeUpSample) {
  ASSERT_EQ(a.on_header(header(1)), AssemblyEvent::started);
  for (int first = 0; first < kSamples; first += kBlock) {
    if (first == 16) continue;  // samples 16..23 lost
    ASSERT_EQ(a.on_block(block(1, first)), AssemblyEvent::accepted);
  }
  ASSERT_EQ(a.on_end(end_of(1)), AssemblyEvent::completed);
  const CompletedScan& s = a.completed();
  EXPECT_EQ(s.received_samples, kSamples - kBlock);
  EXPECT_FALSE(s.crc_checked);
  EXPECT_EQ(a.counters().scans_partial, 1U);
  EXPECT_EQ(a.counters().samples_missing, kBlock);
  for (const hazard::LidarSample& x : s.samples) {
    const int k = static_cast<int>(std::lround((x.pulse_time_s - 2.0) / 1e-4));
    EXPECT_TRUE(k < 16 || k >= 24) << k;
  }
}

TEST_F(ScanAssemblerTest, DuplicatedAndReorderedBlocksGiveTheSameScan) {
  ASSERT_EQ(a.on_header(header(2)), AssemblyEvent::started);
  for (int first = kSamples - (kSamples % kBlock); first >= 0; first -= kBlock) {
    ASSERT_EQ(a.on_block(block(2, first)), AssemblyEvent::accepted);
  }
  ASSERT_EQ(a.on_block(block(2, 8)), AssemblyEvent::accepted);  // duplicate
  ASSERT_EQ(a.on_end(end_of(2)), AssemblyEvent::completed);
  EXPECT_TRUE(a.completed().crc_ok);
  EXPECT_EQ(a.counters().samples_duplicated, kBlock);
  EXPECT_EQ(a.completed().received_samples, kSamples);
  // Index order regardless of arrival order.
  for (std::size_t i = 1; i < a.completed().samples.size(); ++i) {
    EXPECT_LT(a.completed().samples[i - 1].pulse_time_s, a.completed().samples[i].pulse_time_s);
  }
}

TEST_F(ScanAssemblerTest, CorruptedSampleFailsTheCrc) {
  ASSERT_EQ(a.on_header(header(3)), AssemblyEvent::started);
  for (int first = 0; first < kSamples; first += kBlock) {
    SampleBlock b = block(3, first);
    if (first == 8) b.samples[2].range ^= 1U;
    ASSERT_EQ(a.on_block(b), AssemblyEvent::accepted);
  }
  ASSERT_EQ(a.on_end(end_of(3)), AssemblyEvent::completed);
  EXPECT_TRUE(a.completed().crc_checked);
  EXPECT_FALSE(a.completed().crc_ok);
  EXPECT_EQ(a.counters().scans_crc_mismatch, 1U);
}

TEST_F(ScanAssemblerTest, LostEndIsCompletedByTheNextHeaderOrByTimeout) {
  ASSERT_EQ(a.on_header(header(4)), AssemblyEvent::started);
  ASSERT_EQ(a.on_block(block(4, 0)), AssemblyEvent::accepted);
  ASSERT_EQ(a.on_header(header(5)), AssemblyEvent::started);
  EXPECT_TRUE(a.take_completion_from_header());
  EXPECT_FALSE(a.take_completion_from_header());
  EXPECT_EQ(a.completed().scan_id, 4U);
  EXPECT_EQ(a.completed().received_samples, kBlock);
  EXPECT_FALSE(a.completed().end_received);
  // Scan 5 ends at 2 s + 5.9 ms; with 0.1 s grace, 2.05 s is too early and 2.2 s is not.
  EXPECT_EQ(a.poll(2.05, 0.1), AssemblyEvent::accepted);
  EXPECT_EQ(a.poll(2.2, 0.1), AssemblyEvent::completed);
  EXPECT_EQ(a.completed().scan_id, 5U);
  EXPECT_EQ(a.completed().received_samples, 0);
  EXPECT_EQ(a.counters().scans_end_lost, 2U);
}

TEST_F(ScanAssemblerTest, RepeatedHeaderDoesNotRestartTheScan) {
  ASSERT_EQ(a.on_header(header(6)), AssemblyEvent::started);
  ASSERT_EQ(a.on_block(block(6, 0)), AssemblyEvent::accepted);
  EXPECT_EQ(a.on_header(header(6)), AssemblyEvent::ignored_duplicate);
  EXPECT_FALSE(a.take_completion_from_header());
  for (int first = kBlock; first < kSamples; first += kBlock) {
    ASSERT_EQ(a.on_block(block(6, first)), AssemblyEvent::accepted);
  }
  ASSERT_EQ(a.on_end(end_of(6)), AssemblyEvent::completed);
  EXPECT_TRUE(a.completed().crc_ok);
  EXPECT_EQ(a.counters().headers_duplicated, 1U);
}

TEST_F(ScanAssemblerTest, BadInputIsRejectedAndCounted) {
  EXPECT_EQ(a.on_block(block(1, 0)), AssemblyEvent::ignored_no_scan);
  ScanHeader big = header(1);
  big.lines = 11;  // 110 > capacity 100
  EXPECT_EQ(a.on_header(big), AssemblyEvent::rejected_header);
  ScanHeader bad_q = header(1);
  bad_q.quantization.range_lsb_m = 0.0;
  EXPECT_EQ(a.on_header(bad_q), AssemblyEvent::rejected_header);
  ASSERT_EQ(a.on_header(header(9)), AssemblyEvent::started);
  EXPECT_EQ(a.on_block(block(8, 0)), AssemblyEvent::ignored_other_id);
  SampleBlock past = block(9, 56);
  past.count = 8;  // 56 + 8 > 60
  EXPECT_EQ(a.on_block(past), AssemblyEvent::rejected_block);
  EXPECT_EQ(a.counters().headers_rejected, 2U);
  EXPECT_EQ(a.counters().blocks_rejected, 1U);
  EXPECT_EQ(a.counters().stray_messages, 2U);
  // CAN links carry the low 16 bits of the id.
  ASSERT_EQ(a.on_header(header(0x12345)), AssemblyEvent::started);
  EXPECT_EQ(a.on_block(block(0x2345, 0)), AssemblyEvent::accepted);
}

}  // namespace
}  // namespace lidar_hil::target
