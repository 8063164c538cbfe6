# hil_bridge/campaign/: Monte Carlo campaigns over the closed loop and single scans (issue 9):
# definitions, the forked-worker runner, results files, statistics and summaries; the
# lidar-hil-campaign program, and lidar-hil-campaign-mpi where MPI is found.
lidar_hil_library(NAME hil_bridge_campaign
  SOURCES campaign_definition.cpp statistics.cpp results_file.cpp executor.cpp progress.cpp
          runner.cpp summary.cpp scan_kind.cpp campaign_cli.cpp
  PUBLIC_LIBS hil_bridge nlohmann_json::nlohmann_json
  PRIVATE_LIBS Boost::headers)
target_compile_definitions(hil_bridge_campaign PRIVATE LIDAR_HIL_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
# The commit this build compiles, written at every build (not at configure time, which would go
# stale with the next commit): results files record it, not whatever the tree is at run time.
set(build_commit_header "${CMAKE_CURRENT_BINARY_DIR}/generated/hil_bridge/campaign/build_commit.hpp")
add_custom_target(hil_bridge_campaign_build_commit
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR} -DOUT=${build_commit_header}
          -P ${PROJECT_SOURCE_DIR}/cmake/write_build_commit.cmake
  BYPRODUCTS ${build_commit_header}
  COMMENT "Recording the build's git commit"
  VERBATIM)
add_dependencies(hil_bridge_campaign hil_bridge_campaign_build_commit)
target_include_directories(hil_bridge_campaign PRIVATE "${CMAKE_CURRENT_BINARY_DIR}/generated")

lidar_hil_test(NAME hil_bridge_campaign_test
  SOURCES campaign_definition_test.cpp statistics_test.cpp results_file_test.cpp
          progress_test.cpp runner_test.cpp summary_test.cpp executor_test.cpp scan_kind_test.cpp
  LIBS hil_bridge_campaign
  TIMEOUT 60)

add_executable(lidar-hil-campaign campaign_main.cpp)
target_link_libraries(lidar-hil-campaign PRIVATE hil_bridge_campaign)
lidar_hil_target_defaults(lidar-hil-campaign)

if(MPI_CXX_FOUND)
  add_executable(lidar-hil-campaign-mpi campaign_mpi_main.cpp)
  target_link_libraries(lidar-hil-campaign-mpi PRIVATE hil_bridge_campaign MPI::MPI_CXX)
  lidar_hil_target_defaults(lidar-hil-campaign-mpi)
endif()
