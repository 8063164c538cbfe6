// The two CAN links (docs/protocol.md, "CAN FD" and "Classic CAN"): the identifier plan, the
// dense CAN FD sample frame, and the compact classic-CAN sample frame. Every other message
// travels as an ISO-TP payload (isotp.hpp) holding the envelope (envelope.hpp), on the
// identifier pair of its stream.
//
// Identifier plan (11-bit, lower wins arbitration: faults, then commands, then state, then the
// scan framing, then samples). Each ISO-TP stream has a data identifier (even) and the
// receiver's flow-control identifier (data + 1):
//   0x010 Status (emulator)   0x012 Status (target)     0x020 ThrustCommand   0x030 ScanRequest
//   0x040 SiteReport          0x050 Heartbeat (emulator) 0x052 Heartbeat (target)
//   0x060 NavState            0x100 ScanHeader          0x110 ScanEnd
//   0x200 sample frames (no ISO-TP); classic CAN uses 0x200..0x20F, the low 4 bits extending
//   the frame count
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>

#include "protocols/can_frame.hpp"
#include "protocols/messages.hpp"
#include "protocols/status.hpp"

namespace lidar_hil::protocols {

struct IsoTpIds {
  std::uint32_t data = 0;          // the sender's frames (SF, FF, CF)
  std::uint32_t flow_control = 0;  // the receiver's FC frames
};
inline constexpr std::uint32_t kSampleFrameId = 0x200;

// The ISO-TP identifiers of a stream (nothing for SampleBlock, which has sample frames).
[[nodiscard]] std::optional<IsoTpIds> isotp_ids(StreamId s);
// The stream whose ISO-TP data identifier is `id`.
[[nodiscard]] std::optional<StreamId> stream_of_isotp_id(std::uint32_t id);

// ---- CAN FD sample frame ------------------------------------------------------------------
//   byte 0     sequence count of the sample-frame stream (8 bits)
//   byte 1     sample count c (1..7)
//   bytes 2-3  scan id, low 16 bits
//   bytes 4-7  index of the first sample in the scan
//   bytes 8..  c packed samples (8 bytes each, body_codec.hpp)
// Length: the smallest legal CAN FD length >= 8 + 8c (c = 7 fills 64 bytes), zero-padded.
inline constexpr std::size_t kCanFdSamplesPerFrame = 7;
inline constexpr std::size_t kCanFdSampleHeaderBytes = 8;

// Encodes samples [0, block.count) of `block` (count 1..7) with BRS set.
[[nodiscard]] EncodeStatus encode_canfd_sample_frame(const SampleBlock& block,
                                                     std::uint8_t sequence, CanFrame& out);
// On kOk, out is an emulator SampleBlock message whose scan_id holds the low 16 bits.
[[nodiscard]] DecodeStatus decode_canfd_sample_frame(const CanFrame& frame, Message& out);

// ---- Classic CAN compact sample frame -------------------------------------------------------
// Two samples per 8-byte frame, their index implied by the frame count f within the scan (frame
// f carries samples 2f and 2f + 1), a 12-bit count split over the identifier and byte 0:
//   identifier  0x200 | (f >> 8) & 0xF
//   byte 0      f & 0xFF
//   bytes 1..7  sample 2f in bits 55..28, sample 2f+1 in bits 27..0 (big-endian bit order)
// A scan with an odd sample count ends with a 5-byte frame (one sample, 4 zero bits).
// Compact sample (28 bits): range code (17 bits, the scan's range LSB), theta and phi as signed
// 4-bit deviations (-8..7) from the raster's nominal angle code, flags (3 bits). Intensity is not
// carried (decodes as 0). Codes outside a field saturate; the encoder counts them.
// Nominal angle code of sample k (i = k % n, j = k / n):
//   round(fov_theta * (2i + 1 - n) / (2n) / angle_lsb), likewise phi with j and m.
inline constexpr std::size_t kCompactSamplesPerFrame = 2;
inline constexpr std::uint32_t kCompactFrameCountModulus = 4096;
inline constexpr std::uint32_t kSampleFrameIdMask = 0x7F0;  // classic: 0x200..0x20F
inline constexpr std::uint32_t kCompactRangeMax = (1U << 17U) - 1U;
inline constexpr std::int32_t kCompactDeviationMax = 7;
inline constexpr std::int32_t kCompactDeviationMin = -8;

// What both ends need from the ScanHeader to expand compact samples.
struct CompactScanContext {
  std::uint32_t scan_id = 0;
  std::uint16_t samples_per_line = 1;  // n
  std::uint16_t lines = 1;             // m
  double fov_theta_rad = 0.0;
  double fov_phi_rad = 0.0;
  SampleQuantization quantization;
  [[nodiscard]] static CompactScanContext from(const ScanHeader& h);
  [[nodiscard]] std::int32_t nominal_theta_code(std::uint32_t k) const;
  [[nodiscard]] std::int32_t nominal_phi_code(std::uint32_t k) const;
  [[nodiscard]] std::uint32_t sample_count() const {
    return static_cast<std::uint32_t>(samples_per_line) * lines;
  }
};

// Encodes samples [first, first + count) of a scan (first even, count 1 or 2; the samples are
// those indices). Adds the number of saturated fields to *clamped if given.
[[nodiscard]] EncodeStatus encode_compact_sample_frame(const CompactScanContext& ctx,
                                                       std::uint32_t first,
                                                       std::span<const SampleCode> samples,
                                                       CanFrame& out, unsigned* clamped = nullptr);

// Sample k of a scan as the compact frame carries it, i.e. as the receiver expands it: the range
// and the angle deviations saturated as the encoder saturates them, no intensity, the flags. On
// classic CAN the ScanEnd's CRC covers these codes (the samples "as the link carried them").
[[nodiscard]] SampleCode compact_as_carried(const CompactScanContext& ctx, std::uint32_t k,
                                            const SampleCode& sample);

// Receiver of compact frames for one scan at a time: unwraps the 12-bit frame count (nearest to
// the highest seen, so up to 2046 consecutive lost frames -- 4092 samples -- are placed
// correctly; after more, the next frame reads as behind and is misplaced) and expands the
// samples. The message's sequence holds the 12-bit frame count.
class CompactSampleDecoder {
 public:
  void start_scan(const CompactScanContext& ctx);
  [[nodiscard]] DecodeStatus decode(const CanFrame& frame, Message& out);
  [[nodiscard]] bool scan_started() const { return started_; }
  // The scan's id (valid once started).
  [[nodiscard]] std::uint32_t scan_id() const { return ctx_.scan_id; }
  // Frames of the scan past the highest one decoded (all of them before the first): once the
  // scan is over, the frames lost at its end.
  [[nodiscard]] std::uint64_t frames_after_highest() const {
    const std::uint64_t frames = (std::uint64_t{ctx_.sample_count()} + 1) / 2;
    const std::uint64_t seen = any_frame_ ? highest_frame_ + 1 : 0;
    return frames > seen ? frames - seen : 0;
  }

 private:
  CompactScanContext ctx_;
  bool started_ = false;
  bool any_frame_ = false;
  std::uint64_t highest_frame_ = 0;
};

}  // namespace lidar_hil::protocols
