# Closed-loop and cross-module suites (label integration). One sub-folder per topic.
add_subdirectory(lidar)
add_subdirectory(hazard)
add_subdirectory(guidance)
add_subdirectory(closed_loop)
add_subdirectory(report)
add_subdirectory(cli)
add_subdirectory(campaign)
