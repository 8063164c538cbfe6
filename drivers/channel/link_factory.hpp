#pragma once
// Opens a link from a short specification, the same way in every program (the target, the
// bridge, the conformance checker), and says which message framing goes with it.
//
//   udp:BIND_PORT:PEER_PORT[:PEER_ADDRESS[:BIND_ADDRESS]]
//                                       UDP to PEER_ADDRESS (default 127.0.0.1), listening on
//                                       BIND_ADDRESS (default 127.0.0.1 for a peer on the
//                                       loopback, 0.0.0.0 (every interface) for one elsewhere);
//                                       only the peer's datagrams are taken
//   can:IFACE  /  canfd:IFACE           SocketCAN raw socket, classic or CAN FD (vcan0 in the VM
//   rig) usb-host[:VID:PID]                  libusb host side (the flight computer)
//   usb-device[:FFS_MOUNT]              FunctionFS device side (the emulated lidar) on a gadget
//                                       set up and bound by someone else
//   usb-gadget[:UDC]                    the same on a gadget of its own: configfs and FunctionFS
//                                       set up, bound to UDC (default the first in
//                                       /sys/class/udc), enabled by the host within 5 s (needs
//                                       root, configfs, libcomposite and usb_f_fs)
//
// Throws std::invalid_argument for a malformed specification (naming the part) and
// std::system_error when the operating system refuses (no AF_CAN here, no such interface, no
// USB device).

#include <memory>
#include <string>

#include "drivers/channel/message_channel.hpp"
#include "drivers/link/link.hpp"

namespace lidar_hil::drivers {

class UsbGadget;

struct OpenedLink {
  std::shared_ptr<UsbGadget> gadget;  // usb-gadget: outlives the link (members die in reverse)
  std::unique_ptr<Link> link;
  Framing framing = Framing::ccsds_datagram;
};

[[nodiscard]] OpenedLink open_link(const std::string& spec);

}  // namespace lidar_hil::drivers
