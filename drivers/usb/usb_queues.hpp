// The bookkeeping both USB ends share (usb_host_link, usb_device_link): ordered send slots and
// the ring of received messages. Transport-free: no libusb, no AIO; both links hold these under
// their own mutex.
//
// Send slots: a message taken by send() is framed into a free slot and queued with the next
// send() order; the transport submits queued slots oldest first (next_queued). When a transfer
// ends, settle() frees an acknowledged slot, or queues an unacknowledged one again in its place
// in send() order (it goes out again after the reconnection, before anything sent later).
//
// Received messages: a bounded ring, allocated once; pop() copies the oldest message out before
// its place can be reused, so a push right after a pop (a held transfer's message going in as
// soon as there is room) never overwrites the message being returned.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "drivers/link/link.hpp"
#include "drivers/usb/usb_framing.hpp"

namespace lidar_hil::drivers {

struct SendSlot {
  std::vector<std::uint8_t> buffer;  // the framed message (usb_framing.hpp)
  std::size_t length = 0;            // [bytes] framed length in `buffer`
  std::uint64_t order = 0;           // send() order
  enum class State : std::uint8_t { free, queued, in_flight } state = State::free;
  bool resent = false;  // queued again after a transfer that was not acknowledged
};

// Frames `payload` into the first free slot of `slots` (buffers already sized), queued with
// the next send() order. Null when every slot is busy.
template <typename Slot>
[[nodiscard]] Slot* queue_message(std::vector<Slot>& slots, std::span<const std::uint8_t> payload,
                                  std::uint64_t& next_order) {
  for (Slot& s : slots) {
    if (s.state != SendSlot::State::free) continue;
    s.length = usb_frame(payload, s.buffer);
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

  // Copies `message` in, received at `rx_time_ns` [ns]. False (nothing taken) when the ring is
  // full or the message is larger than max_message_bytes.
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
