# hil_bridge/: the session between the emulator and the target, clocks, truth evaluation,
# reports and the command-line programs (issue 8).
add_subdirectory(hazard_eval)
lidar_hil_library(NAME hil_bridge
  SOURCES landing_config.cpp simulator.cpp session.cpp landing.cpp report.cpp scan_pictures.cpp
          conformance.cpp replay.cpp
  PUBLIC_LIBS nlohmann_json::nlohmann_json emulator_terrain emulator_lidar emulator_dynamics
              drivers_channel drivers_link_factory drivers_recording drivers_udp drivers_socketcan drivers_usb drivers_faults fsw_target hil_bridge_hazard_eval imaging
              protocols Eigen3::Eigen)

target_compile_definitions(hil_bridge PRIVATE LIDAR_HIL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

lidar_hil_test(NAME hil_bridge_test
  SOURCES landing_config_test.cpp replay_test.cpp
  LIBS hil_bridge)

add_executable(lidar-hil-land land_main.cpp)
target_link_libraries(lidar-hil-land PRIVATE hil_bridge)
lidar_hil_target_defaults(lidar-hil-land)

add_executable(lidar-hil-conformance conformance_main.cpp)
target_link_libraries(lidar-hil-conformance PRIVATE hil_bridge drivers_link_factory)
lidar_hil_target_defaults(lidar-hil-conformance)

add_executable(lidar-hil-replay replay_main.cpp)
target_link_libraries(lidar-hil-replay PRIVATE hil_bridge drivers_link_factory)
lidar_hil_target_defaults(lidar-hil-replay)
add_subdirectory(campaign)
