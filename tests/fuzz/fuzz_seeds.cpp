// Writes the seed corpus of every fuzz target from the golden vectors (the ICD's worked
// examples): seeds/<target>/<n>, in each target's input format.
//   fuzz_seeds DIR
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include "drivers/recording/capture.hpp"
#include "tests/conformance/golden_vectors.hpp"
#include "tests/fuzz/fuzz_frames.hpp"
#include "tests/support/pcapng_builder.hpp"

namespace {

using lidar_hil::conformance::GoldenVector;
using lidar_hil::conformance::Link;

void write(const std::filesystem::path& dir, const std::string& target, int n,
           const std::vector<std::uint8_t>& bytes) {
  std::filesystem::create_directories(dir / target);
  std::ofstream out(dir / target / std::to_string(n), std::ios::binary);
  out.write(reinterpret_cast<const char*>(bytes.data()),
            static_cast<std::streamsize>(bytes.size()));
}

}  // namespace

// The capture reader's seeds: a classic pcap of UDP datagrams (raw IP, ours), one of CAN frames,
// a pcapng (section, an Ethernet interface with nanosecond stamps, an enhanced packet of one
// datagram, a simple packet) and a pcap of USB transfers (usbmon records, both directions: the
// ICD's byte stream, `usb_frames` one transfer each IN, all of them in one OUT transfer of
// whole 512-byte packets, then split across two).
void write_capture_seeds(const std::filesystem::path& dir,
                         const std::vector<std::vector<std::uint8_t>>& usb_frames) {
  namespace drv = lidar_hil::drivers;
  std::filesystem::create_directories(dir);
  const std::vector<std::uint8_t> datagram = {0x0D, 0x01, 0xC0, 0x00, 0x00, 0x03, 1, 1, 0, 0};
  {
    drv::PcapWriter w((dir / "0").string(), drv::kLinktypeRaw);
    drv::CapturedFrame f;
    f.payload = datagram;
    f.src_port = 50000;
    f.dst_port = 50001;
    w.write(f);
    f.time_ns = 1000;
    w.write(f);
  }
  {
    drv::PcapWriter w((dir / "1").string(), drv::kLinktypeCanSocketcan);
    drv::CapturedFrame f;
    f.id = 0x105;
    f.payload = {1, 2, 3, 4};
    w.write(f);
    f.flags = drv::kFrameCanFd | drv::kFrameBitRateSwitch;
    f.payload.assign(20, 7);
    w.write(f);
  }
  lidar_hil::test::PcapngBuilder ng(false);
  ng.section();
  ng.interface(1, 9);
  std::vector<std::uint8_t> packet(12, 0);  // Ethernet: addresses, then IPv4
  packet.push_back(0x08);
  packet.push_back(0x00);
  const std::size_t udp_len = 8 + datagram.size();
  const std::vector<std::uint8_t> ip = {0x45, 0,
                                        0,    static_cast<std::uint8_t>(20 + udp_len),
                                        0,    0,
                                        0x40, 0,
                                        64,   17,
                                        0,    0,
                                        127,  0,
                                        0,    1,
                                        127,  0,
                                        0,    1,
                                        0xC3, 0x50,
                                        0xC3, 0x51,
                                        0,    static_cast<std::uint8_t>(udp_len),
                                        0,    0};
  packet.insert(packet.end(), ip.begin(), ip.end());
  packet.insert(packet.end(), datagram.begin(), datagram.end());
  ng.enhanced(0, 12345, packet);
  ng.simple(packet);
  if (!ng.write((dir / "2").string()))
    std::cerr << "fuzz_seeds: cannot write " << dir / "2"
              << "\n";
  {
    drv::PcapWriter w((dir / "3").string(), drv::kLinktypeUsbLinuxMmapped);
    drv::CapturedFrame f;
    f.id = drv::kUsbRecordedInId;
    std::vector<std::uint8_t> stream;
    for (const auto& frame : usb_frames) {
      f.payload = frame;
      w.write(f);
      stream.insert(stream.end(), frame.begin(), frame.end());
    }
    f.id = drv::kUsbRecordedOutId;
    f.payload = stream;
    f.payload.resize((stream.size() + 511) / 512 * 512, 0);
    w.write(f);
    f.payload.assign(stream.begin(),
                     stream.begin() + static_cast<std::ptrdiff_t>(stream.size() / 2));
    w.write(f);
    f.payload.assign(stream.begin() + static_cast<std::ptrdiff_t>(stream.size() / 2), stream.end());
    w.write(f);
  }
}

int main(int argc, char** argv) {
  if (argc != 2) {
    std::cerr << "usage: fuzz_seeds DIR\n";
    return 2;
  }
  const std::filesystem::path dir = argv[1];
  int n = 0;
  std::vector<std::uint8_t> usb_stream{0x3F};
  std::vector<std::vector<std::uint8_t>> usb_frames;
  std::vector<std::uint8_t> can_classic_samples{0x00, 0x03, 0x00, 0x01, 174, 174};
  for (const GoldenVector& v : lidar_hil::conformance::make_golden_vectors()) {
    ++n;
    switch (v.link) {
      case Link::kUdp: {
        const auto d = lidar_hil::conformance::parse_hex(v.lines.at(0));
        write(dir, "udp", n, d);
        std::vector<std::uint8_t> body{
            static_cast<std::uint8_t>(lidar_hil::protocols::kind_of(v.message.body))};
        body.insert(body.end(), d.begin() + 10, d.end() - 4);
        write(dir, "bodies", n, body);
        break;
      }
      case Link::kUsb: {
        const auto d = lidar_hil::conformance::parse_hex(v.lines.at(0));
        std::vector<std::uint8_t> one{0x00};
        one.insert(one.end(), d.begin(), d.end());
        write(dir, "usb", n, one);
        usb_stream.insert(usb_stream.end(), d.begin(), d.end());
        usb_frames.push_back(d);
        // The envelope alone, for the envelope decoder of the bodies target.
        write(dir, "bodies", 1000 + n, std::vector<std::uint8_t>(d.begin() + 6, d.end() - 4));
        break;
      }
      case Link::kCanFd:
      case Link::kClassicCan: {
        std::vector<std::uint8_t> frames;
        for (const auto& line : v.lines) {
          lidar_hil::protocols::CanFrame f;
          if (lidar_hil::conformance::parse_candump_line(line, f))
            lidar_hil::fuzz::append_frame(frames, f);
        }
        const bool fd = v.link == Link::kCanFd;
        if (v.message.stream().kind == lidar_hil::protocols::MessageKind::kSampleBlock) {
          if (fd) {
            write(dir, "canfd", n, frames);
          } else {
            can_classic_samples.insert(can_classic_samples.end(), frames.begin(), frames.end());
          }
        } else {
          std::vector<std::uint8_t> in{static_cast<std::uint8_t>(fd ? 1 : 0)};
          in.insert(in.end(), frames.begin(), frames.end());
          write(dir, "isotp", n, in);
        }
        break;
      }
    }
  }
  write(dir, "usb", 0, usb_stream);
  write(dir, "can_classic", 0, can_classic_samples);
  write_capture_seeds(dir / "capture", usb_frames);
  return 0;
}
