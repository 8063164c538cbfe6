add_subdirectory(terrain)
add_subdirectory(lidar)
add_subdirectory(dynamics)
