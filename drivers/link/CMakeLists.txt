lidar_hil_library(NAME drivers_link
  SOURCES link.cpp loopback_link.cpp
  PUBLIC_LIBS Threads::Threads
  PRIVATE_LIBS protocols)

lidar_hil_test(NAME drivers_link_test
  SOURCES loopback_bus_test.cpp loopback_link_test.cpp
  LIBS drivers_link Threads::Threads
  LABELS unit TIMEOUT 60)
