// Runs inside the VM rig: our FunctionFS gadget bound to dummy_hcd's UDC, enumerated by the
// same kernel's host side, opened with libusb. The common link suite (a = host, b = gadget),
// then the gadget unbound and re-bound mid-stream.
#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>
#include <stop_token>
#include <string>
#include <thread>

#include <gtest/gtest.h>

#include "drivers/link/testing/link_suite.hpp"
#include "drivers/usb/usb_device_link.hpp"
#include "drivers/usb/usb_gadget.hpp"
#include "drivers/usb/usb_host_link.hpp"

namespace lidar_hil::drivers {
namespace {

using testing::LinkPairUnderTest;
using testing::LinkSuite;
using testing::LinkSuiteParam;

struct UsbRig {
  std::unique_ptr<UsbGadget> gadget;
  UsbDeviceLink* device = nullptr;
  UsbHostLink* host = nullptr;
};

// Gadget, device link (descriptors), bind, host link (waits for enumeration).
LinkPairUnderTest make_usb_pair(std::size_t max_payload) {
  auto gadget = std::make_shared<UsbGadget>(UsbGadgetConfig{});
  UsbDeviceConfig dc;
  dc.ffs_mount = gadget->ffs_mount();
  dc.max_payload_bytes = max_payload;
  auto device = std::make_unique<UsbDeviceLink>(dc);
  gadget->bind();
  UsbHostConfig hc;
  hc.max_payload_bytes = max_payload;
  auto host = std::make_unique<UsbHostLink>(hc);
  EXPECT_TRUE(device->wait_enabled(std::chrono::seconds(5)));
  LinkPairUnderTest t;
  t.a = std::move(host);
  t.b = std::move(device);
  t.sever_b = [gadget] { gadget->unbind(); };
  Link* b = t.b.get();
  t.cleanup = [gadget, b] {
    b->close();  // FunctionFS files closed before the gadget is taken apart
  };
  return t;
}

LinkSuiteParam usb_param() {
  LinkSuiteParam p;
  p.name = "DummyHcdFunctionFs";
  p.payload_bytes = 1024;
  p.rated_frames_per_s = 2'000.0;  // 1024-byte frames of ~120 samples: 240 000 samples/s
  p.rated_frames = 1'000;
  p.flood_frames = 2'000;
  p.a_status_after_sever = LinkStatus::peer_closed;
  p.patience = std::chrono::milliseconds(5'000);
  p.make = [] { return make_usb_pair(4096); };
  return p;
}

INSTANTIATE_TEST_SUITE_P(Usb, LinkSuite, ::testing::Values(usb_param()), testing::link_suite_name);

// A gadget bound to dummy_hcd's UDC, its device link, and the host link that opened it. Members
// go in reverse: host, device (FunctionFS files closed), then the gadget.
struct BoundGadget {
  explicit BoundGadget(const UsbHostConfig& host_config = UsbHostConfig{})
      : gadget(UsbGadgetConfig{}) {
    UsbDeviceConfig dc;
    dc.ffs_mount = gadget.ffs_mount();
    device = std::make_unique<UsbDeviceLink>(dc);
    gadget.bind();
    host = std::make_unique<UsbHostLink>(host_config);
  }
  UsbGadget gadget;
  std::unique_ptr<UsbDeviceLink> device;
  std::unique_ptr<UsbHostLink> host;
};

std::uint32_t seq_of(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | static_cast<std::uint32_t>(p[1]) << 8 |
         static_cast<std::uint32_t>(p[2]) << 16 | static_cast<std::uint32_t>(p[3]) << 24;
}

// Host streams numbered messages to the gadget; the gadget is unbound mid-stream and re-bound.
// The host must report the disconnect, reconnect by itself, and every message it reported as
// acknowledged must have reached the device; the device sees every sequence number at least
// once, in order apart from re-sent ones (a message cut by the disconnect may arrive twice).
TEST(UsbHotplug, UnbindMidStreamLosesNoAcknowledgedMessage) {
  BoundGadget rig;
  UsbGadget& gadget = rig.gadget;
  UsbDeviceLink& device = *rig.device;
  UsbHostLink& host = *rig.host;
  ASSERT_TRUE(device.wait_enabled(std::chrono::seconds(5)));

  constexpr std::uint32_t kMessages = 3'000;
  constexpr std::uint32_t kUnbindAt = 1'000;
  std::set<std::uint32_t> seen;  // the reader's; read here only after it is joined
  std::atomic<std::size_t> seen_count{0};
  std::uint32_t highest_in_order = 0;
  // jthread: an ASSERT that returns early stops and joins the reader too.
  std::jthread reader([&](const std::stop_token& stop) {
    std::vector<std::uint8_t> buf(4096);
    ReceivedFrame rx;
    while (!stop.stop_requested()) {
      const LinkStatus s = device.receive(buf, rx);
      if (s == LinkStatus::ok) {
        const std::uint32_t q = seq_of(buf.data());
        if (q == highest_in_order) ++highest_in_order;
        seen.insert(q);
        seen_count = seen.size();
      } else {
        static_cast<void>(device.wait_readable(std::chrono::milliseconds(20)));
      }
    }
  });
  std::vector<std::uint8_t> payload(700);
  bool saw_peer_closed = false;
  std::uint32_t next = 0;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (next < kMessages && std::chrono::steady_clock::now() < deadline) {
    if (next == kUnbindAt && !saw_peer_closed) {
      gadget.unbind();
      std::this_thread::sleep_for(std::chrono::milliseconds(300));
      gadget.bind();
      saw_peer_closed = true;  // set below only if the host noticed
      saw_peer_closed = host.stats().disconnects > 0 || !host.stats().connected;
      ASSERT_TRUE(saw_peer_closed) << "the host did not notice the unbind";
    }
    for (std::size_t i = 0; i < 4; ++i) payload[i] = static_cast<std::uint8_t>(next >> (8 * i));
    const LinkStatus s = host.send(Frame{0, 0, payload});
    if (s == LinkStatus::ok) {
      ++next;
    } else if (s == LinkStatus::peer_closed) {
      ASSERT_TRUE(host.wait_connected(std::chrono::seconds(10))) << "the host did not recover";
    } else {
      ASSERT_EQ(s, LinkStatus::would_block) << to_string(s);
      std::this_thread::sleep_for(std::chrono::microseconds(200));
    }
  }
  ASSERT_EQ(next, kMessages);
  // Everything sent is acknowledged once the link drains.
  const auto drain = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (host.unacknowledged() > 0 && std::chrono::steady_clock::now() < drain) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  const auto wait_reader = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  while (seen_count < kMessages && std::chrono::steady_clock::now() < wait_reader) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  reader.request_stop();
  reader.join();
  const UsbHostStats hs = host.stats();
  EXPECT_GE(hs.disconnects, 1U);
  EXPECT_GE(hs.reconnects, 1U);
  EXPECT_EQ(host.unacknowledged(), 0U);
  EXPECT_GE(hs.acknowledged, kMessages);
  EXPECT_EQ(seen.size(), kMessages)
      << "messages lost: the device saw " << seen.size() << " of " << kMessages;
  EXPECT_EQ(highest_in_order, kMessages);
  // The gadget's view: it was enabled again after the re-bind. Whether it saw DISABLE is not
  // asserted: FunctionFS drops a pending DISABLE when an ENABLE is queued behind it (f_fs.c,
  // __ffs_event_add), which happens when the service thread is descheduled across a quick
  // unbind/bind (seen under emulation); its in-flight I/O fails either way.
  EXPECT_GE(device.stats().enables, 2U);
  RecordProperty("retransmitted", static_cast<int>(hs.retransmitted));
  std::printf("unbind mid-stream: %llu disconnects, %llu re-sent, %llu acknowledged\n",
              static_cast<unsigned long long>(hs.disconnects),
              static_cast<unsigned long long>(hs.retransmitted),
              static_cast<unsigned long long>(hs.acknowledged));
}

// The speed the rig asked dummy_hcd for: LIDAR_HIL_USB_SPEED=full when the guest loaded it with
// is_high_speed=0 (then every test of this binary runs at full speed, 64-byte bulk packets),
// high otherwise (dummy_hcd's default).
bool expect_full_speed() {
  const char* v = std::getenv("LIDAR_HIL_USB_SPEED");
  return v != nullptr && std::string(v) == "full";
}

// The kernel's own view of the device, apart from libusb: /sys/bus/usb/devices/*/speed in Mbit/s.
std::string sysfs_speed_of(std::uint16_t vid, std::uint16_t pid) {
  namespace fs = std::filesystem;
  auto read = [](const fs::path& p) {
    std::ifstream f(p);
    std::string v;
    f >> v;
    return v;
  };
  char want_vid[8];
  char want_pid[8];
  std::snprintf(want_vid, sizeof want_vid, "%04x", vid);
  std::snprintf(want_pid, sizeof want_pid, "%04x", pid);
  std::error_code ec;
  for (const auto& d : fs::directory_iterator("/sys/bus/usb/devices", ec)) {
    if (read(d.path() / "idVendor") == want_vid && read(d.path() / "idProduct") == want_pid) {
      return read(d.path() / "speed");
    }
  }
  return "absent";
}

TEST(UsbSpeed, EnumeratesAtTheRigsSpeedWithThatSpeedsBulkPacketSize) {
  BoundGadget rig;
  UsbDeviceLink& device = *rig.device;
  UsbHostLink& host = *rig.host;
  ASSERT_TRUE(device.wait_enabled(std::chrono::seconds(5)));
  const bool full = expect_full_speed();
  const UsbHostStats hs = host.stats();
  // USB 2.0 9.6.6: bulk wMaxPacketSize is 64 at full speed (8..64), 512 at high speed.
  const std::uint16_t packet = full ? 64 : 512;
  EXPECT_EQ(sysfs_speed_of(0x1209, 0x0001), full ? "12" : "480");
  EXPECT_EQ(hs.max_packet_in, packet);
  EXPECT_EQ(hs.max_packet_out, packet);
  if (hs.speed != UsbSpeed::unknown) {
    EXPECT_EQ(hs.speed, full ? UsbSpeed::full : UsbSpeed::high);
  }
  // Messages that are not a multiple of the packet size, shorter than one packet, and spanning
  // many packets (4096 bytes: 64 packets at full speed) cross intact both ways.
  for (const std::size_t size : {std::size_t{1}, std::size_t{63}, std::size_t{64}, std::size_t{65},
                                 std::size_t{1000}, std::size_t{4096}}) {
    std::vector<std::uint8_t> out(size);
    for (std::size_t i = 0; i < size; ++i) out[i] = static_cast<std::uint8_t>(i * 7 + size);
    ASSERT_EQ(host.send(Frame{0, 0, out}), LinkStatus::ok) << size;
    ASSERT_EQ(device.send(Frame{0, 0, out}), LinkStatus::ok) << size;
    for (Link* l : {static_cast<Link*>(&device), static_cast<Link*>(&host)}) {
      std::vector<std::uint8_t> in(4096);
      ReceivedFrame rx;
      const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
      LinkStatus s = LinkStatus::would_block;
      while ((s = l->receive(in, rx)) == LinkStatus::would_block &&
             std::chrono::steady_clock::now() < deadline) {
        static_cast<void>(l->wait_readable(std::chrono::milliseconds(20)));
      }
      ASSERT_EQ(s, LinkStatus::ok) << size;
      ASSERT_EQ(rx.size, size);
      EXPECT_TRUE(std::equal(out.begin(), out.end(), in.begin())) << size;
    }
  }
  host.close();
  device.close();
}

// The device streams faster than the host reads: the host's receive queue (8) fills, its IN
// transfers are held, the device's writes stall and its send() answers would_block. Read late,
// every message arrives once, in order: back-pressure, not loss or duplication.
TEST(UsbHostLinkVm, FullReceiveQueueHoldsTransfersAndLosesNothing) {
  UsbHostConfig hc;
  hc.receive_queue = 8;
  BoundGadget rig(hc);
  UsbDeviceLink& device = *rig.device;
  UsbHostLink& host = *rig.host;
  ASSERT_TRUE(device.wait_enabled(std::chrono::seconds(5)));
  constexpr std::uint32_t kMessages = 300;
  std::atomic<std::uint64_t> refused{0};
  std::atomic<bool> give_up{false};
  std::thread writer([&] {
    std::vector<std::uint8_t> payload(100);
    for (std::uint32_t q = 0; q < kMessages && !give_up;) {
      for (std::size_t i = 0; i < 4; ++i) payload[i] = static_cast<std::uint8_t>(q >> (8 * i));
      payload[4] = static_cast<std::uint8_t>(q * 13U);
      const LinkStatus st = device.send(Frame{0, 0, payload});
      if (st == LinkStatus::ok) {
        ++q;
      } else {
        EXPECT_EQ(st, LinkStatus::would_block) << to_string(st);
        if (st != LinkStatus::would_block) return;
        ++refused;
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
      }
    }
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(500));  // let every queue fill
  std::vector<std::uint8_t> buf(4096);
  ReceivedFrame rx;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  std::uint32_t expect = 0;
  bool in_order = true;
  while (in_order && expect < kMessages && std::chrono::steady_clock::now() < deadline) {
    const LinkStatus st = host.receive(buf, rx);
    if (st == LinkStatus::ok) {
      EXPECT_EQ(rx.size, 100U);
      EXPECT_EQ(buf[4], static_cast<std::uint8_t>(seq_of(buf.data()) * 13U));
      in_order = seq_of(buf.data()) == expect;
      EXPECT_TRUE(in_order) << "got message " << seq_of(buf.data()) << ", expected " << expect
                            << ": reordered, lost or duplicated under back-pressure";
      ++expect;
    } else {
      static_cast<void>(host.wait_readable(std::chrono::milliseconds(20)));
    }
  }
  give_up = true;
  writer.join();
  ASSERT_EQ(expect, kMessages);
  EXPECT_GT(refused.load(), 0U) << "the device never met back-pressure: the test did not fill";
  EXPECT_EQ(host.counters().received, kMessages);
  host.close();
  device.close();
}

TEST(UsbHostLinkVm, AbsentDeviceIsNamedAfterTheTimeout) {
  UsbHostConfig c;
  c.product_id = 0xBEEF;
  c.open_timeout = std::chrono::milliseconds(300);
  try {
    UsbHostLink l(c);
    FAIL() << "opened a device that does not exist";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("1209:beef"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace lidar_hil::drivers
