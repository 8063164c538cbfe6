lidar_hil_library(NAME drivers_recording
  SOURCES capture.cpp
  PUBLIC_LIBS drivers_link)
if(LIDAR_HIL_FUZZ)
  # Coverage feedback for libFuzzer inside the capture reader (tests/fuzz/fuzz_capture.cpp).
  target_compile_options(drivers_recording PRIVATE -fsanitize=fuzzer-no-link)
endif()

# Checks our files with tshark and can-utils' log2long (CI dependencies, scripts/install-deps.sh).
lidar_hil_test(NAME drivers_recording_test
  SOURCES capture_test.cpp
  LIBS drivers_recording
  LABELS integration TIMEOUT 60)

# Protocol-framed traffic (protocols/ccsds.hpp) over UDP, recorded, read back by tshark.
if(TARGET protocols)
  lidar_hil_test(NAME drivers_ccsds_capture_test
    SOURCES ccsds_capture_test.cpp
    LIBS drivers_recording drivers_udp protocols
    LABELS integration TIMEOUT 60)
endif()
