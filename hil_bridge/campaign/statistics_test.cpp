#include "hil_bridge/campaign/statistics.hpp"

#include <cmath>
#include <stdexcept>

#include <gtest/gtest.h>

namespace lidar_hil::campaign {
namespace {

// P(X <= k) for X ~ Binomial(n, p), summed term by term in log space (independent of the beta
// function the implementation uses).
double binomial_cdf(int k, int n, double p) {
  double sum = 0.0;
  for (int i = 0; i <= k; ++i) {
    const double log_term = std::lgamma(n + 1.0) - std::lgamma(i + 1.0) - std::lgamma(n - i + 1.0) +
                            i * std::log(p) + (n - i) * std::log1p(-p);
    sum += std::exp(log_term);
  }
  return sum;
}

// The Clopper-Pearson bounds by bisection on the binomial tails: lower solves
// P(X >= k | p) = alpha/2, upper solves P(X <= k | p) = alpha/2.
double bisect(double lo, double hi, const auto& f) {  // f increasing in p, root in [lo, hi]
  for (int i = 0; i < 200; ++i) {
    const double mid = 0.5 * (lo + hi);
    (f(mid) < 0.0 ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

Interval cp_by_bisection(int k, int n, double alpha) {
  Interval out{0.0, 1.0};
  if (k > 0) {
    out.lo = bisect(1e-15, 1.0 - 1e-15,
                    [&](double p) { return (1.0 - binomial_cdf(k - 1, n, p)) - alpha / 2.0; });
  }
  if (k < n) {
    out.hi =
        bisect(1e-15, 1.0 - 1e-15, [&](double p) { return alpha / 2.0 - binomial_cdf(k, n, p); });
  }
  return out;
}

TEST(ClopperPearson, ZeroAndAllSuccessesHaveClosedForms) {
  // k = 0: upper = 1 - (alpha/2)^(1/n); k = n: lower = (alpha/2)^(1/n).
  const Interval none = clopper_pearson_interval(0, 10);
  EXPECT_DOUBLE_EQ(none.lo, 0.0);
  EXPECT_NEAR(none.hi, 1.0 - std::pow(0.025, 0.1), 1e-12);
  EXPECT_NEAR(none.hi, 0.30850, 1e-5);  // published tables
  const Interval all = clopper_pearson_interval(10, 10);
  EXPECT_NEAR(all.lo, std::pow(0.025, 0.1), 1e-12);
  EXPECT_DOUBLE_EQ(all.hi, 1.0);
}

TEST(ClopperPearson, MatchesBisectionOnTheBinomialCdf) {
  struct Case {
    int k, n;
  };
  for (const Case c : {Case{5, 10}, Case{93, 100}, Case{1, 10}, Case{990, 1000}, Case{200, 1000},
                       Case{0, 1000}, Case{1000, 1000}}) {
    const Interval got =
        clopper_pearson_interval(static_cast<std::uint64_t>(c.k), static_cast<std::uint64_t>(c.n));
    const Interval want = cp_by_bisection(c.k, c.n, 0.05);
    EXPECT_NEAR(got.lo, want.lo, 1e-9) << c.k << "/" << c.n;
    EXPECT_NEAR(got.hi, want.hi, 1e-9) << c.k << "/" << c.n;
  }
  // Published values (e.g. Collett, Modelling Binary Data; R binom.test): 5/10 -> [0.1871,
  // 0.8129]; 93/100 -> [0.8611, 0.9714].
  const Interval half = clopper_pearson_interval(5, 10);
  EXPECT_NEAR(half.lo, 0.1871, 5e-5);
  EXPECT_NEAR(half.hi, 0.8129, 5e-5);
  const Interval paper = clopper_pearson_interval(93, 100);
  EXPECT_NEAR(paper.lo, 0.8611, 5e-5);
  EXPECT_NEAR(paper.hi, 0.9714, 5e-5);
}

TEST(Wilson, MatchesTheScoreFormulaAndKnownValues) {
  // k = 0: [0, z^2/(n+z^2)]; k = n: [n/(n+z^2), 1].
  const double z = 1.959963984540054;
  const Interval none = wilson_interval(0, 10);
  EXPECT_NEAR(none.lo, 0.0, 1e-15);
  EXPECT_NEAR(none.hi, z * z / (10.0 + z * z), 1e-12);
  const Interval all = wilson_interval(10, 10);
  EXPECT_NEAR(all.lo, 10.0 / (10.0 + z * z), 1e-12);
  EXPECT_NEAR(all.hi, 1.0, 1e-15);
  // 5/10: symmetric about 0.5, 0.5 +- z sqrt(0.025 + z^2/400)/(1 + z^2/10) = [0.2366, 0.7634].
  const Interval half = wilson_interval(5, 10);
  EXPECT_NEAR(half.lo, 0.2366, 5e-5);
  EXPECT_NEAR(half.hi, 0.7634, 5e-5);
  EXPECT_NEAR(half.lo + half.hi, 1.0, 1e-12);
  // 93/100 -> [0.8625, 0.9657] (the score interval, by hand).
  const Interval paper = wilson_interval(93, 100);
  EXPECT_NEAR(paper.lo, 0.86250, 5e-5);
  EXPECT_NEAR(paper.hi, 0.96568, 5e-5);
}

TEST(Intervals, HoldThePointEstimateAndShrinkWithN) {
  for (std::uint64_t n : {10u, 100u, 1000u}) {
    for (std::uint64_t k : {std::uint64_t{0}, n / 3, n - 1, n}) {
      const double p = static_cast<double>(k) / static_cast<double>(n);
      const Interval w = wilson_interval(k, n);
      const Interval cp = clopper_pearson_interval(k, n);
      EXPECT_LE(w.lo, p);
      EXPECT_GE(w.hi, p);
      EXPECT_LE(cp.lo, p);
      EXPECT_GE(cp.hi, p);
    }
  }
  EXPECT_LT(clopper_pearson_interval(990, 1000).hi - clopper_pearson_interval(990, 1000).lo,
            clopper_pearson_interval(99, 100).hi - clopper_pearson_interval(99, 100).lo);
  EXPECT_LT(wilson_interval(990, 1000).hi - wilson_interval(990, 1000).lo,
            wilson_interval(99, 100).hi - wilson_interval(99, 100).lo);
}

TEST(Intervals, RejectBadCounts) {
  EXPECT_THROW((void)wilson_interval(0, 0), std::invalid_argument);
  EXPECT_THROW((void)clopper_pearson_interval(11, 10), std::invalid_argument);
  EXPECT_THROW((void)wilson_interval(1, 10, 1.0), std::invalid_argument);
}

TEST(MeanInterval, UsesStudentT) {
  // 1..10: mean 5.5, s = sqrt(55/6), t(0.975; 9) = 2.262157 (tables).
  std::vector<double> v;
  for (int i = 1; i <= 10; ++i) v.push_back(i);
  const Interval ci = mean_t_interval(v);
  const double half = 2.262157 * std::sqrt(55.0 / 6.0) / std::sqrt(10.0);
  EXPECT_NEAR(ci.lo, 5.5 - half, 1e-5);
  EXPECT_NEAR(ci.hi, 5.5 + half, 1e-5);
  EXPECT_NEAR(sample_stddev(v), std::sqrt(55.0 / 6.0), 1e-12);
  const Interval one = mean_t_interval({3.0});
  EXPECT_EQ(one.lo, 3.0);
  EXPECT_EQ(one.hi, 3.0);
}

TEST(Percentile, InterpolatesLinearlyBetweenOrderStatistics) {
  const std::vector<double> v = {4.0, 1.0, 3.0, 2.0};  // sorted 1 2 3 4
  EXPECT_DOUBLE_EQ(percentile(v, 0.0), 1.0);
  EXPECT_DOUBLE_EQ(percentile(v, 1.0), 4.0);
  EXPECT_DOUBLE_EQ(percentile(v, 0.5), 2.5);    // h = 1.5
  EXPECT_DOUBLE_EQ(percentile(v, 0.25), 1.75);  // h = 0.75
  EXPECT_TRUE(std::isnan(percentile({}, 0.5)));
  EXPECT_DOUBLE_EQ(percentile({7.0}, 0.95), 7.0);
  EXPECT_THROW((void)percentile(v, 1.5), std::invalid_argument);
}

}  // namespace
}  // namespace lidar_hil::campaign
