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
  const double extent = config_.ejecta_extent_radii;
  const double e3 = 1.0 / (extent * extent * extent);
  const double e4 = e3 / extent;
  extent2_ = extent * extent;
  ejecta_c1_ = 3.0 * e4;
  ejecta_c0_ = -e3 - 3.0 * e4 * extent;
  inv_norm_ = 1.0 / (1.0 - e3 + 3.0 * e4 * (1.0 - extent));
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
        const std::uint64_t cell_key = feature_key(seed_, Process::crater, bin.stream, cx, cy);
        CounterRng rng(cell_key);
        const int n = rng.poisson(bin.mean_per_cell);
        for (int k = 0; k < n; ++k) {
          Crater c;
          c.id = mix64(cell_key ^ static_cast<std::uint64_t>(k));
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

CraterField::Terms CraterField::terms_of(const Crater& c) const {
  const double radius = 0.5 * c.diameter_m;
  Terms t;
  t.inv_radius2 = 1.0 / (radius * radius);
  t.floor_m = c.rim_height_m - c.depth_m;
  t.depth_m = c.depth_m;
  t.rim_scaled_m = c.rim_height_m * inv_norm_;
  t.blend_m = 0.5 * c.degradation * c.depth_m;
  t.inv_4blend = t.blend_m > 0.0 ? 1.0 / (4.0 * t.blend_m) : 0.0;
  return t;
}

double CraterField::profile_at(const Terms& t, double r2_m2) const {
  const double rho2 = r2_m2 * t.inv_radius2;
  if (!(rho2 < extent2_)) {
    return 0.0;
  }
  const double f_in = t.floor_m + t.depth_m * rho2;
  // Inside ρ <= 1/2 the exterior term is far above the bowl (f_out - f_in >= 8.75 d > k), so the
  // smooth minimum is the bowl itself.
  if (rho2 <= 0.25) {
    return f_in;
  }
  const double rho = std::sqrt(rho2);
  const double f_out = t.rim_scaled_m * (1.0 / (rho2 * rho) + ejecta_c1_ * rho + ejecta_c0_);
  const double lower = std::min(f_in, f_out);
  if (t.blend_m <= 0.0) {
    return lower;
  }
  const double blend = std::max(t.blend_m - std::abs(f_in - f_out), 0.0);
  return lower - blend * blend * t.inv_4blend;
}

double CraterField::profile_m(const Crater& c, double r_m) const {
  return profile_at(terms_of(c), r_m * r_m);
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
    const Terms terms = terms_of(c);
    const double reach = influence_radius_m(c);
    const double reach2 = reach * reach;
    const NodeSpan ys = node_span(c.y_m, reach, cell_m, j0, ny);
    for (long j = ys.first; j <= ys.last; ++j) {
      const double dy = static_cast<double>(j0 + j) * cell_m - c.y_m;
      // Only the chord of the influence disc on this row (a little wider than exact, the
      // r² test below decides); the span is in global node indices, so it does not depend on
      // the block either.
      const double half_chord = std::sqrt(std::max(reach2 - dy * dy, 0.0)) * (1.0 + 1e-12) + 1e-12;
      const NodeSpan xs = node_span(c.x_m, half_chord, cell_m, i0, nx);
      double* row = layer.data() + static_cast<std::size_t>(j) * static_cast<std::size_t>(nx);
      for (long i = xs.first; i <= xs.last; ++i) {
        const double dx = static_cast<double>(i0 + i) * cell_m - c.x_m;
        const double r2 = dx * dx + dy * dy;
        if (r2 < reach2) {
          row[i] += profile_at(terms, r2);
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
