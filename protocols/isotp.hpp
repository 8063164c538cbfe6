// ISO-TP (ISO 15765-2:2016) segmentation and reassembly, normal addressing, on classic CAN
// (TX_DL 8) and CAN FD (TX_DL 12..64), written to interoperate with the Linux kernel's can-isotp
// (net/can/isotp.c) as the independent peer:
//
//   SF  classic  [0x0L] data (L = 1..7)
//       CAN FD   frame > 8 bytes: [0x00][SF_DL] data (SF_DL 8..62); payloads <= 7 use the classic
//                form in a frame of <= 8 bytes, as the kernel does
//   FF  [0x1H][HL] data   FF_DL = H << 8 | HL (8 .. 4095); FF_DL 0 escapes to a 32-bit length
//       in bytes 2..5 (understood on receive, answered with overflow: we hold 4095 bytes)
//   CF  [0x2N] data       N = 1, 2, .., 15, 0, 1, .. ; all CFs but the last are TX_DL long
//   FC  [0x3S][BS][STmin] S: 0 continue, 1 wait, 2 overflow; sent as a CAN FD frame on a CAN FD
//       channel (the kernel's can-isotp in CAN FD mode ignores frames of the other MTU)
// The receiver refuses what the kernel ignores: a FF that does not fill its frame, an FF_DL that
// fits a SF, a 32-bit escape for a length that fits 12 bits, a CF longer than the FF.
//
// Frame padding: with `padding` on, classic frames are padded to 8 bytes with `pad_byte` (the
// kernel's CAN_ISOTP_TX_PADDING, default content 0xCC); CAN FD frames are always padded to the
// next legal length. Timers (N_As, N_Bs, N_Cr, STmin pacing) belong to the driver: the sender
// reports the separation time the peer asked for, the driver waits it and calls abort() on a
// timeout. No heap: the payload lives in a fixed buffer.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <span>

#include "protocols/can_frame.hpp"
#include "protocols/status.hpp"

namespace lidar_hil::protocols {

inline constexpr std::size_t kIsoTpMaxPayload = 4095;

struct IsoTpConfig {
  std::uint32_t tx_id = 0;  // identifier of frames we send (data, or our flow control)
  bool extended_id = false;
  std::uint8_t tx_dl = 8;  // 8 (classic CAN) or a legal CAN FD length 12..64
  bool brs = true;         // CAN FD: switch bit rate in the data phase
  bool padding = true;     // pad classic frames to 8 bytes
  std::uint8_t pad_byte = 0xCC;
  std::uint8_t block_size = 0;       // receiver: BS we grant (0 = no further FC)
  std::uint8_t st_min = 0;           // receiver: STmin we ask for (raw ISO-TP byte)
  std::uint8_t max_wait_frames = 8;  // sender: FC(WAIT) frames tolerated before aborting
};

[[nodiscard]] bool is_valid(const IsoTpConfig& c);
// The separation time [us] an STmin byte asks for (reserved values mean 127 ms).
[[nodiscard]] std::uint32_t st_min_to_us(std::uint8_t st_min);

enum class [[nodiscard]] IsoTpTxStep : std::uint8_t{
    kFrame,            // `frame` holds the next frame to send
    kWaitFlowControl,  // nothing to send until on_flow_control()
    kDone,             // the whole payload was handed out
    kIdle,             // no transfer started
    kAborted,          // the peer refused (overflow), too many waits, a bad FC, or abort()
};

class IsoTpSender {
 public:
  explicit IsoTpSender(const IsoTpConfig& config) : config_(config) {}

  // Starts a transfer; kTooLarge over kIsoTpMaxPayload or if empty, kBadField for a bad config.
  [[nodiscard]] EncodeStatus start(std::span<const std::uint8_t> payload);
  IsoTpTxStep next(CanFrame& frame);
  // Feeds a frame received on the peer's identifier. kUnexpectedFrame if not a FC or not
  // waiting for one; kOversized for FC(overflow) (the transfer is aborted).
  DecodeStatus on_flow_control(const CanFrame& frame);
  // Separation time [us] to wait between consecutive frames (from the last FC).
  [[nodiscard]] std::uint32_t separation_time_us() const { return st_min_to_us(peer_st_min_); }
  void abort() { state_ = State::kAborted; }
  [[nodiscard]] bool busy() const {
    return state_ == State::kFirst || state_ == State::kConsecutive || state_ == State::kWaitFc;
  }

 private:
  enum class State : std::uint8_t { kIdle, kFirst, kConsecutive, kWaitFc, kDone, kAborted };
  void fill(CanFrame& f, std::size_t used) const;

  IsoTpConfig config_;
  State state_ = State::kIdle;
  std::array<std::uint8_t, kIsoTpMaxPayload> buffer_{};
  std::size_t size_ = 0;
  std::size_t offset_ = 0;
  std::uint8_t sn_ = 0;
  std::uint8_t peer_block_size_ = 0;
  std::uint8_t peer_st_min_ = 0;
  std::size_t sent_in_block_ = 0;
  std::uint8_t waits_ = 0;
};

class IsoTpReceiver {
 public:
  explicit IsoTpReceiver(const IsoTpConfig& config) : config_(config) {}

  // Feeds one frame received on the peer's data identifier.
  //   kOk          a whole payload is in payload()
  //   kIncomplete  a transfer is in progress (normal)
  //   any other    the frame was rejected (an in-progress transfer may have been dropped)
  // When `send_fc` comes back true, `fc` holds a flow-control frame to transmit now.
  DecodeStatus on_frame(const CanFrame& frame, CanFrame& fc, bool& send_fc);
  [[nodiscard]] std::span<const std::uint8_t> payload() const { return {buffer_.data(), size_}; }
  // Transfers dropped before completion (a new SF/FF during reception, a bad CF).
  [[nodiscard]] std::uint64_t dropped() const { return dropped_; }
  // A multi-frame transfer is under way (a first frame taken, its consecutive frames awaited).
  [[nodiscard]] bool receiving() const { return receiving_; }
  void reset() { receiving_ = false; }

 private:
  void make_fc(CanFrame& fc, std::uint8_t flow_status) const;

  IsoTpConfig config_;
  std::array<std::uint8_t, kIsoTpMaxPayload> buffer_{};
  std::size_t size_ = 0;
  std::size_t expected_ = 0;
  std::size_t received_ = 0;
  std::size_t rx_dl_ = 8;
  std::uint8_t next_sn_ = 1;
  std::size_t cf_in_block_ = 0;
  bool receiving_ = false;
  std::uint64_t dropped_ = 0;
};

}  // namespace lidar_hil::protocols
