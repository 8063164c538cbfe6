#include "drivers/channel/link_factory.hpp"

#include <charconv>
#include <chrono>
#include <stdexcept>
#include <vector>

#include "drivers/socketcan/socketcan_link.hpp"
#include "drivers/udp/udp_link.hpp"
#include "drivers/usb/usb_device_link.hpp"
#include "drivers/usb/usb_gadget.hpp"
#include "drivers/usb/usb_host_link.hpp"

namespace lidar_hil::drivers {
namespace {

std::vector<std::string> split(const std::string& s) {
  std::vector<std::string> parts;
  std::size_t start = 0;
  for (;;) {
    const std::size_t colon = s.find(':', start);
    parts.push_back(s.substr(start, colon == std::string::npos ? colon : colon - start));
    if (colon == std::string::npos) return parts;
    start = colon + 1;
  }
}

template <class T>
T number(const std::string& text, const std::string& what, int base = 10) {
  T v{};
  const auto [end, ec] = std::from_chars(text.data(), text.data() + text.size(), v, base);
  if (ec != std::errc{} || end != text.data() + text.size()) {
    throw std::invalid_argument("link: " + what + " '" + text + "' is not a number");
  }
  return v;
}

// Where a UDP link listens when the specification does not say: on the loopback interface for a
// peer on it (127.0.0.0/8), so that nothing outside the host reaches the link; on every interface
// for a peer elsewhere (its datagrams arrive on whichever interface routes to it).
std::string default_bind_address(const std::string& peer_address) {
  return peer_address.rfind("127.", 0) == 0 ? "127.0.0.1" : "0.0.0.0";
}

}  // namespace

OpenedLink open_link(const std::string& spec) {
  const std::vector<std::string> p = split(spec);
  const std::string& kind = p[0];
  OpenedLink out;
  if (kind == "udp") {
    if (p.size() < 3 || p.size() > 5) {
      throw std::invalid_argument(
          "link: expected udp:BIND_PORT:PEER_PORT[:PEER_ADDRESS[:BIND_ADDRESS]], got '" + spec +
          "'");
    }
    UdpLinkConfig c;
    c.bind_port = number<std::uint16_t>(p[1], "udp bind port");
    c.peer_port = number<std::uint16_t>(p[2], "udp peer port");
    if (p.size() >= 4) {
      c.peer_address = p[3];
      c.bind_address = p.size() == 5 ? p[4] : default_bind_address(p[3]);
    }
    c.receive_buffer_bytes = 4 << 20;
    out.link = std::make_unique<UdpLink>(c);
    out.framing = Framing::ccsds_datagram;
  } else if (kind == "can" || kind == "canfd") {
    SocketCanConfig c;
    c.interface = p.size() > 1 && !p[1].empty() ? p[1] : "vcan0";
    c.fd = kind == "canfd";
    c.receive_buffer_bytes = 4 << 20;
    out.link = std::make_unique<SocketCanLink>(c);
    out.framing = c.fd ? Framing::can_fd : Framing::can_classic;
  } else if (kind == "usb-host") {
    UsbHostConfig c;
    if (p.size() == 3) {
      c.vendor_id = number<std::uint16_t>(p[1], "usb vendor id", 16);
      c.product_id = number<std::uint16_t>(p[2], "usb product id", 16);
    } else if (p.size() != 1) {
      throw std::invalid_argument("link: expected usb-host[:VID:PID] (hex), got '" + spec + "'");
    }
    out.link = std::make_unique<UsbHostLink>(c);
    out.framing = Framing::usb_bulk;
  } else if (kind == "usb-device") {
    UsbDeviceConfig c;
    if (p.size() > 1) c.ffs_mount = p[1];
    out.link = std::make_unique<UsbDeviceLink>(c);
    out.framing = Framing::usb_bulk;
  } else if (kind == "usb-gadget") {
    if (p.size() > 2) {
      throw std::invalid_argument("link: expected usb-gadget[:UDC], got '" + spec + "'");
    }
    UsbGadgetConfig g;
    if (p.size() == 2) g.udc = p[1];
    out.gadget = std::make_shared<UsbGadget>(g);
    UsbDeviceConfig c;
    c.ffs_mount = out.gadget->ffs_mount();
    auto device = std::make_unique<UsbDeviceLink>(c);
    out.gadget->bind();
    if (!device->wait_enabled(std::chrono::seconds(5))) {
      throw std::runtime_error("link: usb-gadget: the host did not enable the gadget within 5 s");
    }
    out.link = std::move(device);
    out.framing = Framing::usb_bulk;
  } else {
    throw std::invalid_argument(
        "link: '" + kind + "' is not one of udp, can, canfd, usb-host, usb-device, usb-gadget");
  }
  return out;
}

}  // namespace lidar_hil::drivers
