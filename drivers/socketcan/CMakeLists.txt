lidar_hil_library(NAME drivers_socketcan
  SOURCES socketcan_link.cpp isotp_socket.cpp
  PUBLIC_LIBS drivers_link)

# These tests need a kernel with CAN and a vcan0 interface (mtu 72): they run inside the VM rig
# (tests/vm), which this host's kernel (no AF_CAN) cannot replace. Built here, run there (by the
# main build; the fuzz build does not feed the VM).
if(LIDAR_HIL_FUZZ_ONLY)
  return()
endif()
add_executable(drivers_socketcan_vm_test socketcan_link_test.cpp)
target_link_libraries(drivers_socketcan_vm_test PRIVATE drivers_socketcan drivers_recording Threads::Threads GTest::gtest GTest::gtest_main)
lidar_hil_target_defaults(drivers_socketcan_vm_test)

if(TARGET protocols AND EXISTS "${PROJECT_SOURCE_DIR}/protocols/isotp.hpp")
  add_executable(drivers_isotp_vm_test isotp_interop_test.cpp)
  target_link_libraries(drivers_isotp_vm_test PRIVATE drivers_socketcan protocols Threads::Threads GTest::gtest GTest::gtest_main)
  lidar_hil_target_defaults(drivers_isotp_vm_test)
endif()
