#include "drivers/usb/usb_queues.hpp"

#include <cstring>
#include <stdexcept>

namespace lidar_hil::drivers {

bool usb_needs_zero_length_packet(std::size_t transfer_bytes, std::uint16_t max_packet) noexcept {
  const std::size_t packet = max_packet & kUsbMaxPacketSizeMask;
  return transfer_bytes > 0 && (packet == 0 || transfer_bytes % packet == 0);
}

std::size_t usb_read_bytes(std::size_t max_payload, std::uint16_t max_packet) noexcept {
  std::size_t packet = max_packet & kUsbMaxPacketSizeMask;
  if (packet == 0) packet = kUsbLargestBulkPacket;
  return (max_payload + packet - 1) / packet * packet;
}

std::size_t usb_read_capacity(std::size_t max_payload) noexcept {
  return max_payload + kUsbMaxPacketSizeMask - 1;
}

void settle(SendSlot& slot, bool acknowledged_now, std::uint64_t& acknowledged,
            std::uint64_t& resent) {
  if (acknowledged_now) {
    slot.state = SendSlot::State::free;
    ++acknowledged;
    if (slot.resent) ++resent;
    slot.resent = false;
  } else {
    slot.state = SendSlot::State::queued;
    slot.resent = true;
  }
}

MessageRing::MessageRing(std::size_t capacity, std::size_t max_message_bytes) {
  if (capacity == 0) throw std::invalid_argument("MessageRing capacity must be >= 1, got 0");
  if (max_message_bytes == 0) {
    throw std::invalid_argument("MessageRing max_message_bytes must be >= 1, got 0");
  }
  slots_.resize(capacity);
  for (Message& m : slots_) m.bytes.resize(max_message_bytes);
}

bool MessageRing::push(std::span<const std::uint8_t> message, std::int64_t rx_time_ns) {
  if (full()) return false;
  Message& m = slots_[(head_ + count_) % slots_.size()];
  if (message.size() > m.bytes.size()) return false;
  if (!message.empty()) std::memcpy(m.bytes.data(), message.data(), message.size());
  m.size = message.size();
  m.rx_time_ns = rx_time_ns;
  ++count_;
  return true;
}

LinkStatus MessageRing::pop(std::span<std::uint8_t> buffer, ReceivedFrame& out) {
  if (empty()) return LinkStatus::would_block;
  const Message& m = slots_[head_];
  head_ = (head_ + 1) % slots_.size();
  --count_;
  if (m.size > buffer.size()) return LinkStatus::oversized;
  if (m.size > 0) std::memcpy(buffer.data(), m.bytes.data(), m.size);
  out = ReceivedFrame{0, 0, m.size, m.rx_time_ns, false};
  return LinkStatus::ok;
}

}  // namespace lidar_hil::drivers
