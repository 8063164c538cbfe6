# The target side: the flight software's executive (scan assembly, hazard detection, guidance)
# and, with the closed-loop issue, the executable around it.
lidar_hil_library(NAME fsw_target
  SOURCES scan_assembler.cpp executive.cpp target_loop.cpp
  PUBLIC_LIBS protocols drivers_channel fsw_hazard fsw_guidance Eigen3::Eigen)

lidar_hil_test(NAME fsw_target_test
  SOURCES scan_assembler_test.cpp executive_test.cpp target_loop_test.cpp
  LIBS fsw_target drivers_udp test_allocation_counter)

# The target as a program of its own, over any link (udp, can, canfd, usb-host).
add_executable(lidar-hil-target target_main.cpp)
target_link_libraries(lidar-hil-target PRIVATE fsw_target drivers_link_factory drivers_faults)
lidar_hil_target_defaults(lidar-hil-target)
