#include "emulator/terrain/rock_field.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include "emulator/terrain/counter_rng.hpp"

namespace lidar_hil::terrain {
namespace {

constexpr double kRockCell_m = 2.0;  // [m] feature cell side (about 4-20 rocks each at k 0.05-0.2)

// ∫ n(D) dD over [d_lo, d_hi] by composite Simpson in log D (n(D) D is smooth in log D).
template <typename Density>
double integrate_density(const Density& n, double d_lo, double d_hi) {
  constexpr int kSteps = 2048;  // even
  const double l0 = std::log(d_lo);
  const double l1 = std::log(d_hi);
  if (!(l1 > l0)) {
    return 0.0;
  }
  const double h = (l1 - l0) / kSteps;
  double sum = 0.0;
  for (int s = 0; s <= kSteps; ++s) {
    const double d = std::exp(l0 + s * h);
    const double w = (s == 0 || s == kSteps) ? 1.0 : (s % 2 == 1 ? 4.0 : 2.0);
    sum += w * n(d) * d;
  }
  return sum * h / 3.0;
}

}  // namespace

RockField::RockField(const RockConfig& config, std::uint64_t seed, const CraterField* craters)
    : config_(config), seed_(seed) {
  if (craters != nullptr) {
    craters_.emplace(*craters);
  }
  if (config_.rock_density <= 0.0) {
    return;
  }
  const double k = config_.rock_density;
  const double d_min = config_.min_diameter_m;
  const double d_max = config_.max_diameter_m;
  q_ = golombek_rapp_q(k);
  const double q = q_;
  // n(D) = 4 k q exp(-q D) / (π D²), all generations together.
  const auto total = [k, q](double d) {
    return 4.0 * k * q * std::exp(-q * d) / (std::numbers::pi * d * d);
  };
  number_density_ = integrate_density(total, d_min, d_max);

  const int cycles = std::max(1, config_.cycles);
  double share_sum = 0.0;
  for (int g = 0; g < cycles; ++g) {
    share_sum += std::pow(config_.survival_per_cycle, g);
  }
  generations_.resize(static_cast<std::size_t>(cycles));
  for (int g = 0; g < cycles; ++g) {
    RockGeneration& gen = generations_[static_cast<std::size_t>(g)];
    gen.share_at_min = std::pow(config_.survival_per_cycle, g) / share_sum;
    gen.exposed_height_kept = std::pow(1.0 - config_.burial_per_cycle, g);
    gen.elongation_kept = std::pow(1.0 - config_.rounding_per_cycle, g);
    gen.burial_lo = g == 0 ? 0.0 : 1.0 - gen.exposed_height_kept;
    gen.burial_hi =
        g == 0 ? config_.max_burial : 1.0 - (1.0 - config_.max_burial) * gen.exposed_height_kept;
    if (g == 0) {
      gen.q_per_m = q;
      continue;  // the rest, once the older generations are known
    }
    gen.q_per_m = q / std::pow(1.0 - config_.breakdown_per_cycle, g);
    gen.amplitude = gen.share_at_min * k * (q / gen.q_per_m) * std::exp((gen.q_per_m - q) * d_min);
    const double kg = gen.amplitude;
    const double qg = gen.q_per_m;
    gen.number_density_per_m2 = integrate_density(
        [kg, qg](double d) {
          return 4.0 * kg * qg * std::exp(-qg * d) / (std::numbers::pi * d * d);
        },
        d_min, d_max);
  }
  RockGeneration& fresh = generations_.front();
  fresh.number_density_per_m2 = integrate_density(
      [this, &total](double d) { return total(d) * fresh_fraction(d); }, d_min, d_max);
  // Ejecta blocks: C_e = (c b / epochs) (π / 2) (1 - 1/E) ∫ D^(1-b) dD over [D_b, D_max].
  double coverage = 0.0;
  int epochs = 0;
  if (craters_ && config_.ejecta_share > 0.0) {
    const CraterConfig& cc = craters_->config();
    epochs = cc.epochs;
    const double d_lo = std::max(config_.ejecta_min_crater_m, cc.min_diameter_m);
    const double d_hi = cc.max_diameter_m;
    if (cc.enabled && cc.sfd_coefficient > 0.0 && d_hi > d_lo) {
      const double b = cc.sfd_exponent;
      const double moment = std::abs(b - 2.0) < 1e-12
                                ? std::log(d_hi / d_lo)
                                : (std::pow(d_hi, 2.0 - b) - std::pow(d_lo, 2.0 - b)) / (2.0 - b);
      coverage = cc.sfd_coefficient * b / epochs * 0.5 * std::numbers::pi *
                 (1.0 - 1.0 / cc.ejecta_extent_radii) * moment;
    }
  }
  for (std::size_t g = 0; g < generations_.size(); ++g) {
    RockGeneration& gen = generations_[g];
    double background = gen.number_density_per_m2;
    if (coverage > 0.0 && static_cast<int>(g) < epochs) {
      gen.crater_epoch = epochs - 1 - static_cast<int>(g);
      gen.ejecta_rim_density_per_m2 = config_.ejecta_share * gen.number_density_per_m2 / coverage;
      background *= 1.0 - config_.ejecta_share;
    }
    gen.mean_per_cell = background * kRockCell_m * kRockCell_m;
  }
}

double RockField::fresh_fraction(double d_m) const {
  double older = 0.0;
  for (std::size_t g = 1; g < generations_.size(); ++g) {
    older += generations_[g].share_at_min *
             std::exp(-(generations_[g].q_per_m - q_) * (d_m - config_.min_diameter_m));
  }
  return 1.0 - older;
}

double RockField::cumulative_fractional_area(double d_m) const {
  if (config_.rock_density <= 0.0 || d_m >= config_.max_diameter_m) {
    return 0.0;
  }
  const double d = std::max(d_m, config_.min_diameter_m);
  return config_.rock_density * (std::exp(-q_ * d) - std::exp(-q_ * config_.max_diameter_m));
}

double RockField::generation_fractional_area(int generation, double d_m) const {
  if (generation < 0 || static_cast<std::size_t>(generation) >= generations_.size() ||
      d_m >= config_.max_diameter_m) {
    return 0.0;
  }
  const double d = std::max(d_m, config_.min_diameter_m);
  const auto older = [&](const RockGeneration& g) {
    return g.amplitude * (std::exp(-g.q_per_m * d) - std::exp(-g.q_per_m * config_.max_diameter_m));
  };
  if (generation > 0) {
    return older(generations_[static_cast<std::size_t>(generation)]);
  }
  double rest = cumulative_fractional_area(d);
  for (std::size_t g = 1; g < generations_.size(); ++g) {
    rest -= older(generations_[g]);
  }
  return rest;
}

double RockField::max_height_m() const {
  if (config_.rock_density <= 0.0) {
    return 0.0;
  }
  // Older generations are lower at the same diameter (rock_field.hpp, "Burial"), so the fresh
  // bound holds for all.
  return config_.height_to_diameter * (1.0 + config_.height_scatter) * config_.max_diameter_m;
}

double RockField::max_reach_m() const {
  return config_.max_diameter_m / (2.0 * std::sqrt(config_.min_aspect));
}

bool RockField::finish_rock(CounterRng& rng, std::size_t g, const Box& box, bool by_centre,
                            Rock& rock) const {
  const RockGeneration& gen = generations_[g];
  const bool fresh = g == 0;
  const bool has_older = generations_.size() > 1;
  const double d_min = config_.min_diameter_m;
  const double inv_lo = 1.0 / d_min;
  const double inv_span = inv_lo - 1.0 / config_.max_diameter_m;
  rock.generation = static_cast<int>(g);
  double d = d_min;
  for (;;) {
    d = 1.0 / (inv_lo - rng.uniform() * inv_span);
    double accept = std::exp(-gen.q_per_m * (d - d_min));
    if (fresh && has_older) {
      accept *= fresh_fraction(d);
    }
    if (rng.uniform() < accept) {
      break;
    }
  }
  rock.diameter_m = d;
  // The rest of the rock's draws, in their fixed order; its shape is worked out only if it is
  // kept (most of a tile's margin cells hold rocks that miss the box).
  const double aspect0 = rng.uniform(config_.min_aspect, 1.0);
  const double azimuth = rng.uniform(0.0, std::numbers::pi);
  const double height_draw = rng.uniform();
  const double burial0 = rng.uniform(0.0, config_.max_burial);
  const double aspect = fresh ? aspect0 : 1.0 - (1.0 - aspect0) * gen.elongation_kept;
  const double root = std::sqrt(aspect);
  rock.semi_major_m = 0.5 * d / root;
  if (by_centre) {
    if (!(rock.x_m >= box.x_min_m && rock.x_m < box.x_max_m && rock.y_m >= box.y_min_m &&
          rock.y_m < box.y_max_m)) {
      return false;
    }
  } else {
    const double dx = std::max({box.x_min_m - rock.x_m, 0.0, rock.x_m - box.x_max_m});
    const double dy = std::max({box.y_min_m - rock.y_m, 0.0, rock.y_m - box.y_max_m});
    if (!(dx * dx + dy * dy < rock.semi_major_m * rock.semi_major_m)) {
      return false;
    }
  }
  rock.semi_minor_m = 0.5 * d * root;
  rock.cos_azimuth = std::cos(azimuth);
  rock.sin_azimuth = std::sin(azimuth);
  rock.height_m =
      config_.height_to_diameter * d * (1.0 + config_.height_scatter * (2.0 * height_draw - 1.0));
  if (fresh) {
    rock.burial = burial0;
  } else {
    rock.burial = 1.0 - (1.0 - burial0) * gen.exposed_height_kept;
    rock.height_m *= gen.exposed_height_kept * std::sqrt(1.0 - burial0 * burial0) /
                     std::sqrt(1.0 - rock.burial * rock.burial);
  }
  return true;
}

void RockField::collect(const Box& box, bool by_centre, std::vector<Rock>& out) const {
  const double margin = by_centre ? 0.0 : max_reach_m();
  const auto cx0 = static_cast<long>(std::floor((box.x_min_m - margin) / kRockCell_m));
  const auto cx1 = static_cast<long>(std::floor((box.x_max_m + margin) / kRockCell_m));
  const auto cy0 = static_cast<long>(std::floor((box.y_min_m - margin) / kRockCell_m));
  const auto cy1 = static_cast<long>(std::floor((box.y_max_m + margin) / kRockCell_m));
  // Background: per generation and rock cell.
  for (std::size_t g = 0; g < generations_.size(); ++g) {
    const RockGeneration& gen = generations_[g];
    if (gen.mean_per_cell <= 0.0) {
      continue;
    }
    for (long cy = cy0; cy <= cy1; ++cy) {
      for (long cx = cx0; cx <= cx1; ++cx) {
        CounterRng rng(feature_key(seed_, Process::rock, g, cx, cy));
        const int n = rng.poisson(gen.mean_per_cell);
        for (int r = 0; r < n; ++r) {
          Rock rock;
          rock.x_m = (static_cast<double>(cx) + rng.uniform()) * kRockCell_m;
          rock.y_m = (static_cast<double>(cy) + rng.uniform()) * kRockCell_m;
          if (finish_rock(rng, g, box, by_centre, rock)) {
            out.push_back(rock);
          }
        }
      }
    }
  }
  // Ejecta blocks: per generation, crater of its epoch and rock cell, the same cells as above.
  bool any_ejecta = false;
  for (const RockGeneration& gen : generations_) {
    any_ejecta = any_ejecta || gen.ejecta_rim_density_per_m2 > 0.0;
  }
  if (!any_ejecta) {
    return;
  }
  const Box cells{static_cast<double>(cx0) * kRockCell_m, static_cast<double>(cy0) * kRockCell_m,
                  static_cast<double>(cx1 + 1) * kRockCell_m,
                  static_cast<double>(cy1 + 1) * kRockCell_m};
  const double extent = craters_->config().ejecta_extent_radii;
  const double cell_area = kRockCell_m * kRockCell_m;
  for (const Crater& c : craters_->touching(cells)) {
    if (c.diameter_m < config_.ejecta_min_crater_m) {
      continue;
    }
    for (std::size_t g = 0; g < generations_.size(); ++g) {
      const RockGeneration& gen = generations_[g];
      if (gen.crater_epoch != c.epoch || gen.ejecta_rim_density_per_m2 <= 0.0) {
        continue;
      }
      const double rim = 0.5 * c.diameter_m;
      const double rim2 = rim * rim;
      const double outer = extent * rim;
      const double outer2 = outer * outer;
      const long bx0 = std::max(cx0, static_cast<long>(std::floor((c.x_m - outer) / kRockCell_m)));
      const long bx1 = std::min(cx1, static_cast<long>(std::floor((c.x_m + outer) / kRockCell_m)));
      const long by0 = std::max(cy0, static_cast<long>(std::floor((c.y_m - outer) / kRockCell_m)));
      const long by1 = std::min(cy1, static_cast<long>(std::floor((c.y_m + outer) / kRockCell_m)));
      const double mean = gen.ejecta_rim_density_per_m2 * cell_area;
      for (long cy = by0; cy <= by1; ++cy) {
        for (long cx = bx0; cx <= bx1; ++cx) {
          CounterRng rng(feature_key(c.id, Process::rock, 64U + g, cx, cy));
          const int n = rng.poisson(mean);
          for (int r = 0; r < n; ++r) {
            Rock rock;
            rock.x_m = (static_cast<double>(cx) + rng.uniform()) * kRockCell_m;
            rock.y_m = (static_cast<double>(cy) + rng.uniform()) * kRockCell_m;
            const double keep = rng.uniform();
            const double dx = rock.x_m - c.x_m;
            const double dy = rock.y_m - c.y_m;
            const double r2 = dx * dx + dy * dy;
            // On the blanket, kept with probability (R / r)^3: density Λ (R / r)^3.
            if (r2 < rim2 || !(r2 < outer2)) {
              continue;
            }
            const double ratio2 = rim2 / r2;
            if (!(keep < ratio2 * std::sqrt(ratio2))) {
              continue;
            }
            if (finish_rock(rng, g, box, by_centre, rock)) {
              out.push_back(rock);
            }
          }
        }
      }
    }
  }
}

std::vector<Rock> RockField::centred_in(const Box& box) const {
  std::vector<Rock> out;
  collect(box, true, out);
  return out;
}

std::vector<Rock> RockField::touching(const Box& box) const {
  std::vector<Rock> out;
  collect(box, false, out);
  return out;
}

double RockField::height_above_m(const Rock& rock, double dx_m, double dy_m) {
  const double u = (dx_m * rock.cos_azimuth + dy_m * rock.sin_azimuth) / rock.semi_major_m;
  const double v = (-dx_m * rock.sin_azimuth + dy_m * rock.cos_azimuth) / rock.semi_minor_m;
  const double rho2 = u * u + v * v;
  if (!(rho2 < 1.0)) {
    return 0.0;
  }
  const double beta = rock.burial;
  return rock.height_m * (std::sqrt(1.0 - (1.0 - beta * beta) * rho2) - beta) / (1.0 - beta);
}

void RockField::max_into(long i0, long j0, int nx, int ny, double cell_m, double* layer) const {
  const Box box = node_box(i0, j0, nx, ny, cell_m);
  for (const Rock& rock : touching(box)) {
    const double reach = rock.semi_major_m;
    const NodeSpan xs = node_span(rock.x_m, reach, cell_m, i0, nx);
    const NodeSpan ys = node_span(rock.y_m, reach, cell_m, j0, ny);
    for (long j = ys.first; j <= ys.last; ++j) {
      const double dy = static_cast<double>(j0 + j) * cell_m - rock.y_m;
      double* row = layer + static_cast<std::size_t>(j) * static_cast<std::size_t>(nx);
      for (long i = xs.first; i <= xs.last; ++i) {
        const double h = height_above_m(rock, static_cast<double>(i0 + i) * cell_m - rock.x_m, dy);
        row[i] = std::max(row[i], h);
      }
    }
  }
}

}  // namespace lidar_hil::terrain
