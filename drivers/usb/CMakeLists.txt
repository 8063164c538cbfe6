lidar_hil_library(NAME drivers_usb
  SOURCES usb_queues.cpp usb_host_link.cpp usb_device_link.cpp usb_gadget.cpp
  PUBLIC_LIBS drivers_link
  PRIVATE_LIBS PkgConfig::LIBUSB Threads::Threads)

lidar_hil_test(NAME drivers_usb_test
  SOURCES usb_queues_test.cpp
  LIBS drivers_usb
  LABELS unit TIMEOUT 30)

# Needs dummy_hcd, configfs, usb_f_fs and usbmon: runs inside the VM rig (tests/vm), which the
# main build feeds (the fuzz build does not). The ICD's worked examples (tests/conformance) are
# what it puts on and takes off the bus.
if(NOT LIDAR_HIL_FUZZ_ONLY)
  add_executable(drivers_usb_vm_test usb_link_test.cpp)
  target_link_libraries(drivers_usb_vm_test PRIVATE drivers_usb drivers_channel drivers_recording
                        conformance_vectors Threads::Threads GTest::gtest GTest::gtest_main)
  lidar_hil_target_defaults(drivers_usb_vm_test)
endif()
