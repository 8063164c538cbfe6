add_subdirectory(cli)
add_subdirectory(terrain)
add_subdirectory(lidar)
add_subdirectory(dynamics)
