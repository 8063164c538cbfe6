// Runs inside the VM rig: our FunctionFS gadget bound to dummy_hcd's UDC, enumerated by the
// same kernel's host side, opened with libusb. The common link suite (a = host, b = gadget),
// then the gadget unbound and re-bound mid-stream, and the bytes on the bus against the ICD's
// (docs/protocol.md §7 and the worked examples of §13): usbmon's record of what our channels
// send, the worked examples sent as raw transfers (two frames in one, one split across two),
// and the zero-length packet after a transfer of whole packets.
#include <algorithm>
#include <atomic>
#include <cstdlib>
#include <cstring>
#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <map>
#include <poll.h>
#include <set>
#include <stop_token>
#include <string>
#include <thread>
#include <unistd.h>

#include <gtest/gtest.h>

#include "drivers/channel/message_channel.hpp"
#include "drivers/link/testing/link_suite.hpp"
#include "drivers/recording/capture.hpp"
#include "drivers/usb/usb_device_link.hpp"
#include "drivers/usb/usb_gadget.hpp"
#include "drivers/usb/usb_host_link.hpp"
#include "tests/conformance/golden_vectors.hpp"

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
  explicit BoundGadget(const UsbHostConfig& host_config = UsbHostConfig{},
                       UsbDeviceConfig device_config = UsbDeviceConfig{})
      : gadget(UsbGadgetConfig{}) {
    device_config.ffs_mount = gadget.ffs_mount();
    device = std::make_unique<UsbDeviceLink>(device_config);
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
  // The gadget's view of the same endpoints, from FunctionFS at ENABLE.
  EXPECT_EQ(device.stats().max_packet_in, packet);
  EXPECT_EQ(device.stats().max_packet_out, packet);
  // Messages that are not a multiple of the packet size, shorter than one packet, and spanning
  // many packets (2048 bytes, the ICD's largest frame: 32 packets at full speed) cross intact
  // both ways.
  for (const std::size_t size : {std::size_t{1}, std::size_t{63}, std::size_t{64}, std::size_t{65},
                                 std::size_t{1000}, std::size_t{2048}}) {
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

// Receives one frame from `link` within `timeout`: ok, or the last status (would_block when
// nothing came).
LinkStatus receive_within(Link& link, std::vector<std::uint8_t>& buffer, ReceivedFrame& rx,
                          std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  LinkStatus s = LinkStatus::would_block;
  while ((s = link.receive(buffer, rx)) == LinkStatus::would_block &&
         std::chrono::steady_clock::now() < deadline) {
    static_cast<void>(link.wait_readable(std::chrono::milliseconds(10)));
  }
  return s;
}

// A transfer of whole packets ends only with a zero-length packet (ICD §7, USB 2.0 5.8.3): without
// one, the receiver's read (2048 bytes, longer than the transfer) would wait for more and the
// frame would sit there until the next one. Each size goes alone, both ways, and must arrive
// within the deadline as one frame, and nothing after it (the zero-length packet is no frame).
TEST(UsbZeroLengthPacket, AWholeNumberOfPacketsArrivesAtOnceBothWays) {
  BoundGadget rig;
  UsbDeviceLink& device = *rig.device;
  UsbHostLink& host = *rig.host;
  ASSERT_TRUE(device.wait_enabled(std::chrono::seconds(5)));
  const std::uint16_t packet = host.stats().max_packet_in;
  ASSERT_EQ(packet, expect_full_speed() ? 64 : 512);
  ASSERT_EQ(device.stats().max_packet_in, packet);
  std::vector<std::size_t> sizes = {packet, std::size_t{2} * packet, 512, 1024, 1536};
  sizes.push_back(std::size_t{packet} + 1);  // a short last packet: no zero-length one needed
  std::vector<std::uint8_t> in(4096);
  for (const std::size_t size : sizes) {
    std::vector<std::uint8_t> out(size);
    for (std::size_t i = 0; i < size; ++i) out[i] = static_cast<std::uint8_t>(i * 13 + size);
    for (const bool to_host : {true, false}) {
      SCOPED_TRACE(std::to_string(size) + (to_host ? " bytes IN" : " bytes OUT"));
      Link& from = to_host ? static_cast<Link&>(device) : static_cast<Link&>(host);
      Link& to = to_host ? static_cast<Link&>(host) : static_cast<Link&>(device);
      const auto sent_at = std::chrono::steady_clock::now();
      ASSERT_EQ(from.send(Frame{0, 0, out}), LinkStatus::ok);
      ReceivedFrame rx;
      ASSERT_EQ(receive_within(to, in, rx, std::chrono::seconds(2)), LinkStatus::ok)
          << "not delivered: the transfer was not ended by a zero-length packet";
      const auto took = std::chrono::steady_clock::now() - sent_at;
      ASSERT_EQ(rx.size, size);
      EXPECT_TRUE(std::equal(out.begin(), out.end(), in.begin()));
      EXPECT_LT(took, std::chrono::milliseconds(500));
      EXPECT_EQ(receive_within(to, in, rx, std::chrono::milliseconds(50)), LinkStatus::would_block)
          << "a frame of " << rx.size << " bytes after it";
    }
  }
  EXPECT_EQ(host.stats().disconnects, 0U);
}

// A device transfer longer than the host reads at a time (a conformant device may send several
// frames in one): the host's reads are whole packets, so the transfer fills one and goes on in
// the next, where a read ending inside a packet would overflow and lose the device.
TEST(UsbZeroLengthPacket, ATransferLongerThanTheHostsReadArrivesInPieces) {
  UsbDeviceConfig dc;
  dc.max_payload_bytes = 5000;
  BoundGadget rig(UsbHostConfig{}, dc);  // the host reads 2048 bytes at a time
  UsbDeviceLink& device = *rig.device;
  UsbHostLink& host = *rig.host;
  ASSERT_TRUE(device.wait_enabled(std::chrono::seconds(5)));
  std::vector<std::uint8_t> out(5000);
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = static_cast<std::uint8_t>(i * 7 + 1);
  ASSERT_EQ(device.send(Frame{0, 0, out}), LinkStatus::ok);
  std::vector<std::uint8_t> got;
  std::vector<std::uint8_t> in(4096);
  ReceivedFrame rx;
  std::vector<std::size_t> pieces;
  while (got.size() < out.size() &&
         receive_within(host, in, rx, std::chrono::seconds(2)) == LinkStatus::ok) {
    pieces.push_back(rx.size);
    got.insert(got.end(), in.begin(), in.begin() + static_cast<std::ptrdiff_t>(rx.size));
  }
  EXPECT_EQ(pieces, (std::vector<std::size_t>{2048, 2048, 904}));
  EXPECT_EQ(got, out);
  EXPECT_EQ(host.stats().disconnects, 0U);
  EXPECT_TRUE(host.stats().connected);
}

// The ICD's worked examples on USB (docs/protocol.md §13; golden_vectors.hpp, which the
// conformance suite holds to the document) by name.
std::map<std::string, conformance::GoldenVector> usb_examples() {
  std::map<std::string, conformance::GoldenVector> v;
  for (conformance::GoldenVector& g : conformance::make_golden_vectors()) {
    if (g.link == conformance::Link::kUsb) v.emplace(g.name, std::move(g));
  }
  return v;
}

std::vector<std::uint8_t> example_bytes(const std::map<std::string, conformance::GoldenVector>& v,
                                        const std::string& name) {
  return conformance::parse_hex(v.at(name).lines.at(0));
}

// Receives messages on `channel` until `n` arrived or 5 s passed.
std::vector<protocols::Message> receive_messages(MessageChannel& channel, std::size_t n) {
  std::vector<protocols::Message> got;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
  protocols::Message m;
  while (got.size() < n && std::chrono::steady_clock::now() < deadline) {
    if (channel.receive_blocking(m, std::chrono::milliseconds(50)) == ChannelStatus::ok) {
      got.push_back(m);
    }
  }
  return got;
}

void expect_examples(const std::vector<protocols::Message>& got,
                     const std::map<std::string, conformance::GoldenVector>& v,
                     const std::vector<std::string>& names) {
  ASSERT_EQ(got.size(), names.size());
  for (std::size_t i = 0; i < names.size(); ++i) {
    SCOPED_TRACE(names[i]);
    const protocols::Message& want = v.at(names[i]).message;
    EXPECT_EQ(got[i].source, want.source);
    EXPECT_EQ(got[i].sequence, want.sequence);
    EXPECT_TRUE(got[i].body == want.body);
  }
}

// What a third-party end implementing the ICD puts on the bus: the worked examples as raw
// transfers, two frames in one transfer, a frame split across two, a transfer with junk before a
// frame. Each end's channel over our link decodes every one of them.
TEST(UsbIcdBytes, TheWorkedExamplesAsRawTransfersAreDecodedOnBothEnds) {
  BoundGadget rig;
  UsbDeviceLink& device = *rig.device;
  UsbHostLink& host = *rig.host;
  ASSERT_TRUE(device.wait_enabled(std::chrono::seconds(5)));
  const auto v = usb_examples();
  const auto cat = [](std::vector<std::uint8_t> a, const std::vector<std::uint8_t>& b) {
    a.insert(a.end(), b.begin(), b.end());
    return a;
  };
  const auto send_raw = [](Link& link, const std::vector<std::uint8_t>& bytes) {
    ASSERT_EQ(link.send(Frame{0, 0, bytes}), LinkStatus::ok);
  };
  // Device to host: the emulator's examples.
  {
    MessageChannel at_host(host, Framing::usb_bulk, protocols::Node::kTarget);
    send_raw(device, cat(example_bytes(v, "ScanHeader"), example_bytes(v, "SampleBlock")));
    const auto end = example_bytes(v, "ScanEnd");
    send_raw(device, {end.begin(), end.begin() + 10});
    send_raw(device, cat({end.begin() + 10, end.end()}, example_bytes(v, "NavState")));
    send_raw(device, cat({0x00, 0x4C, 0x48, 0x49, 0x00, 0xFF}, example_bytes(v, "Heartbeat")));
    send_raw(device, example_bytes(v, "Status"));
    expect_examples(receive_messages(at_host, 6), v,
                    {"ScanHeader", "SampleBlock", "ScanEnd", "NavState", "Heartbeat", "Status"});
    EXPECT_EQ(at_host.counters().decode.rejected(), 0U);
  }
  // Host to device: the target's.
  {
    MessageChannel at_device(device, Framing::usb_bulk, protocols::Node::kEmulator);
    send_raw(host, cat(example_bytes(v, "ScanRequest"), example_bytes(v, "ThrustCommand")));
    const auto site = example_bytes(v, "SiteReport");
    send_raw(host, {site.begin(), site.begin() + 3});  // inside the sync word
    send_raw(host, {site.begin() + 3, site.end()});
    expect_examples(receive_messages(at_device, 3), v,
                    {"ScanRequest", "ThrustCommand", "SiteReport"});
    EXPECT_EQ(at_device.counters().decode.rejected(), 0U);
  }
  EXPECT_EQ(host.stats().disconnects, 0U);
}

// The kernel's own record of the bus (usbmon's binary interface, Documentation/usb/usbmon.rst):
// each read() of /dev/usbmonN is one event, its 48-byte header then its data, a record of a
// LINKTYPE_USB_LINUX pcap. The events of one bus, kept from open() on.
class UsbmonCapture {
 public:
  explicit UsbmonCapture(unsigned bus)
      : fd_(::open(("/dev/usbmon" + std::to_string(bus)).c_str(), O_RDONLY | O_CLOEXEC)) {}
  ~UsbmonCapture() {
    if (fd_ >= 0) ::close(fd_);
  }
  UsbmonCapture(const UsbmonCapture&) = delete;
  UsbmonCapture& operator=(const UsbmonCapture&) = delete;
  [[nodiscard]] bool open() const { return fd_ >= 0; }
  // The events until none came for `quiet`, as a classic pcap file (microseconds, link type 189).
  [[nodiscard]] std::vector<std::uint8_t> pcap(std::chrono::milliseconds quiet) const {
    std::vector<std::uint8_t> file;
    const auto put32 = [&](std::uint32_t x) {
      for (int i = 0; i < 4; ++i) file.push_back(static_cast<std::uint8_t>(x >> (8 * i)));
    };
    for (const std::uint32_t x : {0xA1B2C3D4U, 0x00040002U, 0U, 0U, 262144U, kLinktypeUsbLinux}) {
      put32(x);
    }
    std::vector<std::uint8_t> event(262144);
    pollfd p{fd_, POLLIN, 0};
    while (::poll(&p, 1, static_cast<int>(quiet.count())) == 1) {
      const ssize_t n = ::read(fd_, event.data(), event.size());
      if (n < 48) break;
      std::int64_t sec = 0;
      std::int32_t usec = 0;
      std::memcpy(&sec, event.data() + 16, 8);
      std::memcpy(&usec, event.data() + 24, 4);
      put32(static_cast<std::uint32_t>(sec));
      put32(static_cast<std::uint32_t>(usec));
      put32(static_cast<std::uint32_t>(n));
      put32(static_cast<std::uint32_t>(n));
      file.insert(file.end(), event.begin(), event.begin() + n);
    }
    return file;
  }

 private:
  int fd_;
};

// The bus and address of the device VID:PID (sysfs busnum, devnum); false when absent.
bool sysfs_address_of(std::uint16_t vid, std::uint16_t pid, unsigned& bus, unsigned& address) {
  namespace fs = std::filesystem;
  char want_vid[8];
  char want_pid[8];
  std::snprintf(want_vid, sizeof want_vid, "%04x", vid);
  std::snprintf(want_pid, sizeof want_pid, "%04x", pid);
  std::error_code ec;
  for (const auto& d : fs::directory_iterator("/sys/bus/usb/devices", ec)) {
    std::string v;
    std::string p;
    std::ifstream(d.path() / "idVendor") >> v;
    std::ifstream(d.path() / "idProduct") >> p;
    if (v == want_vid && p == want_pid) {
      std::ifstream(d.path() / "busnum") >> bus;
      std::ifstream(d.path() / "devnum") >> address;
      return true;
    }
  }
  return false;
}

// What our channels put on the bus is the ICD's worked example, byte for byte: each end sends the
// examples of its side (sequence count 5, as the examples have it), and the kernel's usbmon
// record of the bus, read back by our pcap reader, holds exactly the example's bytes as the
// transfer's data: IN completions for the emulator's, OUT submissions for the target's.
TEST(UsbIcdBytes, WhatOurChannelsSendIsTheWorkedExampleOnTheBus) {
  BoundGadget rig;
  UsbDeviceLink& device = *rig.device;
  UsbHostLink& host = *rig.host;
  ASSERT_TRUE(device.wait_enabled(std::chrono::seconds(5)));
  unsigned bus = 0;
  unsigned address = 0;
  ASSERT_TRUE(sysfs_address_of(0x1209, 0x0001, bus, address));
  const UsbmonCapture usbmon(bus);
  ASSERT_TRUE(usbmon.open()) << "/dev/usbmon" << bus << ": " << std::strerror(errno)
                             << " (is usbmon loaded?)";
  const auto v = usb_examples();
  MessageChannel emulator(device, Framing::usb_bulk, protocols::Node::kEmulator);
  MessageChannel target(host, Framing::usb_bulk, protocols::Node::kTarget);
  const std::vector<std::string> from_emulator = {"ScanHeader", "SampleBlock", "ScanEnd",
                                                  "NavState",   "Heartbeat",   "Status"};
  const std::vector<std::string> from_target = {"ScanRequest", "ThrustCommand", "SiteReport"};
  for (const auto* names : {&from_emulator, &from_target}) {
    for (const std::string& name : *names) {
      const protocols::Message& m = v.at(name).message;
      MessageChannel& sender = m.source == protocols::Node::kEmulator ? emulator : target;
      sender.set_next_sequence(m.stream(), m.sequence);
      ASSERT_EQ(sender.send_blocking(m.body, std::chrono::seconds(2)), ChannelStatus::ok) << name;
    }
  }
  // Every message reaches the other end too.
  expect_examples(receive_messages(target, from_emulator.size()), v, from_emulator);
  expect_examples(receive_messages(emulator, from_target.size()), v, from_target);
  const std::vector<std::uint8_t> file = usbmon.pcap(std::chrono::milliseconds(300));
  const PcapFile capture = parse_pcap(file, "usbmon" + std::to_string(bus));
  std::vector<std::vector<std::uint8_t>> in;
  std::vector<std::vector<std::uint8_t>> out;
  for (const CapturedFrame& f : capture.frames) {
    if (f.id >> 8U != usb_capture_id(bus, address, 0) >> 8U) continue;
    (usb_capture_in(f.id) ? in : out).push_back(f.payload);
  }
  ASSERT_EQ(in.size(), from_emulator.size());
  ASSERT_EQ(out.size(), from_target.size());
  for (std::size_t i = 0; i < in.size(); ++i) {
    EXPECT_EQ(conformance::hex(in[i].data(), in[i].size()), v.at(from_emulator[i]).lines.at(0))
        << from_emulator[i];
  }
  for (std::size_t i = 0; i < out.size(); ++i) {
    EXPECT_EQ(conformance::hex(out[i].data(), out[i].size()), v.at(from_target[i]).lines.at(0))
        << from_target[i];
  }
}

}  // namespace
}  // namespace lidar_hil::drivers
