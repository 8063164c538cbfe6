#include "protocols/can_link.hpp"

#include <algorithm>
#include <array>
#include <cmath>

#include "protocols/body_codec.hpp"
#include "protocols/byte_io.hpp"

namespace lidar_hil::protocols {
namespace {

struct IdEntry {
  StreamId stream;
  std::uint32_t data_id;
};
constexpr std::array<IdEntry, 10> kIdPlan{{
    {{Node::kEmulator, MessageKind::kStatus}, 0x010},
    {{Node::kTarget, MessageKind::kStatus}, 0x012},
    {{Node::kTarget, MessageKind::kThrustCommand}, 0x020},
    {{Node::kTarget, MessageKind::kScanRequest}, 0x030},
    {{Node::kTarget, MessageKind::kSiteReport}, 0x040},
    {{Node::kEmulator, MessageKind::kHeartbeat}, 0x050},
    {{Node::kTarget, MessageKind::kHeartbeat}, 0x052},
    {{Node::kEmulator, MessageKind::kNavState}, 0x060},
    {{Node::kEmulator, MessageKind::kScanHeader}, 0x100},
    {{Node::kEmulator, MessageKind::kScanEnd}, 0x110},
}};

constexpr unsigned kCompactBits = 28;
constexpr std::uint64_t kCompactMask = (1ULL << kCompactBits) - 1U;

std::int32_t nominal_code(double fov_rad, std::uint32_t i, std::uint32_t n, double lsb) {
  const double angle = fov_rad * (2.0 * i + 1.0 - n) / (2.0 * n);
  const double code = std::round(angle / lsb);
  if (!(code > -2147483648.0 && code < 2147483647.0)) return 0;
  return static_cast<std::int32_t>(code);
}

std::int32_t sign_extend_4(std::uint64_t v) {
  const auto x = static_cast<std::int32_t>(v & 0xFU);
  return (x & 0x8) != 0 ? x - 16 : x;
}

}  // namespace

std::optional<IsoTpIds> isotp_ids(StreamId s) {
  for (const IdEntry& e : kIdPlan) {
    if (e.stream == s) return IsoTpIds{e.data_id, e.data_id + 1};
  }
  return std::nullopt;
}

std::optional<StreamId> stream_of_isotp_id(std::uint32_t id) {
  for (const IdEntry& e : kIdPlan) {
    if (e.data_id == id) return e.stream;
  }
  return std::nullopt;
}

EncodeStatus encode_canfd_sample_frame(const SampleBlock& block, std::uint8_t sequence,
                                       CanFrame& out) {
  if (block.count == 0 || block.count > kCanFdSamplesPerFrame) return EncodeStatus::kBadField;
  out = CanFrame{};
  out.id = kSampleFrameId;
  out.fd = true;
  out.brs = true;
  out.data[0] = sequence;
  out.data[1] = static_cast<std::uint8_t>(block.count);
  store_be16(&out.data[2], static_cast<std::uint16_t>(block.scan_id & 0xFFFFU));
  store_be32(&out.data[4], block.first_sample_index);
  for (std::size_t i = 0; i < block.count; ++i) {
    store_packed_sample(&out.data[kCanFdSampleHeaderBytes + 8 * i], block.samples[i]);
  }
  out.len = round_up_fd_length(kCanFdSampleHeaderBytes + 8U * block.count);
  return EncodeStatus::kOk;
}

DecodeStatus decode_canfd_sample_frame(const CanFrame& frame, Message& out) {
  if (!frame.fd || frame.extended) return DecodeStatus::kUnexpectedFrame;
  if (frame.id != kSampleFrameId) return DecodeStatus::kUnknownKind;
  if (frame.len > kCanFdMaxData || !is_legal_fd_length(frame.len)) return DecodeStatus::kBadLength;
  if (frame.len < kCanFdSampleHeaderBytes + 8) return DecodeStatus::kTruncated;
  const std::uint8_t count = frame.data[1];
  if (count == 0 || count > kCanFdSamplesPerFrame) return DecodeStatus::kBadLength;
  const std::size_t used = kCanFdSampleHeaderBytes + 8U * count;
  if (frame.len < used) return DecodeStatus::kTruncated;
  if (frame.len != round_up_fd_length(used)) return DecodeStatus::kOversized;
  for (std::size_t i = used; i < frame.len; ++i) {
    if (frame.data[i] != 0) return DecodeStatus::kBadField;
  }
  auto* block = std::get_if<SampleBlock>(&out.body);
  if (block == nullptr) block = &out.body.emplace<SampleBlock>();
  block->scan_id = load_be16(&frame.data[2]);
  block->first_sample_index = load_be32(&frame.data[4]);
  block->count = count;
  for (std::size_t i = 0; i < count; ++i) {
    block->samples[i] = load_packed_sample(&frame.data[kCanFdSampleHeaderBytes + 8 * i]);
  }
  out.source = Node::kEmulator;
  out.sequence = frame.data[0];
  return DecodeStatus::kOk;
}

CompactScanContext CompactScanContext::from(const ScanHeader& h) {
  CompactScanContext c;
  c.scan_id = h.scan_id;
  c.samples_per_line = h.samples_per_line == 0 ? 1 : h.samples_per_line;
  c.lines = h.lines == 0 ? 1 : h.lines;
  c.fov_theta_rad = static_cast<double>(h.fov_theta_nrad) * 1e-9;
  c.fov_phi_rad = static_cast<double>(h.fov_phi_nrad) * 1e-9;
  c.quantization = h.quantization;
  return c;
}

std::int32_t CompactScanContext::nominal_theta_code(std::uint32_t k) const {
  return nominal_code(fov_theta_rad, k % samples_per_line, samples_per_line,
                      quantization.angle_lsb_rad);
}

std::int32_t CompactScanContext::nominal_phi_code(std::uint32_t k) const {
  return nominal_code(fov_phi_rad, (k / samples_per_line) % lines, lines,
                      quantization.angle_lsb_rad);
}

EncodeStatus encode_compact_sample_frame(const CompactScanContext& ctx, std::uint32_t first,
                                         std::span<const SampleCode> samples, CanFrame& out,
                                         unsigned* clamped) {
  if (samples.empty() || samples.size() > kCompactSamplesPerFrame || (first % 2) != 0) {
    return EncodeStatus::kBadField;
  }
  unsigned n_clamped = 0;
  std::uint64_t word = 0;  // 56 bits: sample A in 55..28, B in 27..0
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const SampleCode& s = samples[i];
    const auto k = static_cast<std::uint32_t>(first + i);
    // The fields as carried; each that differs from the code's saturated.
    const SampleCode carried = compact_as_carried(ctx, k, s);
    n_clamped += (carried.range != s.range ? 1U : 0U) + (carried.theta != s.theta ? 1U : 0U) +
                 (carried.phi != s.phi ? 1U : 0U);
    const std::int32_t dt = carried.theta - ctx.nominal_theta_code(k);
    const std::int32_t dp = carried.phi - ctx.nominal_phi_code(k);
    const std::uint64_t c = (static_cast<std::uint64_t>(carried.range) << 11U) |
                            ((static_cast<std::uint64_t>(dt) & 0xFU) << 7U) |
                            ((static_cast<std::uint64_t>(dp) & 0xFU) << 3U) | carried.flags;
    word |= (c & kCompactMask) << (i == 0 ? 28U : 0U);
  }
  out = CanFrame{};
  const std::uint32_t f = (first / 2) % kCompactFrameCountModulus;
  out.id = kSampleFrameId | (f >> 8U);
  out.data[0] = static_cast<std::uint8_t>(f & 0xFFU);
  for (std::size_t b = 0; b < 7; ++b) {
    out.data[1 + b] = static_cast<std::uint8_t>(word >> (48U - 8U * b));
  }
  out.len = samples.size() == 2 ? 8 : 5;
  if (clamped != nullptr) *clamped += n_clamped;
  return EncodeStatus::kOk;
}

SampleCode compact_as_carried(const CompactScanContext& ctx, std::uint32_t k,
                              const SampleCode& sample) {
  const std::int32_t nominal_theta = ctx.nominal_theta_code(k);
  const std::int32_t nominal_phi = ctx.nominal_phi_code(k);
  SampleCode c;
  c.range = std::min(sample.range, kCompactRangeMax);
  c.theta = nominal_theta +
            std::clamp(sample.theta - nominal_theta, kCompactDeviationMin, kCompactDeviationMax);
  c.phi = nominal_phi +
          std::clamp(sample.phi - nominal_phi, kCompactDeviationMin, kCompactDeviationMax);
  c.intensity = 0;
  c.flags = static_cast<std::uint8_t>(sample.flags & kFlagMask);
  return c;
}

void CompactSampleDecoder::start_scan(const CompactScanContext& ctx) {
  ctx_ = ctx;
  started_ = true;
  any_frame_ = false;
  highest_frame_ = 0;
}

DecodeStatus CompactSampleDecoder::decode(const CanFrame& frame, Message& out) {
  if (frame.fd || frame.extended) return DecodeStatus::kUnexpectedFrame;
  if ((frame.id & kSampleFrameIdMask) != kSampleFrameId) return DecodeStatus::kUnknownKind;
  if (!started_) return DecodeStatus::kUnexpectedFrame;  // no ScanHeader yet
  if (frame.len != 8 && frame.len != 5) {
    return frame.len < 5 ? DecodeStatus::kTruncated : DecodeStatus::kBadLength;
  }
  const std::size_t count = frame.len == 8 ? 2 : 1;
  std::uint64_t word = 0;
  for (std::size_t b = 0; b < 7; ++b) word = (word << 8U) | frame.data[1 + b];
  // A 5-byte frame: bytes 1..4 hold one sample and 4 zero bits.
  if (count == 1 && (frame.data[4] & 0x0FU) != 0) return DecodeStatus::kBadField;
  // Unwrap the 12-bit frame count next to the highest one seen.
  constexpr std::uint32_t kMod = kCompactFrameCountModulus;
  const std::uint32_t f12 = ((frame.id & 0xFU) << 8U) | frame.data[0];
  std::uint64_t f = f12;
  if (any_frame_) {
    const std::uint32_t fwd =
        (f12 + kMod - static_cast<std::uint32_t>(highest_frame_ % kMod)) % kMod;
    if (fwd < kMod / 2) {
      f = highest_frame_ + fwd;
    } else {
      const std::uint32_t back = kMod - fwd;
      if (back > highest_frame_) return DecodeStatus::kBadSequence;
      f = highest_frame_ - back;
    }
  }  // else: the first frame seen is taken as f12: frame counts start at the scan start
  const std::uint64_t first = 2 * f;
  if (first + count > ctx_.sample_count()) return DecodeStatus::kBadField;
  if (!any_frame_ || f > highest_frame_) highest_frame_ = f;
  any_frame_ = true;
  auto* block = std::get_if<SampleBlock>(&out.body);
  if (block == nullptr) block = &out.body.emplace<SampleBlock>();
  block->scan_id = ctx_.scan_id;
  block->first_sample_index = static_cast<std::uint32_t>(first);
  block->count = static_cast<std::uint16_t>(count);
  for (std::size_t i = 0; i < count; ++i) {
    const std::uint64_t c = (word >> (i == 0 ? 28U : 0U)) & kCompactMask;
    const auto k = static_cast<std::uint32_t>(first + i);
    SampleCode& s = block->samples[i];
    s.range = static_cast<std::uint32_t>(c >> 11U);
    s.theta = ctx_.nominal_theta_code(k) + sign_extend_4(c >> 7U);
    s.phi = ctx_.nominal_phi_code(k) + sign_extend_4(c >> 3U);
    s.intensity = 0;
    s.flags = static_cast<std::uint8_t>(c & kFlagMask);
  }
  out.source = Node::kEmulator;
  out.sequence = static_cast<std::uint16_t>(f12);
  return DecodeStatus::kOk;
}

}  // namespace lidar_hil::protocols
