// Runs inside the VM rig: our ISO-TP codec (protocols/isotp.hpp) over a raw SocketCAN link
// against the kernel's CAN_ISOTP (net/can/isotp.c) as the independent peer, both directions,
// classic CAN (TX_DL 8, padded) and CAN FD (TX_DL 64), single- and multi-frame payloads up to
// the 4095-byte maximum, with and without the receiver asking for blocks and separation time.
#include <algorithm>
#include <cstdio>
#include <ostream>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "drivers/socketcan/isotp_socket.hpp"
#include "drivers/socketcan/socketcan_link.hpp"
#include "protocols/isotp.hpp"

namespace lidar_hil::drivers {
namespace {

constexpr std::uint32_t kDataId = 0x7E0;  // the sender's data frames
constexpr std::uint32_t kFcId = 0x7E8;    // the receiver's flow control
constexpr auto kPatience = std::chrono::seconds(5);

struct Case {
  bool fd;
  std::size_t size;
  std::uint8_t block_size;
  std::uint8_t st_min;
};

// gtest prints a failing case with this instead of its bytes.
void PrintTo(const Case& c, std::ostream* os) {
  *os << (c.fd ? "CAN FD, " : "classic CAN, ") << c.size << " bytes, BS " << int{c.block_size}
      << ", STmin " << int{c.st_min};
}

std::string case_name(const ::testing::TestParamInfo<Case>& info) {
  return std::string(info.param.fd ? "Fd" : "Classic") + std::to_string(info.param.size) +
         "BytesBs" + std::to_string(info.param.block_size) + "St" +
         std::to_string(info.param.st_min);
}

std::vector<std::uint8_t> pattern(std::size_t n) {
  std::vector<std::uint8_t> v(n);
  for (std::size_t i = 0; i < n; ++i) v[i] = static_cast<std::uint8_t>(i * 7U + (i >> 8));
  return v;
}

Frame to_frame(const protocols::CanFrame& f) {
  std::uint32_t flags = 0;
  if (f.fd) flags |= kFrameCanFd;
  if (f.brs) flags |= kFrameBitRateSwitch;
  if (f.extended) flags |= kFrameExtendedId;
  return Frame{f.id, flags, f.payload()};
}

protocols::CanFrame from_received(const ReceivedFrame& rx, const std::uint8_t* data) {
  protocols::CanFrame f;
  f.id = rx.id;
  f.extended = (rx.flags & kFrameExtendedId) != 0;
  f.fd = (rx.flags & kFrameCanFd) != 0;
  f.brs = (rx.flags & kFrameBitRateSwitch) != 0;
  f.len = static_cast<std::uint8_t>(rx.size);
  std::copy(data, data + rx.size, f.data.begin());
  return f;
}

SocketCanLink raw_link(std::uint32_t listen_id) {
  SocketCanConfig c;
  c.interface = "vcan0";
  c.fd = true;
  c.filters = {CanFilter{listen_id, 0x7FF, false}};
  return SocketCanLink(c);
}

class IsoTpInterop : public ::testing::TestWithParam<Case> {};

TEST_P(IsoTpInterop, OurSenderToKernelReceiver) {
  const Case c = GetParam();
  IsoTpSocketConfig kc;
  kc.tx_id = kFcId;
  kc.rx_id = kDataId;
  kc.fd = c.fd;
  kc.block_size = c.block_size;
  kc.st_min = c.st_min;
  IsoTpSocket kernel(kc);
  SocketCanLink link = raw_link(kFcId);

  protocols::IsoTpConfig oc;
  oc.tx_id = kDataId;
  oc.tx_dl = c.fd ? 64 : 8;
  oc.brs = c.fd;
  protocols::IsoTpSender sender(oc);
  const auto payload = pattern(c.size);
  ASSERT_EQ(sender.start(payload), protocols::EncodeStatus::kOk);
  const auto deadline = std::chrono::steady_clock::now() + kPatience;
  std::uint8_t buf[64];
  bool done = false;
  while (!done && std::chrono::steady_clock::now() < deadline) {
    protocols::CanFrame f;
    switch (sender.next(f)) {
      case protocols::IsoTpTxStep::kFrame:
        ASSERT_EQ(link.send(to_frame(f)), LinkStatus::ok);
        if (sender.separation_time_us() > 0) {
          std::this_thread::sleep_for(std::chrono::microseconds(sender.separation_time_us()));
        }
        break;
      case protocols::IsoTpTxStep::kWaitFlowControl: {
        ReceivedFrame rx;
        if (link.receive(buf, rx) == LinkStatus::ok) {
          // A flow control that lets the transfer go on is accepted with kOk.
          ASSERT_EQ(sender.on_flow_control(from_received(rx, buf)), protocols::DecodeStatus::kOk);
        } else {
          static_cast<void>(link.wait_readable(std::chrono::milliseconds(20)));
        }
        break;
      }
      case protocols::IsoTpTxStep::kDone:
        done = true;
        break;
      default:
        FAIL() << "our sender aborted or went idle";
    }
  }
  ASSERT_TRUE(done) << "transfer did not finish";
  std::vector<std::uint8_t> got(protocols::kIsoTpMaxPayload + 1);
  std::size_t size = 0;
  ASSERT_TRUE(kernel.wait_readable(kPatience));
  ASSERT_EQ(kernel.receive(got, size), LinkStatus::ok);
  got.resize(size);
  EXPECT_EQ(got, payload);
}

// One transfer from the kernel's sender to our receiver over a fresh pair of sockets.
struct Reception {
  bool done = false;              // our receiver gave back a whole payload
  std::vector<std::uint8_t> got;  // that payload
  // Our receiver refused a consecutive frame with kBadSequence and that frame is the one the
  // kernel sends `lost_frames` frames later: its sequence number and its bytes are those of a
  // later frame of this payload, so the frames between never reached our socket. The refusal
  // was right; the loss is the host's (a TCG guest on a loaded host), not the codec's.
  std::size_t lost_frames = 0;
  std::uint64_t socket_drops = 0;  // of them, what the kernel counted as our queue's (SO_RXQ_OVFL)
  std::string failure;             // anything else that went wrong, with the frame trace
  LinkStatus kernel_send = LinkStatus::ok;
};

// Our receiver's side of one transfer: the frames on `link` until a whole payload, a refusal or
// the deadline.
Reception read_transfer(SocketCanLink& link, const Case& c,
                        const std::vector<std::uint8_t>& payload) {
  Reception r;
  protocols::IsoTpConfig oc;
  oc.tx_id = kFcId;
  oc.tx_dl = c.fd ? 64 : 8;
  oc.brs = c.fd;
  oc.block_size = c.block_size;
  oc.st_min = c.st_min;
  protocols::IsoTpReceiver receiver(oc);
  // Payload bytes in the first frame (2-byte PCI: lengths up to 4095) and in each consecutive
  // frame (1-byte PCI), for telling which frame of the payload a consecutive frame is.
  const std::size_t ff_bytes = oc.tx_dl - 2;
  const std::size_t cf_bytes = oc.tx_dl - 1;
  std::size_t cf_accepted = 0;
  const auto deadline = std::chrono::steady_clock::now() + kPatience;
  std::uint8_t buf[64];
  std::string trace;  // what the kernel sent and what our receiver said, for a failure message
  while (!r.done && std::chrono::steady_clock::now() < deadline) {
    ReceivedFrame rx;
    if (link.receive(buf, rx) != LinkStatus::ok) {
      static_cast<void>(link.wait_readable(std::chrono::milliseconds(20)));
      continue;
    }
    protocols::CanFrame fc;
    bool send_fc = false;
    const protocols::DecodeStatus s = receiver.on_frame(from_received(rx, buf), fc, send_fc);
    char line[96];
    std::snprintf(line, sizeof line, "rx len %zu fd %d pci %02X %02X -> status %d fc %d\n", rx.size,
                  (rx.flags & kFrameCanFd) != 0 ? 1 : 0, buf[0], buf[1], static_cast<int>(s),
                  send_fc ? 1 : 0);
    trace += line;
    if (send_fc && link.send(to_frame(fc)) != LinkStatus::ok) {
      r.failure = "sending our flow control failed\n" + trace;
      return r;
    }
    const bool consecutive = rx.size > 0 && (buf[0] >> 4) == 2;
    if (s == protocols::DecodeStatus::kOk) {
      r.done = true;
    } else if (s == protocols::DecodeStatus::kIncomplete) {
      if (consecutive) ++cf_accepted;
    } else {
      if (s == protocols::DecodeStatus::kBadSequence && consecutive) {
        const std::size_t expected_sn = (cf_accepted + 1) % 16;
        const std::size_t skip = ((buf[0] & 0x0FU) + 16 - expected_sn) % 16;
        const std::size_t offset = ff_bytes + (cf_accepted + skip) * cf_bytes;
        if (skip > 0 && offset < payload.size()) {
          const std::size_t n = std::min(rx.size - 1, payload.size() - offset);
          if (std::equal(buf + 1, buf + 1 + n,
                         payload.begin() + static_cast<std::ptrdiff_t>(offset))) {
            r.lost_frames = skip;
            r.socket_drops = link.counters().dropped;
            return r;
          }
        }
      }
      r.failure = trace + "frames our socket lost (SO_RXQ_OVFL): " +
                  std::to_string(link.counters().dropped);
      return r;
    }
  }
  if (!r.done) r.failure = "transfer did not finish:\n" + trace;
  const auto got = receiver.payload();
  r.got.assign(got.begin(), got.end());
  return r;
}

Reception receive_from_kernel(const Case& c, const std::vector<std::uint8_t>& payload) {
  SocketCanLink link = raw_link(kDataId);
  IsoTpSocketConfig kc;
  kc.tx_id = kDataId;
  kc.rx_id = kFcId;
  kc.fd = c.fd;
  IsoTpSocket kernel(kc);
  LinkStatus kernel_send = LinkStatus::ok;
  Reception r;
  {
    // jthread: joined at the end of this scope, however read_transfer ended, and before the
    // sender's status is read.
    std::jthread sender([&] { kernel_send = kernel.send(payload); });
    r = read_transfer(link, c, payload);
  }
  r.kernel_send = kernel_send;
  return r;
}

TEST_P(IsoTpInterop, KernelSenderToOurReceiver) {
  const Case c = GetParam();
  const auto payload = pattern(c.size);
  // A frame lost on the way (seen once in CI: one consecutive frame of 65, under load)
  // makes our receiver drop the transfer with kBadSequence, as ISO 15765-2 says it must; that
  // refusal is checked, and the transfer is tried again, at most twice.
  constexpr int kAttempts = 3;
  for (int attempt = 1; attempt <= kAttempts; ++attempt) {
    const Reception r = receive_from_kernel(c, payload);
    if (r.lost_frames > 0) {
      std::printf(
          "attempt %d: %zu frame(s) of the kernel's never reached our socket (%llu counted as "
          "our receive queue's overflow); our receiver refused the next with kBadSequence; "
          "trying again\n",
          attempt, r.lost_frames, static_cast<unsigned long long>(r.socket_drops));
      continue;
    }
    ASSERT_TRUE(r.failure.empty()) << r.failure;
    ASSERT_TRUE(r.done);
    EXPECT_EQ(r.kernel_send, LinkStatus::ok);
    EXPECT_EQ(r.got, payload);
    return;
  }
  FAIL() << "frames were lost in each of " << kAttempts << " attempts";
}

INSTANTIATE_TEST_SUITE_P(Vcan, IsoTpInterop,
                         ::testing::Values(Case{false, 5, 0, 0}, Case{false, 7, 0, 0},
                                           Case{false, 8, 0, 0}, Case{false, 100, 0, 0},
                                           Case{false, 300, 4, 1}, Case{false, 4095, 0, 0},
                                           Case{true, 5, 0, 0}, Case{true, 62, 0, 0},
                                           Case{true, 63, 0, 0}, Case{true, 1000, 2, 0},
                                           Case{true, 4095, 0, 0}),
                         case_name);

}  // namespace
}  // namespace lidar_hil::drivers
