#include "emulator/terrain/rock_field.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

#include <gtest/gtest.h>

namespace lidar_hil::terrain {
namespace {

// Measured fractional area of the rocks with diameter >= d (optionally of one generation) over a
// square of the given side, and the standard error of that estimate (rocks as independent
// marks of a Poisson process: SE² = Σ a_i² / side⁴).
struct AreaEstimate {
  double fraction = 0.0;
  double standard_error = 0.0;
};
AreaEstimate fractional_area(const std::vector<Rock>& rocks, double side_m, double d_m,
                             int generation = -1) {
  double area = 0.0;
  double area2 = 0.0;
  for (const Rock& r : rocks) {
    if (r.diameter_m >= d_m && (generation < 0 || r.generation == generation)) {
      const double a = std::numbers::pi * r.semi_major_m * r.semi_minor_m;
      area += a;
      area2 += a * a;
    }
  }
  const double side2 = side_m * side_m;
  return {area / side2, std::sqrt(area2) / side2};
}

// Golombek-Rapp truncated at D_max = 3 m, written out here from the paper's law.
double golombek_rapp(double k, double d_m) {
  const double q = 1.79 + 0.152 / k;
  return k * (std::exp(-q * d_m) - std::exp(-q * 3.0));
}

TEST(RockField, ExposedRocksOfAllGenerationsFollowGolombekRappWithin10Percent) {
  // The contract: with the default rock cycles, the exposed population (all generations) has the
  // cumulative fractional area k exp(-q D). Areas large enough that the estimate's own standard
  // error is at most a third of the 10 % tolerance at every D checked.
  struct Case {
    double k;
    double side_m;
  };
  for (const Case& c : {Case{0.05, 900.0}, Case{0.10, 500.0}, Case{0.20, 400.0}}) {
    RockConfig config;
    config.rock_density = c.k;
    ASSERT_GE(config.cycles, 2) << "the default must age the surface";
    const RockField field(config, 17);
    const auto rocks = field.centred_in({0.0, 0.0, c.side_m, c.side_m});
    std::vector<double> ds = {0.1, 0.2, 0.3, 0.5, 0.8};
    if (c.k >= 0.2) {
      ds.push_back(1.0);
    }
    double sx = 0.0;
    double sy = 0.0;
    double sxx = 0.0;
    double sxy = 0.0;
    double ey = 0.0;
    double exy = 0.0;
    for (const double d : ds) {
      const AreaEstimate measured = fractional_area(rocks, c.side_m, d);
      const double expected = golombek_rapp(c.k, d);
      ASSERT_LT(measured.standard_error, 0.034 * expected) << "area too small, k " << c.k;
      EXPECT_NEAR(measured.fraction, expected, 0.10 * expected) << "k " << c.k << " D " << d;
      sx += d;
      sxx += d * d;
      sy += std::log(measured.fraction);
      sxy += d * std::log(measured.fraction);
      ey += std::log(expected);
      exy += d * std::log(expected);
    }
    // Shape: the least-squares slope of ln F against D is -q (of the truncated law) within 3 %.
    const auto n = static_cast<double>(ds.size());
    const double slope = (n * sxy - sx * sy) / (n * sxx - sx * sx);
    const double expected_slope = (n * exy - sx * ey) / (n * sxx - sx * sx);
    EXPECT_NEAR(slope, expected_slope, 0.03 * std::abs(expected_slope)) << "k " << c.k;
    EXPECT_NEAR(expected_slope, -(1.79 + 0.152 / c.k), 0.01 * (1.79 + 0.152 / c.k));
    // The model's integral agrees with the count.
    const double area = c.side_m * c.side_m;
    EXPECT_NEAR(static_cast<double>(rocks.size()) / area, field.number_density_per_m2(),
                4.0 * std::sqrt(static_cast<double>(rocks.size())) / area);
  }
}

TEST(RockField, EachGenerationHasItsConfiguredShareAndBreakdown) {
  // Generation g >= 1: F_g(D) = k_g exp(-q_g D), q_g = q / (1 - b)^g, k_g q_g = w_g k q
  // exp((q_g - q) D_min), w_g = p^g / Σ p^j; generation 0 is the rest. Derived here from those
  // definitions, not read back from the field.
  RockConfig config;
  config.rock_density = 0.2;
  config.cycles = 3;
  config.survival_per_cycle = 0.6;
  config.breakdown_per_cycle = 0.2;
  const RockField field(config, 5);
  const double side = 300.0;
  const auto rocks = field.centred_in({0.0, 0.0, side, side});
  const double k = 0.2;
  const double q = 1.79 + 0.152 / k;
  const double d_min = 0.1;
  const double w_sum = 1.0 + 0.6 + 0.36;
  const auto older = [&](int g, double d) {
    const double qg = q / std::pow(0.8, g);
    const double kg = (std::pow(0.6, g) / w_sum) * k * (q / qg) * std::exp((qg - q) * d_min);
    return kg * (std::exp(-qg * d) - std::exp(-qg * 3.0));
  };
  for (const double d : {0.1, 0.2, 0.3, 0.5}) {
    for (int g = 0; g < 3; ++g) {
      const double expected =
          g == 0 ? golombek_rapp(k, d) - older(1, d) - older(2, d) : older(g, d);
      const AreaEstimate measured = fractional_area(rocks, side, d, g);
      EXPECT_NEAR(measured.fraction, expected, 4.0 * measured.standard_error + 1e-4 * expected)
          << "generation " << g << " D " << d;
      EXPECT_NEAR(field.generation_fractional_area(g, d), expected, 1e-12);
    }
  }
  // Among the smallest rocks, [0.100, 0.105) m, each older generation has p = 0.6 times the
  // rocks of the next younger one (the exponential factors change that by under 2 % in the bin).
  std::vector<double> smallest(3, 0.0);
  for (const Rock& r : rocks) {
    if (r.diameter_m < 0.105) {
      smallest[static_cast<std::size_t>(r.generation)] += 1.0;
    }
  }
  for (std::size_t g = 1; g < 3; ++g) {
    const double ratio = smallest[g] / smallest[g - 1];
    const double rel_se = std::sqrt(1.0 / smallest[g] + 1.0 / smallest[g - 1]);
    EXPECT_NEAR(ratio, 0.6, 0.6 * (0.02 + 4.0 * rel_se)) << "generation " << g;
  }
}

TEST(RockField, OlderGenerationsAreBuriedFlattenedAndRoundedAsConfigured) {
  RockConfig config;
  config.rock_density = 0.2;
  config.cycles = 3;
  config.burial_per_cycle = 0.3;
  config.rounding_per_cycle = 0.5;
  config.max_burial = 0.4;
  config.min_aspect = 0.5;
  config.height_scatter = 0.2;
  const RockField field(config, 11);
  const auto rocks = field.centred_in({0.0, 0.0, 120.0, 120.0});
  struct Sums {
    double n = 0.0;
    double burial = 0.0;
    double height_ratio = 0.0;
    double min_burial = 1.0;
    double max_burial = 0.0;
    double min_aspect = 1.0;
  };
  std::vector<Sums> by(3);
  for (const Rock& r : rocks) {
    Sums& s = by[static_cast<std::size_t>(r.generation)];
    s.n += 1.0;
    s.burial += r.burial;
    s.height_ratio += r.height_m / r.diameter_m;
    s.min_burial = std::min(s.min_burial, r.burial);
    s.max_burial = std::max(s.max_burial, r.burial);
    s.min_aspect = std::min(s.min_aspect, r.semi_minor_m / r.semi_major_m);
    // Footprint area π a b = π D² / 4 in every generation (the law is on exposed footprints).
    ASSERT_NEAR(r.semi_major_m * r.semi_minor_m, 0.25 * r.diameter_m * r.diameter_m, 1e-12);
    // Each old rock is a fresh rock's ellipsoid body with the ground raised by g cycles: recover
    // the body (A = a / sqrt(1 - β²), C = H / (1 - β)), cut it at the fresh burial
    // β_0 = 1 - (1 - β) / 0.7^g, and the fresh cap must have H_0 / D_0 in 0.5 (1 ± 0.2) and β_0 in
    // [0, 0.4].
    const double t = std::pow(0.7, r.generation);
    const double beta0 = 1.0 - (1.0 - r.burial) / t;
    ASSERT_GE(beta0, -1e-12);
    ASSERT_LE(beta0, 0.4 + 1e-12);
    const double c_m = r.height_m / (1.0 - r.burial);
    const double h0 = c_m * (1.0 - beta0);
    const double d0 =
        r.diameter_m * std::sqrt(1.0 - beta0 * beta0) / std::sqrt(1.0 - r.burial * r.burial);
    ASSERT_GE(h0 / d0, 0.5 * 0.8 - 1e-12);
    ASSERT_LE(h0 / d0, 0.5 * 1.2 + 1e-12);
  }
  for (int g = 0; g < 3; ++g) {
    const Sums& s = by[static_cast<std::size_t>(g)];
    ASSERT_GT(s.n, 3000.0) << g;
    // β_g = 1 - (1 - β_0) 0.7^g with β_0 uniform in [0, 0.4]: uniform in [lo, hi].
    const double t = std::pow(0.7, g);
    const double lo = 1.0 - t;
    const double hi = 1.0 - 0.6 * t;
    const double uniform_se = (hi - lo) / std::sqrt(12.0 * s.n);
    EXPECT_NEAR(s.burial / s.n, 0.5 * (lo + hi), 4.0 * uniform_se) << g;
    EXPECT_GE(s.min_burial, lo - 1e-12) << g;
    EXPECT_LT(s.min_burial, lo + 0.01 * (hi - lo)) << g;
    EXPECT_LE(s.max_burial, hi + 1e-12) << g;
    EXPECT_GT(s.max_burial, hi - 0.01 * (hi - lo)) << g;
    // Elongation 1 - α shrinks by 0.5 per cycle: α >= 1 - 0.5 * 0.5^g, reached.
    const double aspect_lo = 1.0 - 0.5 * std::pow(0.5, g);
    EXPECT_GE(s.min_aspect, aspect_lo - 1e-12) << g;
    EXPECT_LT(s.min_aspect, aspect_lo + 0.01) << g;
    // Mean H / D = 0.5 E[t sqrt(1 - β_0²) / sqrt(1 - β_g²)], β_0 uniform on [0, 0.4]: midpoint
    // rule with 4000 points.
    double mean_factor = 0.0;
    constexpr int kPoints = 4000;
    for (int i = 0; i < kPoints; ++i) {
      const double b0 = 0.4 * (i + 0.5) / kPoints;
      const double bg = 1.0 - (1.0 - b0) * t;
      mean_factor += t * std::sqrt(1.0 - b0 * b0) / std::sqrt(1.0 - bg * bg);
    }
    mean_factor /= kPoints;
    // Height scatter ±20 % uniform and the factor's spread: SE below 0.15 * 0.5 / sqrt(n).
    EXPECT_NEAR(s.height_ratio / s.n, 0.5 * mean_factor, 4.0 * 0.075 / std::sqrt(s.n)) << g;
  }
  // Aged: each older generation is lower relative to its size and more deeply buried.
  EXPECT_LT(by[1].height_ratio / by[1].n, 0.9 * by[0].height_ratio / by[0].n);
  EXPECT_LT(by[2].height_ratio / by[2].n, 0.9 * by[1].height_ratio / by[1].n);
  EXPECT_GT(by[2].burial / by[2].n, by[1].burial / by[1].n);
  EXPECT_GT(by[1].burial / by[1].n, by[0].burial / by[0].n);
  // The heights never exceed the bound the generator uses without generating anything.
  for (const Rock& r : rocks) {
    ASSERT_LE(r.height_m, field.max_height_m());
  }
}

TEST(RockField, OneCycleOrNoSurvivorsIsTheSingleFreshPopulation) {
  RockConfig one;
  one.rock_density = 0.1;
  one.cycles = 1;
  RockConfig none = one;
  none.cycles = 4;
  none.survival_per_cycle = 0.0;
  const auto a = RockField(one, 3).centred_in({0.0, 0.0, 40.0, 40.0});
  const auto b = RockField(none, 3).centred_in({0.0, 0.0, 40.0, 40.0});
  ASSERT_EQ(a.size(), b.size());
  ASSERT_GT(a.size(), 1000U);
  for (std::size_t i = 0; i < a.size(); ++i) {
    ASSERT_EQ(a[i].generation, 0);
    ASSERT_EQ(b[i].generation, 0);
    ASSERT_EQ(a[i].x_m, b[i].x_m);
    ASSERT_EQ(a[i].diameter_m, b[i].diameter_m);
    ASSERT_EQ(a[i].height_m, b[i].height_m);
    ASSERT_EQ(a[i].burial, b[i].burial);
  }
}

TEST(RockField, ShapesVaryAndFreshHeightsAverageHalfTheDiameter) {
  RockConfig c;
  c.rock_density = 0.2;
  const RockField field(c, 2);
  const auto rocks = field.centred_in({0.0, 0.0, 50.0, 50.0});
  ASSERT_GT(rocks.size(), 1000U);
  double ratio = 0.0;
  double fresh = 0.0;
  double min_aspect = 1.0;
  double max_burial = 0.0;
  for (const Rock& r : rocks) {
    // Footprint area pi a b equals pi D^2 / 4.
    ASSERT_NEAR(r.semi_major_m * r.semi_minor_m, 0.25 * r.diameter_m * r.diameter_m, 1e-12);
    ASSERT_GE(r.diameter_m, 0.1);
    ASSERT_LE(r.diameter_m, 3.0);
    if (r.generation != 0) {
      continue;
    }
    fresh += 1.0;
    ratio += r.height_m / r.diameter_m;
    min_aspect = std::min(min_aspect, r.semi_minor_m / r.semi_major_m);
    max_burial = std::max(max_burial, r.burial);
  }
  ASSERT_GT(fresh, 1000.0);
  EXPECT_NEAR(ratio / fresh, 0.5, 0.01);
  EXPECT_LT(min_aspect, 0.65);  // aspect uniform in [0.6, 1]
  EXPECT_GT(max_burial, 0.45);  // burial uniform in [0, 0.5]
}

TEST(RockField, EllipsoidCapHasItsHeightAtTheCentreAndMeetsTheGroundAtTheFootprint) {
  Rock r;
  r.diameter_m = 1.0;
  r.height_m = 0.5;
  r.semi_major_m = 0.6;
  r.semi_minor_m = 0.25 / 0.6;
  r.cos_azimuth = std::cos(0.3);
  r.sin_azimuth = std::sin(0.3);
  for (const double burial : {0.0, 0.4}) {
    r.burial = burial;
    EXPECT_NEAR(RockField::height_above_m(r, 0.0, 0.0), 0.5, 1e-12);
    // Just inside the major-axis end: small; outside: exactly zero.
    const double ux = r.cos_azimuth;
    const double uy = r.sin_azimuth;
    EXPECT_LT(RockField::height_above_m(r, 0.599 * ux, 0.599 * uy), 0.5 * 0.1);
    EXPECT_EQ(RockField::height_above_m(r, 0.601 * ux, 0.601 * uy), 0.0);
    // Half-way along the minor axis: H (sqrt(1 - (1 - b^2)/4) - b) / (1 - b).
    const double m = 0.5 * r.semi_minor_m;
    const double expected =
        0.5 * (std::sqrt(1.0 - (1.0 - burial * burial) * 0.25) - burial) / (1.0 - burial);
    EXPECT_NEAR(RockField::height_above_m(r, -m * uy, m * ux), expected, 1e-12);
  }
}

TEST(RockField, ZeroDensityHasNoRocks) {
  RockConfig c;
  c.rock_density = 0.0;
  const RockField field(c, 2);
  EXPECT_TRUE(field.centred_in({0.0, 0.0, 100.0, 100.0}).empty());
  EXPECT_EQ(field.max_height_m(), 0.0);
}

}  // namespace
}  // namespace lidar_hil::terrain

namespace lidar_hil::terrain {
namespace {

// The default craters (terrain_config.hpp) and rocks at k = 0.2 with their ejecta blocks.
struct EjectaScene {
  CraterConfig craters;
  RockConfig rocks;
  EjectaScene() { rocks.rock_density = 0.2; }
};

TEST(RockField, EjectaBlocksKeepTheExposedLawOverALargeArea) {
  const EjectaScene s;
  ASSERT_GT(s.rocks.ejecta_share, 0.0) << "the default must throw blocks";
  const CraterField craters(s.craters, 23);
  const RockField field(s.rocks, 23, &craters);
  const double side = 500.0;
  const auto rocks = field.centred_in({0.0, 0.0, side, side});
  for (const double d : {0.1, 0.2, 0.3, 0.5, 0.8}) {
    const AreaEstimate measured = fractional_area(rocks, side, d);
    EXPECT_NEAR(measured.fraction, golombek_rapp(0.2, d), 0.10 * golombek_rapp(0.2, d)) << d;
  }
}

TEST(RockField, EjectaBlocksCrowdTheRimsOfTheirEpochsCraters) {
  // Generation 0 goes with the youngest crater epoch (2 of 3). Around its craters of D >= 10 m,
  // block density Λ (R / r)^3 on [R, 2R) over a background (1 - f) n_0, with
  // Λ = f n_0 / C_e, C_e = (c b / epochs) (π / 2) (1 - 1/E) ln(D_max / D_b) for b = 2, worked out
  // here from the configuration: 0.077 * 2 / 3 * π / 2 * 0.5 * ln(6.4).
  const EjectaScene s;
  const CraterField craters(s.craters, 31);
  const RockField field(s.rocks, 31, &craters);
  const double f = s.rocks.ejecta_share;
  const double c_e = 0.077 * 2.0 / 3.0 * 0.5 * std::numbers::pi * 0.5 * std::log(64.0 / 10.0);
  const double n0 = field.generations().front().number_density_per_m2;
  const double lambda = f * n0 / c_e;
  const Box area{0.0, 0.0, 400.0, 400.0};
  const auto rocks = field.centred_in(area);
  double near_count = 0.0;   // fresh rocks with r in [R, 1.25 R)
  double near_expect = 0.0;  // this crater's blocks + background there
  double far_count = 0.0;    // r in [1.75 R, 2 R)
  double far_expect = 0.0;
  int used = 0;
  for (const Crater& c : craters.centred_in({70.0, 70.0, 330.0, 330.0})) {
    if (c.epoch != 2 || c.diameter_m < 10.0) {
      continue;
    }
    ++used;
    const double r_m = 0.5 * c.diameter_m;
    for (const Rock& rock : rocks) {
      if (rock.generation != 0) {
        continue;
      }
      const double rho = std::hypot(rock.x_m - c.x_m, rock.y_m - c.y_m) / r_m;
      near_count += (rho >= 1.0 && rho < 1.25) ? 1.0 : 0.0;
      far_count += (rho >= 1.75 && rho < 2.0) ? 1.0 : 0.0;
    }
    // This crater's blocks, the background, and the other craters' blocks: the craters are a
    // Poisson process, so the others are independent of this one and add f n_0 per m² on
    // average (exactly what Λ was scaled to give).
    const auto expected = [&](double a1, double a2) {
      return 2.0 * std::numbers::pi * lambda * r_m * r_m * (1.0 / a1 - 1.0 / a2) +
             n0 * std::numbers::pi * r_m * r_m * (a2 * a2 - a1 * a1);
    };
    near_expect += expected(1.0, 1.25);
    far_expect += expected(1.75, 2.0);
  }
  ASSERT_GE(used, 5);
  // The other craters' blocks come mostly from a few large craters, so their share varies from
  // place to place by more than Poisson noise: tolerances of 15-25 %.
  EXPECT_GT(near_count, 0.85 * near_expect);
  EXPECT_LT(near_count, 1.2 * near_expect);
  EXPECT_GT(far_count, 0.85 * far_expect);
  EXPECT_LT(far_count, 1.25 * far_expect);
  // Per unit area the rim is more than twice as crowded as the blanket's edge (expected 2.4;
  // without rim clustering it would be 1).
  const double near_area_density = near_count / (1.25 * 1.25 - 1.0);
  const double far_area_density = far_count / (4.0 - 1.75 * 1.75);
  EXPECT_GT(near_area_density, 1.8 * far_area_density);
}

TEST(RockField, NoEjectaShareOrNoCratersIsTheBackgroundAlone) {
  EjectaScene s;
  s.rocks.ejecta_share = 0.0;
  const CraterField craters(s.craters, 4);
  const auto with = RockField(s.rocks, 4, &craters).centred_in({0.0, 0.0, 30.0, 30.0});
  const auto without = RockField(s.rocks, 4).centred_in({0.0, 0.0, 30.0, 30.0});
  ASSERT_EQ(with.size(), without.size());
  for (std::size_t i = 0; i < with.size(); ++i) {
    ASSERT_EQ(with[i].x_m, without[i].x_m);
    ASSERT_EQ(with[i].height_m, without[i].height_m);
  }
}

}  // namespace
}  // namespace lidar_hil::terrain
