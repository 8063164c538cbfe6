#include "emulator/terrain/crater_field.hpp"

#include <algorithm>
#include <cmath>

#include "emulator/terrain/counter_rng.hpp"
#include "emulator/terrain/scratch_buffer.hpp"

namespace lidar_hil::terrain {
namespace {

constexpr double kMinCell = 8.0;          // [m] smallest feature cell
constexpr double kCellPerDiameter = 4.0;  // feature cell side in bin-top diameters

double cumulative(const CraterConfig& c, double d) {
  return c.sfd_coefficient * std::pow(d, -c.sfd_exponent);
}

}  // namespace

Box node_box(long i0, long j0, int nx, int ny, double cell_m) {
  return {static_cast<double>(i0) * cell_m, static_cast<double>(j0) * cell_m,
          static_cast<double>(i0 + nx - 1) * cell_m, static_cast<double>(j0 + ny - 1) * cell_m};
}

NodeSpan node_span(double centre_m, double reach_m, double cell_m, long k0, int n) {
  return {std::max(0L, static_cast<long>(std::ceil((centre_m - reach_m) / cell_m)) - k0),
          std::min(static_cast<long>(n) - 1,
                   static_cast<long>(std::floor((centre_m + reach_m) / cell_m)) - k0)};
}

CraterField::CraterField(const CraterConfig& config, std::uint64_t seed)
    : config_(config), seed_(seed) {
  if (!config_.enabled || config_.sfd_coefficient <= 0.0) {
    return;
  }
  for (int e = 0; e < config_.epochs; ++e) {
    int b = 0;
    for (double d_lo = config_.min_diameter_m; d_lo < config_.max_diameter_m; d_lo *= 2.0, ++b) {
      Bin bin;
      bin.epoch = e;
      bin.d_lo_m = d_lo;
      bin.d_hi_m = std::min(2.0 * d_lo, config_.max_diameter_m);
      bin.cell_m = std::max(kCellPerDiameter * bin.d_hi_m, kMinCell);
      const double density =
          (cumulative(config_, bin.d_lo_m) - cumulative(config_, bin.d_hi_m)) / config_.epochs;
      bin.mean_per_cell = density * bin.cell_m * bin.cell_m;
      bin.stream = static_cast<std::uint64_t>(e) * 64U + static_cast<std::uint64_t>(b);
      bins_.push_back(bin);
    }
  }
}

double CraterField::expected_density_per_m2(double d_lo_m, double d_hi_m) const {
  if (!config_.enabled) {
    return 0.0;
  }
  const double lo = std::max(d_lo_m, config_.min_diameter_m);
  const double hi = std::min(d_hi_m, config_.max_diameter_m);
  return hi > lo ? cumulative(config_, lo) - cumulative(config_, hi) : 0.0;
}

double CraterField::max_depth_m() const {
  if (!config_.enabled) {
    return 0.0;
  }
  // Fresh is deepest: floor at h - d below... i.e. d - h under the pre-impact surface.
  return std::max(
      0.0, (config_.depth_to_diameter - config_.rim_height_to_diameter) * config_.max_diameter_m);
}

double CraterField::max_rim_m() const {
  return config_.enabled ? config_.rim_height_to_diameter * config_.max_diameter_m : 0.0;
}

void CraterField::collect(const Box& box, double margin_factor, bool by_centre,
                          std::vector<Crater>& out) const {
  const double g_step = 1.0 / config_.epochs;
  for (const Bin& bin : bins_) {
    const double margin = by_centre ? 0.0 : 0.5 * bin.d_hi_m * margin_factor;
    const auto cx0 = static_cast<long>(std::floor((box.x_min_m - margin) / bin.cell_m));
    const auto cx1 = static_cast<long>(std::floor((box.x_max_m + margin) / bin.cell_m));
    const auto cy0 = static_cast<long>(std::floor((box.y_min_m - margin) / bin.cell_m));
    const auto cy1 = static_cast<long>(std::floor((box.y_max_m + margin) / bin.cell_m));
    const double degradation = (config_.epochs - 1 - bin.epoch) * g_step;
    const double b = config_.sfd_exponent;
    const double u_lo = std::pow(bin.d_lo_m, -b);
    const double u_hi = std::pow(bin.d_hi_m, -b);
    for (long cy = cy0; cy <= cy1; ++cy) {
      for (long cx = cx0; cx <= cx1; ++cx) {
        CounterRng rng(feature_key(seed_, Process::crater, bin.stream, cx, cy));
        const int n = rng.poisson(bin.mean_per_cell);
        for (int k = 0; k < n; ++k) {
          Crater c;
          c.x_m = (static_cast<double>(cx) + rng.uniform()) * bin.cell_m;
          c.y_m = (static_cast<double>(cy) + rng.uniform()) * bin.cell_m;
          // Inverse CDF of the truncated power law: D^-b uniform between D_lo^-b and D_hi^-b.
          c.diameter_m = std::pow(u_lo + rng.uniform() * (u_hi - u_lo), -1.0 / b);
          c.degradation = degradation;
          c.epoch = bin.epoch;
          c.depth_m =
              c.diameter_m *
              (config_.depth_to_diameter +
               degradation * (config_.degraded_depth_to_diameter - config_.depth_to_diameter));
          c.rim_height_m = c.diameter_m * config_.rim_height_to_diameter * (1.0 - degradation);
          if (by_centre) {
            if (c.x_m >= box.x_min_m && c.x_m < box.x_max_m && c.y_m >= box.y_min_m &&
                c.y_m < box.y_max_m) {
              out.push_back(c);
            }
          } else {
            const double reach = influence_radius_m(c);
            const double dx = std::max({box.x_min_m - c.x_m, 0.0, c.x_m - box.x_max_m});
            const double dy = std::max({box.y_min_m - c.y_m, 0.0, c.y_m - box.y_max_m});
            if (dx * dx + dy * dy < reach * reach) {
              out.push_back(c);
            }
          }
        }
      }
    }
  }
}

std::vector<Crater> CraterField::centred_in(const Box& box) const {
  std::vector<Crater> out;
  collect(box, 0.0, true, out);
  return out;
}

std::vector<Crater> CraterField::touching(const Box& box) const {
  std::vector<Crater> out;
  collect(box, config_.ejecta_extent_radii, false, out);
  return out;
}

double CraterField::profile_m(const Crater& c, double r_m) const {
  const double radius = 0.5 * c.diameter_m;
  const double e = config_.ejecta_extent_radii;
  const double rho = r_m / radius;
  if (!(rho < e)) {
    return 0.0;
  }
  const double d = c.depth_m;
  const double h = c.rim_height_m;
  const double f_in = h - d + d * rho * rho;
  const double e3 = 1.0 / (e * e * e);
  const double e4 = e3 / e;
  const double norm = 1.0 - e3 + 3.0 * e4 * (1.0 - e);
  // Inside ρ < 1/2 the exterior term is far above the bowl; skip the cube there.
  const double f_out =
      rho > 0.5 ? h * (1.0 / (rho * rho * rho) - e3 + 3.0 * e4 * (rho - e)) / norm : h + d * 8.0;
  const double k = 0.5 * c.degradation * d;
  const double lower = std::min(f_in, f_out);
  if (k <= 0.0) {
    return lower;
  }
  const double blend = std::max(k - std::abs(f_in - f_out), 0.0);
  return lower - blend * blend / (4.0 * k);
}

void CraterField::add_to(long i0, long j0, int nx, int ny, double cell_m, double* out) const {
  if (bins_.empty()) {
    return;
  }
  const Box box = node_box(i0, j0, nx, ny, cell_m);
  const std::vector<Crater> craters = touching(box);
  const auto n_nodes = static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny);
  ScratchDoubles layer(ScratchSlot::crater, n_nodes);
  for (const Crater& c : craters) {
    const double reach = influence_radius_m(c);
    const NodeSpan xs = node_span(c.x_m, reach, cell_m, i0, nx);
    const NodeSpan ys = node_span(c.y_m, reach, cell_m, j0, ny);
    for (long j = ys.first; j <= ys.last; ++j) {
      const double dy = static_cast<double>(j0 + j) * cell_m - c.y_m;
      double* row = layer.data() + static_cast<std::size_t>(j) * static_cast<std::size_t>(nx);
      for (long i = xs.first; i <= xs.last; ++i) {
        const double dx = static_cast<double>(i0 + i) * cell_m - c.x_m;
        const double r2 = dx * dx + dy * dy;
        if (r2 < reach * reach) {
          row[i] += profile_m(c, std::sqrt(r2));
        }
      }
    }
  }
  const double lo = -max_depth_m();
  const double hi = max_rim_m();
  for (std::size_t n = 0; n < n_nodes; ++n) {
    out[n] += std::clamp(layer[n], lo, hi);
  }
}

}  // namespace lidar_hil::terrain
