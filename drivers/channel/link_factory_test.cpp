#include "drivers/channel/link_factory.hpp"

#include <array>
#include <chrono>
#include <cstdint>
#include <stdexcept>
#include <string>

#include <gtest/gtest.h>

#include "drivers/udp/udp_link.hpp"

namespace lidar_hil::drivers {
namespace {

// A malformed specification is refused before anything is opened, naming what is wrong.
TEST(LinkFactory, MalformedSpecificationsNameThePart) {
  const auto refusal = [](const std::string& spec) {
    try {
      (void)open_link(spec);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("(accepted)");
  };
  EXPECT_NE(refusal("bogus").find("not one of udp, can, canfd, usb-host, usb-device, usb-gadget"),
            std::string::npos);
  EXPECT_NE(refusal("udp:9000").find("expected udp:BIND_PORT:PEER_PORT"), std::string::npos);
  EXPECT_NE(refusal("udp:9000:9001:127.0.0.1:127.0.0.1:x").find("[:PEER_ADDRESS[:BIND_ADDRESS]]"),
            std::string::npos);
  EXPECT_NE(refusal("udp:9000:9001:localhost").find("peer_address must be an IPv4 address"),
            std::string::npos);
  EXPECT_NE(refusal("udp:x:9001").find("udp bind port 'x' is not a number"), std::string::npos);
  EXPECT_NE(refusal("udp:9000:70000").find("udp peer port '70000'"), std::string::npos);
  EXPECT_NE(refusal("usb-host:1209").find("expected usb-host[:VID:PID]"), std::string::npos);
  EXPECT_NE(refusal("usb-host:12g9:0001").find("usb vendor id '12g9'"), std::string::npos);
  EXPECT_NE(refusal("usb-gadget:dummy_udc.0:x").find("expected usb-gadget[:UDC]"),
            std::string::npos);
}

TEST(LinkFactory, UdpOnLoopbackOpensWithTheDatagramFraming) {
  const OpenedLink l = open_link("udp:0:9:127.0.0.1");
  ASSERT_NE(l.link, nullptr);
  EXPECT_EQ(l.framing, Framing::ccsds_datagram);
  EXPECT_EQ(l.gadget, nullptr);
}

// The peer's address is its own, not the one the link listens on: a flight computer elsewhere is
// reached from a link bound to another address. Shown on two loopback addresses (127.0.0.2 is
// the loopback interface too): each end takes the other's datagrams, and only those.
TEST(LinkFactory, UdpPeerAddressIsNotTheBindAddress) {
  // b listens on 127.0.0.2 and sends to 127.0.0.1; a listens on 127.0.0.1 (the default for a
  // peer on the loopback) and sends to 127.0.0.2. Ports chosen by the kernel, then exchanged.
  OpenedLink b = open_link("udp:0:9:127.0.0.1:127.0.0.2");
  auto& bu = dynamic_cast<UdpLink&>(*b.link);
  OpenedLink a = open_link("udp:0:" + std::to_string(bu.local_port()) + ":127.0.0.2");
  auto& au = dynamic_cast<UdpLink&>(*a.link);
  bu.set_peer_port(au.local_port());
  const std::array<std::uint8_t, 3> ping{1, 2, 3};
  const std::array<std::uint8_t, 2> pong{4, 5};
  std::array<std::uint8_t, 64> buf{};
  ReceivedFrame rx;
  ASSERT_EQ(au.send(Frame{0, 0, ping}), LinkStatus::ok);
  ASSERT_TRUE(bu.wait_readable(std::chrono::seconds(2)));
  ASSERT_EQ(bu.receive(buf, rx), LinkStatus::ok);
  EXPECT_EQ(rx.size, ping.size());
  ASSERT_EQ(bu.send(Frame{0, 0, pong}), LinkStatus::ok);
  ASSERT_TRUE(au.wait_readable(std::chrono::seconds(2)));
  ASSERT_EQ(au.receive(buf, rx), LinkStatus::ok);
  EXPECT_EQ(rx.size, pong.size());
  // A link bound where the old specification bound it (the peer's address, 127.0.0.2) and
  // sending from there is not a's peer: its datagram is refused.
  OpenedLink c = open_link("udp:0:" + std::to_string(au.local_port()) + ":127.0.0.1:127.0.0.2");
  ASSERT_EQ(c.link->send(Frame{0, 0, ping}), LinkStatus::ok);
  EXPECT_FALSE(au.wait_readable(std::chrono::milliseconds(50)) &&
               au.receive(buf, rx) == LinkStatus::ok);
  EXPECT_EQ(au.counters().rejected, 1U);
}

// A peer off the host: the link listens on every interface (binding the peer's address, as the
// old specification did, fails: it is not ours). Nothing is sent.
TEST(LinkFactory, UdpToAPeerElsewhereListensOnEveryInterface) {
  const OpenedLink l = open_link("udp:0:9:192.0.2.1");  // TEST-NET-1: never routed
  ASSERT_NE(l.link, nullptr);
  EXPECT_NE(dynamic_cast<const UdpLink&>(*l.link).local_port(), 0);
}

}  // namespace
}  // namespace lidar_hil::drivers
