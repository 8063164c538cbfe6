# Synthetic Mars terrain with ground truth, generated tile by tile on demand (issue 3).
lidar_hil_library(NAME emulator_terrain
  SOURCES
    terrain_config.cpp
    coarse_dem.cpp
    fractal_base.cpp
    crater_field.cpp
    rock_field.cpp
    terrain_generator.cpp
    tiled_terrain.cpp
    node_block.cpp
    truth_evaluator.cpp
    function_height_source.cpp
    terrain_render.cpp
    terrain_server.cpp
    terrain_client.cpp
  PUBLIC_LIBS imaging
  PRIVATE_LIBS Boost::headers nlohmann_json::nlohmann_json Threads::Threads)

add_executable(lidar-hil-terrain terrain_cli.cpp)
target_link_libraries(lidar-hil-terrain PRIVATE emulator_terrain emulator_cli imaging
                                                nlohmann_json::nlohmann_json)
lidar_hil_target_defaults(lidar-hil-terrain)

lidar_hil_test(NAME emulator_terrain_test
  SOURCES
    counter_rng_test.cpp
    scratch_buffer_test.cpp
    terrain_config_test.cpp
    coarse_dem_test.cpp
    fractal_base_test.cpp
    crater_field_test.cpp
    rock_field_test.cpp
    terrain_generator_test.cpp
    tiled_terrain_test.cpp
    truth_evaluator_test.cpp
    terrain_render_test.cpp
    terrain_server_test.cpp
  LIBS emulator_terrain Boost::headers nlohmann_json::nlohmann_json Threads::Threads)
