#pragma once
// pcapng files by hand (the format dumpcap and Wireshark write by default), in either byte
// order: section header, interface description (link type, an if_name and an if_tsresol option),
// enhanced and simple packets, and a block of any other type. Header only, for the capture
// reader's unit test and the fuzz seeds (tests/fuzz/fuzz_seeds.cpp).

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>
#include <vector>

namespace lidar_hil::test {

class PcapngBuilder {
 public:
  explicit PcapngBuilder(bool big_endian) : big_(big_endian) {}

  void u16(std::vector<std::uint8_t>& b, std::uint16_t v) const {
    for (int i = 0; i < 2; ++i) {
      b.push_back(static_cast<std::uint8_t>(v >> (big_ ? 8 * (1 - i) : 8 * i)));
    }
  }
  void u32(std::vector<std::uint8_t>& b, std::uint32_t v) const {
    for (int i = 0; i < 4; ++i) {
      b.push_back(static_cast<std::uint8_t>(v >> (big_ ? 8 * (3 - i) : 8 * i)));
    }
  }
  // A block of `type` around `body` (padded to 32 bits), its length before and after.
  void block(std::uint32_t type, std::vector<std::uint8_t> body) {
    body.resize((body.size() + 3) & ~std::size_t{3}, 0);
    const auto length = static_cast<std::uint32_t>(body.size() + 12);
    u32(bytes, type);
    u32(bytes, length);
    bytes.insert(bytes.end(), body.begin(), body.end());
    u32(bytes, length);
  }
  void section() {
    std::vector<std::uint8_t> b;
    u32(b, 0x1A2B3C4D);
    u16(b, 1);
    u16(b, 0);
    u32(b, 0xFFFFFFFF);  // section length unknown
    u32(b, 0xFFFFFFFF);
    block(0x0A0D0D0A, b);
  }
  // tsresol: the if_tsresol option's byte, or -1 for none (microseconds).
  void interface(std::uint16_t linktype, int tsresol, std::uint32_t snaplen = 0) {
    std::vector<std::uint8_t> b;
    u16(b, linktype);
    u16(b, 0);
    u32(b, snaplen);
    u16(b, 2);  // if_name "lo" (passed over)
    u16(b, 2);
    b.insert(b.end(), {'l', 'o', 0, 0});
    if (tsresol >= 0) {
      u16(b, 9);
      u16(b, 1);
      b.insert(b.end(), {static_cast<std::uint8_t>(tsresol), 0, 0, 0});
    }
    u16(b, 0);  // opt_endofopt
    u16(b, 0);
    block(1, b);
  }
  void enhanced(std::uint32_t interface_id, std::uint64_t ticks,
                const std::vector<std::uint8_t>& data) {
    std::vector<std::uint8_t> b;
    u32(b, interface_id);
    u32(b, static_cast<std::uint32_t>(ticks >> 32));
    u32(b, static_cast<std::uint32_t>(ticks));
    u32(b, static_cast<std::uint32_t>(data.size()));
    u32(b, static_cast<std::uint32_t>(data.size()));
    b.insert(b.end(), data.begin(), data.end());
    block(6, b);
  }
  void simple(const std::vector<std::uint8_t>& data) {
    std::vector<std::uint8_t> b;
    u32(b, static_cast<std::uint32_t>(data.size()));
    b.insert(b.end(), data.begin(), data.end());
    block(3, b);
  }
  // False when the file cannot be written.
  [[nodiscard]] bool write(const std::string& path) const {
    std::FILE* f = std::fopen(path.c_str(), "wb");
    if (f == nullptr) return false;
    const bool all = std::fwrite(bytes.data(), 1, bytes.size(), f) == bytes.size();
    return std::fclose(f) == 0 && all;
  }

  std::vector<std::uint8_t> bytes;

 private:
  bool big_;
};

}  // namespace lidar_hil::test
