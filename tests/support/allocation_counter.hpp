#pragma once
// Allocation counting for tests that prove a path never touches the heap (after Drake's
// LimitMalloc). Linking the `test_allocation_counter` library replaces the global operator new
// and delete of the whole test binary (under ThreadSanitizer, whose runtime owns them, it installs
// the sanitizer's malloc hook instead); a CountAllocations scope counts every allocation made on
// any thread while it lives.
//
//   {
//     lidar_hil::test_support::CountAllocations count;
//     detector.process_scan(...);
//     EXPECT_EQ(count.allocations(), 0);
//   }

namespace lidar_hil::test_support {

class CountAllocations {
 public:
  CountAllocations();
  ~CountAllocations();
  CountAllocations(const CountAllocations&) = delete;
  CountAllocations& operator=(const CountAllocations&) = delete;
  // Allocations since this scope began.
  [[nodiscard]] long allocations() const;
};

}  // namespace lidar_hil::test_support
