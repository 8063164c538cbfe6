# The transfer framing alone (no libusb): the links and the capture files (drivers/recording) use it.
lidar_hil_library(NAME drivers_usb_framing
  SOURCES usb_framing.cpp)

lidar_hil_library(NAME drivers_usb
  SOURCES usb_queues.cpp usb_host_link.cpp usb_device_link.cpp usb_gadget.cpp
  PUBLIC_LIBS drivers_link drivers_usb_framing
  PRIVATE_LIBS PkgConfig::LIBUSB Threads::Threads)

lidar_hil_test(NAME drivers_usb_test
  SOURCES usb_framing_test.cpp usb_queues_test.cpp
  LIBS drivers_usb
  LABELS unit TIMEOUT 30)

# Needs dummy_hcd, configfs and usb_f_fs: runs inside the VM rig (tests/vm), which the main build
# feeds (the fuzz build does not).
if(NOT LIDAR_HIL_FUZZ_ONLY)
  add_executable(drivers_usb_vm_test usb_link_test.cpp)
  target_link_libraries(drivers_usb_vm_test PRIVATE drivers_usb Threads::Threads GTest::gtest GTest::gtest_main)
  lidar_hil_target_defaults(drivers_usb_vm_test)
endif()
