# Conformance suites: the worked examples of docs/protocol.md are the golden vectors here
# (golden/*.txt); tshark decodes our UDP datagrams as an independent CCSDS decoder.
add_library(conformance_vectors STATIC golden_vectors.cpp bus_load_table.cpp)
target_include_directories(conformance_vectors PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(conformance_vectors PUBLIC protocols)
lidar_hil_target_defaults(conformance_vectors)

add_executable(protocols_golden protocols_golden.cpp)
target_link_libraries(protocols_golden PRIVATE conformance_vectors)
lidar_hil_target_defaults(protocols_golden)

lidar_hil_test(NAME protocols_conformance_test
  SOURCES protocols_conformance_test.cpp tshark_test.cpp
  LIBS conformance_vectors
  LABELS conformance
  TIMEOUT 120)
target_compile_definitions(protocols_conformance_test PRIVATE
  LIDAR_HIL_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  LIDAR_HIL_BINARY_DIR="${CMAKE_CURRENT_BINARY_DIR}")

# A second decoder written from docs/protocol.md alone (Python, no shared code).
find_package(Python3 COMPONENTS Interpreter)
if(Python3_FOUND)
  add_test(NAME protocols_icd_python_decoder
    COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/icd_decode.py
            ${CMAKE_CURRENT_SOURCE_DIR}/golden)
  set_tests_properties(protocols_icd_python_decoder PROPERTIES LABELS conformance TIMEOUT 60)
endif()

# Conformance mode (issue 8): lidar-hil-conformance checks a target against the ICD, check by
# check; here against our own target, in-process over the loopback and as a separate process
# over UDP on 127.0.0.1.
add_test(NAME conformance.target_in_process COMMAND lidar-hil-conformance --self)
# The same over the loopback with each other framing: USB bulk frames, CAN FD and classic CAN
# with ISO-TP (over the kernel's vcan in the VM rig: tests/vm).
foreach(framing usb canfd can)
  add_test(NAME conformance.target_in_process_${framing}
           COMMAND lidar-hil-conformance --self --framing ${framing})
  set_tests_properties(conformance.target_in_process_${framing} PROPERTIES
    LABELS conformance TIMEOUT 120 PASS_REGULAR_EXPRESSION "[0-9]+ passed, 0 failed")
endforeach()
add_test(NAME conformance.target_process_udp
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run_target_conformance.sh
          $<TARGET_FILE:lidar-hil-target> $<TARGET_FILE:lidar-hil-conformance>)
set_tests_properties(conformance.target_in_process conformance.target_process_udp PROPERTIES
  LABELS conformance TIMEOUT 120 PASS_REGULAR_EXPRESSION "[0-9]+ passed, 0 failed")

# The checker itself: it passes our target and fails it, check by check, with a duty switched off.
lidar_hil_test(NAME conformance_checker_test
  SOURCES checker_test.cpp
  LIBS hil_bridge
  LABELS conformance
  TIMEOUT 120)
