#include "protocols/can_link.hpp"

#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "protocols/test_messages.hpp"

namespace lidar_hil::protocols {
namespace {

TEST(CanIdPlan, CommandsWinArbitrationOverStateScanFramingAndSamples) {
  const auto thrust = isotp_ids({Node::kTarget, MessageKind::kThrustCommand});
  const auto fault = isotp_ids({Node::kEmulator, MessageKind::kStatus});
  const auto nav = isotp_ids({Node::kEmulator, MessageKind::kNavState});
  const auto header = isotp_ids({Node::kEmulator, MessageKind::kScanHeader});
  ASSERT_TRUE(thrust && fault && nav && header);
  EXPECT_LT(fault->data, thrust->data);
  EXPECT_LT(thrust->data, nav->data);
  EXPECT_LT(nav->data, header->data);
  EXPECT_LT(header->data, kSampleFrameId);
  EXPECT_EQ(thrust->flow_control, thrust->data + 1);
  EXPECT_FALSE(isotp_ids({Node::kEmulator, MessageKind::kSampleBlock}).has_value());
  EXPECT_FALSE(isotp_ids({Node::kEmulator, MessageKind::kThrustCommand}).has_value());
  // Every identifier is unique and 11-bit, and maps back to its stream.
  std::vector<std::uint32_t> ids{kSampleFrameId};
  for (std::uint8_t k = kMinKind; k <= kMaxKind; ++k) {
    for (const Node n : {Node::kEmulator, Node::kTarget}) {
      const StreamId s{n, static_cast<MessageKind>(k)};
      if (const auto p = isotp_ids(s)) {
        ids.push_back(p->data);
        ids.push_back(p->flow_control);
        EXPECT_EQ(stream_of_isotp_id(p->data), s);
        EXPECT_LE(p->flow_control, 0x7FFU);
      }
    }
  }
  std::sort(ids.begin(), ids.end());
  EXPECT_EQ(std::adjacent_find(ids.begin(), ids.end()), ids.end());
  EXPECT_EQ(ids.size(), 1U + 2U * 10U);
}

TEST(CanFdSampleFrame, BytesOfOneSampleWrittenOutByHand) {
  CanFrame f;
  ASSERT_EQ(encode_canfd_sample_frame(examples::sample_block(1), 0x2A, f), EncodeStatus::kOk);
  EXPECT_TRUE(f.fd);
  EXPECT_TRUE(f.brs);
  EXPECT_EQ(f.id, 0x200U);
  ASSERT_EQ(f.len, 16);  // 8 + 8 bytes, a legal length
  // Sample: range 25000 = 0x061A8 (20 bits), theta = phi = -4950 = 0x1ECAA (17 bits), intensity
  // and flags 0: 0000 0110 0001 1010 1000 | 1 1110 1100 1010 1010 | 1 1110 1100 1010 1010 | 0..
  const std::array<std::uint8_t, 16> expected{0x2A, 0x01, 0x00, 0x07, 0x00, 0x00, 0x00, 0x00,
                                              0x06, 0x1A, 0x8F, 0x65, 0x57, 0xB2, 0xA8, 0x00};
  EXPECT_TRUE(std::equal(expected.begin(), expected.end(), f.data.begin()));
}

TEST(CanFdSampleFrame, RoundTripsAndUsesLegalLengths) {
  const std::array<std::uint8_t, 8> expected_len{0, 16, 24, 32, 48, 48, 64, 64};
  for (std::uint16_t c = 1; c <= 7; ++c) {
    const SampleBlock b = examples::sample_block(c, 70000);
    CanFrame f;
    ASSERT_EQ(encode_canfd_sample_frame(b, static_cast<std::uint8_t>(c), f), EncodeStatus::kOk);
    EXPECT_EQ(f.len, expected_len[c]);
    Message m;
    ASSERT_EQ(decode_canfd_sample_frame(f, m), DecodeStatus::kOk);
    EXPECT_EQ(std::get<SampleBlock>(m.body), b);
    EXPECT_EQ(m.sequence, c);
  }
  CanFrame f;
  EXPECT_EQ(encode_canfd_sample_frame(examples::sample_block(8), 0, f), EncodeStatus::kBadField);
  EXPECT_EQ(encode_canfd_sample_frame(examples::sample_block(0), 0, f), EncodeStatus::kBadField);
}

TEST(CanFdSampleFrame, RejectsBadFrames) {
  CanFrame good;
  ASSERT_EQ(encode_canfd_sample_frame(examples::sample_block(4), 0, good), EncodeStatus::kOk);
  Message m;
  CanFrame f = good;
  f.fd = false;
  EXPECT_EQ(decode_canfd_sample_frame(f, m), DecodeStatus::kUnexpectedFrame);
  f = good;
  f.id = 0x201;
  EXPECT_EQ(decode_canfd_sample_frame(f, m), DecodeStatus::kUnknownKind);
  f = good;
  f.len = 40;  // not a legal FD length
  EXPECT_EQ(decode_canfd_sample_frame(f, m), DecodeStatus::kBadLength);
  f = good;
  f.len = 32;  // 4 samples need 40 bytes
  EXPECT_EQ(decode_canfd_sample_frame(f, m), DecodeStatus::kTruncated);
  f = good;
  f.len = 64;
  EXPECT_EQ(decode_canfd_sample_frame(f, m), DecodeStatus::kOversized);
  f = good;
  f.data[45] = 1;  // padding must be zero
  EXPECT_EQ(decode_canfd_sample_frame(f, m), DecodeStatus::kBadField);
  f = good;
  f.data[1] = 0;
  EXPECT_EQ(decode_canfd_sample_frame(f, m), DecodeStatus::kBadLength);
  f = good;
  f.data[1] = 8;
  EXPECT_EQ(decode_canfd_sample_frame(f, m), DecodeStatus::kBadLength);
}

CompactScanContext table1_context(std::uint16_t n, std::uint16_t m) {
  ScanHeader h = examples::scan_header();
  h.samples_per_line = n;
  h.lines = m;
  return CompactScanContext::from(h);
}

TEST(CompactSampleFrame, NominalAnglesAreTheRasterCentres) {
  // 10 deg over 100 samples at 0.001 deg: theta_i = -4.95 + 0.1 i deg -> code -4950 + 100 i.
  const CompactScanContext ctx = table1_context(100, 100);
  EXPECT_EQ(ctx.nominal_theta_code(0), -4950);
  EXPECT_EQ(ctx.nominal_theta_code(99), 4950);
  EXPECT_EQ(ctx.nominal_theta_code(150), -4950 + 100 * 50);
  EXPECT_EQ(ctx.nominal_phi_code(150), -4950 + 100 * 1);
  EXPECT_EQ(ctx.nominal_phi_code(9999), 4950);
}

TEST(CompactSampleFrame, BytesWrittenOutByHand) {
  const CompactScanContext ctx = table1_context(100, 100);
  // Samples 2 and 3: range 25000 (0b0_0110_0001_1010_1000, 17 bits), deviations theta +1 / -2,
  // phi 0 / +3, flags 1 / 4.
  const std::array<SampleCode, 2> s{
      SampleCode{25000, ctx.nominal_theta_code(2) + 1, ctx.nominal_phi_code(2), 0, 1},
      SampleCode{25001, ctx.nominal_theta_code(3) - 2, ctx.nominal_phi_code(3) + 3, 0, 4}};
  CanFrame f;
  ASSERT_EQ(encode_compact_sample_frame(ctx, 2, s, f), EncodeStatus::kOk);
  ASSERT_EQ(f.len, 8);
  EXPECT_FALSE(f.fd);
  // A = 25000 << 11 | 0001 << 7 | 0000 << 3 | 001 = 0x30D4081
  // B = 25001 << 11 | 1110 << 7 | 0011 << 3 | 100 = 0x30D4F1C
  // word = A << 28 | B = 0x30D4081_30D4F1C
  const std::array<std::uint8_t, 8> expected{0x01, 0x30, 0xD4, 0x08, 0x13, 0x0D, 0x4F, 0x1C};
  EXPECT_TRUE(std::equal(expected.begin(), expected.end(), f.data.begin()));
}

TEST(CompactSampleFrame, AWholeScanRoundTripsWithLossAndAnOddCount) {
  std::mt19937 rng(5);
  std::uniform_int_distribution<std::int32_t> dev(-8, 7);
  std::uniform_int_distribution<std::uint32_t> range(0, kCompactRangeMax);
  for (const auto& [n, m] : {std::pair<std::uint16_t, std::uint16_t>{100, 100}, {3, 3}}) {
    const CompactScanContext ctx = table1_context(n, m);
    std::vector<SampleCode> scan(ctx.sample_count());
    for (std::uint32_t k = 0; k < scan.size(); ++k) {
      scan[k] = SampleCode{range(rng), ctx.nominal_theta_code(k) + dev(rng),
                           ctx.nominal_phi_code(k) + dev(rng), 0, static_cast<std::uint8_t>(k % 8)};
    }
    CompactSampleDecoder dec;
    dec.start_scan(ctx);
    std::vector<int> got(scan.size(), 0);
    for (std::uint32_t k = 0; k < scan.size(); k += 2) {
      const std::size_t c = std::min<std::size_t>(2, scan.size() - k);
      CanFrame f;
      unsigned clamped = 0;
      ASSERT_EQ(encode_compact_sample_frame(ctx, k, std::span(scan.data() + k, c), f, &clamped),
                EncodeStatus::kOk);
      EXPECT_EQ(clamped, 0U);
      EXPECT_EQ(f.len, c == 2 ? 8 : 5);
      if (k / 2 >= 1000 && k / 2 < 3000) continue;  // 2000 frames lost in a row
      Message msg;
      ASSERT_EQ(dec.decode(f, msg), DecodeStatus::kOk);
      const auto& b = std::get<SampleBlock>(msg.body);
      ASSERT_EQ(b.first_sample_index, k);
      for (std::size_t i = 0; i < b.count; ++i) {
        EXPECT_EQ(b.samples[i], scan[k + i]);
        ++got[k + i];
      }
    }
    const auto received = std::count(got.begin(), got.end(), 1);
    EXPECT_EQ(static_cast<std::size_t>(received), n == 100 ? scan.size() - 4000 : scan.size());
  }
}

TEST(CompactSampleFrame, AsCarriedIsWhatTheReceiverExpands) {
  // Codes beyond every compact field (ranges over 17 bits, deviations beyond -8..7, intensity,
  // flag bits): compact_as_carried gives exactly what the decoder expands from the frame.
  std::mt19937 rng(11);
  std::uniform_int_distribution<std::int32_t> dev(-20, 20);
  std::uniform_int_distribution<std::uint32_t> range(0, 2 * kCompactRangeMax);
  std::uniform_int_distribution<std::uint32_t> byte(0, 255);
  const CompactScanContext ctx = table1_context(100, 100);
  CompactSampleDecoder dec;
  dec.start_scan(ctx);
  int saturated = 0;
  for (std::uint32_t k = 0; k < 2000; k += 2) {
    std::array<SampleCode, 2> s{};
    for (std::uint32_t i = 0; i < 2; ++i) {
      s[i] = SampleCode{range(rng), ctx.nominal_theta_code(k + i) + dev(rng),
                        ctx.nominal_phi_code(k + i) + dev(rng),
                        static_cast<std::uint8_t>(byte(rng) & 0x7FU),
                        static_cast<std::uint8_t>(byte(rng))};
    }
    CanFrame f;
    unsigned clamped = 0;
    ASSERT_EQ(encode_compact_sample_frame(ctx, k, s, f, &clamped), EncodeStatus::kOk);
    saturated += clamped > 0 ? 1 : 0;
    Message msg;
    ASSERT_EQ(dec.decode(f, msg), DecodeStatus::kOk);
    const auto& b = std::get<SampleBlock>(msg.body);
    for (std::uint32_t i = 0; i < 2; ++i) {
      EXPECT_EQ(compact_as_carried(ctx, k + i, s[i]), b.samples[i]) << "sample " << k + i;
    }
  }
  EXPECT_GT(saturated, 500);  // most pairs had a field to saturate
  // A code the frame carries whole comes back unchanged, less its intensity.
  const SampleCode whole{1234, ctx.nominal_theta_code(7) - 8, ctx.nominal_phi_code(7) + 7, 99, 5};
  SampleCode expected = whole;
  expected.intensity = 0;
  EXPECT_EQ(compact_as_carried(ctx, 7, whole), expected);
}

TEST(CompactSampleFrame, TheTwelveBitFrameCountSpansIdentifierAndFirstByte) {
  const CompactScanContext ctx = table1_context(100, 100);
  const std::array<SampleCode, 2> s{
      SampleCode{1, ctx.nominal_theta_code(0), ctx.nominal_phi_code(0), 0, 0},
      SampleCode{1, ctx.nominal_theta_code(1), ctx.nominal_phi_code(1), 0, 0}};
  CanFrame f;
  ASSERT_EQ(encode_compact_sample_frame(ctx, 2 * 0x4A7, s, f), EncodeStatus::kOk);
  EXPECT_EQ(f.id, 0x204U);
  EXPECT_EQ(f.data[0], 0xA7);
  // 2046 lost frames are the most a jump can span: frame 200 then 2247 is placed correctly.
  CompactSampleDecoder dec;
  dec.start_scan(ctx);
  Message m;
  ASSERT_EQ(encode_compact_sample_frame(ctx, 2 * 200, s, f), EncodeStatus::kOk);
  ASSERT_EQ(dec.decode(f, m), DecodeStatus::kOk);
  ASSERT_EQ(encode_compact_sample_frame(ctx, 2 * 2247, s, f), EncodeStatus::kOk);
  ASSERT_EQ(dec.decode(f, m), DecodeStatus::kOk);
  EXPECT_EQ(std::get<SampleBlock>(m.body).first_sample_index, 2U * 2247U);
  EXPECT_EQ(m.sequence, 2247U);
  // A frame further behind than the start of the scan is refused.
  CompactSampleDecoder dec2;
  dec2.start_scan(ctx);
  ASSERT_EQ(encode_compact_sample_frame(ctx, 2 * 10, s, f), EncodeStatus::kOk);
  ASSERT_EQ(dec2.decode(f, m), DecodeStatus::kOk);
  ASSERT_EQ(encode_compact_sample_frame(ctx, 2 * 4000, s, f), EncodeStatus::kOk);
  EXPECT_EQ(dec2.decode(f, m), DecodeStatus::kBadSequence);
}

TEST(CompactSampleFrame, OutOfRangeFieldsSaturateAndAreCounted) {
  const CompactScanContext ctx = table1_context(100, 100);
  const std::array<SampleCode, 2> s{
      SampleCode{kCompactRangeMax + 1, ctx.nominal_theta_code(0) + 9, ctx.nominal_phi_code(0) - 9,
                 0, 0},
      SampleCode{5, ctx.nominal_theta_code(1), ctx.nominal_phi_code(1), 0, 0}};
  CanFrame f;
  unsigned clamped = 0;
  ASSERT_EQ(encode_compact_sample_frame(ctx, 0, s, f, &clamped), EncodeStatus::kOk);
  EXPECT_EQ(clamped, 3U);
  CompactSampleDecoder dec;
  dec.start_scan(ctx);
  Message msg;
  ASSERT_EQ(dec.decode(f, msg), DecodeStatus::kOk);
  const auto& b = std::get<SampleBlock>(msg.body);
  EXPECT_EQ(b.samples[0].range, kCompactRangeMax);
  EXPECT_EQ(b.samples[0].theta, ctx.nominal_theta_code(0) + 7);
  EXPECT_EQ(b.samples[0].phi, ctx.nominal_phi_code(0) - 8);
}

TEST(CompactSampleFrame, DecoderRejectsBadFrames) {
  const CompactScanContext ctx = table1_context(3, 3);
  CompactSampleDecoder dec;
  CanFrame f;
  f.id = kSampleFrameId;
  f.len = 8;
  Message msg;
  EXPECT_EQ(dec.decode(f, msg), DecodeStatus::kUnexpectedFrame);  // no scan started
  dec.start_scan(ctx);
  f.len = 6;
  EXPECT_EQ(dec.decode(f, msg), DecodeStatus::kBadLength);
  f.len = 4;
  EXPECT_EQ(dec.decode(f, msg), DecodeStatus::kTruncated);
  f.len = 8;
  f.data[0] = 5;  // samples 10, 11 of a 9-sample scan
  EXPECT_EQ(dec.decode(f, msg), DecodeStatus::kBadField);
  f.data[0] = 4;
  f.len = 5;
  f.data[4] = 0x01;  // the spare nibble of a 5-byte frame
  EXPECT_EQ(dec.decode(f, msg), DecodeStatus::kBadField);
  f.fd = true;
  EXPECT_EQ(dec.decode(f, msg), DecodeStatus::kUnexpectedFrame);
}

}  // namespace
}  // namespace lidar_hil::protocols
