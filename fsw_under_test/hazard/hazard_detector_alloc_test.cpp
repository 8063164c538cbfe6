// Proves the per-scan path allocates nothing: this binary links tests/support's allocation
// counter, which replaces the global operator new (after Drake's LimitMalloc).

#include <vector>

#include <gtest/gtest.h>

#include "fsw_under_test/hazard/hazard_detector.hpp"
#include "fsw_under_test/hazard/hazard_test_support.hpp"
#include "tests/support/allocation_counter.hpp"

using CountAllocations = lidar_hil::test_support::CountAllocations;

namespace lidar_hil::hazard {
namespace {

constexpr double kDeg = M_PI / 180.0;

TEST(HazardDetectorAllocation, TheCounterSeesAllocations) {
  // The control: without it a broken counter would pass the real test.
  CountAllocations counter;
  std::vector<int> v(100, 1);
  EXPECT_GE(counter.allocations(), 1);
  EXPECT_EQ(v[99], 1);
}

TEST(HazardDetectorAllocation, ScansAllocateNothingAfterInitialise) {
  // Rocky slope, tilted sensor, a lost line and bad samples: every branch of the scan path.
  const testing::HeightFn terrain = [](double x, double y) {
    const bool rock = std::sin(0.4 * x) * std::cos(0.5 * y) > 0.98;
    return 0.12 * x - 0.05 * y + (rock ? 0.7 : 0.0);
  };
  SensorPose start = testing::nadir_pose(0.0, {0.0, 0.0, 120.0});
  start.q_ls =
      start.q_ls * Eigen::Quaterniond(Eigen::AngleAxisd(3.0 * kDeg, Eigen::Vector3d::UnitY()));
  SensorPose end = start;
  end.time_s = 1.0;
  end.position_m.z() = 118.0;
  std::vector<LidarSample> samples = testing::raster_scan(start, 100, 10.0 * kDeg, terrain, 0.01);
  for (int i = 3000; i < 3200; ++i) {
    samples[static_cast<std::size_t>(i)].flags = 0;  // lost line(s)
  }
  PoseHistory poses(8);
  ASSERT_EQ(poses.append(start), PoseStatus::ok);
  ASSERT_EQ(poses.append(end), PoseStatus::ok);
  const SiteXY previous{1.0, -2.0};

  for (const PlaneFitVariant v :
       {PlaneFitVariant::paper_coarse_grid, PlaneFitVariant::per_cell_robust,
        PlaneFitVariant::least_squares}) {
    HazardConfig config;
    config.grid_cells = 110;
    config.max_samples = 10'000;
    config.variant = v;
    HazardDetector detector;
    ASSERT_TRUE(detector.initialise(config).ok());
    HazardResult result;
    long allocations = 0;
    {
      CountAllocations counter;
      for (int scan = 0; scan < 3; ++scan) {
        const ScanStatus status = detector.process_scan(samples, poses, &previous, result);
        if (status != ScanStatus::ok) {
          break;
        }
      }
      const std::vector<Eigen::Vector3d> none;
      (void)detector.process_points(none, 0.3, nullptr, result);
      allocations = counter.allocations();
    }
    EXPECT_EQ(allocations, 0) << to_string(v);
    // It did real work.
    ASSERT_TRUE(detector.process_scan(samples, poses, &previous, result) == ScanStatus::ok);
    EXPECT_GT(result.samples_used, 9000);
    EXPECT_GT(result.cells_safe, 0);
    EXPECT_GT(result.cells_hazard, 0);
  }
}

}  // namespace
}  // namespace lidar_hil::hazard
