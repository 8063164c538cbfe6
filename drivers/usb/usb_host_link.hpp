// The flight-computer side of the USB lidar: libusb, one vendor-class interface with a bulk IN
// and a bulk OUT endpoint, whose addresses are read from the active configuration descriptor
// (a device controller may renumber them: dummy_hcd turns OUT 0x01 / IN 0x82 into 0x02 / 0x81).
// The bytes on the bus are the ICD's (docs/protocol.md §7, usb_queues.hpp): a send() payload
// (one LHIL frame from the channel) is one bulk OUT transfer of exactly those bytes, submitted
// with LIBUSB_TRANSFER_ADD_ZERO_PACKET when its length is a multiple of the OUT endpoint's
// wMaxPacketSize (usbfs sets URB_ZERO_PACKET: the host controller sends the zero-length packet).
// IN transfers are read max_payload_bytes rounded up to whole packets at a time, and each
// completed one is a received frame of the bytes it holds, whatever they are (several frames,
// part of one, junk: the channel's deframer resynchronises); a device transfer longer than that
// arrives as several frames, a zero-length one (a zero-length packet) as none.
//
// - Asynchronous: `in_flight_in` IN transfers always submitted; up to `out_slots` OUT transfers
//   queued or in flight. An event thread runs libusb's event loop; send() and receive() never
//   block.
// - Back-pressure, not loss: an IN transfer that finds the receive queue full is held
//   and resubmitted only when the application has made room, so the device's writes stall
//   instead of being dropped. send() with every OUT slot busy answers would_block.
// - Acknowledgement: an OUT message is acknowledged when its bulk transfer completed (every
//   packet ACKed by the device's controller, i.e. the device has it). counters().acknowledged.
//   A message not yet acknowledged when the device goes away is kept and sent again, in order,
//   once the device is back; so no message send() took is lost, and none acknowledged is resent.
// - Hotplug: arrival and departure through libusb hotplug where the platform has it, plus a
//   100 ms re-open poll while disconnected. While the device is away send() and receive() answer
//   peer_closed (receive() first hands out what already arrived); disconnects() counts them.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>

#include "drivers/link/link.hpp"
#include "drivers/usb/usb_queues.hpp"

namespace lidar_hil::drivers {

struct UsbHostConfig {
  std::uint16_t vendor_id = 0x1209;  // pid.codes test VID
  std::uint16_t product_id = 0x0001;
  int interface_number = 0;
  // [bytes] the largest send() payload, <= kUsbMaxPayloadBytes; IN transfers are read this long,
  // rounded up to whole packets
  std::size_t max_payload_bytes = kUsbDefaultMaxPayloadBytes;
  std::size_t in_flight_in = 4;                   // IN transfers kept submitted, >= 1
  std::size_t out_slots = 8;                      // OUT messages queued or in flight, >= 1
  std::size_t receive_queue = 64;                 // received IN transfers, >= 1
  std::chrono::milliseconds open_timeout{5'000};  // constructor: wait this long for the device
};

// The bus speed a device enumerated at (the values of libusb_speed).
enum class UsbSpeed : std::uint8_t { unknown = 0, low = 1, full = 2, high = 3, super = 4 };

struct UsbHostStats {
  std::uint64_t acknowledged = 0;   // OUT messages whose transfer completed
  std::uint64_t retransmitted = 0;  // OUT messages sent again after a reconnection
  std::uint64_t disconnects = 0;
  std::uint64_t reconnects = 0;
  bool connected = false;
  // Of the device as last opened: the speed it enumerated at (unknown where libusb cannot tell)
  // and the bulk endpoints' wMaxPacketSize [bytes] in that speed's descriptors (64 at full
  // speed, 512 at high speed).
  UsbSpeed speed = UsbSpeed::unknown;
  std::uint16_t max_packet_in = 0;
  std::uint16_t max_packet_out = 0;
};

class UsbHostLink final : public Link {
 public:
  // Throws std::runtime_error naming the VID:PID when the device does not appear in open_timeout,
  // std::invalid_argument for a bad config field.
  explicit UsbHostLink(const UsbHostConfig& config);
  ~UsbHostLink() override;

  [[nodiscard]] LinkStatus send(const Frame& frame) override;
  [[nodiscard]] LinkStatus receive(std::span<std::uint8_t> buffer, ReceivedFrame& out) override;
  [[nodiscard]] bool wait_readable(std::chrono::nanoseconds timeout) override;
  [[nodiscard]] LinkCounters counters() const override;
  [[nodiscard]] std::size_t max_payload_bytes() const override;
  void close() override;

  [[nodiscard]] UsbHostStats stats() const;
  // Sleeps until the device is connected (true) or `timeout` passes.
  [[nodiscard]] bool wait_connected(std::chrono::nanoseconds timeout) const;
  // OUT messages taken by send() and not yet acknowledged.
  [[nodiscard]] std::size_t unacknowledged() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace lidar_hil::drivers
