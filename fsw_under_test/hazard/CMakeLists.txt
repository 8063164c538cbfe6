# fsw_hazard: hazard detection and safe-site selection (issue 6). Flight code: no emulator, no
# files, no heap or exceptions on the per-scan path.
lidar_hil_library(NAME fsw_hazard
  SOURCES
    georeference.cpp
    elevation_map.cpp
    hazard_config.cpp
    hazard_detector.cpp
    plane_fit.cpp
    site_selection.cpp
    smooth_surface.cpp
  PUBLIC_LIBS Eigen3::Eigen)

lidar_hil_test(NAME fsw_hazard_test
  SOURCES
    elevation_map_test.cpp
    georeference_test.cpp
    hazard_config_test.cpp
    hazard_detector_test.cpp
    plane_fit_test.cpp
    smooth_surface_test.cpp
  LIBS fsw_hazard
  LABELS unit
  TIMEOUT 60)

# Links the allocation counter (it replaces the global operator new): a binary of its own.
lidar_hil_test(NAME fsw_hazard_alloc_test
  SOURCES hazard_detector_alloc_test.cpp
  LIBS fsw_hazard test_allocation_counter
  LABELS unit
  TIMEOUT 60)
