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

# The vector cell walk of trace_bundle, one translation unit per instruction set (AVX2/FMA four
# lanes, AVX-512 eight), each compiled for its own; the tracer picks one from the CPU at run time
# and the rest of the build stays at the x86-64 baseline (cell_walk_kernel.hpp).
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$" AND
   CMAKE_CXX_COMPILER_ID MATCHES "GNU|Clang")
  target_sources(emulator_lidar PRIVATE cell_walk_avx2.cpp cell_walk_avx512.cpp
                                        plane_model_avx512.cpp)
  set_source_files_properties(cell_walk_avx2.cpp PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma")
  set_source_files_properties(cell_walk_avx512.cpp PROPERTIES COMPILE_OPTIONS
    "-mavx512f;-mavx512vl;-mavx512dq;-mavx2;-mfma")
  # The adaptive mode's plane model, vectorized by the compiler; without contracted multiply-adds
  # it gives the baseline build's bits (plane_model_rays.hpp).
  set_source_files_properties(plane_model_avx512.cpp PROPERTIES COMPILE_OPTIONS
    "-mavx512f;-mavx512vl;-mavx512dq;-ffp-contract=off")
  target_compile_definitions(emulator_lidar PRIVATE LIDAR_HIL_HAVE_VECTOR_KERNELS=1)
endif()

# The command-line scanner: a terrain scene in, a PLY point cloud and range and relief images
# out.
add_executable(lidar-hil-scan lidar_scan_cli.cpp)
target_link_libraries(lidar-hil-scan PRIVATE emulator_lidar emulator_terrain emulator_cli imaging)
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
