#include "drivers/faults/fault_link.hpp"

#include <bit>
#include <cmath>
#include <vector>

#include <gtest/gtest.h>

#include "drivers/link/loopback_link.hpp"

namespace lidar_hil::drivers {
namespace {

struct Rig {
  std::unique_ptr<FaultLink> a;
  std::unique_ptr<LoopbackLink> b;
  std::int64_t clock_ns = 0;
};

std::unique_ptr<Rig> make_rig(FaultConfig config) {
  auto rig = std::make_unique<Rig>();
  LoopbackConfig lc;
  lc.capacity = 40'000;
  lc.max_payload_bytes = 64;
  LoopbackPair p = make_loopback_pair(lc);
  Rig* r = rig.get();
  config.clock_ns = [r] { return r->clock_ns; };
  rig->a = std::make_unique<FaultLink>(std::move(p.a), std::move(config));
  rig->b = std::move(p.b);
  return rig;
}

std::vector<std::uint8_t> payload_of(std::uint32_t seq) {
  std::vector<std::uint8_t> p(16, 0);
  for (int i = 0; i < 4; ++i)
    p[static_cast<std::size_t>(i)] = static_cast<std::uint8_t>(seq >> (8 * i));
  return p;
}
std::uint32_t seq_of(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | static_cast<std::uint32_t>(p[1]) << 8 |
         static_cast<std::uint32_t>(p[2]) << 16 | static_cast<std::uint32_t>(p[3]) << 24;
}

// Sends n frames and returns the sequence numbers that arrived, in arrival order.
std::vector<std::uint32_t> run(Rig& rig, std::uint32_t n) {
  for (std::uint32_t i = 0; i < n; ++i) {
    const auto p = payload_of(i);
    EXPECT_EQ(rig.a->send(Frame{0, 0, p}), LinkStatus::ok);
  }
  std::vector<std::uint32_t> got;
  std::uint8_t buf[64];
  ReceivedFrame rx;
  while (rig.b->receive(buf, rx) == LinkStatus::ok) got.push_back(seq_of(buf));
  return got;
}

TEST(FaultLink, SameSeedSameFramesOtherSeedOtherFrames) {
  FaultConfig c;
  c.drop_probability = 0.2;
  c.duplicate_probability = 0.1;
  c.reorder_probability = 0.1;
  c.seed = 42;
  auto r1 = make_rig(c);
  auto r2 = make_rig(c);
  c.seed = 43;
  auto r3 = make_rig(c);
  const auto a = run(*r1, 2000);
  const auto b = run(*r2, 2000);
  const auto d = run(*r3, 2000);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, d);
}

// Binomial: n = 20 000, p = 0.1 -> mean 2 000, sigma = sqrt(n p (1 - p)) = 42.4; accept 5 sigma.
TEST(FaultLink, IndependentDropsFollowTheirProbability) {
  FaultConfig c;
  c.drop_probability = 0.1;
  auto r = make_rig(c);
  const auto got = run(*r, 20'000);
  const double dropped = 20'000.0 - static_cast<double>(got.size());
  EXPECT_NEAR(dropped, 2'000.0, 5.0 * std::sqrt(20'000.0 * 0.1 * 0.9));
  EXPECT_EQ(r->a->fault_stats().dropped, static_cast<std::uint64_t>(dropped));
  for (std::size_t i = 1; i < got.size(); ++i)
    ASSERT_LT(got[i - 1], got[i]);  // drops never reorder
}

// Gilbert-Elliott with start 0.01, end 0.25: bursts are geometric with mean 1 / 0.25 = 4 frames;
// the stationary bad fraction is 0.01 / (0.01 + 0.25) = 3.85 %.
TEST(FaultLink, BurstsHaveTheirMeanLengthAndFraction) {
  FaultConfig c;
  c.burst_start_probability = 0.01;
  c.burst_end_probability = 0.25;
  auto r = make_rig(c);
  constexpr std::uint32_t kN = 40'000;
  const auto got = run(*r, kN);
  std::vector<bool> arrived(kN, false);
  for (std::uint32_t s : got) arrived[s] = true;
  std::size_t bursts = 0;
  std::size_t lost = 0;
  for (std::uint32_t i = 0; i < kN; ++i) {
    if (!arrived[i]) {
      ++lost;
      if (i == 0 || arrived[i - 1]) ++bursts;
    }
  }
  const double mean_burst = static_cast<double>(lost) / static_cast<double>(bursts);
  EXPECT_NEAR(mean_burst, 4.0, 0.6);
  EXPECT_NEAR(static_cast<double>(lost) / kN, 0.01 / 0.26, 0.01);
  EXPECT_EQ(r->a->fault_stats().burst_dropped, lost);
}

TEST(FaultLink, CorruptionFlipsExactlyTheConfiguredBits) {
  FaultConfig c;
  c.corrupt_probability = 1.0;
  c.corrupt_bits = 3;
  auto r = make_rig(c);
  for (std::uint32_t i = 0; i < 200; ++i) {
    const auto p = payload_of(i);
    ASSERT_EQ(r->a->send(Frame{0, 0, p}), LinkStatus::ok);
    std::uint8_t buf[64];
    ReceivedFrame rx;
    ASSERT_EQ(r->b->receive(buf, rx), LinkStatus::ok);
    int flipped = 0;
    for (std::size_t k = 0; k < p.size(); ++k)
      flipped += std::popcount(static_cast<unsigned>(p[k] ^ buf[k]));
    EXPECT_EQ(flipped, 3);
  }
  EXPECT_EQ(r->a->fault_stats().corrupted, 200U);
}

TEST(FaultLink, DuplicatesAndReordersAdjacentFrames) {
  FaultConfig c;
  c.duplicate_probability = 1.0;
  auto r = make_rig(c);
  EXPECT_EQ(run(*r, 3), (std::vector<std::uint32_t>{0, 0, 1, 1, 2, 2}));
  FaultConfig o;
  o.reorder_probability = 0.5;
  o.seed = 7;
  auto q = make_rig(o);
  const auto got = run(*q, 1000);
  // Nothing lost (the last frame may still be held), and every frame is at most a few places
  // from home: a held frame goes out right after the next frame that is not itself held.
  EXPECT_GE(got.size() + q->a->held(), 1000U);
  EXPECT_GT(q->a->fault_stats().reordered, 400U);
  std::size_t out_of_order = 0;
  for (std::size_t i = 1; i < got.size(); ++i) out_of_order += got[i] < got[i - 1] ? 1U : 0U;
  EXPECT_GT(out_of_order, 100U);
}

TEST(FaultLink, DelayHoldsFramesUntilTheyAreDue) {
  FaultConfig c;
  c.delay_s = 0.010;
  c.jitter_s = 0.002;
  auto r = make_rig(c);
  const auto p = payload_of(5);
  ASSERT_EQ(r->a->send(Frame{0, 0, p}), LinkStatus::ok);
  std::uint8_t buf[64];
  ReceivedFrame rx;
  r->clock_ns = 9'999'999;  // just before the 10 ms minimum
  EXPECT_EQ(r->a->pump(), 0U);
  EXPECT_EQ(r->b->receive(buf, rx), LinkStatus::would_block);
  r->clock_ns = 12'000'000;  // past delay + jitter
  EXPECT_EQ(r->a->pump(), 1U);
  EXPECT_EQ(r->b->receive(buf, rx), LinkStatus::ok);
  EXPECT_EQ(seq_of(buf), 5U);
}

TEST(FaultLink, DisconnectWindowRefusesFrames) {
  FaultConfig c;
  c.disconnect_at_frame = 10;
  c.disconnect_frames = 5;
  auto r = make_rig(c);
  for (std::uint32_t i = 0; i < 20; ++i) {
    const auto p = payload_of(i);
    EXPECT_EQ(r->a->send(Frame{0, 0, p}),
              i >= 10 && i < 15 ? LinkStatus::peer_closed : LinkStatus::ok)
        << i;
  }
  r->a->set_disconnected(true);
  const auto p = payload_of(99);
  EXPECT_EQ(r->a->send(Frame{0, 0, p}), LinkStatus::peer_closed);
  EXPECT_EQ(r->a->fault_stats().refused_disconnected, 6U);
}

TEST(FaultLink, RejectsBadConfigurationNamingTheField) {
  FaultConfig c;
  c.drop_probability = 1.5;
  LoopbackPair p = make_loopback_pair(LoopbackConfig{});
  try {
    FaultLink f(std::move(p.a), c);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("drop_probability"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace lidar_hil::drivers

namespace lidar_hil::drivers {
namespace {

TEST(FaultLinkWindow, DropWindowLosesExactlyThoseFramesAndDisablingPassesEverything) {
  FaultConfig c;
  c.drop_window_at_frame = 10;
  c.drop_window_frames = 100;
  auto rig = make_rig(c);
  const std::vector<std::uint32_t> got = run(*rig, 200);
  ASSERT_EQ(got.size(), 100U);
  for (std::size_t i = 0; i < got.size(); ++i) {
    EXPECT_EQ(got[i], i < 10 ? i : i + 100);  // 0..9, then 110..199
  }
  EXPECT_EQ(rig->a->fault_stats().window_dropped, 100U);

  FaultConfig all;
  all.drop_probability = 1.0;
  auto off = make_rig(all);
  off->a->set_enabled(false);
  EXPECT_EQ(run(*off, 50).size(), 50U);
  EXPECT_EQ(off->a->fault_stats().frames, 0U);  // nothing drawn while disabled
  off->a->set_enabled(true);
  EXPECT_TRUE(run(*off, 5).empty());
}

TEST(FaultSpec, RoundTripsAndRefusesWhatItCannotTake) {
  FaultConfig c;
  c.drop_probability = 0.1 + 0.2;  // not a short decimal: the text must keep every bit
  c.drop_window_at_frame = 1000;
  c.drop_window_frames = 100;
  c.duplicate_probability = 1e-3;
  c.reorder_probability = 1.0;
  c.corrupt_probability = 0.0;
  c.seed = 18'446'744'073'709'551'615ULL;
  EXPECT_EQ(fault_spec(c),
            "drop=0.30000000000000004,burst=1000:100,duplicate=0.001,reorder=1,corrupt=0,"
            "seed=18446744073709551615");
  const FaultConfig back = parse_fault_spec(fault_spec(c));
  EXPECT_EQ(back.drop_probability, c.drop_probability);
  EXPECT_EQ(back.drop_window_at_frame, 1000U);
  EXPECT_EQ(back.drop_window_frames, 100U);
  EXPECT_EQ(back.duplicate_probability, 1e-3);
  EXPECT_EQ(back.reorder_probability, 1.0);
  EXPECT_EQ(back.seed, c.seed);
  // Items are optional and in any order; the rest keep FaultConfig's defaults.
  const FaultConfig some = parse_fault_spec("seed=3,drop=0.5");
  EXPECT_EQ(some.drop_probability, 0.5);
  EXPECT_EQ(some.seed, 3U);
  EXPECT_EQ(some.duplicate_probability, 0.0);
  EXPECT_EQ(parse_fault_spec("").drop_probability, 0.0);
  for (const char* bad :
       {"drop", "drop=", "drop=1.5", "drop=-0.1", "drop=0.1x", "drop=nan", "burst=10",
        "burst=10:", "burst=a:3", "seed=-1", "delay=0.1", "drop=0.1,,seed=1"}) {
    EXPECT_THROW((void)parse_fault_spec(bad), std::invalid_argument) << bad;
  }
  try {
    (void)parse_fault_spec("drop=0.1,jitter=2");
    ADD_FAILURE() << "accepted jitter";
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()),
              "fault spec item 'jitter=2': not one of drop, burst, duplicate, reorder, corrupt, "
              "seed");
  }
}

}  // namespace
}  // namespace lidar_hil::drivers
