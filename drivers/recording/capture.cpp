#include "drivers/recording/capture.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <functional>
#include <limits>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <thread>

namespace lidar_hil::drivers {

namespace {

constexpr std::uint32_t kMagicNs = 0xA1B23C4D;
constexpr std::uint32_t kMagicUs = 0xA1B2C3D4;
constexpr std::uint32_t kSnapLen = 262144;  // tcpdump's default: a USB transfer of 64 KiB fits
constexpr std::size_t kMaxIpv4Bytes = 65535;
constexpr std::uint32_t kCanEffFlag = 0x80000000U;
constexpr std::uint8_t kCanFdBrs = 0x01;
constexpr std::uint8_t kCanFdFdf = 0x04;
constexpr std::size_t kCanRecordBytes = 16;
constexpr std::size_t kCanFdRecordBytes = 72;
constexpr std::size_t kIpv4HeaderBytes = 20;
constexpr std::size_t kUdpHeaderBytes = 8;
constexpr std::int64_t kNsPerS = 1'000'000'000;
constexpr std::size_t kMaxCanFdData = 64;
constexpr std::uint32_t kLinktypeEthernet = 1;
constexpr std::uint32_t kLinktypeLinuxSll = 113;
constexpr std::uint32_t kLinktypeLinuxSll2 = 276;
constexpr std::uint16_t kEthertypeIpv4 = 0x0800;
constexpr std::uint16_t kEthertypeVlan = 0x8100;

bool carries_ip(std::uint32_t linktype) {
  return linktype == kLinktypeRaw || linktype == kLinktypeEthernet ||
         linktype == kLinktypeLinuxSll || linktype == kLinktypeLinuxSll2;
}

// usbmon's record header (Documentation/usb/usbmon.rst, "raw binary format"), in the byte order
// of the host that captured it: the 48 bytes of LINKTYPE_USB_LINUX, 16 more in the mmapped one.
constexpr std::size_t kUsbmonHeaderBytes = 48;
constexpr std::size_t kUsbmonMmappedHeaderBytes = 64;
constexpr std::uint8_t kUsbmonSubmit = 'S';
constexpr std::uint8_t kUsbmonComplete = 'C';
constexpr std::uint8_t kUsbTransferBulk = 3;
constexpr std::uint8_t kUsbmonNoSetup = '-';
constexpr std::int32_t kUsbmonInProgress = -115;  // -EINPROGRESS: a submission's status
// [bytes] the longest transfer a record holds, its header and data within kSnapLen
constexpr std::size_t kMaxUsbTransferBytes = kSnapLen - kUsbmonMmappedHeaderBytes;

std::uint16_t be16(const std::uint8_t* p) { return static_cast<std::uint16_t>(p[0] << 8 | p[1]); }
std::uint32_t be32(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(be16(p)) << 16 | be16(p + 2);
}

// Where the IPv4 packet starts in a record of `linktype` (Ethernet with an optional 802.1Q tag,
// Linux cooked v1 and v2, raw IP); false when the record holds no IPv4 packet.
bool ip_packet_at(std::uint32_t linktype, const std::uint8_t* r, std::size_t n, std::size_t& at) {
  std::size_t type_at = 0;
  switch (linktype) {
    case kLinktypeRaw:
      at = 0;
      return true;
    case kLinktypeEthernet:
      if (n < 14) return false;
      type_at = 12;
      at = 14;
      if (be16(r + 12) == kEthertypeVlan) {
        if (n < 18) return false;
        type_at = 16;
        at = 18;
      }
      break;
    case kLinktypeLinuxSll:
      type_at = 14;
      at = 16;
      break;
    case kLinktypeLinuxSll2:
      type_at = 0;
      at = 20;
      break;
    default:
      return false;
  }
  return n >= at && be16(r + type_at) == kEthertypeIpv4;
}

void put32(std::vector<std::uint8_t>& v, std::uint32_t x) {  // little endian (our file order)
  for (int i = 0; i < 4; ++i) v.push_back(static_cast<std::uint8_t>(x >> (8 * i)));
}
void put16(std::vector<std::uint8_t>& v, std::uint16_t x) {
  v.push_back(static_cast<std::uint8_t>(x));
  v.push_back(static_cast<std::uint8_t>(x >> 8));
}
void put_be16(std::vector<std::uint8_t>& v, std::uint16_t x) {
  v.push_back(static_cast<std::uint8_t>(x >> 8));
  v.push_back(static_cast<std::uint8_t>(x));
}
void put_be32(std::vector<std::uint8_t>& v, std::uint32_t x) {
  for (int i = 3; i >= 0; --i) v.push_back(static_cast<std::uint8_t>(x >> (8 * i)));
}
std::uint16_t ipv4_checksum(const std::uint8_t* h) {
  std::uint32_t sum = 0;
  for (std::size_t i = 0; i < kIpv4HeaderBytes; i += 2)
    sum += static_cast<std::uint32_t>(h[i] << 8 | h[i + 1]);
  while ((sum >> 16) != 0) sum = (sum & 0xFFFFU) + (sum >> 16);
  return static_cast<std::uint16_t>(~sum);
}

}  // namespace

PcapWriter::PcapWriter(const std::string& path, std::uint32_t linktype)
    : out_(path, std::ios::binary | std::ios::trunc), path_(path), linktype_(linktype) {
  if (linktype != kLinktypeRaw && linktype != kLinktypeCanSocketcan &&
      linktype != kLinktypeUsbLinuxMmapped) {
    throw std::invalid_argument(
        "PcapWriter: link type must be 101 (raw IPv4), 227 (SocketCAN) or 220 (usbmon), got " +
        std::to_string(linktype));
  }
  if (!out_) throw std::runtime_error("PcapWriter: cannot create " + path);
  std::vector<std::uint8_t> h;
  put32(h, kMagicNs);
  put16(h, 2);  // version 2.4
  put16(h, 4);
  put32(h, 0);  // thiszone
  put32(h, 0);  // sigfigs
  put32(h, kSnapLen);
  put32(h, linktype);
  out_.write(reinterpret_cast<const char*>(h.data()), static_cast<std::streamsize>(h.size()));
  if (!out_) throw std::runtime_error("PcapWriter: cannot write " + path);
}

void PcapWriter::write(const CapturedFrame& f) {
  std::vector<std::uint8_t> rec;
  if (linktype_ == kLinktypeCanSocketcan) {
    const bool fd = (f.flags & kFrameCanFd) != 0;
    if (f.payload.size() > (fd ? kMaxCanFdData : 8U)) {
      throw std::invalid_argument("PcapWriter: CAN payload of " + std::to_string(f.payload.size()) +
                                  " bytes");
    }
    put_be32(rec, f.id | ((f.flags & kFrameExtendedId) != 0 ? kCanEffFlag : 0U));
    rec.push_back(static_cast<std::uint8_t>(f.payload.size()));
    rec.push_back(fd ? static_cast<std::uint8_t>(
                           kCanFdFdf | ((f.flags & kFrameBitRateSwitch) != 0 ? kCanFdBrs : 0))
                     : std::uint8_t{0});
    rec.push_back(0);
    rec.push_back(0);
    rec.insert(rec.end(), f.payload.begin(), f.payload.end());
    rec.resize(fd ? kCanFdRecordBytes : kCanRecordBytes, 0);
  } else if (linktype_ == kLinktypeUsbLinuxMmapped) {
    if (f.payload.size() > kMaxUsbTransferBytes) {
      throw std::invalid_argument(
          "PcapWriter: USB transfer of " + std::to_string(f.payload.size()) +
          " bytes, more than a record holds (" + std::to_string(kMaxUsbTransferBytes) + ")");
    }
    const bool in = usb_capture_in(f.id);
    const auto len = static_cast<std::uint32_t>(f.payload.size());
    put32(rec, static_cast<std::uint32_t>(records_));  // the URB's tag (64 bits)
    put32(rec, 0);
    rec.push_back(in ? kUsbmonComplete : kUsbmonSubmit);  // the half carrying the data
    rec.push_back(kUsbTransferBulk);
    rec.push_back(static_cast<std::uint8_t>(f.id));        // endpoint
    rec.push_back(static_cast<std::uint8_t>(f.id >> 8U));  // device
    put16(rec, static_cast<std::uint16_t>(f.id >> 16U));   // bus
    rec.push_back(kUsbmonNoSetup);
    rec.push_back(0);                                             // data present
    put32(rec, static_cast<std::uint32_t>(f.time_ns / kNsPerS));  // seconds (64 bits)
    put32(rec, 0);
    put32(rec, static_cast<std::uint32_t>(f.time_ns % kNsPerS / 1000));  // microseconds
    put32(rec, static_cast<std::uint32_t>(in ? 0 : kUsbmonInProgress));  // status
    put32(rec, len);                                                     // URB length
    put32(rec, len);                                                     // captured
    rec.resize(kUsbmonMmappedHeaderBytes, 0);  // setup, interval, start frame, flags, descriptors
    rec.insert(rec.end(), f.payload.begin(), f.payload.end());  // the transfer's bytes as they are
  } else {
    const std::size_t total = kIpv4HeaderBytes + kUdpHeaderBytes + f.payload.size();
    if (total > kMaxIpv4Bytes)
      throw std::invalid_argument("PcapWriter: datagram too large for IPv4");
    rec.push_back(0x45);  // IPv4, 5-word header
    rec.push_back(0);
    put_be16(rec, static_cast<std::uint16_t>(total));
    put_be16(rec, static_cast<std::uint16_t>(records_));  // identification
    put_be16(rec, 0x4000);                                // don't fragment
    rec.push_back(64);                                    // TTL
    rec.push_back(17);                                    // UDP
    put_be16(rec, 0);                                     // checksum, below
    put_be32(rec, f.src_ip);
    put_be32(rec, f.dst_ip);
    const std::uint16_t sum = ipv4_checksum(rec.data());
    rec[10] = static_cast<std::uint8_t>(sum >> 8);
    rec[11] = static_cast<std::uint8_t>(sum);
    put_be16(rec, f.src_port);
    put_be16(rec, f.dst_port);
    put_be16(rec, static_cast<std::uint16_t>(kUdpHeaderBytes + f.payload.size()));
    put_be16(rec, 0);  // no UDP checksum (allowed over IPv4)
    rec.insert(rec.end(), f.payload.begin(), f.payload.end());
  }
  std::vector<std::uint8_t> h;
  put32(h, static_cast<std::uint32_t>(f.time_ns / kNsPerS));
  put32(h, static_cast<std::uint32_t>(f.time_ns % kNsPerS));
  put32(h, static_cast<std::uint32_t>(rec.size()));
  put32(h, static_cast<std::uint32_t>(rec.size()));
  out_.write(reinterpret_cast<const char*>(h.data()), static_cast<std::streamsize>(h.size()));
  out_.write(reinterpret_cast<const char*>(rec.data()), static_cast<std::streamsize>(rec.size()));
  if (!out_) throw std::runtime_error("PcapWriter: cannot write " + path_);
  ++records_;
}

void PcapWriter::flush() { out_.flush(); }

namespace {

constexpr std::uint32_t kPcapngSectionHeader = 0x0A0D0D0A;
constexpr std::uint32_t kPcapngByteOrder = 0x1A2B3C4D;
constexpr std::uint32_t kPcapngInterface = 1;
constexpr std::uint32_t kPcapngObsoletePacket = 2;
constexpr std::uint32_t kPcapngSimplePacket = 3;
constexpr std::uint32_t kPcapngEnhancedPacket = 6;
constexpr std::uint16_t kPcapngOptionEnd = 0;
constexpr std::uint16_t kPcapngOptionTsresol = 9;

const char* const kLinktypesRead =
    "1 Ethernet, 101 raw IP, 113 and 276 Linux cooked, 227 SocketCAN, 189 and 220 usbmon";

using Fail = std::function<void(const std::string&)>;

// A file's fields in its byte order.
struct FileBytes {
  std::span<const std::uint8_t> bytes;
  bool swap = false;
  [[nodiscard]] std::uint32_t u32(std::size_t at) const {
    std::uint32_t v = 0;
    std::memcpy(&v, bytes.data() + at, 4);
    return swap ? __builtin_bswap32(v) : v;
  }
  [[nodiscard]] std::uint16_t u16(std::size_t at) const {
    std::uint16_t v = 0;
    std::memcpy(&v, bytes.data() + at, 2);
    return swap ? __builtin_bswap16(v) : v;
  }
};

// Record `index`'s bytes as a frame stamped time_ns, or skipped and counted: the part of
// read_pcap the classic and the pcapng formats share.
void add_record(PcapFile& file, const Fail& fail, std::uint32_t linktype, const FileBytes& order,
                std::int64_t time_ns, const std::uint8_t* r, std::size_t incl, std::size_t index) {
  const auto bad = [&](const std::string& why) {
    fail("record " + std::to_string(index) + ": " + why);
  };
  CapturedFrame f;
  f.time_ns = time_ns;
  if (linktype == kLinktypeCanSocketcan) {
    if (incl < 8) bad("CAN record of " + std::to_string(incl) + " bytes");
    const std::uint32_t id = be32(r);
    const std::size_t len = r[4];
    const bool fd = (r[5] & kCanFdFdf) != 0 || incl == kCanFdRecordBytes;
    if (len > (fd ? kMaxCanFdData : 8U) || 8 + len > incl) bad("bad length");
    f.id = id & ((id & kCanEffFlag) != 0 ? 0x1FFFFFFFU : 0x7FFU);
    f.flags = ((id & kCanEffFlag) != 0 ? kFrameExtendedId : 0U) | (fd ? kFrameCanFd : 0U) |
              (fd && (r[5] & kCanFdBrs) != 0 ? kFrameBitRateSwitch : 0U);
    f.payload.assign(r + 8, r + 8 + len);
  } else if (carries_usb(linktype)) {
    const std::size_t header =
        linktype == kLinktypeUsbLinuxMmapped ? kUsbmonMmappedHeaderBytes : kUsbmonHeaderBytes;
    if (incl < header) bad("usbmon record of " + std::to_string(incl) + " bytes");
    const FileBytes h{std::span(r, incl), order.swap};
    const std::uint8_t event = r[8];
    const std::uint8_t endpoint = r[10];
    const std::size_t urb_length = h.u32(32);
    const std::size_t captured = h.u32(36);
    if (captured > incl - header) bad("usbmon data past the record");
    // The half of a bulk transfer with its data: an IN one's completion, an OUT one's
    // submission; and the whole of it (a capture may cut a transfer short). Its bytes as they
    // are: the ICD's byte stream, or another device's traffic, which only a decoder tells apart
    // (hil_bridge/replay.hpp keeps the device whose transfers carry the protocol's frames).
    const bool in = (endpoint & 0x80U) != 0;
    if (r[9] != kUsbTransferBulk || r[15] != 0 || captured == 0 || captured != urb_length ||
        event != (in ? kUsbmonComplete : kUsbmonSubmit)) {
      ++file.skipped;
      return;
    }
    f.id = usb_capture_id(h.u16(12), r[11], endpoint);
    f.payload.assign(r + header, r + header + captured);
  } else {
    // Past the link layer to the IP packet; anything but an IPv4 UDP datagram (ARP, IPv6,
    // TCP, ICMP in a capture of a whole interface) is skipped and counted.
    std::size_t ip_at = 0;
    const bool ipv4 = ip_packet_at(linktype, r, incl, ip_at);
    const std::uint8_t* ip = r + ip_at;
    const std::size_t n = incl - ip_at;
    if (!ipv4 || n < kIpv4HeaderBytes + kUdpHeaderBytes || (ip[0] >> 4) != 4 || ip[9] != 17) {
      ++file.skipped;
      return;
    }
    const std::size_t ihl = static_cast<std::size_t>(ip[0] & 0xF) * 4;
    if (ihl < kIpv4HeaderBytes || n < ihl + kUdpHeaderBytes) bad("bad IPv4 header");
    f.src_ip = be32(ip + 12);
    f.dst_ip = be32(ip + 16);
    const std::uint8_t* u = ip + ihl;
    f.src_port = be16(u);
    f.dst_port = be16(u + 2);
    const std::size_t udp_len = be16(u + 4);
    if (udp_len < kUdpHeaderBytes || ihl + udp_len > n) bad("bad UDP length");
    f.payload.assign(u + kUdpHeaderBytes, u + udp_len);
  }
  file.frames.push_back(std::move(f));
}

bool readable_linktype(std::uint32_t linktype) {
  return linktype == kLinktypeCanSocketcan || carries_ip(linktype) || carries_usb(linktype);
}

// CAN, IP or USB: the link types one file's interfaces may mix.
int link_family(std::uint32_t linktype) {
  return linktype == kLinktypeCanSocketcan ? 0 : carries_ip(linktype) ? 1 : 2;
}

// A pcapng file (the format dumpcap and Wireshark write by default): its sections (either byte
// order each), their interfaces (link type, timestamp resolution) and packets (enhanced, simple
// and the obsolete packet block); other blocks are passed over. Every interface a packet is on
// must be of a readable link type, and all of them CAN or all IP.
void read_pcapng(std::span<const std::uint8_t> bytes, PcapFile& file, const Fail& fail) {
  struct Interface {
    std::uint32_t linktype = 0;
    std::uint32_t snaplen = 0;
    bool decimal = true;  // ticks of 10^-exponent s, else of 2^-exponent s
    int exponent = 6;
  };
  std::vector<Interface> interfaces;
  FileBytes fields{bytes};
  bool have_linktype = false;
  std::size_t at = 0;
  std::size_t block = 0;
  std::size_t index = 0;  // packets
  const auto where = [&] { return "pcapng block " + std::to_string(block) + ": "; };
  // A packet's time in ns since 1970; past the int64 ns range (the year 2262) the file is bad.
  const auto to_ns = [&](const Interface& in, std::uint64_t ticks) -> std::int64_t {
    constexpr auto kMax = static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max());
    const auto too_late = [&] { fail(where() + "a timestamp past the year 2262"); };
    if (in.decimal) {
      if (in.exponent <= 9) {
        std::uint64_t scale = 1;
        for (int e = in.exponent; e < 9; ++e) scale *= 10;
        if (ticks > kMax / scale) too_late();
        return static_cast<std::int64_t>(ticks * scale);
      }
      std::uint64_t div = 1;
      for (int e = 9; e < in.exponent; ++e) div *= 10;
      return static_cast<std::int64_t>(ticks / div);  // below 2^64 / 10
    }
    // 2^-exponent s ticks: whole seconds exactly, the fraction to the nearest ns.
    const std::uint64_t whole = ticks >> in.exponent;
    const std::uint64_t frac = ticks - (whole << in.exponent);
    if (whole > kMax / kNsPerS - 1) too_late();
    return static_cast<std::int64_t>(whole) * kNsPerS +
           static_cast<std::int64_t>(
               std::llround(std::ldexp(static_cast<long double>(frac) * 1e9L, -in.exponent)));
  };
  // A packet on interface interface_id, stamped `ticks` of its resolution (none: time 0).
  const auto packet = [&](std::uint32_t interface_id, std::optional<std::uint64_t> ticks,
                          std::size_t data_at, std::size_t captured, std::size_t body_end) {
    if (interface_id >= interfaces.size()) {
      fail(where() + "a packet on interface " + std::to_string(interface_id) + " of " +
           std::to_string(interfaces.size()) + " described");
    }
    if (data_at + captured > body_end) fail(where() + "packet data past the block's end");
    const Interface& on = interfaces[interface_id];
    if (!readable_linktype(on.linktype)) {
      fail(where() + "link type " + std::to_string(on.linktype) + " (read: " + kLinktypesRead +
           ")");
    }
    if (!have_linktype) {
      file.linktype = on.linktype;
      have_linktype = true;
    } else if (link_family(on.linktype) != link_family(file.linktype)) {
      fail(where() + "interfaces of link types " + std::to_string(file.linktype) + " and " +
           std::to_string(on.linktype) + " (CAN, IP and USB) in one file");
    }
    add_record(file, fail, on.linktype, fields, ticks ? to_ns(on, *ticks) : 0,
               bytes.data() + data_at, captured, index++);
  };
  while (at < bytes.size()) {
    if (bytes.size() - at < 12) {  // the file ends inside a block's header
      file.cut_short = true;
      break;
    }
    std::uint32_t type = 0;
    std::memcpy(&type, bytes.data() + at, 4);
    if (type == kPcapngSectionHeader) {  // the same in either byte order
      std::uint32_t order = 0;
      std::memcpy(&order, bytes.data() + at + 8, 4);
      if (order == kPcapngByteOrder) {
        fields.swap = false;
      } else if (order == __builtin_bswap32(kPcapngByteOrder)) {
        fields.swap = true;
      } else {
        fail(where() + "section header with byte-order magic " + std::to_string(order));
      }
      interfaces.clear();  // a section's interfaces are its own
    } else {
      type = fields.u32(at);
    }
    const std::uint32_t length = fields.u32(at + 4);
    if (length >= 12 && length % 4 == 0 && length <= kSnapLen + 4096 &&
        length > bytes.size() - at) {  // a block a record could be, cut off by the file's end
      file.cut_short = true;
      break;
    }
    if (length < 12 || length % 4 != 0 || length > bytes.size() - at) {
      fail(where() + "block length " + std::to_string(length) + " with " +
           std::to_string(bytes.size() - at) + " bytes left");
    }
    if (fields.u32(at + length - 4) != length) fail(where() + "trailing block length differs");
    const std::size_t body = at + 8;
    const std::size_t body_end = at + length - 4;
    const std::size_t body_size = body_end - body;
    if (type == kPcapngInterface) {
      if (body_size < 8) fail(where() + "interface block of " + std::to_string(length) + " bytes");
      Interface in;
      in.linktype = fields.u16(body);
      in.snaplen = fields.u32(body + 4);
      for (std::size_t o = body + 8; o + 4 <= body_end;) {
        const std::uint16_t code = fields.u16(o);
        const std::uint16_t len = fields.u16(o + 2);
        if (code == kPcapngOptionEnd) break;
        if (o + 4 + len > body_end) fail(where() + "option past the block's end");
        if (code == kPcapngOptionTsresol && len >= 1) {
          const std::uint8_t v = bytes[o + 4];
          in.decimal = (v & 0x80) == 0;
          in.exponent = v & 0x7F;
          if ((in.decimal && in.exponent > 18) || (!in.decimal && in.exponent > 63)) {
            fail(where() + "timestamp resolution " + std::to_string(v));
          }
        }
        o += 4 + ((len + 3U) & ~3U);
      }
      interfaces.push_back(in);
    } else if (type == kPcapngEnhancedPacket) {
      if (body_size < 20) fail(where() + "packet block of " + std::to_string(length) + " bytes");
      const std::uint32_t id = fields.u32(body);
      const std::uint64_t ticks =
          static_cast<std::uint64_t>(fields.u32(body + 4)) << 32 | fields.u32(body + 8);
      const std::size_t captured = fields.u32(body + 12);
      packet(id, ticks, body + 20, captured, body_end);
    } else if (type == kPcapngObsoletePacket) {
      if (body_size < 20) fail(where() + "packet block of " + std::to_string(length) + " bytes");
      const std::uint32_t id = fields.u16(body);
      const std::uint64_t ticks =
          static_cast<std::uint64_t>(fields.u32(body + 4)) << 32 | fields.u32(body + 8);
      packet(id, ticks, body + 20, fields.u32(body + 12), body_end);
    } else if (type == kPcapngSimplePacket) {
      // No time and no captured length: the original length, cut at interface 0's snap length.
      if (body_size < 4)
        fail(where() + "simple packet block of " + std::to_string(length) + " bytes");
      std::size_t captured = fields.u32(body);
      if (!interfaces.empty() && interfaces[0].snaplen != 0) {
        captured = std::min<std::size_t>(captured, interfaces[0].snaplen);
      }
      packet(0, std::nullopt, body + 4, captured, body_end);
    }
    at += length;
    ++block;
  }
  if (!have_linktype) {
    // No packet: the first interface's type, if it is one we read.
    for (const Interface& in : interfaces) {
      if (readable_linktype(in.linktype)) {
        file.linktype = in.linktype;
        break;
      }
    }
  }
}

// `path` opened to read, for `who` (the messages): a std::runtime_error naming it when it cannot
// be opened or is a directory (which opens, and fails on the first read).
std::ifstream open_to_read(const std::string& path, const char* who, std::ios::openmode mode) {
  std::ifstream in(path, mode);
  if (!in) throw std::runtime_error(std::string(who) + ": cannot open " + path);
  if (std::filesystem::is_directory(path)) {
    throw std::runtime_error(std::string(who) + ": " + path + " is a directory");
  }
  return in;
}

}  // namespace

PcapFile read_pcap(const std::string& path) {
  std::ifstream in = open_to_read(path, "read_pcap", std::ios::in | std::ios::binary);
  const std::vector<std::uint8_t> bytes((std::istreambuf_iterator<char>(in)),
                                        std::istreambuf_iterator<char>());
  return parse_pcap(bytes, path);
}

PcapFile parse_pcap(std::span<const std::uint8_t> bytes, const std::string& name) {
  const Fail fail = [&](const std::string& why) {
    throw std::runtime_error("read_pcap: " + name + ": " + why);
  };
  PcapFile file;
  std::uint32_t magic = 0;
  if (bytes.size() >= 4) std::memcpy(&magic, bytes.data(), 4);
  if (magic == kPcapngSectionHeader) {
    read_pcapng(bytes, file, fail);
    return file;
  }
  if (bytes.size() < 24) fail("shorter than the 24-byte file header");
  FileBytes fields{bytes};
  bool nanos = false;
  if (magic == kMagicNs || magic == kMagicUs) {
    nanos = magic == kMagicNs;
  } else if (magic == __builtin_bswap32(kMagicNs) || magic == __builtin_bswap32(kMagicUs)) {
    fields.swap = true;
    nanos = magic == __builtin_bswap32(kMagicNs);
  } else {
    fail("not a pcap or pcapng file (magic " + std::to_string(magic) + ")");
  }
  file.linktype = fields.u32(20);
  if (!readable_linktype(file.linktype)) {
    fail("link type " + std::to_string(file.linktype) + " (read: " + kLinktypesRead + ")");
  }
  std::size_t at = 24;
  std::size_t index = 0;
  while (at < bytes.size()) {
    if (bytes.size() - at < 16) {  // the file ends inside a record's header
      file.cut_short = true;
      break;
    }
    const std::uint32_t sec = fields.u32(at);
    const std::uint32_t frac = fields.u32(at + 4);
    const std::uint32_t incl = fields.u32(at + 8);
    at += 16;
    if (incl > kSnapLen) {
      fail("record " + std::to_string(index) + ": " + std::to_string(incl) +
           " bytes, more than a record holds (" + std::to_string(kSnapLen) + ")");
    }
    if (bytes.size() - at < incl) {  // the file ends inside the record's data
      file.cut_short = true;
      break;
    }
    add_record(file, fail, file.linktype, fields,
               static_cast<std::int64_t>(sec) * kNsPerS +
                   (nanos ? frac : static_cast<std::int64_t>(frac) * 1000),
               bytes.data() + at, incl, index);
    at += incl;
    ++index;
  }
  return file;
}

std::string candump_line(const CapturedFrame& f, const std::string& interface) {
  char head[64];
  std::snprintf(head, sizeof head, "(%lld.%06lld) ", static_cast<long long>(f.time_ns / kNsPerS),
                static_cast<long long>((f.time_ns % kNsPerS) / 1000));
  std::string s = head;
  s += interface;
  char id[16];
  if ((f.flags & kFrameExtendedId) != 0) {
    std::snprintf(id, sizeof id, " %08X", f.id);
  } else {
    std::snprintf(id, sizeof id, " %03X", f.id);
  }
  s += id;
  if ((f.flags & kFrameCanFd) != 0) {
    char fl[8];
    std::snprintf(fl, sizeof fl, "##%X", (f.flags & kFrameBitRateSwitch) != 0 ? 1U : 0U);
    s += fl;
  } else {
    s += '#';
  }
  for (std::uint8_t b : f.payload) {
    char h[4];
    std::snprintf(h, sizeof h, "%02X", b);
    s += h;
  }
  return s;
}

std::optional<CapturedFrame> parse_candump_line(const std::string& line, std::string* interface,
                                                std::string* error) {
  auto bad = [&](const char* why) -> std::optional<CapturedFrame> {
    if (error != nullptr) *error = why;
    return std::nullopt;
  };
  long long sec = 0;
  char frac[16] = {};
  char ifname[32] = {};
  char body[300] = {};
  if (line.size() > 290) return bad("line too long");
  if (std::sscanf(line.c_str(), "(%lld.%15[0-9]) %31s %299s", &sec, frac, ifname, body) != 4) {
    return bad("not '(seconds.fraction) interface id#data'");
  }
  CapturedFrame f;
  std::string fr = frac;
  if (fr.size() > 9) return bad("timestamp fraction longer than 9 digits");
  const std::size_t frac_digits = fr.size();
  fr.append(9 - frac_digits, '0');
  f.time_ns = sec * kNsPerS + std::stoll(fr);
  const std::string b = body;
  const std::size_t hash = b.find('#');
  if (hash == std::string::npos || hash == 0 || hash > 8 || (hash != 3 && hash != 8))
    return bad("id must be 3 or 8 hex digits");
  for (std::size_t i = 0; i < hash; ++i) {
    if (std::isxdigit(static_cast<unsigned char>(b[i])) == 0) return bad("id is not hexadecimal");
  }
  f.id = static_cast<std::uint32_t>(std::stoul(b.substr(0, hash), nullptr, 16));
  if (hash == 8) {
    f.flags |= kFrameExtendedId;
    if (f.id > 0x1FFFFFFFU) return bad("29-bit id out of range");
  } else if (f.id > 0x7FFU) {
    return bad("11-bit id out of range");
  }
  std::size_t data_at = hash + 1;
  if (data_at < b.size() && b[data_at] == '#') {
    if (data_at + 1 >= b.size() || std::isxdigit(static_cast<unsigned char>(b[data_at + 1])) == 0) {
      return bad("CAN FD frame without its flags digit");
    }
    f.flags |= kFrameCanFd;
    const unsigned flags = static_cast<unsigned>(std::stoul(b.substr(data_at + 1, 1), nullptr, 16));
    if ((flags & 1U) != 0) f.flags |= kFrameBitRateSwitch;
    data_at += 2;
  } else if (data_at < b.size() && b[data_at] == 'R') {
    return bad("remote frames are not carried by these links");
  }
  const std::string data = b.substr(data_at);
  if (data.size() % 2 != 0) return bad("odd number of data hex digits");
  for (std::size_t i = 0; i < data.size(); i += 2) {
    if (std::isxdigit(static_cast<unsigned char>(data[i])) == 0 ||
        std::isxdigit(static_cast<unsigned char>(data[i + 1])) == 0) {
      return bad("data is not hexadecimal");
    }
    f.payload.push_back(static_cast<std::uint8_t>(std::stoul(data.substr(i, 2), nullptr, 16)));
  }
  if (f.payload.size() > ((f.flags & kFrameCanFd) != 0 ? kMaxCanFdData : 8U))
    return bad("too many data bytes");
  if (interface != nullptr) *interface = ifname;
  return f;
}

std::vector<CapturedFrame> read_candump_log(const std::string& path) {
  std::ifstream in = open_to_read(path, "read_candump_log", std::ios::in);
  std::vector<CapturedFrame> frames;
  std::string line;
  std::size_t number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (line.empty()) continue;
    std::string error;
    auto f = parse_candump_line(line, nullptr, &error);
    if (!f)
      throw std::runtime_error("read_candump_log: " + path + ":" + std::to_string(number) + ": " +
                               error);
    frames.push_back(std::move(*f));
  }
  return frames;
}

void RecordingLink::record(CapturedFrame& f) {
  f.time_ns = std::max(f.time_ns, last_time_ns_);
  last_time_ns_ = f.time_ns;
  if (sinks_.pcap != nullptr) sinks_.pcap->write(f);
  if (sinks_.candump != nullptr) *sinks_.candump << candump_line(f, sinks_.interface) << '\n';
  ++records_;
}

LinkStatus RecordingLink::send(const Frame& frame) {
  const std::int64_t called_ns = realtime_now_ns();
  const LinkStatus s = inner_.send(frame);
  if (s == LinkStatus::ok) {
    CapturedFrame f;
    f.time_ns = called_ns;
    f.id = frame.id;
    f.flags = frame.flags;
    f.payload.assign(frame.payload.begin(), frame.payload.end());
    f.src_port = sinks_.local_port;
    f.dst_port = sinks_.peer_port;
    if (sinks_.usb) f.id = kUsbRecordedInId;
    record(f);
  }
  return s;
}

LinkStatus RecordingLink::receive(std::span<std::uint8_t> buffer, ReceivedFrame& out) {
  const LinkStatus s = inner_.receive(buffer, out);
  if (s == LinkStatus::ok) {
    CapturedFrame f;
    f.time_ns = out.rx_time_ns;
    f.id = out.id;
    f.flags = out.flags;
    f.payload.assign(buffer.begin(), buffer.begin() + static_cast<std::ptrdiff_t>(out.size));
    f.src_port = sinks_.peer_port;
    f.dst_port = sinks_.local_port;
    if (sinks_.usb) f.id = kUsbRecordedOutId;
    record(f);
  }
  return s;
}

std::size_t replay(const std::vector<CapturedFrame>& frames, Link& link, bool keep_timing) {
  std::size_t sent = 0;
  const auto start = std::chrono::steady_clock::now();
  const std::int64_t t0 = frames.empty() ? 0 : frames.front().time_ns;
  for (const CapturedFrame& f : frames) {
    if (keep_timing)
      std::this_thread::sleep_until(start + std::chrono::nanoseconds(f.time_ns - t0));
    const Frame out{f.id, f.flags, f.payload};
    LinkStatus s = link.send(out);
    for (int tries = 0;
         (s == LinkStatus::would_block || s == LinkStatus::queue_full) && tries < 10'000; ++tries) {
      std::this_thread::sleep_for(std::chrono::microseconds(100));
      s = link.send(out);
    }
    if (s != LinkStatus::ok) break;
    ++sent;
  }
  return sent;
}

}  // namespace lidar_hil::drivers
