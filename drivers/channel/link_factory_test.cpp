#include "drivers/channel/link_factory.hpp"

#include <gtest/gtest.h>

#include <stdexcept>
#include <string>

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

}  // namespace
}  // namespace lidar_hil::drivers
