#include "emulator/terrain/scratch_buffer.hpp"

#include <thread>

#include <gtest/gtest.h>

namespace lidar_hil::terrain {
namespace {

TEST(ScratchDoubles, IsZeroedEveryTimeAndReusesTheThreadsBufferPerSlot) {
  double* first = nullptr;
  {
    ScratchDoubles a(ScratchSlot::smooth, 1000);
    ASSERT_EQ(a.size(), 1000U);
    for (std::size_t k = 0; k < a.size(); ++k) {
      ASSERT_EQ(a[k], 0.0);
      a[k] = 1.5;
    }
    first = a.data();
  }
  ScratchDoubles again(ScratchSlot::smooth, 800);  // smaller: same memory, zeroed again
  EXPECT_EQ(again.data(), first);
  for (std::size_t k = 0; k < again.size(); ++k) {
    ASSERT_EQ(again[k], 0.0);
  }
  ScratchDoubles other(ScratchSlot::rock, 800);  // another slot never aliases
  EXPECT_NE(other.data(), again.data());
}

TEST(ScratchDoubles, OtherThreadsGetTheirOwnBuffers) {
  ScratchDoubles mine(ScratchSlot::fractal, 100);
  double* theirs = nullptr;
  std::thread t([&] {
    ScratchDoubles s(ScratchSlot::fractal, 100);
    theirs = s.data();
  });
  t.join();
  EXPECT_NE(theirs, mine.data());
}

TEST(ScratchDoubles, HugeRequestsAreNotKeptByTheThread) {
  const double* huge = nullptr;
  {
    ScratchDoubles big(ScratchSlot::crater, kScratchReuseMaxDoubles + 1);
    huge = big.data();
    EXPECT_EQ(big[kScratchReuseMaxDoubles], 0.0);
  }
  ScratchDoubles small(ScratchSlot::crater, 10);
  EXPECT_NE(small.data(), huge);  // the small one lives in the thread's own buffer
}

}  // namespace
}  // namespace lidar_hil::terrain
