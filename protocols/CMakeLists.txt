# protocols/: the message set, its byte layouts per link, CRCs, sequence accounting and bus-load
# arithmetic (docs/protocol.md). Pure: the C++ standard library only.
lidar_hil_library(NAME protocols
  SOURCES
    status.cpp
    crc.cpp
    quantization.cpp
    body_codec.cpp
    envelope.cpp
    sequence.cpp
    ccsds.cpp
    isotp.cpp
    can_link.cpp
    usb_framing.cpp
    bus_load.cpp
    link_accounting.cpp
)

if(LIDAR_HIL_FUZZ)
  # Coverage feedback for libFuzzer inside the decoders (tests/fuzz/).
  target_compile_options(protocols PRIVATE -fsanitize=fuzzer-no-link)
endif()

# Also in the fuzz build (LIDAR_HIL_FUZZ_ONLY), so that CI runs the decoders' unit tests under
# ASan + UBSan as well (scripts/test.sh: its `-L unit` run there).
lidar_hil_test(NAME protocols_test
  SOURCES
    messages_test.cpp
    crc_test.cpp
    quantization_test.cpp
    body_codec_test.cpp
    sequence_test.cpp
    ccsds_test.cpp
    isotp_test.cpp
    can_link_test.cpp
    usb_framing_test.cpp
    bus_load_test.cpp
    link_accounting_test.cpp
  LIBS protocols
  LABELS unit
  TIMEOUT 60)
if(NOT LIDAR_HIL_FUZZ_ONLY)
  # A binary of its own: the allocation counter replaces operator new for the whole program.
  lidar_hil_test(NAME protocols_no_heap_test
    SOURCES no_heap_test.cpp
    LIBS protocols test_allocation_counter
    LABELS unit
    TIMEOUT 60)
endif()
