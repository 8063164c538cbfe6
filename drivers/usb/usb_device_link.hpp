// The emulator side of the USB lidar: a Linux FunctionFS function (usb_f_fs) with one
// vendor-class interface, bulk OUT (host to lidar: commands) and bulk IN (lidar to host: sample
// frames), descriptors for full speed (64-byte packets) and high speed (512). Endpoint I/O is
// kernel AIO (io_submit through syscall(), completions signalled on an eventfd) with several
// buffers in flight each way; a service thread handles ep0 events and completions.
//
// The bytes on the bus are the ICD's (docs/protocol.md §7, usb_queues.hpp): a send() payload
// (one LHIL frame from the channel) is one write of exactly those bytes to the IN endpoint, and
// when its length is a multiple of the endpoint's wMaxPacketSize a zero-length write follows it,
// submitted with it: FunctionFS queues a request of length 0, which the device controller sends
// as a zero-length packet (f_fs.c sets no usb_request.zero, so this is the only way to ask for
// one). wMaxPacketSize is the current speed's, read at each ENABLE (FUNCTIONFS_ENDPOINT_DESC).
// OUT reads ask for max_payload_bytes rounded up to whole packets (an AIO read that ends inside a
// packet loses what the host sent beyond it), and each completed one is a received frame of the
// bytes it holds, whatever they are: several frames, part of one, junk (the channel's deframer
// resynchronises); a zero-length one (a zero-length packet) is none.
//
// Endpoint I/O is only possible between the ENABLE and DISABLE events of ep0 (the host has
// configured the device); before ENABLE, and after DISABLE or UNBIND, send() and receive()
// answer peer_closed (receive() first hands out what already arrived).
// Acknowledgement, as on the host side: an IN message is acknowledged when its write, and its
// zero-length packet if it has one, completed (the host controller took every packet). A message in
// flight when the host goes away is kept and written again, in order, after the next ENABLE.
// Back-pressure: OUT reads are submitted only while the receive queue has room for what they
// read, so a slow reader stalls the host (it NAKs) instead of losing data.
#pragma once

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>

#include "drivers/link/link.hpp"
#include "drivers/usb/usb_queues.hpp"

namespace lidar_hil::drivers {

struct UsbDeviceConfig {
  std::string ffs_mount = "/dev/ffs-lidar";  // where the FunctionFS instance is mounted
  // [bytes] the largest send() payload, <= kUsbMaxPayloadBytes; OUT reads are this long, rounded
  // up to whole packets
  std::size_t max_payload_bytes = kUsbDefaultMaxPayloadBytes;
  std::size_t reads_in_flight = 4;  // OUT AIO reads kept submitted, >= 1
  std::size_t write_slots = 8;      // IN messages queued or in flight, >= 1
  std::size_t receive_queue = 64;   // received OUT transfers, >= reads_in_flight
};

struct UsbDeviceStats {
  std::uint64_t acknowledged = 0;  // IN messages whose write completed
  std::uint64_t rewritten = 0;     // IN messages written again after a re-enable
  std::uint64_t enables = 0;
  std::uint64_t disables = 0;  // DISABLE and UNBIND events (host gone or reset)
  bool enabled = false;
  // The bulk endpoints' wMaxPacketSize at the speed of the last ENABLE [bytes] (64 at full speed,
  // 512 at high speed), as FunctionFS reports them.
  std::uint16_t max_packet_in = 0;
  std::uint16_t max_packet_out = 0;
};

class UsbDeviceLink final : public Link {
 public:
  // Writes the descriptors and strings to ep0 and opens the endpoint files. Throws
  // std::system_error naming the file that failed.
  explicit UsbDeviceLink(const UsbDeviceConfig& config);
  ~UsbDeviceLink() override;

  [[nodiscard]] LinkStatus send(const Frame& frame) override;
  [[nodiscard]] LinkStatus receive(std::span<std::uint8_t> buffer, ReceivedFrame& out) override;
  [[nodiscard]] bool wait_readable(std::chrono::nanoseconds timeout) override;
  [[nodiscard]] LinkCounters counters() const override;
  [[nodiscard]] std::size_t max_payload_bytes() const override;
  void close() override;

  [[nodiscard]] UsbDeviceStats stats() const;
  [[nodiscard]] bool wait_enabled(std::chrono::nanoseconds timeout) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace lidar_hil::drivers
