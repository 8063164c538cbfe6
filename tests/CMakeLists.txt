# Cross-module suites. Unit tests sit beside their code (name_test.cpp next to name.cpp).
# Labels: unit, integration, conformance, vm, fuzz.
add_subdirectory(support)  # the flight software's allocation tests need it in the fuzz build too
add_subdirectory(integration)
if(LIDAR_HIL_FUZZ_ONLY)
  add_subdirectory(fuzz)
  return()
endif()
add_subdirectory(build)
add_subdirectory(conformance)
add_subdirectory(vm)
