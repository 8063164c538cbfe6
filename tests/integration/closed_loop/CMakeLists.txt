# The closed loop end to end over in-process links (loopback, UDP on 127.0.0.1). CAN FD and USB
# run the same landing inside the VM rig (tests/vm).
lidar_hil_test(NAME closed_loop_test
  SOURCES closed_loop_test.cpp
  LIBS hil_bridge
  LABELS integration
  TIMEOUT 300)
target_compile_definitions(closed_loop_test PRIVATE
  LIDAR_HIL_TARGET_PROGRAM="$<TARGET_FILE:lidar-hil-target>")
add_dependencies(closed_loop_test lidar-hil-target)

# lidar-hil-land against an external target (lidar-hil-target started by hand, as a flight
# computer would be) over UDP on 127.0.0.1; over vcan0 in the VM rig (tests/vm).
add_test(NAME closed_loop.external_target_udp
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/external_target.sh
          $<TARGET_FILE:lidar-hil-land> $<TARGET_FILE:lidar-hil-target> udp)
set_tests_properties(closed_loop.external_target_udp PROPERTIES
  LABELS integration TIMEOUT 120
  PASS_REGULAR_EXPRESSION "the same landing as the in-process target's"
  FAIL_REGULAR_EXPRESSION "external_target: (lidar-hil|the landing differs)")

# lidar-hil-replay: a recorded landing replayed over UDP to a lidar-hil-target process.
add_test(NAME closed_loop.replay_udp
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/replay.sh
          $<TARGET_FILE:lidar-hil-land> $<TARGET_FILE:lidar-hil-target>
          $<TARGET_FILE:lidar-hil-replay> udp)
set_tests_properties(closed_loop.replay_udp PROPERTIES
  LABELS integration TIMEOUT 120
  PASS_REGULAR_EXPRESSION "the landing's target answered as recorded, another scene's did not"
  FAIL_REGULAR_EXPRESSION "replay: lidar-hil")
