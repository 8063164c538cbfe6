// Recording and replay of link traffic in two formats other tools read:
//
// - pcap (libpcap's classic file format, nanosecond timestamps, magic 0xa1b23c4d), with
//   LINKTYPE_RAW (101) for UDP links — each datagram wrapped in the IPv4 and UDP headers it had
//   on the wire, so `tshark -d udp.port==N,ccsds` decodes the CCSDS packets — or
//   LINKTYPE_CAN_SOCKETCAN (227) for CAN: the SocketCAN frame header (CAN id big-endian with
//   the extended-frame flag 0x80000000, length, FD flags with CANFD_FDF 0x04 and CANFD_BRS 0x01),
//   16-byte records for classic frames and 72-byte records for CAN FD — or
//   LINKTYPE_USB_LINUX_MMAPPED (220) for USB: each bulk transfer after the 64-byte header Linux's
//   usbmon gives it (what `tcpdump -i usbmon1`, dumpcap and Wireshark capture on a host): an IN
//   transfer (device to host) as its completion ('C') event, an OUT transfer as its submission
//   ('S') event, the transfer's data as on the bus: the ICD's byte stream of LHIL frames
//   (docs/protocol.md §7), one Link::send payload or one received transfer a record.
// - the candump log format of can-utils: "(1700000000.123456) vcan0 123#DEADBEEF", CAN FD as
//   "123##<flags hex digit>DATA", 29-bit ids as 8 hex digits; what `candump -l` writes and
//   `canplayer -I` reads.
//
// Readers take any bytes: a truncated or garbled file ends the read with an error that names
// the file and the record, never a crash.
#pragma once

#include <cstdint>
#include <fstream>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "drivers/link/link.hpp"

namespace lidar_hil::drivers {

inline constexpr std::uint32_t kLinktypeRaw = 101;
inline constexpr std::uint32_t kLinktypeCanSocketcan = 227;
inline constexpr std::uint32_t kLinktypeUsbLinux = 189;         // usbmon, 48-byte header (read)
inline constexpr std::uint32_t kLinktypeUsbLinuxMmapped = 220;  // usbmon, 64-byte header
// usbmon's link types, with and without the mmapped header's last 16 bytes.
[[nodiscard]] constexpr bool carries_usb(std::uint32_t linktype) {
  return linktype == kLinktypeUsbLinux || linktype == kLinktypeUsbLinuxMmapped;
}

// A USB record's CapturedFrame::id: bus << 16 | device address << 8 | endpoint address (bit 7
// set: IN, device to host).
[[nodiscard]] constexpr std::uint32_t usb_capture_id(std::uint32_t bus, std::uint32_t device,
                                                     std::uint32_t endpoint) {
  return bus << 16U | device << 8U | endpoint;
}
[[nodiscard]] constexpr bool usb_capture_in(std::uint32_t id) { return (id & 0x80U) != 0; }

struct CapturedFrame {
  std::int64_t time_ns = 0;  // [ns] CLOCK_REALTIME
  std::uint32_t id = 0;      // CAN: the identifier; USB: usb_capture_id()
  std::uint32_t flags = 0;   // kFrame* bits
  std::vector<std::uint8_t> payload;
  // UDP records: the addresses of the datagram (host byte order).
  std::uint32_t src_ip = 0x7F000001;
  std::uint32_t dst_ip = 0x7F000001;
  std::uint16_t src_port = 0;
  std::uint16_t dst_port = 0;
};

class PcapWriter {
 public:
  // Throws std::runtime_error naming the path.
  PcapWriter(const std::string& path, std::uint32_t linktype);
  // CAN records: id, flags, payload (<= 8 classic, <= 64 FD). UDP records: payload and the
  // addresses. USB records: id (usb_capture_id) and the transfer's bytes, the payload as is
  // (<= 262080 bytes, a record's snap length less its header). Throws std::invalid_argument for
  // a frame the link type cannot hold.
  void write(const CapturedFrame& frame);
  void flush();
  [[nodiscard]] std::uint64_t records() const { return records_; }

 private:
  std::ofstream out_;
  std::string path_;
  std::uint32_t linktype_;
  std::uint64_t records_ = 0;
};

// Reads a whole capture file written by us, tcpdump, dumpcap or Wireshark: classic pcap (either
// byte order, micro- or nanosecond timestamps) or pcapng (dumpcap's and Wireshark's default: every
// section in its byte order, each interface's link type and timestamp resolution, enhanced,
// simple and obsolete packet blocks; other blocks passed over; the interfaces packets are on all
// CAN, all IP or all USB, `linktype` the first one's). Link types: 227 (SocketCAN); for UDP 101
// (raw IP, ours), 1 (Ethernet, with or without an 802.1Q tag: a capture on `lo` or a NIC), 113
// and 276 (Linux cooked v1 and v2: a capture on `any`), records holding anything but an IPv4 UDP
// datagram skipped and counted; for USB 220 and 189 (usbmon, with and without the mmapped
// header's last 16 bytes), the data of every bulk transfer that has some (IN completions, OUT
// submissions) as it is, every other record (control, interrupt, the data-less halves of a
// transfer, a transfer cut short by the capture) skipped and counted; a capture of a whole bus
// keeps other devices' bulk transfers too, each frame's id naming its bus and device (the replay
// takes the device whose transfers carry the protocol, hil_bridge/replay.hpp). A file that ends
// inside its last record or block (what a capture killed while writing leaves) is read up to it, as
// Wireshark does, and says so (cut_short). Throws std::runtime_error naming the path and the
// problem.
struct PcapFile {
  std::uint32_t linktype = 0;
  std::vector<CapturedFrame> frames;
  std::uint64_t skipped = 0;  // records that are no frame of the link (UDP and USB link types)
  bool cut_short = false;     // the file ends inside a record, which is left out
};
[[nodiscard]] PcapFile read_pcap(const std::string& path);
// The same on a file's bytes (`name` for the messages): any bytes give a PcapFile or a
// std::runtime_error, nothing else (fuzzed: tests/fuzz/fuzz_capture.cpp).
[[nodiscard]] PcapFile parse_pcap(std::span<const std::uint8_t> bytes, const std::string& name);

// One candump log line for `frame` on `interface` (no newline).
[[nodiscard]] std::string candump_line(const CapturedFrame& frame, const std::string& interface);
// Parses one candump log line; nullopt when it is not one (the reason in `error`).
[[nodiscard]] std::optional<CapturedFrame> parse_candump_line(const std::string& line,
                                                              std::string* interface,
                                                              std::string* error);
// Reads a candump log file; throws std::runtime_error naming the path and line of a bad line.
[[nodiscard]] std::vector<CapturedFrame> read_candump_log(const std::string& path);

// The ids of a USB recording's transfers (bus 1, device 2; the gadget's endpoints,
// drivers/usb/usb_device_link.cpp: ep1 OUT, ep2 IN).
inline constexpr std::uint32_t kUsbRecordedOutId = usb_capture_id(1, 2, 0x01);
inline constexpr std::uint32_t kUsbRecordedInId = usb_capture_id(1, 2, 0x82);

// A decorator that records what goes through a link: every frame sent and every frame received,
// in the order the calls happened, to a pcap writer and/or a candump log. A sent frame is stamped
// when the send was called (an answer can arrive before the call returns), a received one with
// its arrival (the kernel's time where the link has it); a record never goes back in time: a
// frame that arrived before the record written last, but was read after it, takes that record's
// time (records in the order of the calls, times not decreasing, as tools expect).
class RecordingLink final : public Link {
 public:
  struct Sinks {
    PcapWriter* pcap = nullptr;
    std::ofstream* candump = nullptr;
    std::string interface = "can0";  // name written in the candump log
    // UDP pcap: addresses to put on sent and received datagrams.
    std::uint16_t local_port = 0;
    std::uint16_t peer_port = 0;
    // USB pcap: the recording is on the device's end (the emulated lidar's): what it sends goes
    // IN to the host (kUsbRecordedInId), what it receives came OUT (kUsbRecordedOutId).
    bool usb = false;
  };
  RecordingLink(Link& inner, Sinks sinks) : inner_(inner), sinks_(std::move(sinks)) {}

  [[nodiscard]] LinkStatus send(const Frame& frame) override;
  [[nodiscard]] LinkStatus receive(std::span<std::uint8_t> buffer, ReceivedFrame& out) override;
  [[nodiscard]] bool wait_readable(std::chrono::nanoseconds timeout) override {
    return inner_.wait_readable(timeout);
  }
  [[nodiscard]] LinkCounters counters() const override { return inner_.counters(); }
  [[nodiscard]] std::size_t max_payload_bytes() const override {
    return inner_.max_payload_bytes();
  }
  void close() override { inner_.close(); }
  [[nodiscard]] std::uint64_t records() const { return records_; }  // frames recorded

 private:
  void record(CapturedFrame& f);
  Link& inner_;
  Sinks sinks_;
  std::uint64_t records_ = 0;
  std::int64_t last_time_ns_ = 0;  // [ns] the last record's
};

// Sends recorded frames through `link`: with `keep_timing`, spaced as recorded (the first at
// once); otherwise as fast as back-pressure allows. Returns how many were sent.
std::size_t replay(const std::vector<CapturedFrame>& frames, Link& link, bool keep_timing);

}  // namespace lidar_hil::drivers
