// The bookkeeping both USB ends share (usb_host_link, usb_device_link): the bulk-transfer rules,
// ordered send slots and the ring of received transfers. Transport-free: no libusb, no AIO; both
// links hold these under their own mutex.
//
// Bulk transfers (docs/protocol.md §7, "USB bulk": a byte stream of LHIL frames): a Link::send
// payload goes out as one transfer of exactly its bytes, and a transfer ends at a packet shorter
// than the endpoint's wMaxPacketSize. One whose length is a whole number of packets would run on
// into the next, so a zero-length packet follows it (usb_needs_zero_length_packet). A read asks
// for a whole number of packets (usb_read_bytes): a read that ends inside a packet overflows when
// the peer's transfer is longer, where one that ends on a packet boundary completes full and the
// rest of the transfer goes to the next read. Every completed read is one received frame of
// whatever bytes it holds (several LHIL frames, part of one, junk); the channel's deframer
// (protocols/usb_framing.hpp) resynchronises on the stream.
//
// Send slots: a message taken by send() is copied into a free slot and queued with the next
// send() order; the transport submits queued slots oldest first (next_queued). When a transfer
// ends, settle() frees an acknowledged slot, or queues an unacknowledged one again in its place
// in send() order (it goes out again after the reconnection, before anything sent later).
//
// Received transfers: a bounded ring, allocated once; pop() copies the oldest one out before its
// place can be reused, so a push right after a pop (a held transfer going in as soon as there is
// room) never overwrites the one being returned.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <span>
#include <vector>

#include "drivers/link/link.hpp"

namespace lidar_hil::drivers {

// [bytes] the default and the largest payload a USB link sends in one transfer: one LHIL frame
// (docs/protocol.md §7: at most 2048 bytes, a whole number of packets at every speed), and what
// a link configured otherwise may carry.
inline constexpr std::size_t kUsbDefaultMaxPayloadBytes = 2048;
inline constexpr std::size_t kUsbMaxPayloadBytes = 65536;
// The packet-size bits of wMaxPacketSize (USB 2.0 9.6.6: bits 12..11 count extra transactions of
// high-bandwidth endpoints, never set on bulk ones).
inline constexpr std::uint16_t kUsbMaxPacketSizeMask = 0x07FF;
inline constexpr std::uint16_t kUsbLargestBulkPacket = 1024;  // [bytes] SuperSpeed (USB 3.2 9.6.6)

// True when a transfer of `transfer_bytes` must be followed by a zero-length packet on an
// endpoint of `max_packet` [bytes]: it is not empty (an empty transfer is one) and a whole number
// of packets. `max_packet` 0 (not known) answers true for every non-empty transfer: a zero-length
// packet too many ends an empty transfer the receiver passes over, one too few holds a frame back.
[[nodiscard]] bool usb_needs_zero_length_packet(std::size_t transfer_bytes,
                                                std::uint16_t max_packet) noexcept;
// [bytes] the length to read for frames of up to `max_payload` on an endpoint of `max_packet`:
// `max_payload` rounded up to a whole number of packets; with `max_packet` 0 (not known) to a
// multiple of 1024, the largest bulk packet, which every bulk packet size divides.
[[nodiscard]] std::size_t usb_read_bytes(std::size_t max_payload,
                                         std::uint16_t max_packet) noexcept;
// [bytes] a read buffer that holds usb_read_bytes(max_payload, p) for every packet size p.
[[nodiscard]] std::size_t usb_read_capacity(std::size_t max_payload) noexcept;

struct SendSlot {
  std::vector<std::uint8_t> buffer;  // the payload, the transfer's bytes
  std::size_t length = 0;            // [bytes] of the payload in `buffer`
  std::uint64_t order = 0;           // send() order
  enum class State : std::uint8_t { free, queued, in_flight } state = State::free;
  bool resent = false;  // queued again after a transfer that was not acknowledged
};

// Copies `payload` into the first free slot of `slots` (buffers already sized), queued with the
// next send() order. Null when every slot is busy.
template <typename Slot>
[[nodiscard]] Slot* queue_message(std::vector<Slot>& slots, std::span<const std::uint8_t> payload,
                                  std::uint64_t& next_order) {
  for (Slot& s : slots) {
    if (s.state != SendSlot::State::free) continue;
    if (!payload.empty()) std::memcpy(s.buffer.data(), payload.data(), payload.size());
    s.length = payload.size();
    s.order = next_order++;
    s.state = SendSlot::State::queued;
    s.resent = false;
    return &s;
  }
  return nullptr;
}

// The queued slot first in send() order, or null.
template <typename Slot>
[[nodiscard]] Slot* next_queued(std::vector<Slot>& slots) {
  Slot* next = nullptr;
  for (Slot& s : slots) {
    if (s.state == SendSlot::State::queued && (next == nullptr || s.order < next->order)) {
      next = &s;
    }
  }
  return next;
}

// A transfer of `slot` ended. Acknowledged: the slot is free; `acknowledged` counts it and
// `resent` too if it had gone out before. Not acknowledged: queued again, marked resent.
void settle(SendSlot& slot, bool acknowledged_now, std::uint64_t& acknowledged,
            std::uint64_t& resent);

class MessageRing {
 public:
  // Throws std::invalid_argument naming the field when either is 0.
  MessageRing(std::size_t capacity, std::size_t max_message_bytes);

  [[nodiscard]] std::size_t size() const { return count_; }
  [[nodiscard]] std::size_t capacity() const { return slots_.size(); }
  [[nodiscard]] bool empty() const { return count_ == 0; }
  [[nodiscard]] bool full() const { return count_ == slots_.size(); }

  // Copies `message` (a transfer's bytes) in, received at `rx_time_ns` [ns]. False (nothing
  // taken) when the ring is full or the message is larger than max_message_bytes.
  [[nodiscard]] bool push(std::span<const std::uint8_t> message, std::int64_t rx_time_ns);
  // Takes the oldest message: copied into `buffer` (ok), or, larger than `buffer`, discarded
  // (oversized). would_block when empty.
  [[nodiscard]] LinkStatus pop(std::span<std::uint8_t> buffer, ReceivedFrame& out);

 private:
  struct Message {
    std::vector<std::uint8_t> bytes;
    std::size_t size = 0;
    std::int64_t rx_time_ns = 0;
  };
  std::vector<Message> slots_;
  std::size_t head_ = 0;
  std::size_t count_ = 0;
};

}  // namespace lidar_hil::drivers
