# Option values of the emulator's programs (lidar-hil-scan, lidar-hil-terrain): numbers in
# ranges and whole numbers in decimal digits, named in every refusal.
lidar_hil_library(NAME emulator_cli SOURCES option_values.cpp)

lidar_hil_test(NAME emulator_cli_test
  SOURCES option_values_test.cpp
  LIBS emulator_cli)
