# Ground-side evaluation of hazard detection: synthetic scenes, emulated scans against the
# terrain's truth, single-scan trials on the real lidar model (the paper's Fig. 11 experiment)
# and pictures of the flight software's maps (paper Figs. 8, 2c and 10). Used by the bridge's
# report and campaigns, bench/hazard and tests/integration/hazard.
lidar_hil_library(NAME hil_bridge_hazard_eval
  SOURCES
    emulated_scan.cpp
    hazard_render.cpp
    scan_trial.cpp
    scene_setup.cpp
  PUBLIC_LIBS fsw_hazard emulator_lidar emulator_terrain imaging Eigen3::Eigen
  PRIVATE_LIBS protocols)

lidar_hil_test(NAME hil_bridge_hazard_eval_test
  SOURCES scan_trial_test.cpp
  LIBS hil_bridge_hazard_eval Threads::Threads
  LABELS unit
  TIMEOUT 120)
