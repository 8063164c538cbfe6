#include "drivers/link/loopback_link.hpp"

#include <algorithm>
#include <condition_variable>
#include <cstring>
#include <mutex>
#include <stdexcept>
#include <string>
#include <vector>

#include "protocols/bus_load.hpp"
#include "protocols/can_frame.hpp"

namespace lidar_hil::drivers {

namespace {

constexpr double kNsPerS = 1.0e9;
constexpr double kBitsPerByte = 8.0;

struct Slot {
  std::uint32_t id = 0;
  std::uint32_t flags = 0;
  std::size_t size = 0;
  std::int64_t deliver_at_ns = 0;  // CLOCK_REALTIME when the frame has left the virtual bus
  std::int64_t queued_at_ns = 0;
};

// One direction: a ring of preallocated slots.
struct Channel {
  std::vector<Slot> slots;
  std::vector<std::uint8_t> bytes;  // slots.size() * max_payload
  std::size_t head = 0;
  std::size_t count = 0;
};

// [s] on the bus for a CAN or CAN FD frame: the protocol's exact bit count of its bytes.
double can_frame_time_s(const LoopbackConfig& config, const Frame& frame) noexcept {
  protocols::CanFrame f;
  f.id = frame.id;
  f.extended = (frame.flags & kFrameExtendedId) != 0;
  f.fd = config.bus == BusModel::can_fd && (frame.flags & kFrameCanFd) != 0;
  f.brs = f.fd && (frame.flags & kFrameBitRateSwitch) != 0;
  // send() refuses longer payloads before timing them; clamp so that any frame gets a time.
  const std::size_t n = std::min(frame.payload.size(),
                                 f.fd ? protocols::kCanFdMaxData : protocols::kClassicCanMaxData);
  std::copy_n(frame.payload.begin(), n, f.data.begin());  // the padding up to len stays zero
  f.len = f.fd ? protocols::round_up_fd_length(n) : static_cast<std::uint8_t>(n);
  return protocols::duration_s(protocols::frame_bits(f), f.brs, config.rates.nominal_bit_rate_bps,
                               config.rates.data_bit_rate_bps);
}

}  // namespace

struct LoopbackLink::Shared {
  LoopbackConfig config;
  std::mutex mutex;
  std::condition_variable readable[2];  // readable[s]: a frame for side s arrived or state changed
  Channel to[2];                        // to[s]: frames travelling to side s
  bool open[2] = {true, true};
  LinkCounters counters[2];
  std::int64_t bus_free_at_ns[2] = {0, 0};  // a shared bus uses [0] for both directions
  LoopbackBusStats bus;

  [[nodiscard]] bool shared_medium() const {
    return config.bus == BusModel::classic_can || config.bus == BusModel::can_fd;
  }
};

std::int64_t loopback_frame_time_ns(const LoopbackConfig& config, const Frame& frame) noexcept {
  double t_s = 0.0;
  switch (config.bus) {
    case BusModel::none:
      return 0;
    case BusModel::classic_can:
    case BusModel::can_fd:
      t_s = can_frame_time_s(config, frame);
      break;
    case BusModel::byte_rate:
      t_s = static_cast<double>(frame.payload.size()) * kBitsPerByte /
            config.rates.nominal_bit_rate_bps;
      break;
  }
  return static_cast<std::int64_t>(t_s * kNsPerS + 0.5);
}

LoopbackPair make_loopback_pair(const LoopbackConfig& config) {
  if (config.capacity < 1) {
    throw std::invalid_argument("LoopbackConfig.capacity must be >= 1, got 0");
  }
  if (config.max_payload_bytes < 1) {
    throw std::invalid_argument("LoopbackConfig.max_payload_bytes must be >= 1, got 0");
  }
  if (config.bus != BusModel::none &&
      !(config.rates.nominal_bit_rate_bps > 0.0 && config.rates.data_bit_rate_bps > 0.0)) {
    throw std::invalid_argument(
        "LoopbackConfig.rates: nominal_bit_rate_bps and data_bit_rate_bps must be > 0 with a bus "
        "model, got " +
        std::to_string(config.rates.nominal_bit_rate_bps) + " and " +
        std::to_string(config.rates.data_bit_rate_bps));
  }
  if (config.bus == BusModel::classic_can && config.max_payload_bytes > 8) {
    throw std::invalid_argument(
        "LoopbackConfig.max_payload_bytes must be <= 8 for classic CAN, got " +
        std::to_string(config.max_payload_bytes));
  }
  if (config.bus == BusModel::can_fd && config.max_payload_bytes > 64) {
    throw std::invalid_argument("LoopbackConfig.max_payload_bytes must be <= 64 for CAN FD, got " +
                                std::to_string(config.max_payload_bytes));
  }
  auto shared = std::make_shared<LoopbackLink::Shared>();
  shared->config = config;
  for (Channel& ch : shared->to) {
    ch.slots.resize(config.capacity);
    ch.bytes.resize(config.capacity * config.max_payload_bytes);
  }
  LoopbackPair pair;
  pair.a = std::make_unique<LoopbackLink>(shared, 0);
  pair.b = std::make_unique<LoopbackLink>(shared, 1);
  return pair;
}

LoopbackLink::LoopbackLink(std::shared_ptr<Shared> shared, int side)
    : shared_(std::move(shared)), side_(side) {}

LoopbackLink::~LoopbackLink() { close(); }

LinkStatus LoopbackLink::send(const Frame& frame) {
  Shared& s = *shared_;
  const int peer = 1 - side_;
  std::lock_guard lock(s.mutex);
  LinkCounters& c = s.counters[side_];
  const LinkStatus check = check_frame(frame, s.config.max_payload_bytes);
  if (check != LinkStatus::ok) {
    ++c.errors;
    return check;
  }
  if (s.config.bus == BusModel::classic_can && (frame.flags & kFrameCanFd) != 0) {
    ++c.errors;
    return LinkStatus::malformed;
  }
  if (!s.open[side_]) {
    return LinkStatus::closed;
  }
  if (!s.open[peer]) {
    return LinkStatus::peer_closed;
  }
  Channel& ch = s.to[peer];
  if (ch.count == ch.slots.size()) {
    ++c.backpressure;
    return LinkStatus::queue_full;
  }
  const std::int64_t now = realtime_now_ns();
  const std::int64_t duration = loopback_frame_time_ns(s.config, frame);
  std::int64_t& bus_free = s.bus_free_at_ns[s.shared_medium() ? 0 : side_];
  const std::int64_t start = std::max(now, bus_free);
  bus_free = start + duration;
  s.bus.busy_ns += duration;
  ++s.bus.frames;

  const std::size_t index = (ch.head + ch.count) % ch.slots.size();
  Slot& slot = ch.slots[index];
  slot.id = frame.id;
  slot.flags = frame.flags;
  slot.size = frame.payload.size();
  slot.deliver_at_ns = bus_free;
  slot.queued_at_ns = now;
  if (!frame.payload.empty()) {
    std::memcpy(ch.bytes.data() + index * s.config.max_payload_bytes, frame.payload.data(),
                frame.payload.size());
  }
  ++ch.count;
  ++c.sent;
  s.readable[peer].notify_all();
  return LinkStatus::ok;
}

LinkStatus LoopbackLink::receive(std::span<std::uint8_t> buffer, ReceivedFrame& out) {
  Shared& s = *shared_;
  std::lock_guard lock(s.mutex);
  LinkCounters& c = s.counters[side_];
  if (!s.open[side_]) {
    return LinkStatus::closed;
  }
  Channel& ch = s.to[side_];
  if (ch.count == 0) {
    return s.open[1 - side_] ? LinkStatus::would_block : LinkStatus::peer_closed;
  }
  Slot& slot = ch.slots[ch.head];
  const std::int64_t now = realtime_now_ns();
  if (slot.deliver_at_ns > now) {
    return LinkStatus::would_block;  // still on the virtual bus
  }
  const std::size_t index = ch.head;
  ch.head = (ch.head + 1) % ch.slots.size();
  --ch.count;
  if (slot.size > buffer.size()) {
    ++c.rejected;
    return LinkStatus::oversized;
  }
  if (slot.size > 0) {
    std::memcpy(buffer.data(), ch.bytes.data() + index * s.config.max_payload_bytes, slot.size);
  }
  out.id = slot.id;
  out.flags = slot.flags;
  out.size = slot.size;
  out.rx_time_ns = std::max(slot.deliver_at_ns, slot.queued_at_ns);
  out.kernel_timestamp = false;
  ++c.received;
  return LinkStatus::ok;
}

bool LoopbackLink::wait_readable(std::chrono::nanoseconds timeout) {
  Shared& s = *shared_;
  std::unique_lock lock(s.mutex);
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    const Channel& ch = s.to[side_];
    if (!s.open[side_] || (ch.count == 0 && !s.open[1 - side_])) {
      return true;  // receive() answers closed / peer_closed at once
    }
    std::chrono::nanoseconds wait_for = deadline - std::chrono::steady_clock::now();
    if (ch.count > 0) {
      const std::int64_t pending = ch.slots[ch.head].deliver_at_ns - realtime_now_ns();
      if (pending <= 0) {
        return true;
      }
      wait_for = std::min(wait_for, std::chrono::nanoseconds(pending));
    }
    if (std::chrono::steady_clock::now() >= deadline) {
      return false;
    }
    s.readable[side_].wait_for(lock, wait_for);
  }
}

LinkCounters LoopbackLink::counters() const {
  std::lock_guard lock(shared_->mutex);
  return shared_->counters[side_];
}

std::size_t LoopbackLink::max_payload_bytes() const { return shared_->config.max_payload_bytes; }

void LoopbackLink::close() {
  Shared& s = *shared_;
  std::lock_guard lock(s.mutex);
  s.open[side_] = false;
  s.readable[0].notify_all();
  s.readable[1].notify_all();
}

LoopbackBusStats LoopbackLink::bus_stats() const {
  std::lock_guard lock(shared_->mutex);
  return shared_->bus;
}

}  // namespace lidar_hil::drivers
