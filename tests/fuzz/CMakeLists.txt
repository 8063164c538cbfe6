# libFuzzer targets, one per decoder, each run for a bounded time as a ctest test (label fuzz)
# under ASan+UBSan (the fuzz preset), seeded with the golden vectors of docs/protocol.md.
if(NOT LIDAR_HIL_FUZZ)
  return()
endif()
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "LIDAR_HIL_FUZZ needs clang (libFuzzer); use the fuzz preset")
endif()
set(LIDAR_HIL_FUZZ_SECONDS 20 CACHE STRING "Seconds each fuzz target runs in ctest")

add_executable(fuzz_seeds fuzz_seeds.cpp ${PROJECT_SOURCE_DIR}/tests/conformance/golden_vectors.cpp)
target_include_directories(fuzz_seeds PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(fuzz_seeds PRIVATE protocols drivers_recording)
lidar_hil_target_defaults(fuzz_seeds)
add_test(NAME fuzz_seed_corpus COMMAND fuzz_seeds ${CMAKE_CURRENT_BINARY_DIR}/seeds)
set_tests_properties(fuzz_seed_corpus PROPERTIES FIXTURES_SETUP fuzz_seeds LABELS fuzz)

foreach(name udp bodies usb isotp canfd can_classic)
  add_executable(fuzz_${name} fuzz_${name}.cpp)
  target_include_directories(fuzz_${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(fuzz_${name} PRIVATE protocols)
  target_compile_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  lidar_hil_target_defaults(fuzz_${name})
  add_test(NAME fuzz_${name}
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run_fuzzer.sh $<TARGET_FILE:fuzz_${name}>
            ${CMAKE_CURRENT_BINARY_DIR}/corpus/${name} ${CMAKE_CURRENT_BINARY_DIR}/seeds/${name}
            ${LIDAR_HIL_FUZZ_SECONDS})
  set_tests_properties(fuzz_${name} PROPERTIES LABELS fuzz FIXTURES_REQUIRED fuzz_seeds TIMEOUT 120)
endforeach()

# The capture-file reader (classic pcap and pcapng), seeded with small files of each kind.
add_executable(fuzz_capture fuzz_capture.cpp)
target_include_directories(fuzz_capture PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(fuzz_capture PRIVATE drivers_recording)
target_compile_options(fuzz_capture PRIVATE -fsanitize=fuzzer)
target_link_options(fuzz_capture PRIVATE -fsanitize=fuzzer)
lidar_hil_target_defaults(fuzz_capture)
add_test(NAME fuzz_capture
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run_fuzzer.sh $<TARGET_FILE:fuzz_capture>
          ${CMAKE_CURRENT_BINARY_DIR}/corpus/capture ${CMAKE_CURRENT_BINARY_DIR}/seeds/capture
          ${LIDAR_HIL_FUZZ_SECONDS})
set_tests_properties(fuzz_capture PROPERTIES LABELS fuzz FIXTURES_REQUIRED fuzz_seeds TIMEOUT 120)
