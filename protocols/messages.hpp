// The lidar-hil message set (docs/protocol.md, "Messages"): one set of messages, carried by four
// links (UDP/CCSDS, CAN FD, classic CAN + ISO-TP, USB bulk). These structs hold the values in
// their wire units (integers with a stated LSB), so that an encode/decode round trip is exact
// and the quantization happens once, at the edge (protocols/quantization.hpp).
//
// Flight-side code: plain aggregates, fixed capacity, no heap.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <numbers>
#include <variant>

namespace lidar_hil::protocols {

// The protocol version carried in every message header. A receiver rejects any other version
// with DecodeStatus::kBadVersion.
inline constexpr std::uint8_t kProtocolVersion = 1;

// Who sent a message. The emulator is the lidar and the vehicle; the target is the flight
// computer under test.
enum class Node : std::uint8_t { kEmulator = 0, kTarget = 1 };

// Message kinds; the numbers are on the wire (the low 7 bits of the stream id).
enum class MessageKind : std::uint8_t {
  kScanRequest = 1,    // target -> emulator
  kScanHeader = 2,     // emulator -> target
  kSampleBlock = 3,    // emulator -> target
  kScanEnd = 4,        // emulator -> target
  kNavState = 5,       // emulator -> target
  kThrustCommand = 6,  // target -> emulator
  kSiteReport = 7,     // target -> emulator
  kHeartbeat = 8,      // both directions
  kStatus = 9,         // both directions
};
inline constexpr std::uint8_t kMinKind = 1;
inline constexpr std::uint8_t kMaxKind = 9;
inline constexpr std::size_t kKindCount = 10;  // array size indexed by kind (0 unused)

// A stream is one (sender, kind) pair; each stream has its own sequence counter. On the wire the
// stream id is one byte: bit 7 the sender (0 emulator, 1 target), bits 6..0 the kind.
struct StreamId {
  Node source = Node::kEmulator;
  MessageKind kind = MessageKind::kHeartbeat;
  friend constexpr bool operator==(const StreamId&, const StreamId&) = default;
};
[[nodiscard]] constexpr std::uint8_t stream_byte(StreamId s) {
  return static_cast<std::uint8_t>((static_cast<unsigned>(s.source) << 7U) |
                                   static_cast<unsigned>(s.kind));
}
[[nodiscard]] constexpr bool is_known_kind(std::uint8_t kind) {
  return kind >= kMinKind && kind <= kMaxKind;
}
// The sender a kind must come from, or both for Heartbeat and Status.
[[nodiscard]] constexpr bool kind_allowed_from(MessageKind kind, Node source) {
  switch (kind) {
    case MessageKind::kScanRequest:
    case MessageKind::kThrustCommand:
    case MessageKind::kSiteReport:
      return source == Node::kTarget;
    case MessageKind::kScanHeader:
    case MessageKind::kSampleBlock:
    case MessageKind::kScanEnd:
    case MessageKind::kNavState:
      return source == Node::kEmulator;
    case MessageKind::kHeartbeat:
    case MessageKind::kStatus:
      return true;
  }
  return false;
}
// Index 0..19 of a stream, for per-stream tables: source * kKindCount + kind.
inline constexpr std::size_t kStreamCount = 2 * kKindCount;
[[nodiscard]] constexpr std::size_t stream_index(StreamId s) {
  return static_cast<std::size_t>(s.source) * kKindCount + static_cast<std::size_t>(s.kind);
}

// ---------------------------------------------------------------------------------------------
// Wire units (the LSB of every field; docs/protocol.md "Quantization").
//   time          uint64  1 ns since the start of the run (mission elapsed time)
//   position      int32   1 mm in the landing frame L        (+-2147.483 km)
//   velocity      int32   1 um/s in L                        (+-2147.483 m/s)
//   acceleration  int32   1 um/s^2 in L                      (+-2147.483 m/s^2)
//   quaternion    int32   2^-30 per component (Hamilton, scalar first)
//   mass          uint32  1 g                                (0 .. 4294.967 t)
//   angle (fov)   uint32  1 nrad                             (0 .. 4.29 rad)
//   cost          uint32  1e-6 (dimensionless)               (0 .. 4294.967)
// Sample fields use the per-scan Quantization carried in ScanHeader (range LSB, angle LSB).
// ---------------------------------------------------------------------------------------------

struct Vec3Code {
  std::int32_t x = 0;
  std::int32_t y = 0;
  std::int32_t z = 0;
  friend constexpr bool operator==(const Vec3Code&, const Vec3Code&) = default;
};
struct QuatCode {  // w, x, y, z; LSB 2^-30
  std::int32_t w = 1 << 30;
  std::int32_t x = 0;
  std::int32_t y = 0;
  std::int32_t z = 0;
  friend constexpr bool operator==(const QuatCode&, const QuatCode&) = default;
};

enum class ScanPattern : std::uint8_t { kRaster = 0 };

// The quantization in force for one scan's samples. IEEE binary64 on the wire, so both sides hold
// bit-identical LSBs (an emulator using the encoder resolution as LSB passes encoder counts
// through exactly). Defaults: Table 1 of the paper (range resolution 2 cm, encoders 0.001 deg).
struct SampleQuantization {
  double range_lsb_m = 0.02;                                // [m]
  double angle_lsb_rad = 0.001 * std::numbers::pi / 180.0;  // [rad]
  friend constexpr bool operator==(const SampleQuantization&, const SampleQuantization&) = default;
};

// Target -> emulator: take a scan. (The lidar may also free-run; then no request is sent.)
struct ScanRequest {
  std::uint32_t scan_id = 0;          // requested id; the emulator echoes it in ScanHeader
  std::uint64_t request_time_ns = 0;  // [ns] target time of the request
  Vec3Code vehicle_position_mm;       // [mm] target's navigated position in L
  QuatCode vehicle_attitude;          // q_LB, LSB 2^-30
  Vec3Code landing_site_mm;           // [mm] current landing site in L
  ScanPattern pattern = ScanPattern::kRaster;
  std::uint16_t samples_per_line = 0;  // fast axis (theta) count n
  std::uint16_t lines = 0;             // slow axis (phi) count m
  std::uint32_t fov_theta_nrad = 0;    // [nrad] full field of view across a line
  std::uint32_t fov_phi_nrad = 0;      // [nrad] full field of view from line to line
  friend bool operator==(const ScanRequest&, const ScanRequest&) = default;
};

// Emulator -> target: a scan starts. Sample k of the scan is fired at
// start_time_ns + k * pulse_period_ns, at raster position i = k % samples_per_line (theta),
// j = k / samples_per_line (phi) (docs/conventions.md, "Mirror kinematics").
struct ScanHeader {
  std::uint32_t scan_id = 0;
  std::uint64_t start_time_ns = 0;    // [ns] time of the first pulse
  std::uint32_t pulse_period_ns = 0;  // [ns] time between pulses (100000 at 10 000 samples/s)
  Vec3Code sensor_position_mm;        // [mm] p_S in L at the first pulse
  QuatCode sensor_attitude;           // q_LS at the first pulse, LSB 2^-30
  Vec3Code sensor_velocity_um_s;      // [um/s] sensor velocity in L (to propagate the pose)
  ScanPattern pattern = ScanPattern::kRaster;
  std::uint16_t samples_per_line = 0;  // n
  std::uint16_t lines = 0;             // m
  std::uint32_t fov_theta_nrad = 0;    // [nrad]
  std::uint32_t fov_phi_nrad = 0;      // [nrad]
  SampleQuantization quantization;
  friend bool operator==(const ScanHeader&, const ScanHeader&) = default;
};

// Sample flags (3 bits on the wire).
inline constexpr std::uint8_t kFlagNoReturn = 0x1;        // no echo above threshold; range invalid
inline constexpr std::uint8_t kFlagSaturated = 0x2;       // detector saturated
inline constexpr std::uint8_t kFlagMultipleReturn = 0x4;  // more than one echo; first reported
inline constexpr std::uint8_t kFlagMask = 0x7;

// One lidar sample in wire codes: value = code * LSB of the scan's SampleQuantization.
struct SampleCode {
  std::uint32_t range = 0;     // 20 bits: [0, 2^20 - 1] x range LSB
  std::int32_t theta = 0;      // 17 bits signed: [-2^16, 2^16 - 1] x angle LSB
  std::int32_t phi = 0;        // 17 bits signed
  std::uint8_t intensity = 0;  // 7 bits: [0, 127], 127 = full scale
  std::uint8_t flags = 0;      // kFlag*
  friend constexpr bool operator==(const SampleCode&, const SampleCode&) = default;
};
inline constexpr std::uint32_t kRangeCodeMax = (1U << 20U) - 1U;
inline constexpr std::int32_t kAngleCodeMax = (1 << 16) - 1;
inline constexpr std::int32_t kAngleCodeMin = -(1 << 16);
inline constexpr std::uint8_t kIntensityCodeMax = 127;

// The largest sample block of any link (USB); UDP and CAN FD carry fewer (link headers).
inline constexpr std::size_t kMaxSamplesPerBlock = 252;

// Emulator -> target: consecutive samples of one scan, first_sample_index .. +count-1.
struct SampleBlock {
  std::uint32_t scan_id = 0;  // on CAN links only the low 16 bits travel
  std::uint32_t first_sample_index = 0;
  std::uint16_t count = 0;  // <= kMaxSamplesPerBlock (and the link's capacity)
  std::array<SampleCode, kMaxSamplesPerBlock> samples{};
};
[[nodiscard]] bool operator==(const SampleBlock& a, const SampleBlock& b);

// Emulator -> target: the scan is complete.
struct ScanEnd {
  std::uint32_t scan_id = 0;
  std::uint32_t sample_count = 0;    // samples sent in this scan
  std::uint32_t samples_crc32c = 0;  // CRC-32C over the 8-byte packed samples, in index order
  std::uint64_t end_time_ns = 0;     // [ns] time of the last pulse
  friend bool operator==(const ScanEnd&, const ScanEnd&) = default;
};

// Emulator -> target: the vehicle's navigation state (the emulated navigation filter output).
struct NavState {
  std::uint64_t time_ns = 0;  // [ns]
  Vec3Code position_mm;       // [mm] centre of mass in L
  Vec3Code velocity_um_s;     // [um/s] in L
  QuatCode attitude;          // q_LB, LSB 2^-30
  std::uint32_t mass_g = 0;   // [g]
  friend bool operator==(const NavState&, const NavState&) = default;
};

// Target -> emulator: the guidance command.
struct ThrustCommand {
  std::uint64_t time_ns = 0;    // [ns] time the command takes effect
  Vec3Code acceleration_um_s2;  // [um/s^2] commanded thrust acceleration in L
  bool engine_on = false;
  friend bool operator==(const ThrustCommand&, const ThrustCommand&) = default;
};

// Target -> emulator: the landing site chosen from a scan.
struct SiteReport {
  std::uint64_t time_ns = 0;     // [ns]
  std::uint32_t scan_id = 0;     // scan the decision was made from
  Vec3Code site_mm;              // [mm] site in L
  std::uint32_t cost_micro = 0;  // site cost, LSB 1e-6 (dimensionless; lower is better)
  bool safe = false;             // the site passed every hazard check
  bool retarget = false;         // the site differs from the previous one
  friend bool operator==(const SiteReport&, const SiteReport&) = default;
};

// Both directions: liveness and time transfer (NTP-style: t1 = echo_origin, t2 = echo_receive,
// t3 = transmit, t4 = local receive time; offset = ((t2 - t1) + (t3 - t4)) / 2; see
// heartbeat_time_transfer()).
struct Heartbeat {
  std::uint64_t transmit_time_ns = 0;      // [ns] sender clock at transmission
  std::uint64_t echo_origin_time_ns = 0;   // [ns] transmit time of the peer's last heartbeat
  std::uint64_t echo_receive_time_ns = 0;  // [ns] sender clock when that heartbeat arrived
  std::uint8_t mode = 0;                   // 0 idle, 1 lockstep, 2 real time
  friend bool operator==(const Heartbeat&, const Heartbeat&) = default;
};

enum class Severity : std::uint8_t { kInfo = 0, kWarning = 1, kFault = 2 };

// Status.code values: protocols/status_codes.hpp.

// Both directions: a status or fault report with the sender's receive counters.
struct Status {
  std::uint64_t time_ns = 0;  // [ns]
  Severity severity = Severity::kInfo;
  std::uint16_t code = 0;     // docs/protocol.md "Status codes"
  std::uint32_t detail = 0;   // code-specific (e.g. a count)
  std::uint32_t rx_lost = 0;  // messages lost since start (all streams)
  std::uint32_t rx_bad = 0;   // messages rejected by a decoder since start
  friend bool operator==(const Status&, const Status&) = default;
};

// Clock offset of the peer relative to us and round-trip delay, from a Heartbeat received at our
// time t4 [ns]. offset_ns > 0: the peer's clock is ahead. Valid only when the heartbeat echoes one
// of ours (echo_origin_time_ns != 0).
struct TimeTransfer {
  std::int64_t offset_ns = 0;
  std::int64_t round_trip_ns = 0;
  bool valid = false;
};
[[nodiscard]] constexpr TimeTransfer heartbeat_time_transfer(const Heartbeat& h,
                                                             std::uint64_t t4_ns) {
  TimeTransfer t;
  if (h.echo_origin_time_ns == 0) return t;
  // The peer's times are anyone's bytes: the differences wrap in unsigned arithmetic (defined
  // for any input) and are read back as signed (modulo 2^64, C++20), which is exact wherever the
  // true values fit in 63 bits; a Heartbeat with times beyond that gives a meaningless transfer,
  // never undefined behaviour.
  const std::uint64_t t1 = h.echo_origin_time_ns;
  const std::uint64_t t2 = h.echo_receive_time_ns;
  const std::uint64_t t3 = h.transmit_time_ns;
  const std::uint64_t t4 = t4_ns;
  const auto twice_offset = static_cast<std::int64_t>((t2 - t1) + (t3 - t4));
  t.offset_ns = twice_offset / 2;
  t.round_trip_ns = static_cast<std::int64_t>((t4 - t1) - (t3 - t2));
  t.valid = true;
  return t;
}

// ICD "Heartbeat rules": the clocks are off by more than limit_ns on every split of the round
// trip between the two directions (|offset| - round trip / 2 > limit).
// Any TimeTransfer is compared without overflow (|INT64_MIN| and a negative round trip
// included): |offset| > limit + round trip / 2, the right side within 64 bits for a limit up to
// 2^62 ns.
[[nodiscard]] constexpr bool clock_offset_beyond(const TimeTransfer& t, std::int64_t limit_ns) {
  if (!t.valid) return false;
  const std::uint64_t offset = t.offset_ns < 0 ? 0 - static_cast<std::uint64_t>(t.offset_ns)
                                               : static_cast<std::uint64_t>(t.offset_ns);
  const std::int64_t bound = limit_ns + t.round_trip_ns / 2;
  return bound < 0 || offset > static_cast<std::uint64_t>(bound);
}

// The transmit times of the last 8 Heartbeats a side sent: a peer's Heartbeat echoing one of them
// measures the two clocks (ICD "Heartbeat rules"); one echoing none (the first, or one long gone)
// does not.
class SentHeartbeats {
 public:
  constexpr void add(std::uint64_t transmit_time_ns) {
    ns_[count_++ % ns_.size()] = transmit_time_ns;
  }
  [[nodiscard]] constexpr bool echoed_by(const Heartbeat& h) const {
    const std::size_t known = count_ < ns_.size() ? count_ : ns_.size();
    for (std::size_t i = 0; i < known; ++i) {
      if (h.echo_origin_time_ns != 0 && ns_[i] == h.echo_origin_time_ns) return true;
    }
    return false;
  }

 private:
  std::array<std::uint64_t, 8> ns_{};
  std::size_t count_ = 0;
};

using MessageBody = std::variant<ScanRequest, ScanHeader, SampleBlock, ScanEnd, NavState,
                                 ThrustCommand, SiteReport, Heartbeat, Status>;

// The kind of a body (the variant index + 1 is the kind number).
[[nodiscard]] constexpr MessageKind kind_of(const MessageBody& body) {
  return static_cast<MessageKind>(body.index() + 1);
}

// A message with its envelope: who sent it, its per-stream sequence count (as wide as the link
// carries it: 14 bits on UDP, 16 on USB and ISO-TP, 8 on CAN sample frames).
struct Message {
  Node source = Node::kEmulator;
  std::uint16_t sequence = 0;
  MessageBody body;
  [[nodiscard]] StreamId stream() const { return StreamId{source, kind_of(body)}; }
};

}  // namespace lidar_hil::protocols
