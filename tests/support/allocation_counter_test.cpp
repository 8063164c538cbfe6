#include "tests/support/allocation_counter.hpp"

#include <memory>
#include <vector>

#include <gtest/gtest.h>

namespace lidar_hil::test_support {
namespace {

// The counter itself must be able to fail: a path that allocates is seen.
// The pointers escape to a volatile sink: an allocation nothing looks at may be elided (clang
// does at -O2), and would then rightly not be counted.
const void* volatile g_sink = nullptr;

TEST(CountAllocations, SeesEveryKindOfAllocation) {
  CountAllocations count;
  auto a = std::make_unique<int>(3);
  g_sink = a.get();
  std::vector<double> v(100);
  g_sink = v.data();
  struct alignas(64) Wide {
    double x[8];
  };
  auto w = std::make_unique<Wide>();
  g_sink = w.get();
  EXPECT_EQ(count.allocations(), 3);
}

TEST(CountAllocations, CountsNothingOutsideAScopeAndNothingForStackWork) {
  auto outside = std::make_unique<int>(1);
  CountAllocations count;
  int sum = 0;
  for (int i = 0; i < 10; ++i) sum += i;
  EXPECT_EQ(sum, 45);
  EXPECT_EQ(count.allocations(), 0);
}

}  // namespace
}  // namespace lidar_hil::test_support
