#include "hil_bridge/campaign/statistics.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include <boost/math/distributions/normal.hpp>
#include <boost/math/distributions/students_t.hpp>
#include <boost/math/special_functions/beta.hpp>

namespace lidar_hil::campaign {
namespace {

void check(std::uint64_t k, std::uint64_t n, double confidence) {
  if (n == 0) throw std::invalid_argument("interval: n = 0 trials");
  if (k > n) {
    throw std::invalid_argument("interval: k = " + std::to_string(k) +
                                " successes exceed n = " + std::to_string(n));
  }
  if (!(confidence > 0.0 && confidence < 1.0)) {
    throw std::invalid_argument("interval: confidence = " + std::to_string(confidence) +
                                " is outside (0, 1)");
  }
}

}  // namespace

Interval wilson_interval(std::uint64_t k, std::uint64_t n, double confidence) {
  check(k, n, confidence);
  const double z =
      boost::math::quantile(boost::math::normal_distribution<double>(), 0.5 + 0.5 * confidence);
  const double nn = static_cast<double>(n);
  const double p = static_cast<double>(k) / nn;
  const double z2 = z * z;
  const double denominator = 1.0 + z2 / nn;
  const double centre = (p + z2 / (2.0 * nn)) / denominator;
  const double half = z / denominator * std::sqrt(p * (1.0 - p) / nn + z2 / (4.0 * nn * nn));
  // At k = 0 (k = n) the bound is exactly 0 (1); rounding must not move it off.
  return {k == 0 ? 0.0 : std::max(0.0, centre - half), k == n ? 1.0 : std::min(1.0, centre + half)};
}

Interval clopper_pearson_interval(std::uint64_t k, std::uint64_t n, double confidence) {
  check(k, n, confidence);
  const double alpha = 1.0 - confidence;
  const double kk = static_cast<double>(k);
  const double nn = static_cast<double>(n);
  Interval out{0.0, 1.0};
  if (k > 0) out.lo = boost::math::ibeta_inv(kk, nn - kk + 1.0, 0.5 * alpha);
  if (k < n) out.hi = boost::math::ibeta_inv(kk + 1.0, nn - kk, 1.0 - 0.5 * alpha);
  return out;
}

double mean(const std::vector<double>& values) {
  if (values.empty()) return std::numeric_limits<double>::quiet_NaN();
  double sum = 0.0;
  for (const double v : values) sum += v;
  return sum / static_cast<double>(values.size());
}

double sample_stddev(const std::vector<double>& values) {
  if (values.size() < 2) return 0.0;
  const double m = mean(values);
  double ss = 0.0;
  for (const double v : values) ss += (v - m) * (v - m);
  return std::sqrt(ss / static_cast<double>(values.size() - 1));
}

Interval mean_t_interval(const std::vector<double>& values, double confidence) {
  if (!(confidence > 0.0 && confidence < 1.0)) {
    throw std::invalid_argument("interval: confidence is outside (0, 1)");
  }
  const double m = mean(values);
  if (values.size() < 2) return {m, m};
  const double dof = static_cast<double>(values.size() - 1);
  const double t = boost::math::quantile(boost::math::students_t_distribution<double>(dof),
                                         0.5 + 0.5 * confidence);
  const double half = t * sample_stddev(values) / std::sqrt(static_cast<double>(values.size()));
  return {m - half, m + half};
}

double percentile(std::vector<double> values, double q) {
  if (values.empty()) return std::numeric_limits<double>::quiet_NaN();
  if (!(q >= 0.0 && q <= 1.0)) throw std::invalid_argument("percentile: q is outside [0, 1]");
  std::sort(values.begin(), values.end());
  const double h = static_cast<double>(values.size() - 1) * q;
  const auto lo = static_cast<std::size_t>(std::floor(h));
  const std::size_t hi = std::min(lo + 1, values.size() - 1);
  return values[lo] + (h - static_cast<double>(lo)) * (values[hi] - values[lo]);
}

}  // namespace lidar_hil::campaign
