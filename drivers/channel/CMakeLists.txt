# Messages over any link: framing, sequence numbering and loss accounting, shared by the bridge
# and the target.
lidar_hil_library(NAME drivers_channel
  SOURCES message_channel.cpp
  PUBLIC_LIBS drivers_link protocols)

# Opens any link from a one-line specification (udp:..., canfd:vcan0, usb-host, ...).
lidar_hil_library(NAME drivers_link_factory
  SOURCES link_factory.cpp
  PUBLIC_LIBS drivers_channel
  PRIVATE_LIBS drivers_udp drivers_socketcan drivers_usb)

lidar_hil_test(NAME drivers_channel_test
  SOURCES message_channel_test.cpp
  LIBS drivers_channel)

lidar_hil_test(NAME drivers_link_factory_test
  SOURCES link_factory_test.cpp
  LIBS drivers_link_factory)
