// The loopback's virtual CAN bus holds each frame for its exact bit time. The expected bit
// counts here are derived apart from the code under test (which is protocols/bus_load's):
// a frame built as a string of '0'/'1' with its CRC from a string polynomial division and its
// stuff bits inserted into the string, hand counts of CAN FD frames, and the closed-form bounds.
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "drivers/link/loopback_link.hpp"

namespace lidar_hil::drivers {
namespace {

constexpr double kOneMbps = 1.0e6;
constexpr std::int64_t kNsPerBitAt1Mbps = 1'000;

// [ns] the loopback holds `payload` with this id on a bus of `bus` at 1 Mbit/s nominal.
std::int64_t frame_ns(BusModel bus, std::uint32_t id, std::uint32_t flags,
                      const std::vector<std::uint8_t>& payload, double data_bps = kOneMbps) {
  LoopbackConfig c;
  c.bus = bus;
  c.rates = CanBitRates{kOneMbps, data_bps};
  return loopback_frame_time_ns(c, Frame{id, flags, payload});
}

// A second method: build the frame as a string of '0'/'1', insert the stuff bits into the
// string itself, and measure its length. Classic CAN, base id only.
std::string bits_of(std::uint32_t v, int width) {
  std::string s;
  for (int i = width - 1; i >= 0; --i) s += ((v >> i) & 1U) != 0 ? '1' : '0';
  return s;
}

std::uint16_t crc15_reference(const std::string& bits) {
  // The CRC as the remainder of the polynomial division, done on a string.
  std::string work = bits;
  work.append(15, '0');
  const std::string poly = "1100010110011001";  // x^15 + x^14 + x^10 + x^8 + x^7 + x^4 + x^3 + 1
  for (std::size_t i = 0; i + poly.size() <= work.size(); ++i) {
    if (work[i] == '1') {
      for (std::size_t j = 0; j < poly.size(); ++j)
        work[i + j] = work[i + j] == poly[j] ? '0' : '1';
    }
  }
  std::uint16_t crc = 0;
  for (std::size_t i = work.size() - 15; i < work.size(); ++i)
    crc = static_cast<std::uint16_t>(crc << 1 | (work[i] == '1'));
  return crc;
}

std::string stuffed(const std::string& in) {
  std::string out;
  int run = 0;
  char last = 'x';
  for (char c : in) {
    out += c;
    run = (c == last) ? run + 1 : 1;
    last = c;
    if (run == 5) {
      const char s = c == '1' ? '0' : '1';
      out += s;
      last = s;
      run = 1;
    }
  }
  return out;
}

std::size_t classic_reference_bits(std::uint32_t id, const std::vector<std::uint8_t>& data,
                                   bool extended = false) {
  std::string f = "0";
  if (extended) {
    f += bits_of(id >> 18, 11);  // base id
    f += "11";                   // SRR, IDE
    f += bits_of(id & 0x3FFFFU, 18);
    f += "000";  // RTR, r1, r0
  } else {
    f += bits_of(id, 11);
    f += "000";  // RTR, IDE, r0
  }
  f += bits_of(static_cast<std::uint32_t>(data.size()), 4);
  for (std::uint8_t b : data) f += bits_of(b, 8);
  f += bits_of(crc15_reference(f), 15);
  return stuffed(f).size() + 1 + 2 + 7 +
         3;  // CRC delimiter, ACK slot + delimiter, EOF, intermission
}

TEST(LoopbackBus, ClassicFrameTimeIsAStringBuiltFramesBits) {
  const std::vector<std::vector<std::uint8_t>> payloads = {
      {},
      {0x00},
      {0xFF, 0xFF},
      {0x55, 0xAA, 0x55},
      {0, 0, 0, 0, 0, 0, 0, 0},
      {0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF},
      {0x12, 0x34, 0x56, 0x78, 0x9A, 0xBC, 0xDE, 0xF0}};
  for (std::uint32_t id : {0x000U, 0x7FFU, 0x123U, 0x555U, 0x0F0U}) {
    for (const auto& p : payloads) {
      const std::int64_t ns = frame_ns(BusModel::classic_can, id, 0, p);
      const auto bits = static_cast<std::int64_t>(classic_reference_bits(id, p));
      EXPECT_EQ(ns, bits * kNsPerBitAt1Mbps) << "id " << id << " len " << p.size();
      // Closed-form bounds: 47 + 8n unstuffed, plus at most floor((34 + 8n - 1) / 4) stuff bits.
      const auto n = static_cast<std::int64_t>(p.size());
      EXPECT_GE(ns, (47 + 8 * n) * kNsPerBitAt1Mbps);
      EXPECT_LE(ns, (47 + 8 * n + (34 + 8 * n - 1) / 4) * kNsPerBitAt1Mbps);
    }
  }
}

// CAN FD, id 0x2AA, no data, no BRS, by hand: SOF 0, id 01010101010, RRS 0, IDE 0, FDF 1,
// res 0, BRS 0, ESI 0, DLC 0000 -> one dynamic stuff bit (after res BRS ESI DLC3 DLC2).
// 22 header bits + 1 stuff + stuff count 4 + CRC-17 17 + 6 fixed stuff bits + 13 tail = 63.
TEST(LoopbackBus, FdEmptyFrameCountedByHand) {
  EXPECT_EQ(frame_ns(BusModel::can_fd, 0x2AA, kFrameCanFd, {}), 63 * kNsPerBitAt1Mbps);
}

// With BRS, the arbitration phase (SOF..BRS, 17 bits here, no stuffing for id 0x2AA: runs of at
// most 3) and the 13-bit tail run at the nominal rate; ESI..CRC at the data rate:
// ESI 0, DLC 1111, then 0x55 bytes (01010101...): no run of 5 anywhere -> no dynamic stuffing;
// 1 + 4 + 512 data-phase bits + 4 stuff count + 21 CRC + 7 fixed stuff bits = 549.
TEST(LoopbackBus, FdBitRateSwitchSplitsThePhases) {
  const std::vector<std::uint8_t> payload(64, 0x55);
  constexpr double kDataBps = 5.0e6;
  const double expected_ns = 1.0e9 * (30.0 / kOneMbps + 549.0 / kDataBps);  // 139 800
  EXPECT_EQ(frame_ns(BusModel::can_fd, 0x2AA, kFrameCanFd | kFrameBitRateSwitch, payload, kDataBps),
            static_cast<std::int64_t>(expected_ns));
  // Without BRS the same bits all take the nominal rate.
  EXPECT_EQ(frame_ns(BusModel::can_fd, 0x2AA, kFrameCanFd, payload, kDataBps),
            (30 + 549) * kNsPerBitAt1Mbps);
}

// A stuff condition on the last data bit: the fixed stuff bit that opens the CRC field takes the
// place of the dynamic one (ISO 11898-1:2015). 0x60 = 0110 0000 ends the data on five zeros,
// 0x70 = 0111 0000 on four: neither gets a dynamic stuff bit, so both frames are equally long.
TEST(LoopbackBus, FdFixedStuffBitReplacesADynamicOneAtTheEndOfData) {
  EXPECT_EQ(frame_ns(BusModel::can_fd, 0x2AA, kFrameCanFd, {0x55, 0x60}),
            frame_ns(BusModel::can_fd, 0x2AA, kFrameCanFd, {0x55, 0x70}));
}

// A 9-byte payload goes on the wire as 12 (the DLC table): it costs what 12 bytes with the same
// first 9 and zero padding cost.
TEST(LoopbackBus, FdPayloadsAreTimedAtTheirWireLength) {
  const std::vector<std::uint8_t> nine(9, 0x55);
  std::vector<std::uint8_t> twelve(12, 0x00);
  for (std::size_t i = 0; i < 9; ++i) twelve[i] = 0x55;
  EXPECT_EQ(frame_ns(BusModel::can_fd, 0x100, kFrameCanFd, nine),
            frame_ns(BusModel::can_fd, 0x100, kFrameCanFd, twelve));
  EXPECT_GT(frame_ns(BusModel::can_fd, 0x100, kFrameCanFd, twelve),
            frame_ns(BusModel::can_fd, 0x100, kFrameCanFd, std::vector<std::uint8_t>(8, 0x55)));
}

// A classic frame on a CAN FD bus (no kFrameCanFd) is timed as a classic frame.
TEST(LoopbackBus, ClassicFramesOnAnFdBusAreClassic) {
  const std::vector<std::uint8_t> p = {0xDE, 0xAD};
  EXPECT_EQ(frame_ns(BusModel::can_fd, 0x123, 0, p),
            static_cast<std::int64_t>(classic_reference_bits(0x123, p)) * kNsPerBitAt1Mbps);
}

TEST(LoopbackBus, ExtendedIdFramesAreTimedAsTheStringBuiltFrame) {
  for (std::uint32_t id : {0x00000000U, 0x1FFFFFFFU, 0x15555555U, 0x12345678U}) {
    for (const std::vector<std::uint8_t>& p :
         {std::vector<std::uint8_t>{}, std::vector<std::uint8_t>{0x55},
          std::vector<std::uint8_t>(8, 0x00)}) {
      EXPECT_EQ(frame_ns(BusModel::classic_can, id, kFrameExtendedId, p),
                static_cast<std::int64_t>(classic_reference_bits(id, p, true)) * kNsPerBitAt1Mbps)
          << "id " << id << " len " << p.size();
    }
  }
}

}  // namespace
}  // namespace lidar_hil::drivers
