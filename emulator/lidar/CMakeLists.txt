# The scanning lidar model and its heightfield ray tracer (issue 4). Uses Eigen and the terrain
# HeightSource contract (a header of emulator/terrain).
lidar_hil_library(NAME emulator_lidar
  SOURCES
    patch_intersection.cpp
    heightfield_tracer.cpp
    beam_bundle.cpp
    scan_pattern.cpp
    scanning_lidar.cpp
    scan_output.cpp
  PUBLIC_LIBS Eigen3::Eigen imaging)

# The command-line scanner: a terrain scene in, a PLY point cloud and a range image out.
add_executable(lidar-hil-scan lidar_scan_cli.cpp)
target_link_libraries(lidar-hil-scan PRIVATE emulator_lidar emulator_terrain imaging)
lidar_hil_target_defaults(lidar-hil-scan)

lidar_hil_test(NAME emulator_lidar_test
  SOURCES
    patch_intersection_test.cpp
    heightfield_tracer_test.cpp
    beam_bundle_test.cpp
    scan_pattern_test.cpp
    scanning_lidar_test.cpp
    scan_output_test.cpp
  LIBS emulator_lidar emulator_terrain Threads::Threads
  LABELS unit
  TIMEOUT 120)
