#include "protocols/sequence.hpp"

#include <algorithm>
#include <cstdint>
#include <random>
#include <set>
#include <vector>

#include <gtest/gtest.h>

namespace lidar_hil::protocols {
namespace {

TEST(SequenceTracker, CountsAGapThenTheLateArrivalAndADuplicate) {
  SequenceTracker t(14);
  EXPECT_EQ(t.observe(10), SequenceEvent::kFirst);
  EXPECT_EQ(t.observe(11), SequenceEvent::kInOrder);
  EXPECT_EQ(t.observe(14), SequenceEvent::kGap);  // 12, 13 missing
  EXPECT_EQ(t.last_gap(), 2U);
  EXPECT_EQ(t.counts().lost, 2U);
  EXPECT_EQ(t.observe(12), SequenceEvent::kReordered);
  EXPECT_EQ(t.counts().lost, 1U);
  EXPECT_EQ(t.observe(12), SequenceEvent::kDuplicate);
  EXPECT_EQ(t.observe(14), SequenceEvent::kDuplicate);
  EXPECT_EQ(t.counts().received, 4U);
  EXPECT_EQ(t.counts().duplicated, 2U);
  EXPECT_EQ(t.counts().reordered, 1U);
  EXPECT_EQ(t.counts().lost, 1U);
}

TEST(SequenceTracker, UnwrapsAcrossTheModulus) {
  SequenceTracker t(14);
  EXPECT_EQ(t.observe(16382), SequenceEvent::kFirst);
  EXPECT_EQ(t.observe(16383), SequenceEvent::kInOrder);
  EXPECT_EQ(t.observe(0), SequenceEvent::kInOrder);
  EXPECT_EQ(t.observe(2), SequenceEvent::kGap);
  EXPECT_EQ(t.observe(16383), SequenceEvent::kDuplicate);
  EXPECT_EQ(t.observe(1), SequenceEvent::kReordered);
  EXPECT_EQ(t.counts().lost, 0U);
  EXPECT_EQ(t.highest(), 16382U + 4U);
}

TEST(SequenceTracker, EightBitCountersAndStaleCounts) {
  SequenceTracker t(8);
  EXPECT_EQ(t.observe(0), SequenceEvent::kFirst);
  EXPECT_EQ(t.observe(127), SequenceEvent::kGap);  // the largest forward jump: 126 lost
  EXPECT_EQ(t.counts().lost, 126U);
  // 127 + 128 = 255 would be half the modulus ahead: classified as behind, and older than the
  // first message: stale.
  EXPECT_EQ(t.observe(255), SequenceEvent::kStale);
  EXPECT_EQ(t.counts().stale, 1U);
  // A count before the first message seen cannot be classified either.
  SequenceTracker u(16);
  EXPECT_EQ(u.observe(100), SequenceEvent::kFirst);
  EXPECT_EQ(u.observe(99), SequenceEvent::kStale);
}

// restart(next): the counts are kept and the stream goes on from `next` (a per-scan count):
// counts skipped before the first arrival are lost, earlier ones are not taken, and the highest
// of the run before does not make the new run's counts read as behind.
TEST(SequenceTracker, RestartKeepsTheCountsAndExpectsTheGivenCount) {
  SequenceTracker t(32);
  for (const std::uint32_t c : {0U, 1U, 2U, 4999U}) (void)t.observe(c);
  EXPECT_EQ(t.counts().lost, 4996U);
  t.restart(0);
  EXPECT_EQ(t.observe(0), SequenceEvent::kInOrder);
  EXPECT_EQ(t.observe(3), SequenceEvent::kGap);  // 1, 2
  EXPECT_EQ(t.counts().lost, 4998U);
  t.restart(0);
  EXPECT_EQ(t.observe(2), SequenceEvent::kGap);  // 0, 1: lost at the start
  EXPECT_EQ(t.last_gap(), 2U);
  EXPECT_EQ(t.observe(1), SequenceEvent::kReordered);
  EXPECT_EQ(t.counts().lost, 4999U);
  t.restart(10);
  EXPECT_EQ(t.observe(8), SequenceEvent::kStale);      // before the restart's count
  EXPECT_EQ(t.observe(9), SequenceEvent::kDuplicate);  // the one it stands for
  EXPECT_EQ(t.observe(10), SequenceEvent::kInOrder);
  EXPECT_EQ(t.counts().received, 9U);
  EXPECT_EQ(t.counts().reordered, 1U);
  EXPECT_EQ(t.counts().stale, 1U);
  EXPECT_EQ(t.counts().duplicated, 1U);
  // On a narrow counter too: restart(0) after the count wrapped.
  SequenceTracker u(12);
  (void)u.observe(4095);
  u.restart(0);
  EXPECT_EQ(u.observe(0), SequenceEvent::kInOrder);
  EXPECT_EQ(u.counts().lost, 0U);
}

// A count far behind is stale and not taken; if the stream's next message carries the count
// after it, the sender started its count over (RFC 3550's probation) and the accounting goes on
// from it, the totals kept. A stale count followed by anything else is just stale, and counts
// just before the first message (within the window) are never taken for a restart.
TEST(SequenceTracker, ASenderThatStartsItsCountOverIsTakenFromItsSecondMessage) {
  SequenceTracker t(16);
  for (std::uint32_t c = 0; c <= 5000; c += 1000) (void)t.observe(c);
  const std::uint64_t lost = t.counts().lost;
  EXPECT_EQ(t.observe(0), SequenceEvent::kStale);
  EXPECT_EQ(t.observe(0), SequenceEvent::kStale);  // again: still on probation for 1
  EXPECT_EQ(t.observe(1), SequenceEvent::kRestarted);
  EXPECT_EQ(t.observe(2), SequenceEvent::kInOrder);
  EXPECT_EQ(t.observe(4), SequenceEvent::kGap);
  EXPECT_EQ(t.observe(3), SequenceEvent::kReordered);
  EXPECT_EQ(t.observe(1), SequenceEvent::kDuplicate);
  EXPECT_EQ(t.counts().stale, 2U);
  EXPECT_EQ(t.counts().lost, lost);
  EXPECT_EQ(t.counts().received, 6U + 4U);
  EXPECT_EQ(t.observe(4000), SequenceEvent::kGap);  // the new run goes on as any other
  // A stale count, then an in-order one: no restart when the next-but-one follows the stale.
  SequenceTracker u(16);
  (void)u.observe(5000);
  (void)u.observe(5001);
  EXPECT_EQ(u.observe(10), SequenceEvent::kStale);
  EXPECT_EQ(u.observe(5002), SequenceEvent::kInOrder);
  EXPECT_EQ(u.observe(11), SequenceEvent::kStale);
  EXPECT_EQ(u.observe(11), SequenceEvent::kStale);
  // Within the window before the first message: late ones, never a restart.
  SequenceTracker v(16);
  (void)v.observe(100);
  EXPECT_EQ(v.observe(98), SequenceEvent::kStale);
  EXPECT_EQ(v.observe(99), SequenceEvent::kStale);
  EXPECT_EQ(v.highest(), 100U);
}

// Against a model that knows what was sent: random loss, duplication and local reordering of
// 20 000 messages through a 14-bit counter.
TEST(SequenceTracker, ExactAgainstAModelOfTheChannel) {
  for (unsigned bits : {8U, 14U, 16U}) {
    std::mt19937 rng(bits);
    std::vector<std::uint64_t> sent(20000);
    for (std::size_t i = 0; i < sent.size(); ++i) sent[i] = 1000 + i;
    std::vector<std::uint64_t> channel;
    std::bernoulli_distribution drop(0.05);
    std::bernoulli_distribution dup(0.03);
    for (const auto s : sent) {
      if (drop(rng)) continue;
      channel.push_back(s);
      if (dup(rng)) channel.push_back(s);
    }
    // Reorder: swap neighbours at distance <= 5 (well inside the window).
    std::uniform_int_distribution<std::size_t> dist(1, 5);
    for (std::size_t i = 7; i + 6 < channel.size(); i += 7)
      std::swap(channel[i], channel[i + dist(rng)]);

    SequenceTracker t(bits);
    std::set<std::uint64_t> got;
    std::uint64_t dups = 0;
    std::uint64_t late = 0;
    std::uint64_t high = 0;
    bool first = true;
    std::uint64_t lowest = 0;
    for (const auto s : channel) {
      (void)t.observe(static_cast<std::uint32_t>(s % (1ULL << bits)));
      if (first) {
        first = false;
        high = s;
        lowest = s;
        got.insert(s);
        continue;
      }
      if (s < lowest) continue;  // stale in the model too (none occur here)
      if (got.count(s) != 0) {
        ++dups;
      } else {
        if (s < high) ++late;
        got.insert(s);
      }
      high = std::max(high, s);
    }
    const std::uint64_t missing = (high - lowest + 1) - got.size();
    EXPECT_EQ(t.counts().received, got.size()) << bits;
    EXPECT_EQ(t.counts().duplicated, dups) << bits;
    EXPECT_EQ(t.counts().reordered, late) << bits;
    EXPECT_EQ(t.counts().lost, missing) << bits;
    EXPECT_EQ(t.counts().stale, 0U) << bits;
  }
}

}  // namespace
}  // namespace lidar_hil::protocols
