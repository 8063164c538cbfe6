#include "emulator/lidar/scanning_lidar.hpp"

#include <algorithm>
#include <array>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <numbers>
#include <optional>
#include <stdexcept>
#include <string>
#include <utility>

#include "emulator/lidar/cell_walk_kernel.hpp"
#include "emulator/lidar/plane_model_rays.hpp"

namespace lidar_hil::lidar {
namespace {

// splitmix64: a small, fast, well-mixed generator; one per pulse.
class PulseRng {
 public:
  PulseRng(std::uint64_t seed, std::uint64_t scan_id, std::uint64_t pulse)
      : state_(mix(seed ^ mix(scan_id + 0x632be59bd9b4e019ULL) ^
                   mix(pulse + 0x8cb92ba72f3d8dd7ULL))) {}

  double uniform() {  // (0, 1)
    return (static_cast<double>(next() >> 11U) + 0.5) * 0x1.0p-53;
  }
  // Standard normal by Box-Muller (both variates used).
  double normal() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    const double u1 = uniform();
    const double u2 = uniform();
    const double r = std::sqrt(-2.0 * std::log(u1));
    const double a = 2.0 * std::numbers::pi * u2;
    spare_ = r * std::sin(a);
    has_spare_ = true;
    return r * std::cos(a);
  }

  // Two normal() calls without their values (no spare pending: a pair's two uniforms), for
  // draws a zero sigma multiplies away, so that later draws keep their values.
  void skip_normal_pair() {
    assert(!has_spare_);
    state_ += 2U * 0x9e3779b97f4a7c15ULL;
  }

 private:
  static std::uint64_t mix(std::uint64_t x) {
    x += 0x9e3779b97f4a7c15ULL;
    x = (x ^ (x >> 30U)) * 0xbf58476d1ce4e5b9ULL;
    x = (x ^ (x >> 27U)) * 0x94d049bb133111ebULL;
    return x ^ (x >> 31U);
  }
  std::uint64_t next() {
    state_ += 0x9e3779b97f4a7c15ULL;
    return mix(state_);
  }
  std::uint64_t state_;
  double spare_ = 0.0;
  bool has_spare_ = false;
};

struct RayReturn {
  double range_m;
  double energy_J;
  bool map_edge;
};

constexpr double kMinLinkRange_m = 1e-3;  // guards the 1 / R^2 of a ray starting on the surface

void require(bool ok, const std::string& message) {
  if (!ok) {
    throw std::invalid_argument("lidar config: " + message);
  }
}

bool finite_nonneg(double x) { return std::isfinite(x) && x >= 0.0; }

}  // namespace

double quantize(double x, double step) {
  if (!(step > 0.0)) {
    return x;
  }
  return std::round(x / step) * step;
}

void validate(const LidarConfig& c) {
  validate(c.pattern);
  require(finite_nonneg(c.pointing_sigma_theta_rad) && c.pointing_sigma_theta_rad <= 0.1,
          "pointing_sigma_theta_rad must be in [0, 0.1]");
  require(finite_nonneg(c.pointing_sigma_phi_rad) && c.pointing_sigma_phi_rad <= 0.1,
          "pointing_sigma_phi_rad must be in [0, 0.1]");
  require(finite_nonneg(c.encoder_step_theta_rad) && c.encoder_step_theta_rad <= 0.1,
          "encoder_step_theta_rad must be in [0, 0.1]");
  require(finite_nonneg(c.encoder_step_phi_rad) && c.encoder_step_phi_rad <= 0.1,
          "encoder_step_phi_rad must be in [0, 0.1]");
  require(finite_nonneg(c.divergence_rad) && c.divergence_rad <= 0.1,
          "divergence_rad = " + std::to_string(c.divergence_rad) + " must be in [0, 0.1]");
  require(c.bundle_rays >= 1 && c.bundle_rays <= 100000,
          "bundle_rays = " + std::to_string(c.bundle_rays) + " must be in [1, 100000]");
  require(c.bundle_layout != BundleLayout::kHexagonal || is_hexagonal_count(c.bundle_rays),
          "bundle_rays = " + std::to_string(c.bundle_rays) +
              " must be 1 + 3K(K+1) (1, 7, 19, 37, 61, ...) for the hexagonal layout");
  require(c.bundle_truncation > 0.0 && c.bundle_truncation <= 5.0,
          "bundle_truncation must be in (0, 5]");
  require(finite_nonneg(c.adaptive_tolerance_m), "adaptive_tolerance_m must be >= 0");
  require(c.constant_fraction > 0.0 && c.constant_fraction <= 1.0,
          "constant_fraction must be in (0, 1]");
  require(finite_nonneg(c.return_separation_m), "return_separation_m must be >= 0");
  require(finite_nonneg(c.range_noise_sigma_m) && c.range_noise_sigma_m <= 100.0,
          "range_noise_sigma_m must be in [0, 100]");
  require(finite_nonneg(c.range_resolution_m) && c.range_resolution_m <= 100.0,
          "range_resolution_m must be in [0, 100]");
  require(c.max_range_m > 0.0 && std::isfinite(c.max_range_m),
          "max_range_m = " + std::to_string(c.max_range_m) + " must be finite and > 0");
  const LinkBudget& l = c.link;
  require(l.pulse_energy_J > 0.0 && std::isfinite(l.pulse_energy_J),
          "link.pulse_energy_J must be > 0");
  require(l.receiver_area_m2 > 0.0 && std::isfinite(l.receiver_area_m2),
          "link.receiver_area_m2 must be > 0");
  require(l.optics_efficiency > 0.0 && l.optics_efficiency <= 1.0,
          "link.optics_efficiency must be in (0, 1]");
  require(l.atmosphere_transmission > 0.0 && l.atmosphere_transmission <= 1.0,
          "link.atmosphere_transmission must be in (0, 1]");
  require(l.reflectance > 0.0 && l.reflectance <= 1.0, "link.reflectance must be in (0, 1]");
  require(finite_nonneg(l.detection_threshold_J), "link.detection_threshold_J must be >= 0");
}

ScanningLidar::ScanningLidar(std::shared_ptr<const HeightfieldTracer> tracer, LidarConfig config)
    : tracer_(std::move(tracer)), config_(config) {
  if (!tracer_) {
    throw std::invalid_argument("ScanningLidar: tracer is null");
  }
  validate(config_);
  bundle_ = make_beam_bundle(config_.divergence_rad, config_.bundle_rays, config_.bundle_layout,
                             config_.bundle_truncation);
  pattern_ = make_scan_pattern(config_.pattern);
  bundle_offsets_.reserve(bundle_.rays.size());
  for (const BundleRay& r : bundle_.rays) {
    bundle_offsets_.push_back(
        Eigen::Vector3d(std::tan(r.offset_x_rad), std::tan(r.offset_y_rad), 1.0).normalized());
  }
  const LinkBudget& lb = config_.link;
  // E_pulse eta T^2 rho A_rx / pi [J m^2]: the link budget's constant factor.
  const double link_k_J_m2 = lb.pulse_energy_J * lb.optics_efficiency * lb.atmosphere_transmission *
                             lb.atmosphere_transmission * lb.reflectance * lb.receiver_area_m2 /
                             std::numbers::pi;
  ray_link_J_m2_.reserve(bundle_.rays.size());
  for (const BundleRay& r : bundle_.rays) {
    ray_link_J_m2_.push_back(r.weight * link_k_J_m2);
  }
  ray0_is_axis_ = bundle_.rays[0].offset_x_rad == 0.0 && bundle_.rays[0].offset_y_rad == 0.0;
}

namespace {

// Insertion in range order; equal ranges keep their order.
void insertion_sort_by_range(std::vector<RayReturn>& v) {
  for (std::size_t i = 1; i < v.size(); ++i) {
    const RayReturn r = v[i];
    std::size_t j = i;
    while (j > 0 && v[j - 1].range_m > r.range_m) {
      v[j] = v[j - 1];
      --j;
    }
    v[j] = r;
  }
}

constexpr std::size_t kMaxRanked = 64;  // one bit per place in range_ranks' `placed`

// Each element's place in v sorted by range, branch free, into rank[0 .. v.size() - 1]; false
// where two ranges are equal or one is NaN (ranks shared; the placed-mask shows it), or v has
// fewer than 2 or more than kMaxRanked elements. A bundle's ranges come in no useful order (the
// terrain's centimetres outweigh the rings' geometric range differences, R psi^2 / 2 < 0.5 mm at
// 500 m and 0.1 deg), so an insertion sort mispredicts on nearly every ray (with the energies,
// that loop held ~3/4 of range_pulse's perf samples). Instead rank_i = #{j : r_j < r_i} is
// counted over a copy of the ranges padded with +inf to a multiple of 8 (inf is never below a
// hit's finite range), on the vector kernels' instruction sets where the CPU has them. `ranges_m`
// is working space.
bool range_ranks(const std::vector<RayReturn>& v, std::vector<double>& ranges_m,
                 std::uint8_t* rank) {
  const std::size_t m = v.size();
  if (m < 2 || m > kMaxRanked) {
    return false;
  }
  const std::size_t padded = (m + 7) & ~std::size_t{7};
  ranges_m.resize(padded);
  double* const r = ranges_m.data();
  for (std::size_t i = 0; i < m; ++i) {
    r[i] = v[i].range_m;
  }
  for (std::size_t i = m; i < padded; ++i) {
    r[i] = std::numeric_limits<double>::infinity();
  }
  const std::uint64_t all = m == kMaxRanked ? ~std::uint64_t{0} : (std::uint64_t{1} << m) - 1U;
  // The counts eight or four compares an instruction where the CPU has them (the kernels'
  // translation units), else two.
  static const auto vector_ranks = [] {
    using Ranks = std::uint64_t (*)(const double*, int, int, std::uint8_t*);
    Ranks f = nullptr;
#ifdef LIDAR_HIL_HAVE_VECTOR_KERNELS
    if (detail::cpu_has_avx512()) {
      f = detail::range_ranks_avx512;
    } else if (detail::cpu_has_avx2_fma()) {
      f = detail::range_ranks_avx2;
    }
#endif
    return f;
  }();
  if (vector_ranks != nullptr) {
    return vector_ranks(r, static_cast<int>(m), static_cast<int>(padded), rank) == all;
  }
  // Four ranges a step in two pairs (GCC/Clang vector extensions: SSE2 on the x86-64 baseline);
  // a lane compare is all ones (-1) when true.
  using Doubles2 = double __attribute__((vector_size(16)));
  using Counts2 = std::int64_t __attribute__((vector_size(16)));
  std::uint64_t placed = 0;
  for (std::size_t i = 0; i < m; ++i) {
    const Doubles2 ri = {r[i], r[i]};
    Counts2 below_a = {0, 0};
    Counts2 below_b = {0, 0};
    for (std::size_t j = 0; j < padded; j += 4) {
      Doubles2 ra;
      Doubles2 rb;
      std::memcpy(&ra, r + j, sizeof ra);
      std::memcpy(&rb, r + j + 2, sizeof rb);
      below_a -= ra < ri;
      below_b -= rb < ri;
    }
    const Counts2 below = below_a + below_b;
    const auto k = static_cast<std::uint8_t>(below[0] + below[1]);
    rank[i] = k;
    placed |= std::uint64_t{1} << k;
  }
  return placed == all;
}

// The plane model's rays (plane_model_rays.hpp), eight a step where the CPU has AVX-512, else one
// at a time (this unit's baseline build of the same loop); the same bits either way.
void plane_model_rays(const detail::PlaneModelInput& in, const detail::PlaneModelOutput& out) {
#ifdef LIDAR_HIL_HAVE_VECTOR_KERNELS
  static const bool avx512 = detail::cpu_has_avx512();
  if (avx512) {
    detail::plane_model_rays_avx512(in, out);
    return;
  }
#endif
  detail::plane_model_rays_body(in, out);
}

// v[order[0]], v[order[1]], ... into spare, then swapped into v (placing into a second array
// saves copying back).
void place_in_order(std::vector<RayReturn>& v, std::vector<RayReturn>& spare,
                    const std::uint8_t* order) {
  const std::size_t m = v.size();
  spare.resize(m);
  for (std::size_t i = 0; i < m; ++i) {
    spare[i] = v[order[i]];
  }
  v.swap(spare);
}

// Sorts v by range, equal ranges in their order: the order insertion_sort_by_range gives, which
// takes the cases range_ranks refuses (equal ranges, as on flat synthetic ground, a NaN, long
// bundles: the count is quadratic). `spare` and `ranges_m` are working space. True where the
// ranks were counted; then, with `order` (room for kMaxRanked), the sorted elements' places in v
// are there.
bool sort_by_range(std::vector<RayReturn>& v, std::vector<RayReturn>& spare,
                   std::vector<double>& ranges_m, std::uint8_t* order = nullptr) {
  std::array<std::uint8_t, kMaxRanked> rank{};
  if (!range_ranks(v, ranges_m, rank.data())) {
    insertion_sort_by_range(v);
    return false;
  }
  std::array<std::uint8_t, kMaxRanked> local{};
  std::uint8_t* const by_rank = order != nullptr ? order : local.data();
  for (std::size_t i = 0; i < v.size(); ++i) {
    by_rank[rank[i]] = static_cast<std::uint8_t>(i);
  }
  place_in_order(v, spare, by_rank);
  return true;
}

// Sorts v as sort_by_range does, trying `order` first (a sort of v's elements' places, e.g. a
// related vector's): when v[order[i]] is increasing in (range, place), that is the sorted
// order, placed in one pass; otherwise the full sort.
void sort_by_range_like(std::vector<RayReturn>& v, const std::uint8_t* order,
                        std::vector<RayReturn>& spare, std::vector<double>& ranges_m) {
  const std::size_t m = v.size();
  bool fits = true;
  for (std::size_t i = 1; i < m && fits; ++i) {
    const double a = v[order[i - 1]].range_m;
    const double b = v[order[i]].range_m;
    fits = a < b || (a == b && order[i - 1] < order[i]);
  }
  if (fits) {
    place_in_order(v, spare, order);
  } else {
    sort_by_range(v, spare, ranges_m);
  }
}

}  // namespace

bool detail::one_return_certain(std::span<const double> lo, std::span<const double> hi,
                                double sep_m, std::vector<std::pair<double, double>>& windows) {
  if (lo.empty()) {
    return true;
  }
  const double t_min = *std::min_element(lo.begin(), lo.end());
  const double t_max = *std::max_element(hi.begin(), hi.end());
  if (t_max - t_min <= sep_m) {
    return true;  // every range within one separation of every other
  }
  const double s = sep_m - 1e-9;
  windows.clear();
  for (std::size_t k = 0; k < lo.size(); ++k) {
    const double a = hi[k] - s;
    const double b = lo[k];
    if (a < b) {
      windows.emplace_back(a, b);
    }
  }
  std::sort(windows.begin(), windows.end());
  double reach = t_min;  // every c in [t_min, reach) is covered
  for (const auto& [a, b] : windows) {
    if (!(a < reach)) {
      break;  // reach itself is in no window: the ranges can split there
    }
    reach = std::max(reach, b);
  }
  return reach > t_max - s;
}

struct ScanningLidar::PulseScratch {
  std::vector<Eigen::Vector3d> dirs;     // [0] the beam axis, [1 + k] bundle ray k
  std::vector<RayHit> hits;              // the same order
  std::vector<double> energy_J;          // bundle ray k's energy (meaningful where it hit)
  std::vector<RayReturn> returns;        // the hits, sorted by range
  std::vector<RayReturn> spare_returns;  // sort_by_range's working space
  std::vector<double> ranges_m;
  // The adaptive model's plane returns, earliest ranges (largest energies), latest ranges
  // (smallest energies).
  std::vector<RayReturn> model;
  std::vector<RayReturn> early;
  std::vector<RayReturn> late;
  // one_return_certain's input (the rays' range intervals) and working space.
  std::vector<double> lo_m;
  std::vector<double> hi_m;
  std::vector<std::pair<double, double>> windows;
  // The plane model's ray arrays (plane_model_rays.hpp): the model's ranges, its energies, the
  // energies at lo and at hi, n each; which rays fit.
  std::vector<double> plane_values;
  std::vector<std::int64_t> plane_fits;
  // A group of pulses traced together (range_pulse_group): pulse g's bundle ray k at g n + k.
  std::vector<Eigen::Vector3d> group_origins;
  std::vector<Eigen::Vector3d> group_dirs;
  std::vector<RayHit> group_hits;

  std::vector<BundleBound> group_bounds;  // each pulse's own, where they do not share one
  // The adaptive mode's group: the pulses' axes, then the rest of the bundles still to trace.
  std::vector<Eigen::Vector3d> axis_origins;
  std::vector<Eigen::Vector3d> axis_dirs;
  std::vector<RayHit> axis_hits;
  std::vector<Eigen::Vector3d> rest_origins;
  std::vector<Eigen::Vector3d> rest_dirs;
  std::vector<RayHit> rest_hits;
  std::vector<BundleBound> rest_bounds;
  std::vector<std::size_t> rest_pulse;

  void size_group_for(std::size_t rays, std::size_t pulses) {
    group_origins.resize(rays);
    group_dirs.resize(rays);
    group_hits.resize(rays);
    group_bounds.resize(pulses);
  }

  void size_for(std::size_t rays) {
    if (dirs.size() != rays + 1) {
      dirs.resize(rays + 1);
      hits.resize(rays + 1);
      energy_J.resize(rays);
      returns.reserve(rays);
      spare_returns.reserve(rays);
      model.reserve(rays);
      early.reserve(rays);
      late.reserve(rays);
    }
  }
};

ScanningLidar::PulseScratch& ScanningLidar::thread_scratch() {
  thread_local PulseScratch scratch;
  return scratch;
}

PulseRange ScanningLidar::range_pulse(const Eigen::Vector3d& origin_m,
                                      const Eigen::Matrix3d& beam_axes_L) const {
  return range_pulse(origin_m, beam_axes_L, thread_scratch());
}

PulseRange ScanningLidar::range_pulse(const Eigen::Vector3d& origin_m,
                                      const Eigen::Matrix3d& beam_axes_L,
                                      PulseScratch& scratch) const {
  PulseRange out;
  const std::size_t n = bundle_.rays.size();
  scratch.size_for(n);
  std::vector<Eigen::Vector3d>& dirs = scratch.dirs;
  std::vector<RayHit>& hits = scratch.hits;
  // dirs[0] is the axis, dirs[1 + k] bundle ray k.
  dirs[0] = beam_axes_L.col(2);
  bundle_directions(beam_axes_L, dirs.data() + 1);
  // A height above which no ray of the bundle (nor the axis) can meet the terrain, and one every
  // ray has met it by.
  // (A one-ray bundle gains nothing from it: its own hierarchical walk is cheaper.)
  const BundleBound bound = n > 1 ? tracer_->bound_bundle(origin_m, dirs) : BundleBound{};
  // A hexagonal or single-ray bundle's ray 0 is the beam axis. Without the adaptive mode, which
  // needs the axis' hit first, the whole bundle goes in one call (fewer, fuller vector batches).
  const bool all_at_once = ray0_is_axis_ && !config_.adaptive_bundle;
  if (all_at_once) {
    tracer_->trace_bundle(origin_m, std::span(dirs).subspan(1), config_.max_range_m, bound,
                          std::span(hits).subspan(1));
    hits[0] = hits[1];
  } else {
    tracer_->trace_bundle(origin_m, std::span(dirs).first(1), config_.max_range_m, bound,
                          std::span(hits).first(1));
  }
  out.centre = hits[0];
  if (out.centre.kind == HitKind::kOriginBelowSurface) {
    out.rays_traced = 1;
    return out;
  }

  // Adaptive: when the terrain under the footprint is within deviation_m of a plane (any slope),
  // the bundle's ranges and energies follow from the plane, with rigorous bounds (header).
  if (config_.adaptive_bundle && n > 1 && bound.valid && out.centre.kind == HitKind::kSurface) {
    if (adaptive_from_plane(origin_m, std::span<const Eigen::Vector3d>(dirs).subspan(1), bound,
                            scratch, out)) {
      return out;
    }
  }

  // The full bundle (the axis' trace reused as ray 0's where they coincide).
  if (!all_at_once) {
    const std::size_t first = ray0_is_axis_ ? 2 : 1;
    if (ray0_is_axis_) {
      hits[1] = out.centre;
    }
    tracer_->trace_bundle(origin_m, std::span(dirs).subspan(first), config_.max_range_m, bound,
                          std::span(hits).subspan(first));
  }
  detect(dirs.data() + 1, hits.data() + 1, scratch, out);
  return out;
}

void ScanningLidar::bundle_directions(const Eigen::Matrix3d& beam_axes_L,
                                      Eigen::Vector3d* dirs) const {
  // The offsets are unit vectors in the beam frame and the axes orthonormal: no renormalisation.
  for (std::size_t k = 0; k < bundle_offsets_.size(); ++k) {
    dirs[k] = beam_axes_L * bundle_offsets_[k];
  }
}

void ScanningLidar::detect(const Eigen::Vector3d* dirs, const RayHit* hits, PulseScratch& scratch,
                           PulseRange& out) const {
  const LinkBudget& lb = config_.link;
  const std::size_t n = bundle_.rays.size();
  std::vector<RayReturn>& returns = scratch.returns;
  returns.clear();
  // Every ray's energy first, hit or not (a miss's, at infinite range, is unused): the divisions
  // are independent and overlap, where inside the sorting loop below each waited on the last
  // (and on its mispredicted branches).
  double* const energy_J = scratch.energy_J.data();
  for (std::size_t k = 0; k < n; ++k) {
    const RayHit& h = hits[k];
    const double cos_i = std::max(0.0, -dirs[k].dot(h.normal));
    const double r = std::max(h.range_m, kMinLinkRange_m);
    energy_J[k] = ray_link_J_m2_[k] * cos_i / (r * r);
  }
  for (std::size_t k = 0; k < n; ++k) {
    const RayHit& h = hits[k];
    if (h.hit() && h.kind != HitKind::kOriginBelowSurface) {
      returns.push_back({h.range_m, energy_J[k], h.kind == HitKind::kMapEdge});
    }
  }
  sort_by_range(returns, scratch.spare_returns, scratch.ranges_m);
  out.rays_traced = static_cast<int>(n) + (ray0_is_axis_ ? 0 : 1);

  // Split into returns and run the discriminator on each.
  struct Detected {
    double range_m;
    double energy_J;
    bool map_edge;
  };
  Detected chosen{0.0, 0.0, false};
  std::size_t begin = 0;
  while (begin < returns.size()) {
    std::size_t end = begin + 1;
    double total = returns[begin].energy_J;
    while (end < returns.size() &&
           returns[end].range_m - returns[end - 1].range_m <= config_.return_separation_m) {
      total += returns[end].energy_J;
      ++end;
    }
    if (total >= lb.detection_threshold_J && total > 0.0) {
      const double level =
          config_.discriminator == Discriminator::kThreshold
              ? lb.detection_threshold_J
              : std::max(lb.detection_threshold_J, config_.constant_fraction * total);
      double cumulative = 0.0;
      std::size_t k = begin;
      for (; k < end; ++k) {
        cumulative += returns[k].energy_J;
        if (cumulative >= level) {
          break;
        }
      }
      k = std::min(k, end - 1);
      const Detected d{returns[k].range_m, total, returns[k].map_edge};
      ++out.returns;
      const bool take =
          out.returns == 1 || config_.return_selection == ReturnSelection::kLast ||
          (config_.return_selection == ReturnSelection::kStrongest && d.energy_J > chosen.energy_J);
      if (take) {
        chosen = d;
      }
    }
    begin = end;
  }
  if (out.returns > 0) {
    out.detected = true;
    out.range_m = chosen.range_m;
    out.energy_J = chosen.energy_J;
    out.map_edge = chosen.map_edge;
  }
}

bool ScanningLidar::range_pulses(std::span<const Eigen::Vector3d> origins_m,
                                 std::span<const Eigen::Matrix3d> beam_axes_L,
                                 std::span<PulseRange> out) const {
  if (origins_m.size() != beam_axes_L.size() || out.size() != origins_m.size()) {
    throw std::invalid_argument("ScanningLidar::range_pulses: origins_m (" +
                                std::to_string(origins_m.size()) + "), beam_axes_L (" +
                                std::to_string(beam_axes_L.size()) + ") and out (" +
                                std::to_string(out.size()) + ") must have one entry per pulse");
  }
  PulseScratch& scratch = thread_scratch();
  const GroupTrace how = range_pulse_group(origins_m.data(), beam_axes_L.data(), origins_m.size(),
                                           scratch, out.data());
  if (how != GroupTrace::kAlone) {
    return how == GroupTrace::kSharedBound;
  }
  for (std::size_t g = 0; g < origins_m.size(); ++g) {
    out[g] = range_pulse(origins_m[g], beam_axes_L[g], scratch);
  }
  return false;
}

ScanningLidar::GroupTrace ScanningLidar::range_pulse_group(const Eigen::Vector3d* origins_m,
                                                           const Eigen::Matrix3d* beam_axes_L,
                                                           std::size_t count, PulseScratch& scratch,
                                                           PulseRange* out) const {
  const std::size_t n = bundle_.rays.size();
  if (count < 2 || n < 2 || !ray0_is_axis_) {
    return GroupTrace::kAlone;
  }
  // Only beams within a few footprints of each other share a bound (a raster's line end, a
  // sparse pattern or a jump of the pose trace do not). Steep ones always do. Oblique ones do
  // where the group's bound is a few levels deep (its pieces at most 2^kMaxSharedObliqueLevel
  // cells): at a shallow incidence, where the relief under the group is deeper, every metre the
  // group's wider bound adds to a ray's walk is many cells, more than the shared bound saves, and
  // each pulse is bounded on its own (marched on from the group's bound) and traced together.
  const double cos_max = std::cos(kMaxGroupSpreadFootprints * bundle_.max_offset_rad);
  bool close = true;
  bool steep = true;
  for (std::size_t g = 0; g < count && close; ++g) {
    const Eigen::Vector3d axis = beam_axes_L[g].col(2);
    close = axis.dot(beam_axes_L[0].col(2)) >= cos_max;
    steep = steep && axis.head<2>().norm() <= -kMaxGroupSlope * axis.z();
  }
  const std::size_t rays = count * n;
  scratch.size_for(n);
  scratch.size_group_for(rays, count);
  for (std::size_t g = 0; g < count; ++g) {
    bundle_directions(beam_axes_L[g], scratch.group_dirs.data() + g * n);
    std::fill_n(scratch.group_origins.begin() + static_cast<std::ptrdiff_t>(g * n), n,
                origins_m[g]);
  }
  const std::span<const Eigen::Vector3d> origins(scratch.group_origins.data(), rays);
  const std::span<const Eigen::Vector3d> dirs(scratch.group_dirs.data(), rays);
  const std::span<RayHit> hits(scratch.group_hits.data(), rays);
  const BundleBound group = close ? tracer_->bound_bundle(origins, dirs) : BundleBound{};
  const bool shared = close && (steep || (group.valid && group.level <= kMaxSharedObliqueLevel));
  if (config_.adaptive_bundle) {
    const bool narrowed = shared && group.valid;
    range_adaptive_group(origins_m, count, group, narrowed, scratch, out);
    return narrowed ? GroupTrace::kSharedBound : GroupTrace::kOwnBounds;
  }
  if (shared) {
    tracer_->trace_bundle(origins, dirs, config_.max_range_m, group, hits);
  } else {
    // Each pulse's own bound (over its bundle rays, the axis among them). Beams close together
    // start their marches from the group's bound: the group's first, long steps are made once
    // (bench_relief100m at 45 deg: 5.6 hierarchy queries a pulse where each pulse alone made 8.7,
    // the scan 0.92 of the time). Others march from the map (`group` has no top).
    for (std::size_t g = 0; g < count; ++g) {
      scratch.group_bounds[g] = tracer_->bound_bundle(origins_m[g], dirs.subspan(g * n, n), group);
    }
    tracer_->trace_bundles(origins, dirs, std::span(scratch.group_bounds.data(), count),
                           config_.max_range_m, hits);
  }
  for (std::size_t g = 0; g < count; ++g) {
    PulseRange& r = out[g];
    r = PulseRange{};
    r.centre = scratch.group_hits[g * n];  // ray 0 is the beam axis
    if (r.centre.kind == HitKind::kOriginBelowSurface) {
      r.rays_traced = 1;
      continue;
    }
    detect(scratch.group_dirs.data() + g * n, scratch.group_hits.data() + g * n, scratch, r);
  }
  return shared ? GroupTrace::kSharedBound : GroupTrace::kOwnBounds;
}

void ScanningLidar::range_adaptive_group(const Eigen::Vector3d* origins_m, std::size_t count,
                                         const BundleBound& group, bool narrowed,
                                         PulseScratch& scratch, PulseRange* out) const {
  // range_pulse's adaptive steps, each for the whole group: every pulse's bound, the axes traced
  // together, each pulse's plane test, then the rest of the bundles whose test failed traced
  // together. Narrowed: the group's heights with each pulse's own box (narrow_bound: no
  // hierarchy query), every ray traced with the group's bound as the full bundle's mode does;
  // otherwise each pulse's bound marched on from the group's, each ray traced with its pulse's.
  const std::size_t n = bundle_.rays.size();
  scratch.axis_origins.resize(count);
  scratch.axis_dirs.resize(count);
  scratch.axis_hits.resize(count);
  for (std::size_t g = 0; g < count; ++g) {
    const std::span<const Eigen::Vector3d> dirs(scratch.group_dirs.data() + g * n, n);
    scratch.group_bounds[g] = narrowed ? tracer_->narrow_bound(origins_m[g], dirs, group)
                                       : tracer_->bound_bundle(origins_m[g], dirs, group);
    scratch.axis_origins[g] = origins_m[g];
    scratch.axis_dirs[g] = dirs[0];  // ray 0 is the beam axis
  }
  const std::span<const BundleBound> bounds(scratch.group_bounds.data(), count);
  // Rays of these pulses, with the group's bound or each with its pulse's.
  const auto trace = [&](std::span<const Eigen::Vector3d> origins,
                         std::span<const Eigen::Vector3d> dirs,
                         std::span<const BundleBound> pulse_bounds, std::span<RayHit> hits) {
    if (narrowed) {
      tracer_->trace_bundle(origins, dirs, config_.max_range_m, group, hits);
    } else {
      tracer_->trace_bundles(origins, dirs, pulse_bounds, config_.max_range_m, hits);
    }
  };
  trace(scratch.axis_origins, scratch.axis_dirs, bounds, scratch.axis_hits);
  scratch.rest_origins.clear();
  scratch.rest_dirs.clear();
  scratch.rest_bounds.clear();
  scratch.rest_pulse.clear();
  for (std::size_t g = 0; g < count; ++g) {
    PulseRange& r = out[g];
    r = PulseRange{};
    r.centre = scratch.axis_hits[g];
    if (r.centre.kind == HitKind::kOriginBelowSurface) {
      r.rays_traced = 1;
      continue;
    }
    const std::span<const Eigen::Vector3d> dirs(scratch.group_dirs.data() + g * n, n);
    if (bounds[g].valid && r.centre.kind == HitKind::kSurface &&
        adaptive_from_plane(origins_m[g], dirs, bounds[g], scratch, r)) {
      continue;
    }
    scratch.rest_pulse.push_back(g);
    scratch.rest_bounds.push_back(bounds[g]);
    for (std::size_t k = 1; k < n; ++k) {
      scratch.rest_origins.push_back(origins_m[g]);
      scratch.rest_dirs.push_back(dirs[k]);
    }
  }
  if (scratch.rest_pulse.empty()) {
    return;
  }
  scratch.rest_hits.resize(scratch.rest_dirs.size());
  trace(scratch.rest_origins, scratch.rest_dirs, scratch.rest_bounds, scratch.rest_hits);
  for (std::size_t p = 0; p < scratch.rest_pulse.size(); ++p) {
    const std::size_t g = scratch.rest_pulse[p];
    RayHit* hits = scratch.group_hits.data() + g * n;
    hits[0] = out[g].centre;
    std::copy_n(scratch.rest_hits.begin() + static_cast<std::ptrdiff_t>(p * (n - 1)), n - 1,
                hits + 1);
    detect(scratch.group_dirs.data() + g * n, hits, scratch, out[g]);
  }
}

bool ScanningLidar::adaptive_from_plane(const Eigen::Vector3d& origin_m,
                                        std::span<const Eigen::Vector3d> dirs,
                                        const BundleBound& bound, PulseScratch& scratch,
                                        PulseRange& out) const {
  // The plane through the beam axis' hit with its local slope: on a smooth footprint the best
  // one to within rounding, and a rough one is rejected after a few nodes (deviation alone would
  // put every ray's range interval past the tolerance: e_k >= deviation / sqrt(1 + |slope|^2)).
  const Eigen::Vector3d& n_c = out.centre.normal;
  if (!(n_c.z() > 0.05)) {
    return false;
  }
  const double slope_x = -n_c.x() / n_c.z();
  const double slope_y = -n_c.y() / n_c.z();
  const double max_deviation_m =
      config_.adaptive_tolerance_m * std::sqrt(1.0 + slope_x * slope_x + slope_y * slope_y);
  const FootprintPlane fp =
      tracer_->footprint_plane(bound, out.centre.point_m, slope_x, slope_y, max_deviation_m);
  if (!fp.valid) {
    return false;
  }
  const LinkBudget& lb = config_.link;
  // Bounds of cos(incidence) = -b . n over the gradient box: the numerator is linear in the
  // gradient (extremes at the box's corners), the norm sqrt(1 + |g|^2) is bounded by the box's
  // nearest and farthest points from 0.
  const auto nearest = [](double lo, double hi) { return lo > 0.0 ? lo : (hi < 0.0 ? -hi : 0.0); };
  const auto farthest = [](double lo, double hi) { return std::max(std::abs(lo), std::abs(hi)); };
  const double gn =
      std::hypot(nearest(fp.grad_x_lo, fp.grad_x_hi), nearest(fp.grad_y_lo, fp.grad_y_hi));
  const double gf =
      std::hypot(farthest(fp.grad_x_lo, fp.grad_x_hi), farthest(fp.grad_y_lo, fp.grad_y_hi));
  const double norm_lo = std::sqrt(1.0 + gn * gn);
  const double norm_hi = std::sqrt(1.0 + gf * gf);
  const double plane_norm = std::sqrt(1.0 + fp.slope_x * fp.slope_x + fp.slope_y * fp.slope_y);
  const double plane_offset =
      fp.z_c_m + fp.slope_x * (origin_m.x() - fp.x_c_m) + fp.slope_y * (origin_m.y() - fp.y_c_m) -
      origin_m.z();  // plane height under the origin minus the origin's [m], < 0 above it
  const std::size_t n = bundle_.rays.size();
  // Every ray's range and energies on the plane, with nothing carried between rays
  // (plane_model_rays.hpp: vectorized, eight rays a step where the CPU has AVX-512), then the
  // sums and extremes in ray order.
  static_assert(sizeof(Eigen::Vector3d) == 3 * sizeof(double));
  detail::PlaneModelInput in;
  in.dirs = dirs.data()->data();
  in.link_J_m2 = ray_link_J_m2_.data();
  in.count = n;
  in.slope_x = fp.slope_x;
  in.slope_y = fp.slope_y;
  in.plane_offset_m = plane_offset;
  in.deviation_m = fp.deviation_m;
  // Every ray's hit lies in [t(top), t(low)] as well (bound_bundle).
  in.top_gap_m = bound.top_m - origin_m.z();
  in.low_gap_m = bound.low_m - origin_m.z();
  in.inv_plane_norm = 1.0 / plane_norm;
  in.inv_norm_hi = 1.0 / norm_hi;
  in.inv_norm_lo = 1.0 / norm_lo;
  in.grad_x_lo = fp.grad_x_lo;
  in.grad_x_hi = fp.grad_x_hi;
  in.grad_y_lo = fp.grad_y_lo;
  in.grad_y_hi = fp.grad_y_hi;
  in.max_range_m = config_.max_range_m;
  in.min_range_m = kMinLinkRange_m;
  scratch.plane_values.resize(4 * n);
  scratch.plane_fits.resize(n);
  scratch.lo_m.resize(n);
  scratch.hi_m.resize(n);
  double* const values = scratch.plane_values.data();
  const detail::PlaneModelOutput rays{
      values,         values + n,     scratch.lo_m.data(),      scratch.hi_m.data(),
      values + 2 * n, values + 3 * n, scratch.plane_fits.data()};
  plane_model_rays(in, rays);
  // Any ray out of the model refuses the pulse, before anything is copied.
  std::int64_t fits = 1;
  for (std::size_t k = 0; k < n; ++k) {
    fits &= rays.fits[k];
  }
  if (fits == 0) {
    return false;
  }
  std::vector<RayReturn>& model = scratch.model;
  std::vector<RayReturn>& early = scratch.early;  // earliest ranges, largest energies
  std::vector<RayReturn>& late = scratch.late;    // latest ranges, smallest energies
  model.resize(n);
  early.resize(n);
  late.resize(n);
  double t_min = std::numeric_limits<double>::infinity();
  double t_max = 0.0;
  double e_lo_total = 0.0;
  double e_hi_total = 0.0;
  double e_model_total = 0.0;
  for (std::size_t k = 0; k < n; ++k) {
    model[k] = RayReturn{rays.t_model_m[k], rays.e_model_J[k], false};
    early[k] = RayReturn{rays.lo_m[k], rays.e_early_J[k], false};
    late[k] = RayReturn{rays.hi_m[k], rays.e_late_J[k], false};
    t_min = std::min(t_min, rays.lo_m[k]);
    t_max = std::max(t_max, rays.hi_m[k]);
    e_lo_total += rays.e_late_J[k];
    e_hi_total += rays.e_early_J[k];
    e_model_total += rays.e_model_J[k];
  }
  // One return for certain (no gap can exceed the separation), detected for certain.
  if (t_max - t_min > config_.return_separation_m &&
      !detail::one_return_certain(scratch.lo_m, scratch.hi_m, config_.return_separation_m,
                                  scratch.windows)) {
    return false;
  }
  const double f =
      config_.discriminator == Discriminator::kThreshold ? 0.0 : config_.constant_fraction;
  const double level_model = std::max(lb.detection_threshold_J, f * e_model_total);
  const double level_lo = std::max(lb.detection_threshold_J, f * e_lo_total);
  const double level_hi = std::max(lb.detection_threshold_J, f * e_hi_total);
  if (!(e_lo_total >= level_hi) || !(e_model_total >= level_model)) {
    return false;  // detection or its crossing not certain from the bounds
  }
  // Ties in ray order, as the crossings below expect. On a plane the three come in nearly one
  // order (t_plane -+ e_k = (offset +- deviation) / D_k keep t_plane's order; only the clamps to
  // [t(Z), t(L)] can move one), so the bounds take the model's order where it fits them: one
  // sort a pulse instead of three (the insertion sorts there were a fifth of a 61-ray adaptive
  // scan's samples).
  std::array<std::uint8_t, kMaxRanked> order{};
  const bool ordered = sort_by_range(model, scratch.spare_returns, scratch.ranges_m, order.data());
  for (std::vector<RayReturn>* v : {&early, &late}) {
    if (ordered) {
      sort_by_range_like(*v, order.data(), scratch.spare_returns, scratch.ranges_m);
    } else {
      sort_by_range(*v, scratch.spare_returns, scratch.ranges_m);
    }
  }
  const auto crossing = [](const std::vector<RayReturn>& v, double level) {
    double cumulative = 0.0;
    for (const RayReturn& r : v) {
      cumulative += r.energy_J;
      if (cumulative >= level) {
        return r.range_m;
      }
    }
    return v.back().range_m;
  };
  const double t_model = crossing(model, level_model);
  const double t_lo = crossing(early, level_lo);
  const double t_hi = crossing(late, level_hi);
  const double bound_m = std::max(t_hi - t_model, t_model - t_lo);
  if (!(bound_m <= config_.adaptive_tolerance_m)) {
    return false;
  }
  out.rays_traced = 1;
  out.single_ray = true;
  out.bound_m = std::max(bound_m, 0.0);
  out.detected = true;
  out.range_m = t_model;
  out.energy_J = e_model_total;
  out.returns = 1;
  return true;
}

Scan ScanningLidar::scan(const PoseFunction& pose, double start_time_s,
                         std::uint64_t scan_id) const {
  Scan s;
  scan_into(pose, start_time_s, scan_id, s);
  return s;
}

void ScanningLidar::scan_into(const PoseFunction& pose, double start_time_s, std::uint64_t scan_id,
                              Scan& out) const {
  begin_scan(start_time_s, scan_id, out);
  scan_pulses(pose, 0, pattern_.size(), out);
}

Scan ScanningLidar::begin_scan(double start_time_s, std::uint64_t scan_id) const {
  Scan s;
  begin_scan(start_time_s, scan_id, s);
  return s;
}

void ScanningLidar::begin_scan(double start_time_s, std::uint64_t scan_id, Scan& s) const {
  if (!std::isfinite(start_time_s)) {
    throw std::invalid_argument("ScanningLidar::scan: start_time_s must be finite");
  }
  s.scan_id = scan_id;
  s.start_time_s = start_time_s;
  s.columns = config_.pattern.samples_per_line;
  s.rows = config_.pattern.lines;
  s.kind = config_.pattern.kind;
  s.fov_rad = config_.pattern.fov_rad;
  s.samples.clear();  // keeps the capacity
  s.truth.clear();
  s.samples.reserve(pattern_.size());
  s.truth.reserve(pattern_.size());
}

void ScanningLidar::scan_pulses(const PoseFunction& pose, std::size_t first, std::size_t count,
                                Scan& s) const {
  if (!pose) {
    throw std::invalid_argument("ScanningLidar::scan: pose function is empty");
  }
  if (first > pattern_.size() || count > pattern_.size() - first) {
    throw std::invalid_argument("ScanningLidar::scan_pulses: pulses [" + std::to_string(first) +
                                ", " + std::to_string(first + count) + ") outside the pattern of " +
                                std::to_string(pattern_.size()));
  }
  const double start_time_s = s.start_time_s;
  const std::uint64_t scan_id = s.scan_id;
  // The footprints of the pulses to come, extrapolated from the last boresight hits, are
  // prefetched (a hint: no result changes) so that their node rows' cache misses overlap this
  // pulse's work: a lone pulse's two pulses ahead, a group's the whole next group, in one box.
  // Half-width: the bundle's outer angle at the hit's range, stretched by 1 / |b_z|.
  const double tan_psi_max = std::tan(0.5 * config_.divergence_rad * config_.bundle_truncation);
  constexpr double kPrefetchMargin_m = 0.2;
  bool have_last_hit = false;
  Eigen::Vector3d last_hit = Eigen::Vector3d::Zero();
  const auto prefetch_ahead = [&](const PulseRange& pr, const Eigen::Matrix3d& axes_L,
                                  double near_pulses, double far_pulses) {
    if (pr.centre.kind != HitKind::kSurface) {
      have_last_hit = false;
      return;
    }
    if (have_last_hit) {
      const Eigen::Vector3d step = pr.centre.point_m - last_hit;
      const Eigen::Vector3d near = pr.centre.point_m + near_pulses * step;
      const Eigen::Vector3d far = pr.centre.point_m + far_pulses * step;
      const double r =
          pr.centre.range_m * tan_psi_max / std::max(std::abs(axes_L.col(2).z()), 0.2) +
          kPrefetchMargin_m;
      tracer_->prefetch(std::min(near.x(), far.x()) - r, std::min(near.y(), far.y()) - r,
                        std::max(near.x(), far.x()) + r, std::max(near.y(), far.y()) + r);
    }
    last_hit = pr.centre.point_m;
    have_last_hit = true;
  };
  PulseScratch& scratch = thread_scratch();
  // Each pulse's time, pose, pointing and beam axes, then its range, kPulsesPerGroup pulses at a
  // time (the pattern's aligned groups [G m, G m + G), so that a scan in pieces cut at multiples
  // of G traces exactly what one scan does).
  struct PulseSetup {
    double t;
    SensorPose pose;
    PulseRng rng;
    double theta;
    double phi;
  };
  std::array<std::optional<PulseSetup>, kPulsesPerGroup> setup;
  std::array<Eigen::Vector3d, kPulsesPerGroup> origins;
  std::array<Eigen::Matrix3d, kPulsesPerGroup> axes;
  std::array<PulseRange, kPulsesPerGroup> ranged;
  for (std::size_t group_first = first; group_first < first + count;) {
    const std::size_t group_end =
        std::min(first + count, (group_first / kPulsesPerGroup + 1) * kPulsesPerGroup);
    const std::size_t m = group_end - group_first;
    for (std::size_t g = 0; g < m; ++g) {
      const std::size_t k = group_first + g;
      const PatternPoint& pp = pattern_[k];
      const double t = start_time_s + pp.time_offset_s;
      const SensorPose p = pose(t);
      if (!p.position_m.allFinite() || !p.q_LS.coeffs().allFinite() ||
          std::abs(p.q_LS.norm() - 1.0) > 1e-6) {
        throw std::invalid_argument("ScanningLidar::scan: pose at t = " + std::to_string(t) +
                                    " s must have a finite position_m and a unit q_LS");
      }
      PulseRng rng(config_.seed, scan_id, k);
      // Draws: the pointing pair (theta, phi), then the range noise. A zero sigma skips its
      // draws (the same numbers follow: sigma 0 times a draw is 0).
      double theta = pp.theta_rad;
      double phi = pp.phi_rad;
      if (config_.pointing_sigma_theta_rad > 0.0 || config_.pointing_sigma_phi_rad > 0.0) {
        theta += config_.pointing_sigma_theta_rad * rng.normal();
        phi += config_.pointing_sigma_phi_rad * rng.normal();
      } else {
        rng.skip_normal_pair();
      }
      origins[g] = p.position_m;
      axes[g] = p.q_LS.toRotationMatrix() * beam_axes_sensor(theta, phi);
      setup[g].emplace(PulseSetup{t, p, rng, theta, phi});
    }
    const bool grouped = config_.group_pulses && m == kPulsesPerGroup &&
                         range_pulse_group(origins.data(), axes.data(), m, scratch,
                                           ranged.data()) != GroupTrace::kAlone;
    if (grouped) {
      // From the group's first to its last hit: per pulse 1 / (m - 1) of that step.
      const double per_pulse = 1.0 / static_cast<double>(m - 1);
      have_last_hit = ranged[0].centre.kind == HitKind::kSurface;
      last_hit = ranged[0].centre.point_m;
      prefetch_ahead(ranged[m - 1], axes[m - 1], per_pulse, static_cast<double>(m) * per_pulse);
    } else {
      for (std::size_t g = 0; g < m; ++g) {
        ranged[g] = range_pulse(origins[g], axes[g], scratch);
        prefetch_ahead(ranged[g], axes[g], 2.0, 2.0);
      }
    }
    for (std::size_t g = 0; g < m; ++g) {
      const std::size_t k = group_first + g;
      const PatternPoint& pp = pattern_[k];
      PulseSetup& ps = *setup[g];
      const double t = ps.t;
      const SensorPose& p = ps.pose;
      PulseRng& rng = ps.rng;
      const double theta = ps.theta;
      const double phi = ps.phi;
      const PulseRange& pr = ranged[g];
      const bool commanded = config_.encoder_reports == EncoderReports::kCommanded;
      const double noise =
          config_.range_noise_sigma_m > 0.0 ? config_.range_noise_sigma_m * rng.normal() : 0.0;
      double range_m = 0.0;
      double intensity_J = 0.0;
      std::uint16_t flags = 0;
      if (pr.detected) {
        range_m = quantize(std::max(0.0, pr.range_m + noise), config_.range_resolution_m);
        intensity_J = pr.energy_J;
        flags |= kSampleValid;
      } else {
        flags |= kSampleNoReturn;
      }
      if (pr.returns > 1) flags |= kSampleMultipleReturns;
      if (pr.single_ray) flags |= kSampleAdaptiveSingleRay;
      if (pr.map_edge) flags |= kSampleMapEdge;
      if (pr.centre.kind == HitKind::kOriginBelowSurface) flags |= kSampleSensorBelowSurface;
      // Each record written whole, once (default-constructing it in place and then filling it
      // stores every byte twice).
      s.samples.push_back(LidarSample{
          .range_m = range_m,
          .theta_rad = quantize(commanded ? pp.theta_rad : theta, config_.encoder_step_theta_rad),
          .phi_rad = quantize(commanded ? pp.phi_rad : phi, config_.encoder_step_phi_rad),
          .intensity_J = intensity_J,
          .time_s = t,
          .index = static_cast<std::uint32_t>(k),
          .column = static_cast<std::uint16_t>(pp.column),
          .row = static_cast<std::uint16_t>(pp.row),
          .flags = flags});
      const bool boresight_hit =
          pr.centre.kind == HitKind::kSurface || pr.centre.kind == HitKind::kMapEdge;
      s.truth.push_back(PulseTruth{
          .boresight_hit = boresight_hit,
          .boresight_range_m = boresight_hit ? pr.centre.range_m : 0.0,
          .boresight_point_m = boresight_hit ? pr.centre.point_m : Eigen::Vector3d::Zero(),
          .detected_range_m = pr.detected ? pr.range_m : 0.0,
          .theta_actual_rad = theta,
          .phi_actual_rad = phi,
          .pose = p,
          .rays_traced = pr.rays_traced,
          .adaptive_bound_m = pr.bound_m});
    }
    group_first = group_end;
  }
}

}  // namespace lidar_hil::lidar
