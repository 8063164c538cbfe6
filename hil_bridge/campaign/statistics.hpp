#pragma once
// Confidence intervals and order statistics for campaign summaries.
//
// Proportions (k successes in n trials), two-sided level 1 - alpha:
//  - Wilson score interval (Wilson 1927):
//      centre = (p + z^2/2n) / (1 + z^2/n),
//      half   = z / (1 + z^2/n) * sqrt(p(1-p)/n + z^2/4n^2),   z = Phi^-1(1 - alpha/2);
//  - Clopper-Pearson "exact" interval (Clopper & Pearson 1934), from the beta quantiles
//      lower = B^-1(alpha/2; k, n-k+1)  (0 when k = 0),
//      upper = B^-1(1-alpha/2; k+1, n-k) (1 when k = n),
//    i.e. the p at which P(X >= k | p) = alpha/2 and P(X <= k | p) = alpha/2.
// Means: Student t interval, mean +- t(1-alpha/2; n-1) s / sqrt(n).
// Percentiles: linear interpolation between order statistics (Hyndman & Fan type 7, numpy's
// default): h = (n-1) q, x[floor h] + (h - floor h)(x[floor h + 1] - x[floor h]).

#include <cstdint>
#include <vector>

namespace lidar_hil::campaign {

struct Interval {
  double lo = 0.0;
  double hi = 0.0;
};

// Throws std::invalid_argument if k > n, n = 0 or confidence outside (0, 1).
[[nodiscard]] Interval wilson_interval(std::uint64_t k, std::uint64_t n, double confidence = 0.95);
[[nodiscard]] Interval clopper_pearson_interval(std::uint64_t k, std::uint64_t n,
                                                double confidence = 0.95);
// Needs at least 2 values (otherwise the interval is [mean, mean]).
[[nodiscard]] Interval mean_t_interval(const std::vector<double>& values, double confidence = 0.95);

[[nodiscard]] double mean(const std::vector<double>& values);           // NaN for none
[[nodiscard]] double sample_stddev(const std::vector<double>& values);  // n-1; 0 for n < 2
// q in [0, 1]; NaN for none. Sorts a copy.
[[nodiscard]] double percentile(std::vector<double> values, double q);

}  // namespace lidar_hil::campaign
