cmake_minimum_required(VERSION 3.25)
project(lidar_hil VERSION 0.1.0 LANGUAGES C CXX)

# lidar-hil: a hardware-in-the-loop rig for lidar-based hazard avoidance on planetary landers.
# The folder layout is the architecture (docs/architecture.md, DESIGN.md): one library target
# per folder or sub-folder, PRIVATE links, listed sources, and a configure-time check that the
# flight software never reaches the emulator or the bridge.

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)

option(LIDAR_HIL_WERROR "Treat warnings as errors on project targets" ON)
option(LIDAR_HIL_FUZZ "Build libFuzzer targets (clang only)" OFF)
option(LIDAR_HIL_BENCH "Build benchmarks" ON)
option(LIDAR_HIL_FUZZ_ONLY "Build only what the fuzz targets need" OFF)
set(LIDAR_HIL_SANITIZE "" CACHE STRING "Sanitizers for all targets: address,undefined | thread | empty")

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
  set(CMAKE_C_COMPILER_LAUNCHER "${CCACHE_PROGRAM}")
endif()

if(LIDAR_HIL_SANITIZE)
  add_compile_options(-fsanitize=${LIDAR_HIL_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${LIDAR_HIL_SANITIZE})
  # For the few places that must know (test support: allocation counting, MPI ranks' leak check).
  if(LIDAR_HIL_SANITIZE MATCHES "address")
    add_compile_definitions(LIDAR_HIL_SANITIZE_ADDRESS=1)
  endif()
  if(LIDAR_HIL_SANITIZE MATCHES "thread")
    add_compile_definitions(LIDAR_HIL_SANITIZE_THREAD=1)
  endif()
endif()

list(APPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")
include(LidarHil)

enable_testing()
find_package(GTest REQUIRED)
include(GoogleTest)

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(Threads REQUIRED)
find_package(Boost 1.74 REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(PNG REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBUSB REQUIRED IMPORTED_TARGET libusb-1.0)
if(NOT LIDAR_HIL_FUZZ_ONLY)
  find_package(MPI COMPONENTS CXX)  # optional: lidar-hil-campaign-mpi (hil_bridge/campaign)
  if(LIDAR_HIL_BENCH)
    find_package(benchmark REQUIRED)
  endif()
endif()

add_subdirectory(protocols)
# The fuzz build (LIDAR_HIL_FUZZ_ONLY) holds these too: the terrain and the lidar with its ray
# tracer's vector kernels, the links, the flight software (where the threads are) and the bridge
# with the closed-loop suites, whose unit and integration tests CI runs there under ASan + UBSan
# (scripts/test.sh).
add_subdirectory(imaging)
add_subdirectory(emulator)
add_subdirectory(drivers)
add_subdirectory(fsw_under_test)
add_subdirectory(hil_bridge)
if(NOT LIDAR_HIL_FUZZ_ONLY AND LIDAR_HIL_BENCH)
  add_subdirectory(bench)
endif()
add_subdirectory(tests)

# DESIGN.md's dependency table, enforced on the whole target graph (cmake/LidarHil.cmake).
lidar_hil_check_layering()
