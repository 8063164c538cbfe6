# Project-wide CMake helpers: target defaults, tests, and the layering check.

# Warnings on project code only; third-party headers come in through imported targets, which CMake
# marks SYSTEM, so they do not trip these. -Wsign-conversion: clang's -Wconversion has it and GCC's
# does not (for C++), so without it the g++ build CI runs passed code the clang presets rejected.
function(lidar_hil_target_defaults target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wpedantic -Wconversion -Wsign-conversion
                                           -Wshadow -Wnon-virtual-dtor -Wold-style-cast -Wcast-align
                                           )
  if(LIDAR_HIL_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()

# lidar_hil_library(NAME name SOURCES ... [PUBLIC_LIBS ...] [PRIVATE_LIBS ...])
# A static library whose include root is the repository root, so that code includes
# "protocols/messages.hpp", "emulator/terrain/tile.hpp", and so on.
function(lidar_hil_library)
  cmake_parse_arguments(ARG "" "NAME" "SOURCES;PUBLIC_LIBS;PRIVATE_LIBS" ${ARGN})
  add_library(${ARG_NAME} STATIC ${ARG_SOURCES})
  target_include_directories(${ARG_NAME} PUBLIC ${PROJECT_SOURCE_DIR})
  target_link_libraries(${ARG_NAME} PUBLIC ${ARG_PUBLIC_LIBS} PRIVATE ${ARG_PRIVATE_LIBS})
  lidar_hil_target_defaults(${ARG_NAME})
endfunction()

# lidar_hil_test(NAME name SOURCES ... LIBS ... [LABELS unit] [TIMEOUT s])
# A GoogleTest executable; each TEST becomes one ctest test carrying the labels.
function(lidar_hil_test)
  cmake_parse_arguments(ARG "" "NAME;TIMEOUT" "SOURCES;LIBS;LABELS" ${ARGN})
  if(NOT ARG_LABELS)
    set(ARG_LABELS unit)
  endif()
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 120)
  endif()
  add_executable(${ARG_NAME} ${ARG_SOURCES})
  target_link_libraries(${ARG_NAME} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main)
  lidar_hil_target_defaults(${ARG_NAME})
  gtest_discover_tests(${ARG_NAME}
    DISCOVERY_TIMEOUT 60
    DISCOVERY_MODE PRE_TEST
    PROPERTIES LABELS "${ARG_LABELS}" TIMEOUT ${ARG_TIMEOUT})
endfunction()

# Collects every target defined below `dir`.
function(_lidar_hil_collect_targets dir out)
  get_property(targets DIRECTORY "${dir}" PROPERTY BUILDSYSTEM_TARGETS)
  get_property(subdirs DIRECTORY "${dir}" PROPERTY SUBDIRECTORIES)
  foreach(sub IN LISTS subdirs)
    _lidar_hil_collect_targets("${sub}" sub_targets)
    list(APPEND targets ${sub_targets})
  endforeach()
  set(${out} ${targets} PARENT_SCOPE)
endfunction()

# The top folder a project target belongs to (protocols, drivers, emulator, ...), or "" for
# imported and third-party targets.
function(_lidar_hil_layer target out)
  set(layer "")
  if(TARGET ${target})
    get_target_property(imported ${target} IMPORTED)
    if(NOT imported)
      get_target_property(src ${target} SOURCE_DIR)
      file(RELATIVE_PATH rel "${PROJECT_SOURCE_DIR}" "${src}")
      string(REGEX REPLACE "/.*" "" layer "${rel}")
    endif()
  endif()
  set(${out} "${layer}" PARENT_SCOPE)
endfunction()

# Every project target reachable from `target` through link libraries (PUBLIC, PRIVATE, INTERFACE).
function(_lidar_hil_reachable target out)
  set(seen "")
  set(todo ${target})
  while(todo)
    list(POP_FRONT todo t)
    if(NOT TARGET ${t} OR t IN_LIST seen)
      continue()
    endif()
    list(APPEND seen ${t})
    get_target_property(imported ${t} IMPORTED)
    if(imported)
      continue()
    endif()
    get_target_property(libs ${t} LINK_LIBRARIES)
    get_target_property(ilibs ${t} INTERFACE_LINK_LIBRARIES)
    foreach(l IN LISTS libs ilibs)
      string(REGEX REPLACE "^\\$<LINK_ONLY:(.*)>$" "\\1" l "${l}")
      if(l AND TARGET ${l})
        list(APPEND todo ${l})
      endif()
    endforeach()
  endwhile()
  list(REMOVE_ITEM seen ${target})
  set(${out} ${seen} PARENT_SCOPE)
endfunction()

# DESIGN.md's table: which folder may use which. Tests, benchmarks and scripts may use anything.
# imaging/ (PNG output for ground tools) is an addition: docs/architecture.md says why; flight
# code may not link it. tests/support (the allocation counter) may be linked by any test binary;
# the check is transitive, so nothing reaches another layer through it.
set(LIDAR_HIL_ALLOWED_protocols "protocols;tests")
set(LIDAR_HIL_ALLOWED_drivers "drivers;protocols;tests")
set(LIDAR_HIL_ALLOWED_imaging "imaging;tests")
set(LIDAR_HIL_ALLOWED_emulator "emulator;imaging;tests")
set(LIDAR_HIL_ALLOWED_fsw_under_test "fsw_under_test;protocols;drivers;tests")
set(LIDAR_HIL_ALLOWED_hil_bridge "hil_bridge;emulator;fsw_under_test;protocols;drivers;imaging;tests")

function(lidar_hil_check_layering)
  _lidar_hil_collect_targets("${PROJECT_SOURCE_DIR}" all)
  set(violations "")
  foreach(t IN LISTS all)
    _lidar_hil_layer(${t} layer)
    if(NOT DEFINED LIDAR_HIL_ALLOWED_${layer})
      continue()
    endif()
    _lidar_hil_reachable(${t} deps)
    foreach(d IN LISTS deps)
      _lidar_hil_layer(${d} dlayer)
      if(dlayer AND NOT dlayer IN_LIST LIDAR_HIL_ALLOWED_${layer})
        list(APPEND violations "${t} (${layer}/) reaches ${d} (${dlayer}/)")
      endif()
    endforeach()
  endforeach()
  if(violations)
    list(JOIN violations "\n  " msg)
    message(FATAL_ERROR "Layering violation (DESIGN.md, 'Folders and what may depend on what'):\n  ${msg}")
  endif()
endfunction()
