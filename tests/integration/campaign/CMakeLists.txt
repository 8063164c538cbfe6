# Campaigns end to end (issue 9): the smoke campaign through lidar-hil-campaign (forked workers),
# killed and resumed, and through mpirun -np 2 lidar-hil-campaign-mpi, with identical results.
lidar_hil_test(NAME campaign_integration_test
  SOURCES campaign_integration_test.cpp
  LIBS hil_bridge_campaign
  LABELS integration
  TIMEOUT 300)
target_compile_definitions(campaign_integration_test PRIVATE
  LIDAR_HIL_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  LIDAR_HIL_CAMPAIGN_PROGRAM="$<TARGET_FILE:lidar-hil-campaign>")
add_dependencies(campaign_integration_test lidar-hil-campaign)
if(TARGET lidar-hil-campaign-mpi)
  target_compile_definitions(campaign_integration_test PRIVATE
    LIDAR_HIL_CAMPAIGN_MPI_PROGRAM="$<TARGET_FILE:lidar-hil-campaign-mpi>"
    LIDAR_HIL_MPIEXEC="${MPIEXEC_EXECUTABLE}")
  add_dependencies(campaign_integration_test lidar-hil-campaign-mpi)
endif()
