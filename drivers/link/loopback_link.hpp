// An in-process link: two ends joined by two bounded queues, thread-safe (one sender and one
// receiver per end at a time, or more behind the mutex). Optionally a bit-rate model: a frame is
// delivered no earlier than the end of its transmission on a virtual bus of the given rate, the
// bus shared by both directions (CAN is a half-duplex bus), so a "1 Mbit/s classic CAN" loopback
// carries no more than that bus could. Without a model frames are delivered at once.
//
// The CAN bit counts are the protocol's (protocols/bus_load.hpp: exact bits of each frame's
// actual bytes, stuffing and CRC included; a CAN FD payload counted at its wire length, 9 bytes
// as 12), so the loopback's bus and the protocol's bus-load arithmetic cannot disagree.
//
// Memory is allocated once, at construction: `capacity` slots of `max_payload_bytes` per
// direction. A full queue answers queue_full (back-pressure, the frame is not taken).
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <utility>

#include "drivers/link/link.hpp"

namespace lidar_hil::drivers {

struct CanBitRates {
  double nominal_bit_rate_bps = 1.0e6;  // [bit/s] arbitration phase
  double data_bit_rate_bps = 1.0e6;     // [bit/s] CAN FD data phase (used only with BRS)
};

enum class BusModel : std::uint8_t {
  none,         // deliver at once
  classic_can,  // exact classic CAN bit count (protocols::frame_bits) at nominal_bit_rate_bps
  can_fd,       // exact CAN FD bit count, data phase at data_bit_rate_bps when BRS is set
  byte_rate,    // full duplex, payload bytes * 8 / nominal_bit_rate_bps per frame (e.g. a serial
                // line)
};

struct LoopbackConfig {
  std::size_t capacity = 1024;           // frames queued per direction, >= 1
  std::size_t max_payload_bytes = 2048;  // [bytes], >= 1
  BusModel bus = BusModel::none;
  CanBitRates rates{};
};

// Time a frame holds the virtual bus under `config`, [ns].
[[nodiscard]] std::int64_t loopback_frame_time_ns(const LoopbackConfig& config,
                                                  const Frame& frame) noexcept;

struct LoopbackBusStats {
  std::int64_t busy_ns = 0;  // [ns] total time frames held the bus
  std::uint64_t frames = 0;
};

class LoopbackLink;

// Both ends of one loopback. Throws std::invalid_argument naming a bad config field.
struct LoopbackPair {
  std::unique_ptr<LoopbackLink> a;
  std::unique_ptr<LoopbackLink> b;
};
[[nodiscard]] LoopbackPair make_loopback_pair(const LoopbackConfig& config);

class LoopbackLink final : public Link {
 public:
  struct Shared;
  LoopbackLink(std::shared_ptr<Shared> shared, int side);
  ~LoopbackLink() override;

  [[nodiscard]] LinkStatus send(const Frame& frame) override;
  [[nodiscard]] LinkStatus receive(std::span<std::uint8_t> buffer, ReceivedFrame& out) override;
  [[nodiscard]] bool wait_readable(std::chrono::nanoseconds timeout) override;
  [[nodiscard]] LinkCounters counters() const override;
  [[nodiscard]] std::size_t max_payload_bytes() const override;
  void close() override;

  // The virtual bus, shared by both ends.
  [[nodiscard]] LoopbackBusStats bus_stats() const;

 private:
  std::shared_ptr<Shared> shared_;
  int side_;
};

}  // namespace lidar_hil::drivers
