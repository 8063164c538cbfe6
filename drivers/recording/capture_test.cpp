// Recording formats against independent readers: tshark (Wireshark's dissectors) for pcap, and
// can-utils' log2long for the candump log. Both are installed by scripts/install-deps.sh; a
// missing tool fails the test with its name (it is a CI dependency, not optional).
#include "drivers/recording/capture.hpp"

#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "drivers/link/loopback_link.hpp"
#include "tests/support/pcapng_builder.hpp"

namespace lidar_hil::drivers {
namespace {

std::string temp_path(const std::string& name) {
  return (std::filesystem::temp_directory_path() /
          ("lidar_hil_capture_" + std::to_string(getpid()) + "_" + name))
      .string();
}

std::string run(const std::string& command) {
  std::string out;
  FILE* p = popen(command.c_str(), "r");
  if (p == nullptr) return out;
  char buf[512];
  while (fgets(buf, sizeof buf, p) != nullptr) out += buf;
  const int rc = pclose(p);
  EXPECT_EQ(rc, 0) << command << " exited with " << rc
                   << " (is it installed? scripts/install-deps.sh)";
  return out;
}

// A CCSDS space packet primary header (CCSDS 133.0-B-2): version 0, type 0 (telemetry), no
// secondary header, APID, sequence flags 3 (unsegmented), sequence count, data length - 1.
std::vector<std::uint8_t> ccsds_packet(std::uint16_t apid, std::uint16_t seq,
                                       std::size_t data_bytes) {
  std::vector<std::uint8_t> p(6 + data_bytes, 0xA5);
  p[0] = static_cast<std::uint8_t>((apid >> 8) & 0x07);
  p[1] = static_cast<std::uint8_t>(apid);
  p[2] = static_cast<std::uint8_t>(0xC0 | ((seq >> 8) & 0x3F));
  p[3] = static_cast<std::uint8_t>(seq);
  p[4] = static_cast<std::uint8_t>((data_bytes - 1) >> 8);
  p[5] = static_cast<std::uint8_t>(data_bytes - 1);
  return p;
}

TEST(Pcap, UdpRoundTripsThroughOurReader) {
  const std::string path = temp_path("udp_rt.pcap");
  {
    PcapWriter w(path, kLinktypeRaw);
    for (std::uint16_t i = 0; i < 5; ++i) {
      CapturedFrame f;
      f.time_ns = 1'700'000'000'123'456'789LL + i * 1'000'000LL;
      f.payload = ccsds_packet(0x123, i, 10U + i);
      f.src_port = 40000;
      f.dst_port = 45000;
      w.write(f);
    }
  }
  const PcapFile file = read_pcap(path);
  EXPECT_EQ(file.linktype, kLinktypeRaw);
  ASSERT_EQ(file.frames.size(), 5U);
  EXPECT_EQ(file.frames[3].time_ns, 1'700'000'000'126'456'789LL);
  EXPECT_EQ(file.frames[3].payload, ccsds_packet(0x123, 3, 13));
  EXPECT_EQ(file.frames[3].dst_port, 45000);
  std::filesystem::remove(path);
}

TEST(Pcap, TsharkDecodesOurUdpCaptureAsCcsds) {
  const std::string path = temp_path("udp_ccsds.pcap");
  {
    PcapWriter w(path, kLinktypeRaw);
    for (std::uint16_t i = 0; i < 3; ++i) {
      CapturedFrame f;
      f.time_ns = 1'700'000'000'000'000'000LL + i;
      f.payload = ccsds_packet(static_cast<std::uint16_t>(0x100 + i),
                               static_cast<std::uint16_t>(7 + i), 20);
      f.src_port = 40001;
      f.dst_port = 45001;
      w.write(f);
    }
  }
  const std::string out =
      run("tshark -r " + path +
          " -d udp.port==45001,ccsds -T fields -E separator=, -e udp.srcport -e udp.dstport "
          "-e ccsds.apid -e ccsds.seqnum -e ccsds.length 2>/dev/null");
  EXPECT_EQ(out, "40001,45001,256,7,19\n40001,45001,257,8,19\n40001,45001,258,9,19\n");
  std::filesystem::remove(path);
}

TEST(Pcap, TsharkReadsOurCanCaptureClassicFdAndExtended) {
  const std::string path = temp_path("can.pcap");
  {
    PcapWriter w(path, kLinktypeCanSocketcan);
    CapturedFrame a;
    a.time_ns = 1'700'000'000'000'000'000LL;
    a.id = 0x123;
    a.payload = {0xDE, 0xAD, 0xBE, 0xEF};
    w.write(a);
    CapturedFrame b = a;
    b.id = 0x1ABCDEF;
    b.flags = kFrameExtendedId | kFrameCanFd | kFrameBitRateSwitch;
    b.payload.assign(12, 0x55);
    w.write(b);
  }
  const std::string out =
      run("tshark -r " + path +
          " -T fields -E separator=, -e frame.len -e can.id -e can.len -e can.flags.xtd "
          "-e canfd.flags.brs 2>/dev/null");
  std::istringstream lines(out);
  std::string l1;
  std::string l2;
  std::getline(lines, l1);
  std::getline(lines, l2);
  EXPECT_EQ(l1.substr(0, 3), "16,") << out;
  // tshark prints can.id in decimal: 0x123 = 291, 0x1ABCDEF = 28036591.
  EXPECT_NE(l1.find(",291,4,"), std::string::npos) << out;
  EXPECT_EQ(l2.substr(0, 3), "72,") << out;
  EXPECT_NE(l2.find(",28036591,12,1,"), std::string::npos) << out;
  EXPECT_EQ(l2.back(), '1') << "BRS flag: " << out;
  // Our reader gives back what we wrote.
  const PcapFile file = read_pcap(path);
  ASSERT_EQ(file.frames.size(), 2U);
  EXPECT_EQ(file.frames[1].id, 0x1ABCDEFU);
  EXPECT_EQ(file.frames[1].flags, kFrameExtendedId | kFrameCanFd | kFrameBitRateSwitch);
  EXPECT_EQ(file.frames[1].payload, std::vector<std::uint8_t>(12, 0x55));
  std::filesystem::remove(path);
}

// A classic pcap file (microsecond, little-endian) of `linktype` holding `records` as given.
void write_raw_pcap(const std::string& path, std::uint32_t linktype,
                    const std::vector<std::vector<std::uint8_t>>& records) {
  std::vector<std::uint8_t> b;
  const auto put32 = [&](std::uint32_t v) {
    for (int i = 0; i < 4; ++i) b.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
  };
  const auto put16 = [&](std::uint16_t v) {
    b.push_back(static_cast<std::uint8_t>(v));
    b.push_back(static_cast<std::uint8_t>(v >> 8));
  };
  put32(0xA1B2C3D4);
  put16(2);
  put16(4);
  put32(0);
  put32(0);
  put32(65535);
  put32(linktype);
  std::uint32_t t = 1;
  for (const auto& r : records) {
    put32(1'700'000'000);
    put32(t++);
    put32(static_cast<std::uint32_t>(r.size()));
    put32(static_cast<std::uint32_t>(r.size()));
    b.insert(b.end(), r.begin(), r.end());
  }
  std::FILE* f = std::fopen(path.c_str(), "wb");
  ASSERT_NE(f, nullptr);
  ASSERT_EQ(std::fwrite(b.data(), 1, b.size(), f), b.size());
  std::fclose(f);
}

// An IPv4 packet 127.0.0.1 -> 127.0.0.1 of protocol `proto` (17: UDP from port 40000 to
// `dst_port` with `payload`).
std::vector<std::uint8_t> ipv4(std::uint8_t proto, std::uint16_t dst_port,
                               const std::vector<std::uint8_t>& payload) {
  const std::size_t udp_len = 8 + payload.size();
  std::vector<std::uint8_t> p = {0x45,
                                 0,
                                 static_cast<std::uint8_t>((20 + udp_len) >> 8),
                                 static_cast<std::uint8_t>(20 + udp_len),
                                 0,
                                 0,
                                 0x40,
                                 0,
                                 64,
                                 proto,
                                 0,
                                 0,
                                 127,
                                 0,
                                 0,
                                 1,
                                 127,
                                 0,
                                 0,
                                 1};
  const std::vector<std::uint8_t> udp = {0x9C,
                                         0x40,
                                         static_cast<std::uint8_t>(dst_port >> 8),
                                         static_cast<std::uint8_t>(dst_port),
                                         static_cast<std::uint8_t>(udp_len >> 8),
                                         static_cast<std::uint8_t>(udp_len),
                                         0,
                                         0};
  p.insert(p.end(), udp.begin(), udp.end());
  p.insert(p.end(), payload.begin(), payload.end());
  return p;
}

std::vector<std::uint8_t> with_header(std::vector<std::uint8_t> header,
                                      const std::vector<std::uint8_t>& packet) {
  header.insert(header.end(), packet.begin(), packet.end());
  return header;
}

// Captures of whole interfaces by other tools: Ethernet (what tcpdump and dumpcap write for `lo`
// or a NIC, 802.1Q tags included) and Linux cooked v1 and v2 (`-i any`). The UDP datagrams are
// read with their ports and payload; ARP, TCP and IPv6 records are skipped and counted.
// USB bulk transfers as usbmon records: our reader gives back the transfers' bytes as they are
// with their direction, and tshark's usb dissector reads each as a bulk transfer of that length
// on its endpoint (IN completions, OUT submissions), with exactly those bytes: the ICD's frame
// (docs/protocol.md §13, the Heartbeat on USB), no header of the link's.
TEST(Pcap, UsbTransfersRoundTripAndTsharkReadsThemAsUsbmon) {
  const std::string path = temp_path("usb.pcap");
  const std::string heartbeat =
      "4c48494c001d010800050000000312c804000000000312b8c3b40000000312b8c5a80189e810ce";
  std::vector<std::uint8_t> heartbeat_bytes;
  for (std::size_t i = 0; i < heartbeat.size(); i += 2) {
    heartbeat_bytes.push_back(
        static_cast<std::uint8_t>(std::stoul(heartbeat.substr(i, 2), nullptr, 16)));
  }
  // 64 and 512: whole packets, recorded as they are (the zero-length packet is the bus's, not
  // the transfer's data).
  const std::vector<std::size_t> sizes = {heartbeat_bytes.size(), 64, 5000, 1, 512};
  {
    PcapWriter w(path, kLinktypeUsbLinuxMmapped);
    for (std::size_t i = 0; i < sizes.size(); ++i) {
      CapturedFrame f;
      f.time_ns = 1'700'000'000'000'000'000LL + static_cast<std::int64_t>(i) * 1'000'000;
      f.id = i % 2 == 0 ? kUsbRecordedInId : kUsbRecordedOutId;
      if (i == 0) {
        f.payload = heartbeat_bytes;
      } else {
        for (std::size_t k = 0; k < sizes[i]; ++k)
          f.payload.push_back(static_cast<std::uint8_t>(k * 7 + i));
      }
      w.write(f);
    }
    // A record holds 262144 bytes, its 64-byte header among them.
    CapturedFrame too_big;
    too_big.id = kUsbRecordedInId;
    too_big.payload.assign(262144 - 64 + 1, 0);
    EXPECT_THROW(w.write(too_big), std::invalid_argument);
    too_big.payload.pop_back();
    w.write(too_big);
  }
  const PcapFile file = read_pcap(path);
  EXPECT_EQ(file.linktype, kLinktypeUsbLinuxMmapped);
  EXPECT_EQ(file.skipped, 0U);
  ASSERT_EQ(file.frames.size(), sizes.size() + 1);
  EXPECT_EQ(file.frames[0].payload, heartbeat_bytes);
  EXPECT_EQ(file.frames.back().payload.size(), 262144U - 64U);
  for (std::size_t i = 0; i < sizes.size(); ++i) {
    SCOPED_TRACE(i);
    EXPECT_EQ(file.frames[i].id, i % 2 == 0 ? kUsbRecordedInId : kUsbRecordedOutId);
    EXPECT_EQ(usb_capture_in(file.frames[i].id), i % 2 == 0);
    ASSERT_EQ(file.frames[i].payload.size(), sizes[i]);
    if (i > 0) {
      EXPECT_EQ(file.frames[i].payload.back(), static_cast<std::uint8_t>((sizes[i] - 1) * 7 + i));
    }
    // usbmon keeps microseconds.
    EXPECT_EQ(file.frames[i].time_ns,
              1'700'000'000'000'000'000LL + static_cast<std::int64_t>(i) * 1'000'000);
  }
  const std::string out = run(
      "tshark -r " + path +
      " -c 5 -T fields -E separator=, -e usb.urb_type -e usb.transfer_type "
      "-e usb.endpoint_address -e usb.device_address -e usb.bus_id -e usb.data_len 2>/dev/null");
  EXPECT_EQ(out,
            "'C',0x03,0x82,2,1,39\n'S',0x03,0x01,2,1,64\n'C',0x03,0x82,2,1,5000\n"
            "'S',0x03,0x01,2,1,1\n'C',0x03,0x82,2,1,512\n")
      << out;
  // The data tshark finds in the first record: the ICD's frame, byte for byte.
  const std::string data = run("tshark -r " + path + " -c 1 -T fields -e usb.capdata 2>/dev/null");
  EXPECT_EQ(data, heartbeat + "\n") << data;
  std::filesystem::remove(path);
}

// A capture of a whole usbmon bus (LINKTYPE_USB_LINUX, 48-byte headers here; big-endian too):
// the data-carrying halves of bulk transfers are frames, their bytes as they are, another
// device's too (its id names it: the replay tells the devices apart); control transfers, the
// other halves and a transfer the capture cut short are skipped and counted.
TEST(Pcap, ReadsTheBulkTransfersOfAUsbmonBusCapture) {
  for (const bool big_endian : {false, true}) {
    SCOPED_TRACE(big_endian ? "big-endian" : "little-endian");
    std::vector<std::uint8_t> bytes;
    const auto u16 = [&](std::uint16_t v) {
      for (int k = 0; k < 2; ++k) {
        bytes.push_back(static_cast<std::uint8_t>(big_endian ? v >> (8 * (1 - k)) : v >> (8 * k)));
      }
    };
    const auto u32 = [&](std::uint32_t v) {
      for (int k = 0; k < 4; ++k) {
        bytes.push_back(static_cast<std::uint8_t>(big_endian ? v >> (8 * (3 - k)) : v >> (8 * k)));
      }
    };
    u32(0xA1B2C3D4);  // microsecond pcap
    u16(2);
    u16(4);
    u32(0);
    u32(0);
    u32(262144);
    u32(kLinktypeUsbLinux);
    // One usbmon record: event, transfer type, endpoint, device, then its data (urb_length as
    // given, data_len the bytes carried).
    const auto record = [&](char event, std::uint8_t type, std::uint8_t endpoint,
                            std::uint8_t device, std::vector<std::uint8_t> data,
                            std::uint32_t urb_length) {
      u32(1'700'000'000);
      u32(250);
      u32(static_cast<std::uint32_t>(48 + data.size()));
      u32(static_cast<std::uint32_t>(48 + data.size()));
      u32(7);  // id
      u32(0);
      bytes.push_back(static_cast<std::uint8_t>(event));
      bytes.push_back(type);
      bytes.push_back(endpoint);
      bytes.push_back(device);
      u16(3);  // bus
      bytes.push_back(type == 2 ? 0 : '-');
      bytes.push_back(data.empty() ? '<' : 0);
      u32(1'700'000'000);
      u32(0);
      u32(250);
      u32(0);  // status
      u32(urb_length);
      u32(static_cast<std::uint32_t>(data.size()));
      for (int k = 0; k < 8; ++k) bytes.push_back(0);
      bytes.insert(bytes.end(), data.begin(), data.end());
    };
    const std::vector<std::uint8_t> data = {0x4C, 0x48, 0x49, 0x4C, 0x00, 0xAA, 0xBB};
    record('S', 2, 0x80, 1, {}, 18);                       // a control request: skipped
    record('S', 3, 0x82, 5, {}, 512);                      // an IN transfer submitted: no data yet
    record('C', 3, 0x82, 5, data, 7);                      // ... completed: a frame
    record('S', 3, 0x01, 5, data, 7);                      // an OUT transfer: a frame
    record('C', 3, 0x01, 5, {}, 7);                        // ... its completion: skipped
    record('C', 3, 0x82, 5, {0x4C, 0x48, 0x49}, 7);        // cut short by the capture: skipped
    record('C', 3, 0x81, 4, {0x55, 0x53, 0x42, 0x53}, 4);  // a disk's status block: a frame
    const PcapFile file = parse_pcap(bytes, "bus.pcap");
    EXPECT_EQ(file.linktype, kLinktypeUsbLinux);
    ASSERT_EQ(file.frames.size(), 3U);
    EXPECT_EQ(file.skipped, 4U);
    EXPECT_EQ(file.frames[0].id, usb_capture_id(3, 5, 0x82));
    EXPECT_EQ(file.frames[1].id, usb_capture_id(3, 5, 0x01));
    EXPECT_EQ(file.frames[2].id, usb_capture_id(3, 4, 0x81));
    EXPECT_EQ(file.frames[0].payload, data);
    EXPECT_EQ(file.frames[1].payload, data);
    EXPECT_EQ(file.frames[2].payload, (std::vector<std::uint8_t>{0x55, 0x53, 0x42, 0x53}));
    EXPECT_EQ(file.frames[1].time_ns, 1'700'000'000'000'250'000LL);
    // A record shorter than its header, or data past its end, is an error that names it.
    std::vector<std::uint8_t> cut(bytes.begin(), bytes.begin() + 24);
    for (const std::uint32_t v : {1'700'000'000U, 0U, 20U, 20U}) {
      for (int k = 0; k < 4; ++k) {
        cut.push_back(static_cast<std::uint8_t>(big_endian ? v >> (8 * (3 - k)) : v >> (8 * k)));
      }
    }
    cut.resize(cut.size() + 20, 0);
    try {
      (void)parse_pcap(cut, "cut.pcap");
      ADD_FAILURE() << "no error";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("cut.pcap: record 0: usbmon record of 20 bytes"),
                std::string::npos)
          << e.what();
    }
  }
}

TEST(Pcap, ReadsUdpFromEthernetAndLinuxCookedCaptures) {
  const std::vector<std::uint8_t> mac12(12, 0);
  const auto eth = [&](std::uint16_t type, const std::vector<std::uint8_t>& packet) {
    std::vector<std::uint8_t> h = mac12;
    h.push_back(static_cast<std::uint8_t>(type >> 8));
    h.push_back(static_cast<std::uint8_t>(type));
    return with_header(h, packet);
  };
  std::vector<std::uint8_t> vlan_header = mac12;
  for (const int x : {0x81, 0x00, 0x00, 0x05, 0x08, 0x00}) {
    vlan_header.push_back(static_cast<std::uint8_t>(x));
  }
  const std::string path = temp_path("eth.pcap");
  write_raw_pcap(
      path, 1,
      {eth(0x0806, std::vector<std::uint8_t>(28, 0)),                               // ARP
       eth(0x0800, ipv4(17, 9001, {1, 2, 3})), eth(0x0800, ipv4(6, 9001, {4, 5})),  // TCP
       eth(0x86DD, std::vector<std::uint8_t>(48, 0)),                               // IPv6
       with_header(vlan_header, ipv4(17, 9002, {7}))});
  const PcapFile eth_file = read_pcap(path);
  EXPECT_EQ(eth_file.linktype, 1U);
  EXPECT_EQ(eth_file.skipped, 3U);
  ASSERT_EQ(eth_file.frames.size(), 2U);
  EXPECT_EQ(eth_file.frames[0].payload, (std::vector<std::uint8_t>{1, 2, 3}));
  EXPECT_EQ(eth_file.frames[0].src_port, 40000);
  EXPECT_EQ(eth_file.frames[0].dst_port, 9001);
  EXPECT_EQ(eth_file.frames[0].time_ns, 1'700'000'000'000'002'000LL);  // the second record
  EXPECT_EQ(eth_file.frames[1].payload, (std::vector<std::uint8_t>{7}));
  EXPECT_EQ(eth_file.frames[1].dst_port, 9002);

  // Linux cooked v1: packet type, ARPHRD, address length, 8 address bytes, protocol.
  std::vector<std::uint8_t> sll = {0, 4, 0, 1, 0, 6, 0, 0, 0, 0, 0, 0, 0, 0, 0x08, 0x00};
  write_raw_pcap(path, 113, {with_header(sll, ipv4(17, 9003, {9, 9}))});
  const PcapFile sll_file = read_pcap(path);
  ASSERT_EQ(sll_file.frames.size(), 1U);
  EXPECT_EQ(sll_file.frames[0].dst_port, 9003);
  EXPECT_EQ(sll_file.frames[0].payload, (std::vector<std::uint8_t>{9, 9}));
  // Linux cooked v2: protocol, reserved, interface index, ARPHRD, packet type, address length,
  // 8 address bytes.
  std::vector<std::uint8_t> sll2 = {0x08, 0x00, 0, 0, 0, 0, 0, 1, 0, 1,
                                    4,    6,    0, 0, 0, 0, 0, 0, 0, 0};
  write_raw_pcap(path, 276, {with_header(sll2, ipv4(17, 9004, {8}))});
  const PcapFile sll2_file = read_pcap(path);
  ASSERT_EQ(sll2_file.frames.size(), 1U);
  EXPECT_EQ(sll2_file.frames[0].dst_port, 9004);
  EXPECT_EQ(sll2_file.frames[0].payload, (std::vector<std::uint8_t>{8}));

  write_raw_pcap(path, 105, {});  // 802.11: not read
  try {
    static_cast<void>(read_pcap(path));
    ADD_FAILURE() << "link type 105 read";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("link type 105"), std::string::npos) << e.what();
  }
  std::filesystem::remove(path);
}

// pcapng as dumpcap and Wireshark write it: two interfaces (Ethernet with nanosecond stamps,
// Linux cooked with the default microseconds), packets on both, a name resolution block passed
// over, an ARP packet skipped; in a second section of the other byte order, raw IP with
// stamps of 2^-20 s and a simple packet (no time). The same frames in either byte order.
TEST(Pcap, ReadsPcapngSectionsInterfacesAndPacketBlocks) {
  const std::vector<std::uint8_t> eth_ip = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x08, 0x00};
  const std::vector<std::uint8_t> eth_arp = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x08, 0x06};
  const std::vector<std::uint8_t> sll = {0, 4, 0, 1, 0, 6, 0, 0, 0, 0, 0, 0, 0, 0, 0x08, 0x00};
  const std::string path = temp_path("capture.pcapng");
  for (const bool big : {false, true}) {
    test::PcapngBuilder b(big);
    b.section();
    b.interface(1, 9);     // Ethernet, 10^-9 s
    b.interface(113, -1);  // Linux cooked, 10^-6 s (no option)
    b.enhanced(0, 1'700'000'000'123'456'789ULL, with_header(eth_ip, ipv4(17, 9001, {1, 2, 3})));
    b.block(4, std::vector<std::uint8_t>(8, 0));  // name resolution: passed over
    b.enhanced(0, 1'700'000'000'200'000'000ULL,
               with_header(eth_arp, std::vector<std::uint8_t>(28, 0)));
    b.enhanced(1, 1'700'000'001'000'001ULL, with_header(sll, ipv4(17, 9002, {4})));
    test::PcapngBuilder other(!big);  // a second section, in the other byte order
    other.section();
    other.interface(101, 0x80 | 20, 64);  // raw IP, 2^-20 s, snap length 64
    other.enhanced(0, (std::uint64_t{1'700'000'002} << 20) | (1U << 19), ipv4(17, 9003, {5, 6}));
    other.simple(ipv4(17, 9004, {7}));
    b.bytes.insert(b.bytes.end(), other.bytes.begin(), other.bytes.end());
    ASSERT_TRUE(b.write(path));
    const PcapFile f = read_pcap(path);
    EXPECT_EQ(f.linktype, 1U) << big;  // the first interface a packet is on
    EXPECT_EQ(f.skipped, 1U);
    ASSERT_EQ(f.frames.size(), 4U) << big;
    EXPECT_EQ(f.frames[0].time_ns, 1'700'000'000'123'456'789LL);
    EXPECT_EQ(f.frames[0].dst_port, 9001);
    EXPECT_EQ(f.frames[0].payload, (std::vector<std::uint8_t>{1, 2, 3}));
    EXPECT_EQ(f.frames[1].time_ns, 1'700'000'001'000'001'000LL);  // microseconds
    EXPECT_EQ(f.frames[1].dst_port, 9002);
    EXPECT_EQ(f.frames[2].time_ns, 1'700'000'002'500'000'000LL);  // half a second in 2^-20 s
    EXPECT_EQ(f.frames[2].payload, (std::vector<std::uint8_t>{5, 6}));
    EXPECT_EQ(f.frames[3].time_ns, 0);  // a simple packet has no time
    EXPECT_EQ(f.frames[3].dst_port, 9004);
  }
  std::filesystem::remove(path);
}

// Our own files converted by Wireshark's editcap to pcapng (an independent writer): the same
// frames, bit for bit, UDP and CAN (classic, FD, extended identifiers).
TEST(Pcap, ReadsEditcapsPcapngOfOurCapturesAsTheOriginals) {
  const std::string udp = temp_path("ours_udp.pcap");
  const std::string can = temp_path("ours_can.pcap");
  const std::string usb = temp_path("ours_usb.pcap");
  {
    PcapWriter w(udp, kLinktypeRaw);
    for (std::uint16_t i = 0; i < 3; ++i) {
      CapturedFrame f;
      f.time_ns = 1'700'000'000'000'000'000LL + 1'000'003 * i;
      f.payload = ccsds_packet(static_cast<std::uint16_t>(0x100 + i), i, 20 + i);
      f.src_port = 40001;
      f.dst_port = static_cast<std::uint16_t>(45001 + i);
      w.write(f);
    }
    PcapWriter c(can, kLinktypeCanSocketcan);
    CapturedFrame a;
    a.time_ns = 1'700'000'000'000'000'007LL;
    a.id = 0x123;
    a.payload = {1, 2, 3};
    c.write(a);
    CapturedFrame fd;
    fd.time_ns = a.time_ns + 5;
    fd.id = 0x1ABCDE;
    fd.flags = kFrameExtendedId | kFrameCanFd | kFrameBitRateSwitch;
    fd.payload.assign(48, 0x5A);
    c.write(fd);
    PcapWriter u(usb, kLinktypeUsbLinuxMmapped);
    CapturedFrame in;
    in.time_ns = 1'700'000'000'000'001'000LL;
    in.id = kUsbRecordedInId;
    in.payload.assign(300, 0x11);
    u.write(in);
    CapturedFrame out = in;
    out.id = kUsbRecordedOutId;
    out.payload.assign(2, 0x22);
    u.write(out);
  }
  for (const std::string& original : {udp, can, usb}) {
    const std::string ng = original + "ng";
    run("editcap -F pcapng " + original + " " + ng);
    const PcapFile a = read_pcap(original);
    const PcapFile b = read_pcap(ng);
    EXPECT_EQ(b.linktype, a.linktype);
    ASSERT_EQ(b.frames.size(), a.frames.size()) << ng;
    for (std::size_t k = 0; k < a.frames.size(); ++k) {
      EXPECT_EQ(b.frames[k].time_ns, a.frames[k].time_ns) << k;
      EXPECT_EQ(b.frames[k].payload, a.frames[k].payload) << k;
      EXPECT_EQ(b.frames[k].id, a.frames[k].id) << k;
      EXPECT_EQ(b.frames[k].flags, a.frames[k].flags) << k;
      EXPECT_EQ(b.frames[k].dst_port, a.frames[k].dst_port) << k;
    }
    std::filesystem::remove(ng);
    std::filesystem::remove(original);
  }
}

TEST(Pcap, ReaderNamesTheProblemInABadPcapng) {
  const std::string path = temp_path("bad.pcapng");
  const auto error_of = [&](const test::PcapngBuilder& b) -> std::string {
    if (!b.write(path)) return "not written";
    try {
      static_cast<void>(read_pcap(path));
    } catch (const std::runtime_error& e) {
      return e.what();
    }
    return "";
  };
  const auto has = [](const std::string& what, const std::string& part) {
    return what.find(part) != std::string::npos;
  };
  test::PcapngBuilder unknown_interface(false);
  unknown_interface.section();
  unknown_interface.interface(1, 9);
  unknown_interface.enhanced(1, 0, ipv4(17, 9001, {1}));
  EXPECT_TRUE(has(error_of(unknown_interface), "block 2: a packet on interface 1 of 1 described"))
      << error_of(unknown_interface);
  test::PcapngBuilder mixed(false);
  mixed.section();
  mixed.interface(101, 9);
  mixed.interface(227, 9);
  mixed.enhanced(0, 0, ipv4(17, 9001, {1}));
  mixed.enhanced(1, 0, std::vector<std::uint8_t>(16, 0));
  EXPECT_TRUE(has(error_of(mixed),
                  "block 4: interfaces of link types 101 and 227 (CAN, IP and USB) in one file"))
      << error_of(mixed);
  test::PcapngBuilder wifi(false);
  wifi.section();
  wifi.interface(105, 9);
  wifi.enhanced(0, 0, std::vector<std::uint8_t>(30, 0));
  EXPECT_TRUE(has(error_of(wifi), "link type 105")) << error_of(wifi);
  test::PcapngBuilder cut(false);
  cut.section();
  cut.interface(101, 9);
  cut.enhanced(0, 0, ipv4(17, 9001, {1, 2, 3, 4, 5}));
  cut.bytes.resize(cut.bytes.size() - 6);  // cut short, not bad: read up to the cut
  EXPECT_TRUE(parse_pcap(cut.bytes, "cut.pcapng").cut_short);
  test::PcapngBuilder long_block(false);  // a block longer than any record: garbage, named
  long_block.section();
  long_block.interface(101, 9);
  long_block.u32(long_block.bytes, 6);  // an enhanced packet block's header, 1 GiB long
  long_block.u32(long_block.bytes, 1U << 30U);
  long_block.bytes.resize(long_block.bytes.size() + 8, 0);
  EXPECT_TRUE(has(error_of(long_block), "block 2: block length 1073741824"))
      << error_of(long_block);
  // Found by fuzz_capture: seconds as ticks (if_tsresol 0), far in the future.
  test::PcapngBuilder late(false);
  late.section();
  late.interface(101, 0);
  late.enhanced(0, std::uint64_t{1} << 62, ipv4(17, 9001, {1}));
  EXPECT_TRUE(has(error_of(late), "block 2: a timestamp past the year 2262")) << error_of(late);
  test::PcapngBuilder late_binary(false);
  late_binary.section();
  late_binary.interface(101, 0x80 | 1);  // half seconds
  late_binary.enhanced(0, ~std::uint64_t{0}, ipv4(17, 9001, {1}));
  EXPECT_TRUE(has(error_of(late_binary), "block 2: a timestamp past the year 2262"))
      << error_of(late_binary);
  test::PcapngBuilder trailer(false);
  trailer.section();
  trailer.interface(101, 9);
  trailer.bytes.back() ^= 0x01;  // the interface block's trailing length, its high byte
  EXPECT_TRUE(has(error_of(trailer), "block 1: trailing block length differs"))
      << error_of(trailer);
  std::filesystem::remove(path);
}

TEST(Pcap, ReaderNamesTheProblemInABadFile) {
  const std::string path = temp_path("bad.pcap");
  {
    PcapWriter w(path, kLinktypeCanSocketcan);
    CapturedFrame a;
    a.payload = {1, 2};
    w.write(a);
  }
  // A record longer than any the reader takes is garbage, named.
  {
    std::fstream f(path, std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(24 + 8);
    const std::uint32_t huge = 1U << 30U;
    f.write(reinterpret_cast<const char*>(&huge), 4);
  }
  try {
    static_cast<void>(read_pcap(path));
    FAIL() << "a record of 1 GiB was read";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("record 0: 1073741824 bytes, more than a record holds"),
              std::string::npos)
        << e.what();
  }
  std::filesystem::remove(path);
}

// A capture killed while it wrote ends inside a record (or a pcapng block): the records before
// the cut are read and the file says it was cut short, in either format, wherever the cut falls.
TEST(Pcap, AFileCutInsideItsLastRecordIsReadUpToTheCut) {
  const std::string path = temp_path("cut.pcap");
  {
    PcapWriter w(path, kLinktypeCanSocketcan);
    for (std::uint32_t id = 1; id <= 3; ++id) {
      CapturedFrame a;
      a.id = id;
      a.payload = {1, 2};
      w.write(a);
    }
  }
  const auto whole = std::filesystem::file_size(path);
  const auto record = (whole - 24) / 3;
  EXPECT_FALSE(read_pcap(path).cut_short);
  for (const std::uintmax_t cut : {std::uintmax_t{1}, std::uintmax_t{3}, record - 16,
                                   record - 1}) {  // in the data, the header, its first byte
    std::filesystem::copy_file(path, path + ".cut",
                               std::filesystem::copy_options::overwrite_existing);
    std::filesystem::resize_file(path + ".cut", whole - cut);
    const PcapFile f = read_pcap(path + ".cut");
    EXPECT_TRUE(f.cut_short) << "cut " << cut;
    ASSERT_EQ(f.frames.size(), 2U) << "cut " << cut;
    EXPECT_EQ(f.frames[1].id, 2U);
  }
  test::PcapngBuilder ng(false);
  ng.section();
  ng.interface(101, 9);
  ng.enhanced(0, 1'000'000'000, ipv4(17, 9001, {1}));
  ng.enhanced(0, 2'000'000'000, ipv4(17, 9001, {2}));
  std::uint32_t last_block = 0;  // the last block's length, its trailing copy (little-endian)
  std::memcpy(&last_block, ng.bytes.data() + ng.bytes.size() - 4, 4);
  for (const std::size_t cut : {std::size_t{4}, std::size_t{20}, std::size_t{last_block - 4}}) {
    // its trailing length, its data, its header
    const std::vector<std::uint8_t> cut_bytes(ng.bytes.begin(),
                                              ng.bytes.end() - static_cast<std::ptrdiff_t>(cut));
    const PcapFile f = parse_pcap(cut_bytes, "cut.pcapng");
    EXPECT_TRUE(f.cut_short) << "cut " << cut;
    EXPECT_EQ(f.frames.size(), 1U) << "cut " << cut;
  }
  std::filesystem::remove(path);
  std::filesystem::remove(path + ".cut");
}

TEST(Candump, LinesInCanUtilsFormat) {
  CapturedFrame f;
  f.time_ns = 1'436'509'052'249'713'000LL;
  f.id = 0x123;
  f.payload = {0xDE, 0xAD, 0xBE, 0xEF};
  EXPECT_EQ(candump_line(f, "vcan0"), "(1436509052.249713) vcan0 123#DEADBEEF");
  f.id = 0x1ABCDE;
  f.flags = kFrameExtendedId | kFrameCanFd | kFrameBitRateSwitch;
  EXPECT_EQ(candump_line(f, "can1"), "(1436509052.249713) can1 001ABCDE##1DEADBEEF");
  f.payload.clear();
  f.flags = 0;
  f.id = 0x7FF;
  EXPECT_EQ(candump_line(f, "can0"), "(1436509052.249713) can0 7FF#");
}

TEST(Candump, ParserRoundTripsAndRefusesMalformedLines) {
  CapturedFrame f;
  f.time_ns = 1'700'000'000'000'001'000LL;
  f.id = 0x1FFFFFFF;
  f.flags = kFrameExtendedId | kFrameCanFd;
  f.payload.assign(64, 0x3C);
  std::string itf;
  const auto back = parse_candump_line(candump_line(f, "vcan0"), &itf, nullptr);
  ASSERT_TRUE(back.has_value());
  EXPECT_EQ(itf, "vcan0");
  EXPECT_EQ(back->id, f.id);
  EXPECT_EQ(back->flags, f.flags);
  EXPECT_EQ(back->payload, f.payload);
  EXPECT_EQ(back->time_ns, f.time_ns);
  for (const char* bad :
       {"", "garbage", "(1.0) can0 800#00", "(1.0) can0 12#00", "(1.0) can0 123#0",
        "(1.0) can0 123#GG", "(1.0) can0 123##", "(1.0) can0 123#000102030405060708",
        "(1.0) can0 123#R", "(1.0) can0 123456789#00"}) {
    std::string error;
    EXPECT_FALSE(parse_candump_line(bad, nullptr, &error).has_value()) << bad;
    EXPECT_FALSE(error.empty()) << bad;
  }
}

TEST(Candump, Log2longReadsOurLog) {
  const std::string path = temp_path("log.log");
  {
    std::ofstream out(path);
    CapturedFrame f;
    f.time_ns = 1'700'000'000'000'000'000LL;
    f.id = 0x321;
    f.payload = {0x01, 0x02, 0xA0};
    out << candump_line(f, "can0") << '\n';
  }
  const std::string out = run("log2long < " + path);
  // log2long prints "  can0  321   [3]  01 02 A0" (spacing per can-utils' lib.c).
  EXPECT_NE(out.find("321"), std::string::npos) << out;
  EXPECT_NE(out.find("[3]  01 02 A0"), std::string::npos) << out;
  const auto frames = read_candump_log(path);
  ASSERT_EQ(frames.size(), 1U);
  EXPECT_EQ(frames[0].payload, (std::vector<std::uint8_t>{0x01, 0x02, 0xA0}));
  std::filesystem::remove(path);
}

TEST(RecordingLink, RecordsBothDirectionsAndReplaysThem) {
  LoopbackConfig lc;
  lc.max_payload_bytes = 64;
  LoopbackPair p = make_loopback_pair(lc);
  std::ostringstream ignored;
  const std::string log_path = temp_path("rec.log");
  {
    std::ofstream log(log_path);
    RecordingLink a(*p.a, RecordingLink::Sinks{nullptr, &log, "can0", 0, 0});
    const std::uint8_t d1[2] = {1, 2};
    const std::uint8_t d2[3] = {3, 4, 5};
    ASSERT_EQ(a.send(Frame{0x10, 0, d1}), LinkStatus::ok);
    ASSERT_EQ(p.b->send(Frame{0x20, 0, d2}), LinkStatus::ok);
    std::uint8_t buf[64];
    ReceivedFrame rx;
    ASSERT_EQ(a.receive(buf, rx), LinkStatus::ok);
  }
  const auto frames = read_candump_log(log_path);
  ASSERT_EQ(frames.size(), 2U);
  EXPECT_EQ(frames[0].id, 0x10U);
  EXPECT_EQ(frames[1].id, 0x20U);
  // Replay through a fresh loopback: the same frames come out.
  LoopbackPair q = make_loopback_pair(lc);
  EXPECT_EQ(replay(frames, *q.a, false), 2U);
  std::uint8_t buf[64];
  ReceivedFrame rx;
  ASSERT_EQ(q.b->receive(buf, rx), LinkStatus::ok);
  EXPECT_EQ(rx.id, 0x10U);
  ASSERT_EQ(q.b->receive(buf, rx), LinkStatus::ok);
  EXPECT_EQ(rx.id, 0x20U);
  EXPECT_EQ(rx.size, 3U);
  std::filesystem::remove(log_path);
}

// A frame that arrived before a send but is read after it is recorded after the send, at the
// send's time: the records keep the calls' order and their times do not go back.
TEST(RecordingLink, AFrameReadAfterASendNeverGoesBackInTime) {
  LoopbackConfig lc;
  lc.max_payload_bytes = 64;
  LoopbackPair p = make_loopback_pair(lc);
  const std::string log_path = temp_path("order.log");
  const std::uint8_t d[1] = {7};
  {
    std::ofstream log(log_path);
    RecordingLink a(*p.a, RecordingLink::Sinks{nullptr, &log, "can0", 0, 0});
    ASSERT_EQ(p.b->send(Frame{0x20, 0, d}), LinkStatus::ok);  // arrives now
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
    ASSERT_EQ(a.send(Frame{0x10, 0, d}), LinkStatus::ok);
    std::uint8_t buf[64];
    ReceivedFrame rx;
    ASSERT_EQ(a.receive(buf, rx), LinkStatus::ok);  // read 5 ms after it arrived
    EXPECT_LE(rx.rx_time_ns + 4'000'000, realtime_now_ns());
  }
  const auto frames = read_candump_log(log_path);
  ASSERT_EQ(frames.size(), 2U);
  EXPECT_EQ(frames[0].id, 0x10U);
  EXPECT_EQ(frames[1].id, 0x20U);
  EXPECT_EQ(frames[1].time_ns, frames[0].time_ns);
  std::filesystem::remove(log_path);
}

}  // namespace
}  // namespace lidar_hil::drivers
