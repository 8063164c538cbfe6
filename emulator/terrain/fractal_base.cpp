#include "emulator/terrain/fractal_base.hpp"

#include <algorithm>
#include <cmath>

#include "emulator/terrain/counter_rng.hpp"
#include "emulator/terrain/scratch_buffer.hpp"

namespace lidar_hil::terrain {
namespace {

constexpr int kMaxOctaves = 40;

double smoothstep(double f) { return f * f * (3.0 - 2.0 * f); }

// Weight of lattice node n in the interpolation at coordinate t (lattice units).
double node_weight(long n, double t) {
  const double base = std::floor(t);
  const auto n0 = static_cast<long>(base);
  const double s = smoothstep(t - base);
  if (n == n0) {
    return 1.0 - s;
  }
  if (n == n0 + 1) {
    return s;
  }
  return 0.0;
}

}  // namespace

double unit_octave_structure_function(double lag) {
  // z(u, v) = Σ_ab w_a(u) w_b(v) V_ab, V iid with variance 1/3. Along x:
  // E[(z(u + r, v) - z(u, v))²] = (1/3) E_v[Σ_b w_b(v)²] E_u[Σ_a (w_a(u + r) - w_a(u))²].
  constexpr int kSteps = 4096;
  constexpr double kValueVariance = 1.0 / 3.0;
  double ev = 0.0;
  double eu = 0.0;
  for (int k = 0; k < kSteps; ++k) {
    const double t = (k + 0.5) / kSteps;
    const double s = smoothstep(t);
    ev += (1.0 - s) * (1.0 - s) + s * s;
    const double t2 = t + lag;
    const long lo = 0;
    const long hi = static_cast<long>(std::floor(t2)) + 1;
    double sum = 0.0;
    for (long n = lo; n <= hi; ++n) {
      const double d = node_weight(n, t2) - node_weight(n, t);
      sum += d * d;
    }
    eu += sum;
  }
  return kValueVariance * (ev / kSteps) * (eu / kSteps);
}

FractalBase::FractalBase(const FractalConfig& config, std::uint64_t seed) : seed_(seed) {
  for (int o = 0; o < kMaxOctaves; ++o) {
    const double lambda = config.max_wavelength_m / std::ldexp(1.0, o);
    if (lambda < config.min_wavelength_m * (1.0 - 1e-9)) {
      break;
    }
    wavelength_m_.push_back(lambda);
    CounterRng rng(feature_key(seed, Process::octave, static_cast<std::uint64_t>(o), 0, 0));
    offset_x_.push_back(rng.uniform());
    offset_y_.push_back(rng.uniform());
  }
  // Unscaled amplitudes λ^H, then the scale A from the RMS slope at the baseline.
  double d_unit = 0.0;
  for (const double lambda : wavelength_m_) {
    const double a = std::pow(lambda, config.hurst);
    d_unit += a * a * unit_octave_structure_function(config.rms_slope_baseline_m / lambda);
  }
  const double target_d = std::pow(config.rms_slope * config.rms_slope_baseline_m, 2.0);
  const double scale = d_unit > 0.0 ? std::sqrt(target_d / d_unit) : 0.0;
  for (const double lambda : wavelength_m_) {
    amplitude_m_.push_back(scale * std::pow(lambda, config.hurst));
    bound_m_ += amplitude_m_.back();
  }
}

double FractalBase::structure_function_m2(double lag_m) const {
  double d = 0.0;
  for (std::size_t o = 0; o < wavelength_m_.size(); ++o) {
    d += amplitude_m_[o] * amplitude_m_[o] *
         unit_octave_structure_function(lag_m / wavelength_m_[o]);
  }
  return d;
}

double FractalBase::lattice_value(std::size_t octave, long ix, long iy) const {
  return 2.0 * unit_from_bits(feature_key(seed_, Process::fractal, octave, ix, iy)) - 1.0;
}

double FractalBase::height_m(double x_m, double y_m) const {
  double sum = 0.0;
  for (std::size_t o = 0; o < wavelength_m_.size(); ++o) {
    if (amplitude_m_[o] == 0.0) {
      continue;
    }
    const double inv = 1.0 / wavelength_m_[o];
    const double tx = x_m * inv + offset_x_[o];
    const double ty = y_m * inv + offset_y_[o];
    const double bx = std::floor(tx);
    const double by = std::floor(ty);
    const auto ix = static_cast<long>(bx);
    const auto iy = static_cast<long>(by);
    const double sx = smoothstep(tx - bx);
    const double sy = smoothstep(ty - by);
    const double v00 = lattice_value(o, ix, iy);
    const double v10 = lattice_value(o, ix + 1, iy);
    const double v01 = lattice_value(o, ix, iy + 1);
    const double v11 = lattice_value(o, ix + 1, iy + 1);
    // y first, then x: the block fill interpolates each lattice column once per node row.
    const double c0 = v00 + sy * (v01 - v00);
    const double c1 = v10 + sy * (v11 - v10);
    sum += amplitude_m_[o] * (c0 + sx * (c1 - c0));
  }
  return sum;
}

void FractalBase::add_to(long i0, long j0, int nx, int ny, double cell_m, double* out) const {
  // Per octave: interpolation spans per column and per row, the lattice block once, then a pass
  // over the nodes. The per-node arithmetic is exactly height_m's, octave by octave, so a node
  // gets the same bits from any block; the octave sum is kept per node in `acc` in the same order.
  const auto n_nodes = static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny);
  ScratchDoubles acc(ScratchSlot::fractal, n_nodes);
  std::vector<long> col_ix(static_cast<std::size_t>(nx));
  std::vector<double> col_s(static_cast<std::size_t>(nx));
  // Runs of columns between the same two lattice columns: the node loop is then a contiguous,
  // vectorisable pass per run (same arithmetic per node as before).
  struct Run {
    std::size_t k = 0;  // lattice column (relative to lx0)
    int begin = 0;      // node columns [begin, end)
    int end = 0;
  };
  std::vector<Run> runs;
  runs.reserve(static_cast<std::size_t>(nx));
  std::vector<double> lattice;
  std::vector<double> column;  // lattice values interpolated to the current node row
  for (std::size_t o = 0; o < wavelength_m_.size(); ++o) {
    const double a = amplitude_m_[o];
    if (a == 0.0) {
      continue;
    }
    const double inv = 1.0 / wavelength_m_[o];
    for (int i = 0; i < nx; ++i) {
      const double tx = static_cast<double>(i0 + i) * cell_m * inv + offset_x_[o];
      const double bx = std::floor(tx);
      col_ix[static_cast<std::size_t>(i)] = static_cast<long>(bx);
      col_s[static_cast<std::size_t>(i)] = smoothstep(tx - bx);
    }
    const long lx0 = col_ix.front();
    const long lx1 = col_ix.back() + 1;
    const auto lw = static_cast<std::size_t>(lx1 - lx0 + 1);
    column.resize(lw);
    runs.clear();
    for (int i = 0; i < nx; ++i) {
      const auto k = static_cast<std::size_t>(col_ix[static_cast<std::size_t>(i)] - lx0);
      if (runs.empty() || runs.back().k != k) {
        runs.push_back({k, i, i + 1});
      } else {
        runs.back().end = i + 1;
      }
    }
    const auto ty_of = [&](int j) {
      return static_cast<double>(j0 + j) * cell_m * inv + offset_y_[o];
    };
    const auto ly0 = static_cast<long>(std::floor(ty_of(0)));
    const auto ly1 = static_cast<long>(std::floor(ty_of(ny - 1))) + 1;
    lattice.resize(lw * static_cast<std::size_t>(ly1 - ly0 + 1));
    for (long ly = ly0; ly <= ly1; ++ly) {
      for (long lx = lx0; lx <= lx1; ++lx) {
        lattice[static_cast<std::size_t>(ly - ly0) * lw + static_cast<std::size_t>(lx - lx0)] =
            lattice_value(o, lx, ly);
      }
    }
    for (int j = 0; j < ny; ++j) {
      const double ty = ty_of(j);
      const double by = std::floor(ty);
      const auto iy = static_cast<long>(by);
      const double sy = smoothstep(ty - by);
      const double* row0 = lattice.data() + static_cast<std::size_t>(iy - ly0) * lw;
      const double* row1 = row0 + lw;
      for (std::size_t k = 0; k < lw; ++k) {
        column[k] = row0[k] + sy * (row1[k] - row0[k]);
      }
      double* dst = acc.data() + static_cast<std::size_t>(j) * static_cast<std::size_t>(nx);
      const double* sx = col_s.data();
      for (const Run& run : runs) {
        const double c0 = column[run.k];
        const double dc = column[run.k + 1] - c0;
        for (int i = run.begin; i < run.end; ++i) {
          dst[i] += a * (c0 + sx[i] * dc);
        }
      }
    }
  }
  for (std::size_t n = 0; n < n_nodes; ++n) {
    out[n] += acc[n];
  }
}

}  // namespace lidar_hil::terrain
