#include "emulator/lidar/heightfield_tracer.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif
#include "emulator/lidar/cell_walk_kernel.hpp"

namespace lidar_hil::lidar {

namespace {
constexpr std::array<std::pair<VectorKernel, const char*>, 6> kKernelNames = {{
    {VectorKernel::kWidest, "widest"},
    {VectorKernel::kAvx2x4, "avx2x4"},
    {VectorKernel::kAvx2x8, "avx2x8"},
    {VectorKernel::kAvx512x8, "avx512x8"},
    {VectorKernel::kAvx512x16, "avx512x16"},
    {VectorKernel::kNone, "none"},
}};
}  // namespace

const char* to_string(VectorKernel k) {
  for (const auto& [kernel, name] : kKernelNames) {
    if (kernel == k) {
      return name;
    }
  }
  return "?";
}

bool parse_vector_kernel(std::string_view name, VectorKernel& out) {
  for (const auto& [kernel, kernel_name] : kKernelNames) {
    if (name == kernel_name) {
      out = kernel;
      return true;
    }
  }
  return false;
}

// Here, in a translation unit built for the x86-64 baseline: the kernels' own are built for
// their instruction sets and may be entered only when these are true.
bool detail::cpu_has_avx2_fma() {
#ifdef LIDAR_HIL_HAVE_VECTOR_KERNELS
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#else
  return false;
#endif
}

bool detail::cpu_has_avx512() {
#ifdef LIDAR_HIL_HAVE_VECTOR_KERNELS
  return cpu_has_avx2_fma() && __builtin_cpu_supports("avx512f") &&
         __builtin_cpu_supports("avx512vl") && __builtin_cpu_supports("avx512dq");
#else
  return false;
#endif
}

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// The single-ray walk's descent (walk()): levels a step, for rays steeper than kSteepSlope
// (horizontal over vertical) and for the others.
constexpr int kSteepDescentLevels = 4;
constexpr int kDescentLevels = 3;
constexpr double kSteepSlope = 0.25;
constexpr double kUnitTolerance = 1e-6;  // allowed | |b| - 1 |
constexpr int kMaxTileCells = 65536;
// Past the height where the ray is certainly inside the solid (below min_height_m) the walk
// still runs this far, so rounding at the slab boundary cannot lose a hit on a flat floor.
constexpr double kSlabMargin_m = 1e-3;

constexpr std::array<double, 32> kInvPow2 = [] {
  std::array<double, 32> a{};
  double v = 1.0;
  for (double& x : a) {
    x = v;
    v *= 0.5;
  }
  return a;
}();

// Index of the cell (unit spacing) a ray at coordinate p enters when moving with sign(dir):
// on a boundary, the cell ahead of it.
// Truncation plus a correction instead of std::floor/ceil: without SSE4.1 (the x86-64 baseline)
// those are library calls, and this runs several times per ray.
int entry_index(double p, double dir) {
  // Clamp before the cast so far-away points cannot overflow int.
  const double c = std::clamp(p, -1.0e9, 1.0e9);
  const int i = static_cast<int>(c);  // rounds toward zero
  if (dir >= 0.0) {
    return c < static_cast<double>(i) ? i - 1 : i;  // floor
  }
  return (c > static_cast<double>(i) ? i + 1 : i) - 1;  // ceil - 1
}

// floor(p) as an int, without the library call (see entry_index).
int floor_index(double p) { return entry_index(p, 1.0); }

// The ray's segment over cell (ci, cj) between t and t_exit, in the tile-local cell coordinates
// of the caller (origin (lax, lay) [cells], rates (bxs, bys) [cells/m]).
CellSegment cell_segment(double lax, double lay, double az, double bxs, double bys, double bz,
                         int ci, int cj, double t, double t_exit) {
  CellSegment seg;
  seg.u0 = std::clamp(lax + bxs * t - ci, 0.0, 1.0);
  seg.v0 = std::clamp(lay + bys * t - cj, 0.0, 1.0);
  seg.z0 = az + bz * t;
  seg.du = bxs;
  seg.dv = bys;
  seg.dz = bz;
  seg.length_m = t_exit - t;
  return seg;
}

// min of mn[] and max of mx[] over blocks [bi0, bi1] x [bj0, bj1] of a level with d blocks a
// side (row-major), folded into lo and hi: four blocks of a row at a time (SSE, the x86-64
// baseline), the rest one by one. min and max are exact, so the order changes nothing. Also the
// nodes' own min and max, with mn = mx = the node heights and d their row stride.
void min_max_blocks(const float* mn, const float* mx, int d, int bi0, int bi1, int bj0, int bj1,
                    float& lo, float& hi) {
  // Folded in locals (through the references, every step of the scalar loop stored them).
  float l = lo;
  float h = hi;
#ifdef __SSE2__
  __m128 vlo = _mm_set1_ps(l);
  __m128 vhi = _mm_set1_ps(h);
  // The loaded value first: minps/maxps return the second operand where either is NaN, so a
  // NaN node is skipped, as std::min and std::max (the scalar loop) skip it.
  const auto fold4 = [&](const float* rmn, const float* rmx, int at) {
    vlo = _mm_min_ps(_mm_loadu_ps(rmn + at), vlo);
    vhi = _mm_max_ps(_mm_loadu_ps(rmx + at), vhi);
  };
#endif
  for (int bj = bj0; bj <= bj1; ++bj) {
    const std::size_t row = static_cast<std::size_t>(bj) * static_cast<std::size_t>(d);
    const float* rmn = mn + row;
    const float* rmx = mx + row;
    int bi = bi0;
#ifdef __SSE2__
    if (bi1 - bi0 >= 3) {
      for (; bi + 3 <= bi1; bi += 4) {
        fold4(rmn, rmx, bi);
      }
      if (bi <= bi1) {
        fold4(rmn, rmx, bi1 - 3);  // the last four, overlapping the ones before (min and max
        bi = bi1 + 1;              // are idempotent)
      }
    }
#endif
    for (; bi <= bi1; ++bi) {
      l = std::min(l, rmn[bi]);
      h = std::max(h, rmx[bi]);
    }
  }
#ifdef __SSE2__
  alignas(16) float l4[4];
  alignas(16) float h4[4];
  _mm_store_ps(l4, vlo);
  _mm_store_ps(h4, vhi);
  l = std::min({l, l4[0], l4[1], l4[2], l4[3]});
  h = std::max({h, h4[0], h4[1], h4[2], h4[3]});
#endif
  lo = l;
  hi = h;
}

double exit_param(double lo, double hi, double origin, double dir) {
  if (dir > 0.0) {
    return (hi - origin) / dir;
  }
  if (dir < 0.0) {
    return (lo - origin) / dir;
  }
  return kInf;
}

// Lane l's hit as the kernel found it (a lane it resolved).
RayHit kernel_hit(const detail::PieceHits& got, int l) {
  RayHit hit;
  hit.kind = HitKind::kSurface;
  hit.range_m = got.t[l];
  hit.point_m = Eigen::Vector3d(got.px[l], got.py[l], got.pz[l]);
  hit.normal = Eigen::Vector3d(got.nx[l], got.ny[l], got.nz[l]);
  return hit;
}

// One call of the tracer's vector kernel on `in` (PieceLanes or BoundedLanes); a last call of at
// most half the lanes takes the one-vector build (half the work).
template <class Lanes>
void run_cell_walk(VectorKernel kernel, int lanes, const detail::WalkFrame& frame, const Lanes& in,
                   detail::PieceHits& got) {
#ifdef LIDAR_HIL_HAVE_VECTOR_KERNELS
  const bool half = in.count <= lanes / 2;
  switch (kernel) {
    case VectorKernel::kAvx512x16:
      half ? detail::cell_walk_avx512(frame, in, got) : detail::cell_walk_avx512_x2(frame, in, got);
      break;
    case VectorKernel::kAvx512x8:
      detail::cell_walk_avx512(frame, in, got);
      break;
    case VectorKernel::kAvx2x8:
      half ? detail::cell_walk_avx2(frame, in, got) : detail::cell_walk_avx2_x2(frame, in, got);
      break;
    default:
      detail::cell_walk_avx2(frame, in, got);
      break;
  }
#else
  (void)kernel, (void)lanes, (void)frame, (void)in, (void)got;
  throw std::logic_error("HeightfieldTracer: no vector kernel in this build");  // not reached
#endif
}

}  // namespace

struct HeightfieldTracer::PreparedTile {
  std::shared_ptr<const terrain::TileHeights> heights;
  const float* h = nullptr;
  int n = 0;               // cells per side
  int stride = 0;          // nodes per side
  int top = 0;             // top level; dim[top] == 1
  double top_max_m = 0.0;  // [m] the tile's maximum (level top's one block; a node's, n == 1)
  double x0_m = 0.0;
  double y0_m = 0.0;
  struct Level {
    int dim = 0;                   // blocks per side
    const float* max_m = nullptr;  // row-major dim^2, level >= 1
    const float* min_m = nullptr;
  };
  std::vector<Level> level;  // level[0].dim = n (cells; no arrays, the nodes serve)
  std::vector<float> max_storage;
  std::vector<float> min_storage;
  std::size_t slot = 0;
  std::size_t held = 0;                            // [bytes] this tile keeps alive
  mutable std::atomic<std::uint64_t> last_use{0};  // epoch of the last access (LRU)

  [[nodiscard]] float node(int i, int j) const {
    return h[static_cast<std::size_t>(j) * static_cast<std::size_t>(stride) +
             static_cast<std::size_t>(i)];
  }
  [[nodiscard]] CellCorners corners(int ci, int cj) const {
    const float* row0 = h + static_cast<std::size_t>(cj) * static_cast<std::size_t>(stride) +
                        static_cast<std::size_t>(ci);
    const float* row1 = row0 + stride;
    return {row0[0], row0[1], row1[0], row1[1]};
  }
  // Level kBlockLevel's maxima (the vector kernel's blocks), or null in a tile without it.
  [[nodiscard]] const float* block_max() const {
    return top >= detail::kBlockLevel ? level[detail::kBlockLevel].max_m : nullptr;
  }
  [[nodiscard]] std::size_t bytes() const {
    return (max_storage.size() + min_storage.size()) * sizeof(float) + level.size() * sizeof(Level);
  }
};

HeightfieldTracer::HeightfieldTracer(std::shared_ptr<const terrain::HeightSource> source,
                                     SurfaceModel model, TracerLimits limits)
    : source_(std::move(source)), model_(model), limits_(limits) {
  if (!source_) {
    throw std::invalid_argument("HeightfieldTracer: source is null; pass a terrain::HeightSource");
  }
  if (limits_.max_bytes == 0) {
    throw std::invalid_argument("HeightfieldTracer: limits.max_bytes must be >= 1");
  }
  cell_m_ = source_->cell_m();
  tile_cells_ = source_->tile_cells();
  tile_min_ = source_->tile_min();
  tile_max_ = source_->tile_max();
  z_min_m_ = source_->min_height_m();
  z_max_m_ = source_->max_height_m();
  if (!(cell_m_ > 0.0) || !std::isfinite(cell_m_)) {
    throw std::invalid_argument("HeightfieldTracer: cell_m = " + std::to_string(cell_m_) +
                                " must be finite and > 0");
  }
  if (tile_cells_ < 1 || tile_cells_ > kMaxTileCells) {
    throw std::invalid_argument("HeightfieldTracer: tile_cells = " + std::to_string(tile_cells_) +
                                " must be in [1, 65536]");
  }
  if (tile_min_.x > tile_max_.x || tile_min_.y > tile_max_.y) {
    throw std::invalid_argument("HeightfieldTracer: tile_min must be <= tile_max on both axes");
  }
  if (!(z_min_m_ <= z_max_m_) || !std::isfinite(z_min_m_) || !std::isfinite(z_max_m_)) {
    throw std::invalid_argument(
        "HeightfieldTracer: min_height_m must be finite and <= max_height_m");
  }
  if (limits_.vector_kernel > VectorKernel::kNone) {
    throw std::invalid_argument("HeightfieldTracer: limits.vector_kernel = " +
                                std::to_string(static_cast<int>(limits_.vector_kernel)) +
                                " is not a VectorKernel");
  }
  if (limits_.vector_bundles && detail::cpu_has_avx2_fma()) {
    const bool avx512 = detail::cpu_has_avx512();
    switch (limits_.vector_kernel) {
      case VectorKernel::kWidest:
      case VectorKernel::kAvx512x16:
        vector_kernel_ = avx512 ? VectorKernel::kAvx512x16 : VectorKernel::kAvx2x8;
        break;
      case VectorKernel::kAvx512x8:
        vector_kernel_ = avx512 ? VectorKernel::kAvx512x8 : VectorKernel::kAvx2x8;
        break;
      case VectorKernel::kAvx2x4:
      case VectorKernel::kAvx2x8:
        vector_kernel_ = limits_.vector_kernel;
        break;
      case VectorKernel::kNone:
        break;
    }
  }
  vector_lanes_ = vector_kernel_ == VectorKernel::kAvx512x16 ? 16
                  : vector_kernel_ == VectorKernel::kAvx2x4  ? 4
                  : vector_kernel_ == VectorKernel::kNone    ? 0
                                                             : 8;
  inv_cell_m_ = 1.0 / cell_m_;
  inv_tile_m_ = 1.0 / (cell_m_ * tile_cells_);
  // The kernel's blocks: level kBlockLevel, where the tiles have it (dims n, ceil(n / 2), ...).
  if (limits_.vector_block_walk && tile_cells_ > (1 << (detail::kBlockLevel - 1))) {
    kernel_block_dim_ = tile_cells_;
    for (int l = 0; l < detail::kBlockLevel; ++l) {
      kernel_block_dim_ = (kernel_block_dim_ + 1) / 2;
    }
  }
  tiles_x_ = tile_max_.x - tile_min_.x + 1;
  tiles_y_ = tile_max_.y - tile_min_.y + 1;
  const double tile_m = cell_m_ * tile_cells_;
  map_x0_m_ = tile_min_.x * tile_m;
  map_x1_m_ = (tile_max_.x + 1) * tile_m;
  map_y0_m_ = tile_min_.y * tile_m;
  map_y1_m_ = (tile_max_.y + 1) * tile_m;
  const auto count = static_cast<std::size_t>(tiles_x_) * static_cast<std::size_t>(tiles_y_);
  slots_ = std::make_unique<std::atomic<const PreparedTile*>[]>(count);
  for (std::size_t k = 0; k < count; ++k) {
    slots_[k].store(nullptr, std::memory_order_relaxed);
  }
}

HeightfieldTracer::~HeightfieldTracer() = default;

class HeightfieldTracer::CallGuard {
 public:
  explicit CallGuard(const HeightfieldTracer& t) : t_(t) { t_.in_flight_.fetch_add(1); }
  ~CallGuard() {
    if (t_.in_flight_.fetch_sub(1) == 1 && t_.retired_count_.load() > 0) {
      t_.free_retired();
    }
  }
  CallGuard(const CallGuard&) = delete;
  CallGuard& operator=(const CallGuard&) = delete;

 private:
  const HeightfieldTracer& t_;
};

void HeightfieldTracer::free_retired() const {
  const std::lock_guard lock(build_mutex_);
  // A call that started after the last one ended reads the nulled slots (all seq_cst), never a
  // retired tile; one that started before it is counted in in_flight_.
  if (in_flight_.load() != 0) {
    return;
  }
  for (const auto& t : retired_) {
    held_bytes_.fetch_sub(t->held, std::memory_order_relaxed);
  }
  retired_.clear();
  retired_count_.store(0);
}

void HeightfieldTracer::evict_locked(const PreparedTile* keep) const {
  std::size_t live = 0;
  for (const auto& t : owned_) {
    live += t->held;
  }
  while (live > limits_.max_bytes && owned_.size() > 1) {
    std::size_t victim = owned_.size();
    std::uint64_t oldest = std::numeric_limits<std::uint64_t>::max();
    for (std::size_t k = 0; k < owned_.size(); ++k) {
      const std::uint64_t u = owned_[k]->last_use.load(std::memory_order_relaxed);
      if (owned_[k].get() != keep && u < oldest) {
        oldest = u;
        victim = k;
      }
    }
    if (victim == owned_.size()) {
      break;
    }
    std::unique_ptr<PreparedTile> t = std::move(owned_[victim]);
    owned_[victim] = std::move(owned_.back());
    owned_.pop_back();
    slots_[t->slot].store(nullptr);
    live -= t->held;
    hierarchy_bytes_.fetch_sub(t->bytes(), std::memory_order_relaxed);
    retired_.push_back(std::move(t));
    retired_count_.store(retired_.size());
    ++tiles_evicted_;
  }
}

std::size_t HeightfieldTracer::tiles_prepared() const {
  const std::lock_guard lock(build_mutex_);
  return owned_.size();
}

std::size_t HeightfieldTracer::held_bytes() const {
  return held_bytes_.load(std::memory_order_relaxed);
}

std::size_t HeightfieldTracer::tiles_built() const {
  const std::lock_guard lock(build_mutex_);
  return tiles_built_;
}

std::size_t HeightfieldTracer::tiles_evicted() const {
  const std::lock_guard lock(build_mutex_);
  return tiles_evicted_;
}

std::size_t HeightfieldTracer::hierarchy_bytes() const {
  return hierarchy_bytes_.load(std::memory_order_relaxed);
}

const HeightfieldTracer::PreparedTile& HeightfieldTracer::prepared(int tx, int ty) const {
  const auto slot =
      static_cast<std::size_t>(ty - tile_min_.y) * static_cast<std::size_t>(tiles_x_) +
      static_cast<std::size_t>(tx - tile_min_.x);
  // seq_cst loads (plain moves on x86): see free_retired().
  if (const PreparedTile* p = slots_[slot].load()) {
    const std::uint64_t e = epoch_.load(std::memory_order_relaxed);
    if (p->last_use.load(std::memory_order_relaxed) != e) {
      p->last_use.store(e, std::memory_order_relaxed);
    }
    return *p;
  }
  const std::lock_guard lock(build_mutex_);
  if (const PreparedTile* p = slots_[slot].load()) {
    return *p;
  }
  auto tile = std::make_unique<PreparedTile>();
  tile->heights = source_->tile(terrain::TileIndex{tx, ty});
  const auto& th = tile->heights;
  const std::string where = "tile (" + std::to_string(tx) + ", " + std::to_string(ty) + ")";
  if (!th) {
    throw std::runtime_error("HeightfieldTracer: HeightSource returned no tile for " + where);
  }
  if (th->cells != tile_cells_) {
    throw std::runtime_error("HeightfieldTracer: " + where +
                             " has cells = " + std::to_string(th->cells) +
                             ", the source says tile_cells = " + std::to_string(tile_cells_));
  }
  const int n = tile_cells_;
  const auto nodes = static_cast<std::size_t>(n + 1) * static_cast<std::size_t>(n + 1);
  if (th->surface_m.size() != nodes) {
    throw std::runtime_error("HeightfieldTracer: " + where +
                             " has surface_m.size() = " + std::to_string(th->surface_m.size()) +
                             ", expected " + std::to_string(nodes));
  }
  // Every march clips to the source's bounds and the hierarchy's min/max skip a NaN, so a height
  // outside them would be a surface the rays pass through: refuse the tile instead.
  for (std::size_t k = 0; k < nodes; ++k) {
    const float v = th->surface_m[k];
    if (!(v >= z_min_m_ && v <= z_max_m_)) {
      const std::size_t stride = static_cast<std::size_t>(n) + 1;
      throw std::runtime_error("HeightfieldTracer: " + where + " node (" +
                               std::to_string(k % stride) + ", " + std::to_string(k / stride) +
                               ") height " + std::to_string(v) +
                               " m is not within the source's [min_height_m, max_height_m] = [" +
                               std::to_string(z_min_m_) + ", " + std::to_string(z_max_m_) + "]");
    }
  }
  tile->h = th->surface_m.data();
  tile->n = n;
  tile->stride = n + 1;
  const double tile_m = cell_m_ * n;
  tile->x0_m = tx * tile_m;
  tile->y0_m = ty * tile_m;
  // Level sizes first, then one buffer for all levels.
  std::vector<int> dims{n};
  while (dims.back() > 1) {
    dims.push_back((dims.back() + 1) / 2);
  }
  std::vector<std::size_t> offset(dims.size(), 0);
  std::size_t total = 0;
  for (std::size_t l = 1; l < dims.size(); ++l) {
    offset[l] = total;
    total += static_cast<std::size_t>(dims[l]) * static_cast<std::size_t>(dims[l]);
  }
  tile->max_storage.resize(total);
  tile->min_storage.resize(total);
  for (std::size_t l = 1; l < dims.size(); ++l) {
    const int d = dims[l];
    const int prev = dims[l - 1];
    float* mx = tile->max_storage.data() + offset[l];
    float* mn = tile->min_storage.data() + offset[l];
    const float* cmx = tile->max_storage.data() + offset[l - 1];
    const float* cmn = tile->min_storage.data() + offset[l - 1];
    for (int bj = 0; bj < d; ++bj) {
      for (int bi = 0; bi < d; ++bi) {
        float hi = -std::numeric_limits<float>::infinity();
        float lo = std::numeric_limits<float>::infinity();
        if (l == 1) {
          const int i1 = std::min(2 * bi + 2, n);
          const int j1 = std::min(2 * bj + 2, n);
          for (int j = 2 * bj; j <= j1; ++j) {
            for (int i = 2 * bi; i <= i1; ++i) {
              const float v = tile->node(i, j);
              hi = std::max(hi, v);
              lo = std::min(lo, v);
            }
          }
        } else {
          for (int j = 2 * bj; j <= std::min(2 * bj + 1, prev - 1); ++j) {
            for (int i = 2 * bi; i <= std::min(2 * bi + 1, prev - 1); ++i) {
              const auto k = static_cast<std::size_t>(j) * static_cast<std::size_t>(prev) +
                             static_cast<std::size_t>(i);
              hi = std::max(hi, cmx[k]);
              lo = std::min(lo, cmn[k]);
            }
          }
        }
        const auto k = static_cast<std::size_t>(bj) * static_cast<std::size_t>(d) +
                       static_cast<std::size_t>(bi);
        mx[k] = hi;
        mn[k] = lo;
      }
    }
  }
  tile->level.resize(dims.size());
  for (std::size_t l = 0; l < dims.size(); ++l) {
    tile->level[l].dim = dims[l];
    if (l > 0) {
      tile->level[l].max_m = tile->max_storage.data() + offset[l];
      tile->level[l].min_m = tile->min_storage.data() + offset[l];
    }
  }
  tile->top = static_cast<int>(dims.size()) - 1;
  if (tile->top > 0) {
    tile->top_max_m = tile->level[static_cast<std::size_t>(tile->top)].max_m[0];
  } else {
    const CellCorners k = tile->corners(0, 0);
    tile->top_max_m = std::max(std::max(k.h00, k.h10), std::max(k.h01, k.h11));
  }
  tile->slot = slot;
  tile->held = tile->bytes() + sizeof(PreparedTile) +
               (th->surface_m.capacity() + th->smooth_m.capacity()) * sizeof(float);
  tile->last_use.store(epoch_.fetch_add(1, std::memory_order_relaxed) + 1,
                       std::memory_order_relaxed);
  hierarchy_bytes_.fetch_add(tile->bytes(), std::memory_order_relaxed);
  held_bytes_.fetch_add(tile->held, std::memory_order_relaxed);
  ++tiles_built_;
  const PreparedTile* raw = tile.get();
  owned_.push_back(std::move(tile));
  slots_[slot].store(raw);
  evict_locked(raw);
  return *raw;
}

void HeightfieldTracer::validate(const Ray& ray) const {
  if (!ray.origin_m.allFinite()) {
    throw std::invalid_argument("Ray: origin_m must be finite");
  }
  const double norm = ray.direction.norm();
  if (!std::isfinite(norm) || std::abs(norm - 1.0) > kUnitTolerance) {
    throw std::invalid_argument("Ray: direction must be a unit vector (|b| = " +
                                std::to_string(norm) + ", allowed 1 +- 1e-6)");
  }
  if (!(ray.max_range_m >= 0.0)) {
    throw std::invalid_argument("Ray: max_range_m = " + std::to_string(ray.max_range_m) +
                                " must be >= 0");
  }
}

bool HeightfieldTracer::clip(const Ray& ray, Clip& out) const {
  double t0 = 0.0;
  double t1 = ray.max_range_m;
  const auto slab = [&](double lo, double hi, double a, double b, int axis) {
    if (b == 0.0) {
      return a >= lo && a <= hi;
    }
    const double ib = 1.0 / b;
    double ta = (lo - a) * ib;
    double tb = (hi - a) * ib;
    if (ta > tb) {
      std::swap(ta, tb);
    }
    if (ta > t0) {
      t0 = ta;
      out.entered_from_side = true;
      out.side_axis = axis;
    }
    t1 = std::min(t1, tb);
    return true;
  };
  if (!slab(map_x0_m_, map_x1_m_, ray.origin_m.x(), ray.direction.x(), 0) ||
      !slab(map_y0_m_, map_y1_m_, ray.origin_m.y(), ray.direction.y(), 1)) {
    return false;
  }
  const double az = ray.origin_m.z();
  const double bz = ray.direction.z();
  if (bz == 0.0) {
    if (az > z_max_m_) {
      return false;
    }
  } else if (bz < 0.0) {
    const double ibz = 1.0 / bz;
    const double t_top = (z_max_m_ - az) * ibz;
    if (t_top > t0) {
      t0 = t_top;
      out.entered_from_side = false;
    }
    const double t_floor = (z_min_m_ - az) * ibz;
    t1 = std::min(t1, t_floor + kSlabMargin_m + 1e-9 * std::abs(t_floor));
  } else {
    const double t_top = (z_max_m_ - az) / bz;
    t1 = std::min(t1, t_top + kSlabMargin_m + 1e-9 * std::abs(t_top));
  }
  out.t0 = std::max(t0, 0.0);
  out.t1 = std::max(t1, 0.0);
  if (out.t0 == 0.0) {
    out.entered_from_side = false;
  }
  return out.t0 <= out.t1 && t1 >= 0.0;
}

double HeightfieldTracer::height_at(double x_m, double y_m) const {
  const CallGuard guard(*this);
  if (!(x_m >= map_x0_m_ && x_m <= map_x1_m_ && y_m >= map_y0_m_ && y_m <= map_y1_m_)) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  const double tile_m = cell_m_ * tile_cells_;
  const int tx = std::clamp(static_cast<int>(std::floor(x_m / tile_m)), tile_min_.x, tile_max_.x);
  const int ty = std::clamp(static_cast<int>(std::floor(y_m / tile_m)), tile_min_.y, tile_max_.y);
  const PreparedTile& t = prepared(tx, ty);
  const double lx = (x_m - t.x0_m) / cell_m_;
  const double ly = (y_m - t.y0_m) / cell_m_;
  const int ci = std::clamp(static_cast<int>(std::floor(lx)), 0, t.n - 1);
  const int cj = std::clamp(static_cast<int>(std::floor(ly)), 0, t.n - 1);
  return surface_height(t.corners(ci, cj), std::clamp(lx - ci, 0.0, 1.0),
                        std::clamp(ly - cj, 0.0, 1.0), model_);
}

HeightBounds HeightfieldTracer::height_bounds(double x0_m, double y0_m, double x1_m,
                                              double y1_m) const {
  const CallGuard guard(*this);
  return height_bounds_impl(x0_m, y0_m, x1_m, y1_m, 4);
}

HeightBounds HeightfieldTracer::height_bounds_impl(double x0_m, double y0_m, double x1_m,
                                                   double y1_m, int blocks_per_span) const {
  HeightBounds out;
  if (x0_m > x1_m) {
    std::swap(x0_m, x1_m);
  }
  if (y0_m > y1_m) {
    std::swap(y0_m, y1_m);
  }
  x0_m = std::max(x0_m, map_x0_m_);
  y0_m = std::max(y0_m, map_y0_m_);
  x1_m = std::min(x1_m, map_x1_m_);
  y1_m = std::min(y1_m, map_y1_m_);
  if (!(x0_m <= x1_m && y0_m <= y1_m)) {
    return out;
  }
  out.inside_map = true;
  out.min_m = kInf;
  out.max_m = -kInf;
  // Cell and tile indices by multiplication with the inverses, on the box widened by a hair
  // (kIndexPad cells): a box edge that rounds across a cell boundary then takes the neighbour
  // cell in as well, never leaves a sliver out.
  constexpr double kIndexPad = 1e-7;  // [cells]
  const double pad_m = kIndexPad * cell_m_;
  x0_m -= pad_m;
  y0_m -= pad_m;
  x1_m += pad_m;
  y1_m += pad_m;
  const int tx0 = std::clamp(floor_index(x0_m * inv_tile_m_), tile_min_.x, tile_max_.x);
  const int tx1 = std::clamp(floor_index(x1_m * inv_tile_m_), tile_min_.x, tile_max_.x);
  const int ty0 = std::clamp(floor_index(y0_m * inv_tile_m_), tile_min_.y, tile_max_.y);
  const int ty1 = std::clamp(floor_index(y1_m * inv_tile_m_), tile_min_.y, tile_max_.y);
  const int n = tile_cells_;
  for (int ty = ty0; ty <= ty1; ++ty) {
    for (int tx = tx0; tx <= tx1; ++tx) {
      const PreparedTile& t = prepared(tx, ty);
      const int cx0 = std::clamp(floor_index((x0_m - t.x0_m) * inv_cell_m_), 0, n - 1);
      const int cx1 = std::clamp(floor_index((x1_m - t.x0_m) * inv_cell_m_), 0, n - 1);
      const int cy0 = std::clamp(floor_index((y0_m - t.y0_m) * inv_cell_m_), 0, n - 1);
      const int cy1 = std::clamp(floor_index((y1_m - t.y0_m) * inv_cell_m_), 0, n - 1);
      const int span = std::max(cx1 - cx0, cy1 - cy0) + 1;
      int l = 0;
      // Blocks of at most 1 / blocks_per_span of the box: a cover of up to about
      // (blocks_per_span + 2)^2 blocks.
      while (l < t.top && (1 << (l + 1)) * blocks_per_span <= span) {
        ++l;
      }
      float lo = std::numeric_limits<float>::infinity();
      float hi = -lo;
      if (l == 0) {
        // The nodes themselves: a row of nodes is a row of "blocks" whose min and max are the
        // node (four at a time; the scalar loop's min/max chains waited on each node).
        min_max_blocks(t.h, t.h, t.stride, cx0, cx1 + 1, cy0, cy1 + 1, lo, hi);
        out.min_m = std::min(out.min_m, static_cast<double>(lo));
        out.max_m = std::max(out.max_m, static_cast<double>(hi));
        continue;
      }
      const int d = t.level[static_cast<std::size_t>(l)].dim;
      const float* mx = t.level[static_cast<std::size_t>(l)].max_m;
      const float* mn = t.level[static_cast<std::size_t>(l)].min_m;
      min_max_blocks(mn, mx, d, cx0 >> l, cx1 >> l, cy0 >> l, cy1 >> l, lo, hi);
      out.min_m = std::min(out.min_m, static_cast<double>(lo));
      out.max_m = std::max(out.max_m, static_cast<double>(hi));
    }
  }
  return out;
}

void HeightfieldTracer::prefetch(double x0_m, double y0_m, double x1_m, double y1_m) const {
  const CallGuard guard(*this);
  x0_m = std::max(x0_m, map_x0_m_);
  y0_m = std::max(y0_m, map_y0_m_);
  x1_m = std::min(x1_m, map_x1_m_);
  y1_m = std::min(y1_m, map_y1_m_);
  if (!(x0_m <= x1_m && y0_m <= y1_m)) {
    return;
  }
  constexpr double kMaxSpan_m = 50.0;  // a footprint, not a map: bound the work
  if (x1_m - x0_m > kMaxSpan_m || y1_m - y0_m > kMaxSpan_m) {
    return;
  }
  const double tile_m = cell_m_ * tile_cells_;
  const int tx0 = std::clamp(static_cast<int>(std::floor(x0_m / tile_m)), tile_min_.x, tile_max_.x);
  const int tx1 = std::clamp(static_cast<int>(std::floor(x1_m / tile_m)), tile_min_.x, tile_max_.x);
  const int ty0 = std::clamp(static_cast<int>(std::floor(y0_m / tile_m)), tile_min_.y, tile_max_.y);
  const int ty1 = std::clamp(static_cast<int>(std::floor(y1_m / tile_m)), tile_min_.y, tile_max_.y);
  const int n = tile_cells_;
  constexpr int kFloatsPerLine = 16;
  for (int ty = ty0; ty <= ty1; ++ty) {
    for (int tx = tx0; tx <= tx1; ++tx) {
      const auto slot =
          static_cast<std::size_t>(ty - tile_min_.y) * static_cast<std::size_t>(tiles_x_) +
          static_cast<std::size_t>(tx - tile_min_.x);
      const PreparedTile* t = slots_[slot].load();
      if (t == nullptr) {
        continue;
      }
      const int i0 = std::clamp(static_cast<int>((x0_m - t->x0_m) * inv_cell_m_), 0, n);
      const int i1 = std::clamp(static_cast<int>((x1_m - t->x0_m) * inv_cell_m_) + 1, 0, n);
      const int j0 = std::clamp(static_cast<int>((y0_m - t->y0_m) * inv_cell_m_), 0, n);
      const int j1 = std::clamp(static_cast<int>((y1_m - t->y0_m) * inv_cell_m_) + 1, 0, n);
      for (int j = j0; j <= j1; ++j) {
        const float* row = t->h + static_cast<std::size_t>(j) * static_cast<std::size_t>(t->stride);
        for (int i = i0; i <= i1 + kFloatsPerLine - 1; i += kFloatsPerLine) {
          __builtin_prefetch(row + std::min(i, i1));
        }
      }
    }
  }
}

RayHit HeightfieldTracer::finish_hit(const Ray& ray, const Clip& c, const PreparedTile& tile,
                                     int ci, int cj, double t) const {
  RayHit hit;
  hit.range_m = t;
  hit.point_m = ray.origin_m + t * ray.direction;
  if (c.entered_from_side && t <= c.t0) {
    hit.kind = HitKind::kMapEdge;
    hit.normal = Eigen::Vector3d::Zero();
    const double b = c.side_axis == 0 ? ray.direction.x() : ray.direction.y();
    hit.normal[c.side_axis] = b > 0.0 ? -1.0 : 1.0;
    return hit;
  }
  hit.kind = HitKind::kSurface;
  const double u = std::clamp((hit.point_m.x() - tile.x0_m) * inv_cell_m_ - ci, 0.0, 1.0);
  const double v = std::clamp((hit.point_m.y() - tile.y0_m) * inv_cell_m_ - cj, 0.0, 1.0);
  const SurfaceGradient g = surface_gradient(tile.corners(ci, cj), u, v, model_);
  // (-gx, -gy, 1) / sqrt(1 + gx^2 + gy^2): one division instead of normalized()'s three.
  const double gx = g.dh_du * inv_cell_m_;
  const double gy = g.dh_dv * inv_cell_m_;
  const double inv_norm = 1.0 / std::sqrt(1.0 + gx * gx + gy * gy);
  hit.normal = Eigen::Vector3d(-gx * inv_norm, -gy * inv_norm, inv_norm);
  return hit;
}

bool HeightfieldTracer::origin_below_surface(const Ray& ray, RayHit& out) const {
  const Eigen::Vector3d& a = ray.origin_m;
  if (a.z() > z_max_m_) {
    return false;
  }
  const double h = height_at(a.x(), a.y());
  if (!(a.z() <= h)) {
    return false;  // above the surface, or outside the map (NaN)
  }
  const double tile_m = cell_m_ * tile_cells_;
  const int tx = std::clamp(static_cast<int>(std::floor(a.x() / tile_m)), tile_min_.x, tile_max_.x);
  const int ty = std::clamp(static_cast<int>(std::floor(a.y() / tile_m)), tile_min_.y, tile_max_.y);
  const PreparedTile& t = prepared(tx, ty);
  const int ci = std::clamp(static_cast<int>(std::floor((a.x() - t.x0_m) / cell_m_)), 0, t.n - 1);
  const int cj = std::clamp(static_cast<int>(std::floor((a.y() - t.y0_m) / cell_m_)), 0, t.n - 1);
  Clip none;
  out = finish_hit(ray, none, t, ci, cj, 0.0);
  out.kind = HitKind::kOriginBelowSurface;
  return true;
}

RayHit HeightfieldTracer::trace(const Ray& ray, const TraceHint& hint) const {
  const CallGuard guard(*this);
  validate(ray);
  RayHit below;
  if (origin_below_surface(ray, below)) {
    return below;
  }
  Clip c;
  if (!clip(ray, c)) {
    return {};
  }
  int first_level = 64;
  if (hint.t_start > c.t0) {
    if (hint.t_start > c.t1) {
      return {};
    }
    c.t0 = hint.t_start;
    c.entered_from_side = false;
    first_level = std::max(0, hint.start_level);
  }
  return walk(ray, c, first_level);
}

namespace {

[[noreturn]] __attribute__((noinline, cold)) void throw_walk_stuck(int tx, int ty) {
  throw std::logic_error("HeightfieldTracer: the walk of tile (" + std::to_string(tx) + ", " +
                         std::to_string(ty) + ") descended more often than a ray can");
}

}  // namespace

RayHit HeightfieldTracer::walk(const Ray& ray, const Clip& c, int first_level) const {
  const double ax = ray.origin_m.x();
  const double ay = ray.origin_m.y();
  const double az = ray.origin_m.z();
  const double bx = ray.direction.x();
  const double by = ray.direction.y();
  const double bz = ray.direction.z();
  const double inv_tile_m = inv_tile_m_;
  const double inv_cell = inv_cell_m_;
  const double bxs = bx * inv_cell;  // [cells/m]
  const double bys = by * inv_cell;
  const int step_x = bx > 0.0 ? 1 : -1;
  const int step_y = by > 0.0 ? 1 : -1;
  const bool bx_zero = bx == 0.0;
  const bool by_zero = by == 0.0;
  const double inv_bxs = bx_zero ? 0.0 : 1.0 / bxs;
  const double inv_bys = by_zero ? 0.0 : 1.0 / bys;
  const double inv_bz = bz < 0.0 ? 1.0 / bz : 0.0;
  const bool steep =
      bz < 0.0 && bx * bx + by * by < kSteepSlope * kSteepSlope * bz * bz;  // within ~14 deg

  int tx = std::clamp(entry_index((ax + bx * c.t0) * inv_tile_m, bx), tile_min_.x, tile_max_.x);
  int ty = std::clamp(entry_index((ay + by * c.t0) * inv_tile_m, by), tile_min_.y, tile_max_.y);
  double t_cur = c.t0;
  const int n = tile_cells_;

  for (;;) {
    const PreparedTile& tile = prepared(tx, ty);
    const double lax = (ax - tile.x0_m) * inv_cell;  // ray origin in tile-local cells
    const double lay = (ay - tile.y0_m) * inv_cell;
    const double tex = bx_zero ? kInf : ((step_x > 0 ? n : 0) - lax) * inv_bxs;
    const double tey = by_zero ? kInf : ((step_y > 0 ? n : 0) - lay) * inv_bys;
    const double t_end = std::min(std::min(tex, tey), c.t1);
    // A descending ray that stays above the whole tile (most of an oblique ray's tiles, high
    // above the terrain) crosses it in one test of the tile's maximum.
    const bool passes_above =
        first_level >= tile.top && bz < 0.0 && (tile.top_max_m - az) * inv_bz > t_end;

    // Walk the tile's quadtree on [t_cur, t_end]. At each block the walk first moves t to where
    // the ray comes down to the block's maximum (for descending rays): nothing in the block can
    // be hit before that, which takes near-vertical rays through the empty part of the height
    // slab in one step per level.
    int l = std::min(tile.top, first_level);
    int ci = 0;
    int cj = 0;
    double t = t_cur;
    if (l < tile.top) {
      const int dl = tile.level[static_cast<std::size_t>(l)].dim;
      ci = std::clamp(entry_index((lax + bxs * t) * kInvPow2[static_cast<std::size_t>(l)], bxs), 0,
                      dl - 1);
      cj = std::clamp(entry_index((lay + bys * t) * kInvPow2[static_cast<std::size_t>(l)], bys), 0,
                      dl - 1);
    }
    // A ray crosses each block of each level at most once (t only grows), and it descends into
    // a block at most once: a tile takes fewer than 4 n + 64 descents (4 n blocks on its path
    // over all levels). More is a defect, reported instead of looping (every other step moves
    // t on to a block's exit).
    int descents_left = 4 * n + 64;
    for (; !passes_above;) {
      const int x0 = ci << l;
      const int y0 = cj << l;
      const double bound_x = step_x > 0 ? std::min(x0 + (1 << l), n) : x0;
      const double bound_y = step_y > 0 ? std::min(y0 + (1 << l), n) : y0;
      const double tx_exit = bx_zero ? kInf : (bound_x - lax) * inv_bxs;
      const double ty_exit = by_zero ? kInf : (bound_y - lay) * inv_bys;
      double t_exit = std::min(std::min(tx_exit, ty_exit), t_end);
      if (t_exit < t) {
        t_exit = t;
      }
      CellCorners k{};
      double block_max = 0.0;
      if (l > 0) {
        const PreparedTile::Level& lv = tile.level[static_cast<std::size_t>(l)];
        block_max = lv.max_m[static_cast<std::size_t>(cj) * static_cast<std::size_t>(lv.dim) +
                             static_cast<std::size_t>(ci)];
      } else {
        k = tile.corners(ci, cj);
        block_max = std::max(std::max(k.h00, k.h10), std::max(k.h01, k.h11));
      }
      bool skip = false;
      if (bz < 0.0) {
        const double t_reach = (block_max - az) * inv_bz;
        if (t_reach > t_exit) {
          skip = true;
        } else if (t_reach > t) {
          t = t_reach;
        }
      } else if (az + bz * t > block_max) {
        skip = true;
      }
      if (!skip) {
        if (l > 0) {
          if (--descents_left < 0) [[unlikely]] {
            throw_walk_stuck(tx, ty);
          }
          // Several levels at a time: fewer dependent loads per ray. A steep ray comes down
          // through few cells of a block, so it goes down four (one trace 1.2x faster at nadir
          // than with two, bench/lidar/results), others three (1.01-1.04x at 45-60 deg).
          const int down = std::min(l, steep ? kSteepDescentLevels : kDescentLevels);
          l -= down;
          const int dl = tile.level[static_cast<std::size_t>(l)].dim;
          const double scale = kInvPow2[static_cast<std::size_t>(l)];
          const int pi = entry_index((lax + bxs * t) * scale, bxs);
          const int pj = entry_index((lay + bys * t) * scale, bys);
          ci = std::clamp(pi, ci << down, std::min(((ci + 1) << down) - 1, dl - 1));
          cj = std::clamp(pj, cj << down, std::min(((cj + 1) << down) - 1, dl - 1));
          continue;
        }
        const double s =
            intersect_cell(k, cell_segment(lax, lay, az, bxs, bys, bz, ci, cj, t, t_exit), model_);
        if (s >= 0.0) {
          return finish_hit(ray, c, tile, ci, cj, t + s);
        }
      }
      // Step to the neighbouring block at this level. On leaving the tile, the next tile's walk
      // starts at this level: a ray skimming the surface stays low instead of descending again
      // from the top (any start level is exact, see TraceHint).
      if (t_exit >= t_end) {
        first_level = l;
        break;
      }
      const int d = tile.level[static_cast<std::size_t>(l)].dim;
      bool crossed_parent = false;
      if (tx_exit <= ty_exit) {
        ci += step_x;
        if (ci < 0 || ci >= d) {
          first_level = l;
          break;
        }
        crossed_parent = step_x > 0 ? (ci & 1) == 0 : (ci & 1) == 1;
      } else {
        cj += step_y;
        if (cj < 0 || cj >= d) {
          first_level = l;
          break;
        }
        crossed_parent = step_y > 0 ? (cj & 1) == 0 : (cj & 1) == 1;
      }
      t = t_exit;
      if (crossed_parent && l < tile.top) {
        ++l;
        ci >>= 1;
        cj >>= 1;
      }
    }

    if (t_end >= c.t1) {
      return {};
    }
    if (tex <= tey) {
      tx += step_x;
      if (tx < tile_min_.x || tx > tile_max_.x) {
        return {};
      }
    } else {
      ty += step_y;
      if (ty < tile_min_.y || ty > tile_max_.y) {
        return {};
      }
    }
    t_cur = std::max(t_cur, t_end);
  }
}

namespace {

// The checks inline (a bundle runs them per ray), the messages out of line.
[[noreturn]] __attribute__((noinline, cold)) void throw_not_unit(double n2) {
  throw std::invalid_argument("Ray: direction must be a unit vector (|b| = " +
                              std::to_string(std::sqrt(n2)) + ", allowed 1 +- 1e-6)");
}

[[noreturn]] __attribute__((noinline, cold)) void throw_bad_origin(const Eigen::Vector3d& origin_m,
                                                                   double max_range_m) {
  if (!origin_m.allFinite()) {
    throw std::invalid_argument("Ray: origin_m must be finite");
  }
  throw std::invalid_argument("Ray: max_range_m = " + std::to_string(max_range_m) +
                              " must be >= 0");
}

inline void validate_direction(const Eigen::Vector3d& d) {
  // |b|^2 within 2e-6 of 1 is |b| within 1e-6, without the square root.
  const double n2 = d.squaredNorm();
  if (!(std::abs(n2 - 1.0) <= 2.0 * kUnitTolerance)) [[unlikely]] {
    throw_not_unit(n2);
  }
}

void require_one_origin_per_ray(const char* what, std::size_t origins, std::size_t directions) {
  if (origins != directions) {
    throw std::invalid_argument(
        std::string(what) + ": origins_m.size() = " + std::to_string(origins) +
        " must equal directions.size() = " + std::to_string(directions) + " (one origin per ray)");
  }
}

inline void validate_origin(const Eigen::Vector3d& origin_m, double max_range_m) {
  // Finite: x - x is 0 for finite x, NaN for infinities and NaN.
  const double zero =
      (origin_m.x() - origin_m.x()) + (origin_m.y() - origin_m.y()) + (origin_m.z() - origin_m.z());
  if (!(zero == 0.0 && max_range_m >= 0.0)) [[unlikely]] {
    throw_bad_origin(origin_m, max_range_m);
  }
}

// Every ray of a bundle (ray k from origins[k * origin_stride]) checked as trace() checks one:
// in one branch-free pass, then, only when one fails, again ray by ray for the message. The pass
// takes two values at a time (GCC/Clang vector extensions, SSE2 on the x86-64 baseline): the
// origins as one run of doubles (an Eigen::Vector3d is three packed doubles) summed as x - x (0
// for a finite x, NaN otherwise), the directions two rays at a time, with trace()'s arithmetic.
void validate_bundle(const Eigen::Vector3d* origins, std::size_t origin_stride,
                     std::span<const Eigen::Vector3d> directions, double max_range_m) {
  static_assert(sizeof(Eigen::Vector3d) == 3 * sizeof(double));
  using Doubles2 = double __attribute__((vector_size(16)));
  using Counts2 = std::int64_t __attribute__((vector_size(16)));
  bool bad = !(max_range_m >= 0.0);
  const std::size_t n_values = 3 * (origin_stride == 0 ? 1 : directions.size());
  const auto* const o = reinterpret_cast<const double*>(origins);  // null for no rays
  Doubles2 zero_a = {0.0, 0.0};
  Doubles2 zero_b = {0.0, 0.0};
  std::size_t i = 0;
  for (; i + 4 <= n_values; i += 4) {
    Doubles2 a;
    Doubles2 b;
    std::memcpy(&a, o + i, sizeof a);
    std::memcpy(&b, o + i + 2, sizeof b);
    zero_a += a - a;
    zero_b += b - b;
  }
  double zero = (zero_a[0] + zero_a[1]) + (zero_b[0] + zero_b[1]);
  for (; i < n_values; ++i) {
    zero += o[i] - o[i];
  }
  bad = bad || !(zero == 0.0);
  const std::size_t n = directions.size();
  const Eigen::Vector3d* const d = directions.data();
  const auto n2_minus_1 = [](Doubles2 x, Doubles2 y, Doubles2 z) {
    return (x * x + y * y + z * z) - 1.0;
  };
  constexpr double kTolerance = 2.0 * kUnitTolerance;  // on |b|^2
  Counts2 unit = {-1, -1};                             // a lane compare is all ones (-1) when true
  for (std::size_t k = 0; k < n; k += 2) {
    const std::size_t k1 = k + 1 < n ? k + 1 : k;  // an odd last ray in both lanes
    const Doubles2 e = n2_minus_1(Doubles2{d[k].x(), d[k1].x()}, Doubles2{d[k].y(), d[k1].y()},
                                  Doubles2{d[k].z(), d[k1].z()});
    const Doubles2 abs_e = e < 0.0 ? -e : e;  // NaN stays NaN, and fails the test
    unit &= abs_e <= kTolerance;
  }
  bad = bad || (unit[0] & unit[1]) != -1;
  if (bad) [[unlikely]] {
    validate_origin(n_values > 0 ? origins[0] : Eigen::Vector3d::Zero(), max_range_m);
    for (std::size_t j = 0; j < n; ++j) {
      validate_origin(origins[j * origin_stride], max_range_m);
      validate_direction(directions[j]);
    }
  }
}

// Horizontal travel per metre of descent, s = b_xy / -b_z, of a bundle's rays: at height z a ray
// is at a_xy + (a_z - z) s. A ray from its own origin a_k is at a_xy + (a_z - z) s + e, with
// e = (a_k - a)_xy + (a_k - a)_z s (a: the first origin); [e_lo, e_hi] holds every ray's e.
struct BundleSlopes {
  double sx_lo = kInf;
  double sx_hi = -kInf;
  double sy_lo = kInf;
  double sy_hi = -kInf;
  double ex_lo = 0.0;
  double ex_hi = 0.0;
  double ey_lo = 0.0;
  double ey_hi = 0.0;
  double az_min = 0.0;      // [m] the lowest origin
  double max_slope2 = 0.0;  // max |s|^2
  bool descending = true;   // false: a ray with b_z >= 0 (the rest is then not filled in)
};

// Two rays at a time (GCC/Clang vector extensions: SSE2 on the x86-64 baseline; the scalar
// loop's eight min/max chains each waited on the last ray's).
BundleSlopes bundle_slopes(const Eigen::Vector3d* origins, std::size_t origin_stride,
                           std::span<const Eigen::Vector3d> directions) {
  using Doubles2 = double __attribute__((vector_size(16)));
  // std::min and std::max lane by lane (b < a ? b : a, a < b ? b : a).
  const auto vmin = [](Doubles2 a, Doubles2 b) { return b < a ? b : a; };
  const auto vmax = [](Doubles2 a, Doubles2 b) { return a < b ? b : a; };
  const Eigen::Vector3d& a = origins[0];
  BundleSlopes out;
  out.az_min = a.z();
  Doubles2 sx_lo = {kInf, kInf};
  Doubles2 sx_hi = {-kInf, -kInf};
  Doubles2 sy_lo = sx_lo;
  Doubles2 sy_hi = sx_hi;
  Doubles2 ex_lo = {0.0, 0.0};
  Doubles2 ex_hi = ex_lo;
  Doubles2 ey_lo = ex_lo;
  Doubles2 ey_hi = ex_lo;
  Doubles2 az_min = {a.z(), a.z()};
  Doubles2 slope2 = {0.0, 0.0};
  const Doubles2 minus_one = {-1.0, -1.0};
  const std::size_t n = directions.size();
  // One ray alone, as two lanes of the same ray.
  const auto add = [&](std::size_t k0, std::size_t k1) {
    const Eigen::Vector3d& d0 = directions[k0];
    const Eigen::Vector3d& d1 = directions[k1];
    const Doubles2 inv = minus_one / Doubles2{d0.z(), d1.z()};
    const Doubles2 sx = Doubles2{d0.x(), d1.x()} * inv;
    const Doubles2 sy = Doubles2{d0.y(), d1.y()} * inv;
    sx_lo = vmin(sx_lo, sx);
    sx_hi = vmax(sx_hi, sx);
    sy_lo = vmin(sy_lo, sy);
    sy_hi = vmax(sy_hi, sy);
    slope2 = vmax(slope2, sx * sx + sy * sy);
    if (origin_stride != 0) {
      const Eigen::Vector3d da0 = origins[k0] - a;
      const Eigen::Vector3d da1 = origins[k1] - a;
      const Doubles2 daz = {da0.z(), da1.z()};
      const Doubles2 ex = Doubles2{da0.x(), da1.x()} + daz * sx;
      const Doubles2 ey = Doubles2{da0.y(), da1.y()} + daz * sy;
      ex_lo = vmin(ex_lo, ex);
      ex_hi = vmax(ex_hi, ex);
      ey_lo = vmin(ey_lo, ey);
      ey_hi = vmax(ey_hi, ey);
      az_min = vmin(az_min, Doubles2{origins[k0].z(), origins[k1].z()});
    }
  };
  for (std::size_t k = 0; k < n; k += 2) {
    const std::size_t k1 = k + 1 < n ? k + 1 : k;
    if (!(directions[k].z() < 0.0 && directions[k1].z() < 0.0)) {
      out.descending = false;  // an upward or horizontal ray: no shared start
      return out;
    }
    add(k, k1);
  }
  out.sx_lo = std::min(sx_lo[0], sx_lo[1]);
  out.sx_hi = std::max(sx_hi[0], sx_hi[1]);
  out.sy_lo = std::min(sy_lo[0], sy_lo[1]);
  out.sy_hi = std::max(sy_hi[0], sy_hi[1]);
  out.ex_lo = std::min(ex_lo[0], ex_lo[1]);
  out.ex_hi = std::max(ex_hi[0], ex_hi[1]);
  out.ey_lo = std::min(ey_lo[0], ey_lo[1]);
  out.ey_hi = std::max(ey_hi[0], ey_hi[1]);
  out.az_min = std::min(az_min[0], az_min[1]);
  out.max_slope2 = std::max(slope2[0], slope2[1]);
  return out;
}

// The box of every ray's path between heights top and low (a_z - z >= 0 on both: both at or
// below every origin), `origin_m` the first origin.
inline void bundle_box(const Eigen::Vector3d& origin_m, const BundleSlopes& s, double top,
                       double low, double& x0, double& y0, double& x1, double& y1) {
  const double dt = origin_m.z() - top;
  const double db = origin_m.z() - low;
  x0 = origin_m.x() + std::min(dt * s.sx_lo, db * s.sx_lo) + s.ex_lo;
  x1 = origin_m.x() + std::max(dt * s.sx_hi, db * s.sx_hi) + s.ex_hi;
  y0 = origin_m.y() + std::min(dt * s.sy_lo, db * s.sy_lo) + s.ey_lo;
  y1 = origin_m.y() + std::max(dt * s.sy_hi, db * s.sy_hi) + s.ey_hi;
}

// The level to start the walks at: blocks about as wide as the rays travel across [low, top].
int bundle_start_level(double top, double low, const BundleSlopes& s, double inv_cell_m) {
  const double cells = (top - low) * std::sqrt(s.max_slope2) * inv_cell_m;
  int level = 0;
  while (level < 30 && static_cast<double>(1 << level) < cells) {
    ++level;
  }
  return level;
}

}  // namespace

BundleBound HeightfieldTracer::bound_bundle(const Eigen::Vector3d& origin_m,
                                            std::span<const Eigen::Vector3d> directions) const {
  return bound_bundle_impl(&origin_m, 0, directions, nullptr);
}

BundleBound HeightfieldTracer::bound_bundle(const Eigen::Vector3d& origin_m,
                                            std::span<const Eigen::Vector3d> directions,
                                            const BundleBound& within) const {
  return bound_bundle_impl(&origin_m, 0, directions, &within);
}

BundleBound HeightfieldTracer::bound_bundle(std::span<const Eigen::Vector3d> origins_m,
                                            std::span<const Eigen::Vector3d> directions) const {
  require_one_origin_per_ray("bound_bundle", origins_m.size(), directions.size());
  return bound_bundle_impl(origins_m.data(), 1, directions, nullptr);
}

BundleBound HeightfieldTracer::bound_bundle_impl(const Eigen::Vector3d* origins,
                                                 std::size_t origin_stride,
                                                 std::span<const Eigen::Vector3d> directions,
                                                 const BundleBound* within) const {
  const CallGuard guard(*this);
  BundleBound out;
  if (origin_stride == 0 || !directions.empty()) {
    validate_bundle(origins, origin_stride, directions, 0.0);
  }
  if (directions.empty()) {
    return out;
  }
  const Eigen::Vector3d& origin_m = origins[0];
  const BundleSlopes s = bundle_slopes(origins, origin_stride, directions);
  if (!s.descending) {
    return out;  // an upward or horizontal ray: no shared start
  }
  const double az = origin_m.z();
  double z_top = std::min(z_max_m_, s.az_min);  // no ray meets the terrain above z_top
  double z_low = z_min_m_;                      // every ray has met it by z_low, once `low_holds`
  bool low_holds = false;
  if (within != nullptr && within->has_top) {
    // These rays are among `within`'s: its heights hold for them (their paths between the two
    // lie in its box), so the march starts there.
    z_top = std::min(z_top, within->top_m);
    if (within->valid) {
      z_low = std::max(z_low, within->low_m);
      low_holds = true;
    }
  }
  if (!(z_top >= z_low)) {
    return out;  // the origin is under the slab floor: below the surface or off the map
  }
  const auto box = [&](double top, double low, double& x0, double& y0, double& x1, double& y1) {
    bundle_box(origin_m, s, top, low, x0, y0, x1, y1);
  };
  const auto on_map = [&](double x0, double y0, double x1, double y1) {
    return x0 >= map_x0_m_ && x1 <= map_x1_m_ && y0 >= map_y0_m_ && y1 <= map_y1_m_;
  };
  // The march (a fat ray's maximum-mipmap walk, in height): look at the rays' paths over a
  // height interval [z_top - dz, z_top] at a time. Where the terrain in the box holding them is
  // below the interval, the rays cross it clear: step down and double dz. Where it is below
  // z_top, they are clear down to its maximum. Where it reaches z_top, a ray may meet it in the
  // interval: look at a shorter one, until a shorter one would not shrink the box (its travel
  // is within the bundle's own width, or a few cells). Near-vertical bundles take the whole slab
  // at once, and the march is the old fixed-point rounds (Z' = max, L' = min of the box); oblique
  // ones, whose box over the whole slab spans most of the relief, home in on the stretch of
  // their path that comes near the terrain. Parts of a box off the map hold no surface (a ray
  // entering the map from the side below the edge's height hits the edge nodes, which are on
  // it), so the march also starts outside the map.
  constexpr int kMaxMarchSteps = 64;
  constexpr int kBundleBlocksPerSpan = 4;
  constexpr double kStopCells = 4.0;
  // Any height the march reaches is a valid bound; a step gaining less than this is no gain.
  constexpr double kBundleConverged_m = 0.01;
  const double s_max = std::max(std::max(std::abs(s.sx_lo), std::abs(s.sx_hi)),
                                std::max(std::abs(s.sy_lo), std::abs(s.sy_hi)));
  const double spread = std::max(s.sx_hi - s.sx_lo, s.sy_hi - s.sy_lo);
  const double origins_width = std::max(s.ex_hi - s.ex_lo, s.ey_hi - s.ey_lo);
  // An interval's box travels at most a tile: the march prepares only tiles near the rays' paths
  // (an oblique bundle's box over the whole slab would span a strip of the map).
  const double max_dz = s_max > 0.0 ? cell_m_ * tile_cells_ / s_max : kInf;
  double dz = std::min(z_top - z_low, max_dz);
  double last_min = z_low;  // the lowest terrain in the last box looked at
  for (int step = 0; step < kMaxMarchSteps; ++step) {
    const double zl = std::max(z_top - dz, z_low);
    double x0 = 0.0;
    double y0 = 0.0;
    double x1 = 0.0;
    double y1 = 0.0;
    box(z_top, zl, x0, y0, x1, y1);
    const HeightBounds hb = height_bounds_impl(x0, y0, x1, y1, kBundleBlocksPerSpan);
    const double hi = hb.inside_map ? hb.max_m : -kInf;
    if (hb.inside_map) {
      last_min = hb.min_m;
      // The whole box on the map and its terrain at or above some height in the interval: at
      // that height every ray is inside the box, so under the surface.
      if (hb.min_m >= zl && (!low_holds || hb.min_m > z_low) && on_map(x0, y0, x1, y1)) {
        z_low = std::min(hb.min_m, z_top);
        low_holds = true;
      }
    }
    if (hi < zl) {
      z_top = zl;
      if (zl <= z_low) {
        break;  // clear down to the floor: the rays miss, or low already holds
      }
      dz = std::min(2.0 * dz, max_dz);
      continue;
    }
    if (hi < z_top - kBundleConverged_m) {
      z_top = hi;
      continue;
    }
    const double travel = (z_top - zl) * s_max;
    const double width = (az - zl) * spread + origins_width;
    if (travel <= std::max(width, kStopCells * cell_m_)) {
      break;
    }
    dz = 0.25 * (z_top - zl);
  }
  out.has_top = true;
  out.top_m = z_top;
  // Where the march found no height every ray has met the terrain by: from the lowest terrain
  // it last saw, the rounds L' = min over the box of [Z, L] (valid once L' >= L).
  if (!low_holds) {
    double guess = std::min(last_min, z_top);
    for (int round = 0; round < 3 && guess > z_min_m_; ++round) {
      double x0 = 0.0;
      double y0 = 0.0;
      double x1 = 0.0;
      double y1 = 0.0;
      box(z_top, guess, x0, y0, x1, y1);
      if (!on_map(x0, y0, x1, y1)) {
        break;
      }
      const HeightBounds hb = height_bounds_impl(x0, y0, x1, y1, kBundleBlocksPerSpan);
      if (hb.min_m >= guess) {
        z_low = std::min(hb.min_m, z_top);
        low_holds = true;
        break;
      }
      guess = hb.min_m;
    }
  }
  out.low_m = z_low;  // the slab floor unless low holds
  box(out.top_m, out.low_m, out.x0_m, out.y0_m, out.x1_m, out.y1_m);
  out.valid = low_holds && on_map(out.x0_m, out.y0_m, out.x1_m, out.y1_m);
  out.level = bundle_start_level(out.top_m, out.low_m, s, inv_cell_m_);
  return out;
}

BundleBound HeightfieldTracer::narrow_bound(const Eigen::Vector3d& origin_m,
                                            std::span<const Eigen::Vector3d> directions,
                                            const BundleBound& within) const {
  validate_bundle(&origin_m, 0, directions, 0.0);
  BundleBound out;
  if (!within.valid || directions.empty()) {
    return out;
  }
  const BundleSlopes s = bundle_slopes(&origin_m, 0, directions);
  if (!s.descending || !(origin_m.z() >= within.top_m)) {
    return out;
  }
  out = within;
  bundle_box(origin_m, s, within.top_m, within.low_m, out.x0_m, out.y0_m, out.x1_m, out.y1_m);
  // These paths lie in within's box (the caller's guarantee); the intersection keeps rounding
  // from widening it.
  out.x0_m = std::max(out.x0_m, within.x0_m);
  out.y0_m = std::max(out.y0_m, within.y0_m);
  out.x1_m = std::min(out.x1_m, within.x1_m);
  out.y1_m = std::min(out.y1_m, within.y1_m);
  out.level = bundle_start_level(out.top_m, out.low_m, s, inv_cell_m_);
  return out;
}

RayHit HeightfieldTracer::walk_cells(const Ray& ray, const PreparedTile& tile, double t0, double t1,
                                     bool& left_tile) const {
  // Level 0 only: the caller's segment crosses a few cells of this one tile.
  left_tile = false;
  const double az = ray.origin_m.z();
  const double bz = ray.direction.z();
  const double lax = (ray.origin_m.x() - tile.x0_m) * inv_cell_m_;  // origin in tile cells
  const double lay = (ray.origin_m.y() - tile.y0_m) * inv_cell_m_;
  const double bxs = ray.direction.x() * inv_cell_m_;  // [cells/m]
  const double bys = ray.direction.y() * inv_cell_m_;
  const int n = tile.n;
  int ci = entry_index(lax + bxs * t0, bxs);
  int cj = entry_index(lay + bys * t0, bys);
  if (ci < 0 || ci >= n || cj < 0 || cj >= n) {
    left_tile = true;
    return {};
  }
  // Most pieces (near-nadir beams over gentle relief) lie in one cell: the cell the ray is in
  // just before t1 is its entry cell seen backwards. Then one intersection, no stepping.
  if (entry_index(lax + bxs * t1, -bxs) == ci && entry_index(lay + bys * t1, -bys) == cj) {
    const double s = intersect_cell(
        tile.corners(ci, cj), cell_segment(lax, lay, az, bxs, bys, bz, ci, cj, t0, t1), model_);
    if (s >= 0.0) {
      return finish_hit(ray, Clip{}, tile, ci, cj, t0 + s);
    }
    left_tile = true;  // not expected on a bundle piece: let the caller's full walk decide
    return {};
  }
  const int step_x = bxs > 0.0 ? 1 : -1;
  const int step_y = bys > 0.0 ? 1 : -1;
  const double inv_bxs = bxs == 0.0 ? 0.0 : 1.0 / bxs;
  const double inv_bys = bys == 0.0 ? 0.0 : 1.0 / bys;
  double t = t0;
  for (int guard = 0; guard < 4 * n + 4; ++guard) {
    const double tx_exit =
        bxs == 0.0 ? kInf : (static_cast<double>(ci + (step_x > 0 ? 1 : 0)) - lax) * inv_bxs;
    const double ty_exit =
        bys == 0.0 ? kInf : (static_cast<double>(cj + (step_y > 0 ? 1 : 0)) - lay) * inv_bys;
    double t_exit = std::min(std::min(tx_exit, ty_exit), t1);
    if (t_exit < t) {
      t_exit = t;
    }
    const CellCorners k = tile.corners(ci, cj);
    const double cell_max = std::max(std::max(k.h00, k.h10), std::max(k.h01, k.h11));
    // A descending ray is lowest at the segment's end: skip the cell if it is above every node.
    if (!(bz < 0.0) || az + bz * t_exit <= cell_max) {
      const double s =
          intersect_cell(k, cell_segment(lax, lay, az, bxs, bys, bz, ci, cj, t, t_exit), model_);
      if (s >= 0.0) {
        return finish_hit(ray, Clip{}, tile, ci, cj, t + s);
      }
    }
    if (t_exit >= t1) {
      return {};
    }
    if (tx_exit <= ty_exit) {
      ci += step_x;
    } else {
      cj += step_y;
    }
    if (ci < 0 || ci >= n || cj < 0 || cj >= n) {
      left_tile = true;
      return {};
    }
    t = t_exit;
  }
  left_tile = true;  // not reached: a segment inside a tile crosses at most 2n cells
  return {};
}

FootprintPlane HeightfieldTracer::footprint_plane(const BundleBound& bound) const {
  return footprint_plane_impl(bound, nullptr);
}

FootprintPlane HeightfieldTracer::footprint_plane(const BundleBound& bound,
                                                  const Eigen::Vector3d& anchor_m, double slope_x,
                                                  double slope_y, double max_deviation_m) const {
  const PlaneAnchor a{anchor_m, slope_x, slope_y, max_deviation_m};
  return footprint_plane_impl(bound, &a);
}

FootprintPlane HeightfieldTracer::footprint_plane_impl(const BundleBound& bound,
                                                       const PlaneAnchor* anchor) const {
  const CallGuard guard(*this);
  FootprintPlane out;
  if (!bound.valid) {
    return out;
  }
  const int n = tile_cells_;
  // The global cells meeting the box (clamped to the map), and their nodes c0..c1+1, r0..r1+1.
  const int gx0 = tile_min_.x * n;
  const int gx1 = (tile_max_.x + 1) * n - 1;
  const int gy0 = tile_min_.y * n;
  const int gy1 = (tile_max_.y + 1) * n - 1;
  const int c0 = std::clamp(floor_index(bound.x0_m * inv_cell_m_), gx0, gx1);
  const int c1 = std::clamp(floor_index(bound.x1_m * inv_cell_m_), gx0, gx1);
  const int r0 = std::clamp(floor_index(bound.y0_m * inv_cell_m_), gy0, gy1);
  const int r1 = std::clamp(floor_index(bound.y1_m * inv_cell_m_), gy0, gy1);
  constexpr int kMaxNodesPerSide = 64;
  if (c1 - c0 + 2 > kMaxNodesPerSide || r1 - r0 + 2 > kMaxNodesPerSide) {
    return out;
  }
  // Visit every node once, a row at a time: tile (tx, ty) gives its nodes up to, not including,
  // its last row and column, except the box's last tile on each axis (neighbours share those
  // nodes bit for bit). f(j, i_lo, i_hi, i_right_hi, row, up) for global node row j: its nodes
  // i_lo..i_hi at row[0 .. i_hi - i_lo]; a node's right neighbour counts where its cell is in the
  // box (i <= i_right_hi = min(i_hi, c1)), its upper one where j <= r1 (up, the next row, else
  // null); both are then in this tile. f returns false to stop (for_each_row then does too).
  const auto for_each_row = [&](auto&& f) {
    const int tx0 = floor_index(static_cast<double>(c0) / n);
    const int tx1 = std::min(floor_index(static_cast<double>(c1 + 1) / n), tile_max_.x);
    const int ty0 = floor_index(static_cast<double>(r0) / n);
    const int ty1 = std::min(floor_index(static_cast<double>(r1 + 1) / n), tile_max_.y);
    for (int ty = ty0; ty <= ty1; ++ty) {
      for (int tx = tx0; tx <= tx1; ++tx) {
        const PreparedTile& t = prepared(tx, ty);
        const int i_lo = std::max(c0, tx * n);
        const int i_hi = tx == tx1 ? c1 + 1 : std::min(c1 + 1, tx * n + n - 1);
        const int j_lo = std::max(r0, ty * n);
        const int j_hi = ty == ty1 ? r1 + 1 : std::min(r1 + 1, ty * n + n - 1);
        for (int j = j_lo; j <= j_hi; ++j) {
          const float* row =
              t.h + static_cast<std::size_t>(j - ty * n) * static_cast<std::size_t>(t.stride) +
              static_cast<std::size_t>(i_lo - tx * n);
          if (!f(j, i_lo, i_hi, std::min(i_hi, c1), row, j <= r1 ? row + t.stride : nullptr)) {
            return false;
          }
        }
      }
    }
    return true;
  };
  // Node by node: f(i, j, h, h_right, h_up), NaN for a neighbour that does not count.
  const auto for_each_node = [&](auto&& f) {
    return for_each_row(
        [&](int j, int i_lo, int i_hi, int i_right_hi, const float* row, const float* up) {
          for (int i = i_lo; i <= i_hi; ++i) {
            const double h = row[i - i_lo];
            const double right = i <= i_right_hi ? static_cast<double>(row[i - i_lo + 1])
                                                 : std::numeric_limits<double>::quiet_NaN();
            const double above = up != nullptr ? static_cast<double>(up[i - i_lo])
                                               : std::numeric_limits<double>::quiet_NaN();
            if (!f(i, j, h, right, above)) {
              return false;
            }
          }
          return true;
        });
  };
  if (anchor != nullptr) {
    // One pass, a node row at a time: deviation from the given plane (stopping at the node where
    // it passes max_deviation_m: a rough footprint is refused after a few), then the row's
    // gradient bounds without the per-node neighbour tests.
    const double px = anchor->slope_x * cell_m_;  // [m per cell]
    const double py = anchor->slope_y * cell_m_;
    const double ai = anchor->point_m.x() * inv_cell_m_;
    const double aj = anchor->point_m.y() * inv_cell_m_;
    const double az = anchor->point_m.z();
    double dev = 0.0;
    double gx_lo = kInf;
    double gx_hi = -kInf;
    double gy_lo = kInf;
    double gy_hi = -kInf;
    const bool complete = for_each_row(
        [&](int j, int i_lo, int i_hi, int i_right_hi, const float* row, const float* up) {
          const double row_term = py * (j - aj);
          for (int i = i_lo; i <= i_hi; ++i) {
            const double h = row[i - i_lo];
            dev = std::max(dev, std::abs(h - (az + px * (i - ai) + row_term)));
            if (!(dev <= anchor->max_deviation_m)) {
              return false;
            }
          }
          for (int i = i_lo; i <= i_right_hi; ++i) {
            const double d = static_cast<double>(row[i - i_lo + 1]) - row[i - i_lo];
            gx_lo = std::min(gx_lo, d);
            gx_hi = std::max(gx_hi, d);
          }
          if (up != nullptr) {
            for (int i = i_lo; i <= i_hi; ++i) {
              const double d = static_cast<double>(up[i - i_lo]) - row[i - i_lo];
              gy_lo = std::min(gy_lo, d);
              gy_hi = std::max(gy_hi, d);
            }
          }
          return true;
        });
    if (!complete || !(gx_lo <= gx_hi) || !(gy_lo <= gy_hi)) {
      return out;
    }
    out.valid = true;
    out.x_c_m = anchor->point_m.x();
    out.y_c_m = anchor->point_m.y();
    out.z_c_m = az;
    out.slope_x = anchor->slope_x;
    out.slope_y = anchor->slope_y;
    out.deviation_m = dev * (1.0 + 1e-12) + 1e-9;
    out.grad_x_lo = gx_lo * inv_cell_m_;
    out.grad_x_hi = gx_hi * inv_cell_m_;
    out.grad_y_lo = gy_lo * inv_cell_m_;
    out.grad_y_hi = gy_hi * inv_cell_m_;
    return out;
  }
  // Least squares on the node grid, coordinates centred on the grid: the x, y sums vanish.
  const double ic = 0.5 * (c0 + c1 + 1);
  const double jc = 0.5 * (r0 + r1 + 1);
  double sum_h = 0.0;
  double sum_xh = 0.0;
  double sum_yh = 0.0;
  double sum_xx = 0.0;
  double sum_yy = 0.0;
  int count = 0;
  double gx_lo = kInf;
  double gx_hi = -kInf;
  double gy_lo = kInf;
  double gy_hi = -kInf;
  for_each_node([&](int i, int j, double h, double right, double up) {
    const double x = i - ic;
    const double y = j - jc;
    sum_h += h;
    sum_xh += x * h;
    sum_yh += y * h;
    sum_xx += x * x;
    sum_yy += y * y;
    ++count;
    // Gradient bounds: on a bilinear (or Embree-triangulated) cell, dh/du lies between its two
    // x edge differences and dh/dv between its two y edge differences.
    if (right == right) {
      gx_lo = std::min(gx_lo, right - h);
      gx_hi = std::max(gx_hi, right - h);
    }
    if (up == up) {
      gy_lo = std::min(gy_lo, up - h);
      gy_hi = std::max(gy_hi, up - h);
    }
    return true;
  });
  const int expected = (c1 - c0 + 2) * (r1 - r0 + 2);
  if (count != expected || !(gx_lo <= gx_hi) || !(gy_lo <= gy_hi)) {
    return out;  // not reached for a box inside the map
  }
  const double mean = sum_h / count;
  const double px = sum_xh / sum_xx;  // [m per cell]
  const double py = sum_yh / sum_yy;
  // The surface minus the plane is bilinear (or linear) on every cell: its extremes are at nodes.
  double dev = 0.0;
  for_each_node([&](int i, int j, double h, double, double) {
    dev = std::max(dev, std::abs(h - (mean + px * (i - ic) + py * (j - jc))));
    return true;
  });
  out.valid = true;
  out.x_c_m = ic * cell_m_;
  out.y_c_m = jc * cell_m_;
  out.z_c_m = mean;
  out.slope_x = px * inv_cell_m_;
  out.slope_y = py * inv_cell_m_;
  // Rounding of the sums and residuals (float node heights, double arithmetic).
  out.deviation_m = dev * (1.0 + 1e-12) + 1e-9;
  out.grad_x_lo = gx_lo * inv_cell_m_;
  out.grad_x_hi = gx_hi * inv_cell_m_;
  out.grad_y_lo = gy_lo * inv_cell_m_;
  out.grad_y_hi = gy_hi * inv_cell_m_;
  return out;
}

void HeightfieldTracer::trace_bundle(const Eigen::Vector3d& origin_m,
                                     std::span<const Eigen::Vector3d> directions,
                                     double max_range_m, const BundleBound& bound,
                                     std::span<RayHit> hits) const {
  trace_bundle_impl(&origin_m, 0, directions, max_range_m, bound, hits);
}

void HeightfieldTracer::trace_bundle(std::span<const Eigen::Vector3d> origins_m,
                                     std::span<const Eigen::Vector3d> directions,
                                     double max_range_m, const BundleBound& bound,
                                     std::span<RayHit> hits) const {
  require_one_origin_per_ray("trace_bundle", origins_m.size(), directions.size());
  trace_bundle_impl(origins_m.data(), 1, directions, max_range_m, bound, hits);
}

void HeightfieldTracer::trace_bundle_impl(const Eigen::Vector3d* origins, std::size_t origin_stride,
                                          std::span<const Eigen::Vector3d> directions,
                                          double max_range_m, const BundleBound& bound,
                                          std::span<RayHit> hits) const {
  const CallGuard guard(*this);
  if (hits.size() != directions.size()) {
    throw std::invalid_argument(
        "trace_bundle: hits.size() = " + std::to_string(hits.size()) +
        " must equal directions.size() = " + std::to_string(directions.size()));
  }
  if (origin_stride == 0 || !directions.empty()) {
    validate_bundle(origins, origin_stride, directions, max_range_m);
  }
  if (directions.empty()) {
    return;
  }
  // A ray whose origin is on or below the surface returns that.
  RayHit below;
  const Ray first{origins[0], directions[0], max_range_m};
  const bool first_below = origin_below_surface(first, below);
  if (first_below && origin_stride == 0) {
    for (RayHit& h : hits) {
      h = below;
    }
    return;
  }
  // Every piece in one tile: the kernel takes the rays straight from the arrays and finds their
  // pieces itself (when no origin is on or below the surface).
  const PreparedTile* local = bound_tile(bound);
  if (vector_lanes_ > 0 && bound.valid && local != nullptr && !first_below &&
      (origin_stride == 0 || !any_origin_below(std::span(origins, directions.size())))) {
    trace_bundle_in_tile(origins, origin_stride, directions, max_range_m, std::span(&bound, 1),
                         directions.size(), *local, hits);
    return;
  }
  trace_rays_bounded(origins, origin_stride, directions, max_range_m, std::span(&bound, 1),
                     directions.size(), hits);
}

void HeightfieldTracer::trace_rays_bounded(const Eigen::Vector3d* origins,
                                           std::size_t origin_stride,
                                           std::span<const Eigen::Vector3d> directions,
                                           double max_range_m, std::span<const BundleBound> bounds,
                                           std::size_t rays_per_bound,
                                           std::span<RayHit> hits) const {
  // Ray k takes bounds[k / rays_per_bound]. Short pieces go several at a time through the vector
  // kernel, each in the tile where it starts (its bound's tile when the box lies in one), the
  // lanes filled across bounds; what the kernel does not settle, and every other ray, takes the
  // scalar path.
  Ray ray{origins[0], directions[0], max_range_m};
  RayHit below;
  bool origin_below = origin_below_surface(ray, below);
  Eigen::Vector3d below_checked = origins[0];  // runs of rays share an origin: looked at once
  // One kernel call's lanes, each with its ray's index and its tile.
  struct Batch {
    detail::PieceLanes in{};  // zeros in the lanes a last, partial call leaves idle
    std::array<std::size_t, detail::kMaxLanes> ray{};
    std::array<const PreparedTile*, detail::kMaxLanes> tile{};
    // Ray k from `a` along `b`, its piece [t0, t1] walked in `t`.
    void add(std::size_t k, const PreparedTile& t, const double* a, const double* b, double t0,
             double t1) {
      const auto l = static_cast<std::size_t>(in.count++);
      in.h[l] = t.h;
      in.block_max[l] = t.block_max();
      in.x0_m[l] = t.x0_m;
      in.y0_m[l] = t.y0_m;
      in.ax[l] = a[0];
      in.ay[l] = a[1];
      in.az[l] = a[2];
      in.bx[l] = b[0];
      in.by[l] = b[1];
      in.bz[l] = b[2];
      in.t0[l] = t0;
      in.t1[l] = t1;
      ray[l] = k;
      tile[l] = &t;
    }
  };
  Batch lanes;
  // Lanes whose piece left its tile go on in the next tile, through the kernel again (in calls
  // of their own); what that does not settle either takes the scalar path.
  Batch next;
  const detail::WalkFrame frame = kernel_frame();
  const double tile_m = cell_m_ * tile_cells_;
  // One kernel call on `batch`: the hits it settles; on_unresolved(lane, t) for the others, which
  // meet nothing before t.
  const auto walk_batch = [&](Batch& batch, auto&& on_unresolved) {
    detail::PieceHits got;  // NOLINT(cppcoreguidelines-pro-type-member-init): the kernel fills it
    run_cell_walk(vector_kernel_, vector_lanes_, frame, batch.in, got);
    for (int l = 0; l < batch.in.count; ++l) {
      const auto li = static_cast<std::size_t>(l);
      if ((got.resolved >> static_cast<unsigned>(l) & 1U) != 0) {
        hits[batch.ray[li]] = kernel_hit(got, l);
      } else {
        on_unresolved(li, std::max(batch.in.t0[li], got.t_resume[li]));
      }
    }
    batch.in.count = 0;
  };
  const auto scalar = [&](std::size_t k, const PreparedTile* tile, double t0, double t1) {
    ray.origin_m = origins[k * origin_stride];
    ray.direction = directions[k];
    hits[k] = trace_piece(ray, bounds[k / rays_per_bound], tile, t0, t1);
  };
  const auto flush_next = [&] {
    walk_batch(next, [&](std::size_t li, double t) {
      scalar(next.ray[li], next.tile[li], t, next.in.t1[li]);
    });
  };
  const auto flush = [&] {
    const detail::PieceLanes& in = lanes.in;
    walk_batch(lanes, [&](std::size_t li, double t_resume) {
      const std::size_t k = lanes.ray[li];
      const PreparedTile* tile = lanes.tile[li];
      if (t_resume > in.t0[li] && t_resume < in.t1[li]) {
        // Just past where the kernel stopped (by more than the rounding of a position in cells,
        // so that the kernel finds the entry cell there; a hit in the gap would be at most that
        // far off): in another tile, the piece goes on there.
        const double t_past = t_resume + 1e-9 * (1.0 + t_resume);
        const int tx = floor_index((in.ax[li] + in.bx[li] * t_past) * inv_tile_m_);
        const int ty = floor_index((in.ay[li] + in.by[li] * t_past) * inv_tile_m_);
        if ((tx * tile_m != tile->x0_m || ty * tile_m != tile->y0_m) && tx >= tile_min_.x &&
            tx <= tile_max_.x && ty >= tile_min_.y && ty <= tile_max_.y) {
          if (next.in.count == vector_lanes_) {
            flush_next();
          }
          const std::array<double, 3> a{in.ax[li], in.ay[li], in.az[li]};
          const std::array<double, 3> b{in.bx[li], in.by[li], in.bz[li]};
          next.add(k, prepared(tx, ty), a.data(), b.data(), t_past, in.t1[li]);
          return;
        }
      }
      scalar(k, tile, t_resume, in.t1[li]);
    });
    // A call's worth of lanes gone on at once; the rest at the end.
    if (next.in.count >= vector_lanes_ / 2) {
      flush_next();
    }
  };
  std::size_t bound_index = bounds.size();  // none looked at yet
  const PreparedTile* local = nullptr;
  const PreparedTile* last_tile = nullptr;
  bool vector = false;
  for (std::size_t k = 0; k < directions.size(); ++k) {
    if (k / rays_per_bound != bound_index) {
      bound_index = k / rays_per_bound;
      local = bound_tile(bounds[bound_index]);
      vector = vector_lanes_ > 0 && bounds[bound_index].valid;
      if (local != nullptr) {
        last_tile = local;
      }
    }
    const BundleBound& bound = bounds[bound_index];
    const Eigen::Vector3d& a = origins[k * origin_stride];
    ray.origin_m = a;
    ray.direction = directions[k];
    if (a != below_checked) {
      below_checked = a;
      origin_below = origin_below_surface(ray, below);
    }
    if (origin_below) {
      hits[k] = below;
      continue;
    }
    const double bz = ray.direction.z();
    if (!bound.has_top || !(bz < 0.0)) {
      hits[k] = walk_whole(ray);
      continue;
    }
    const double inv_bz = 1.0 / bz;
    const double t_start = std::max(0.0, (bound.top_m - a.z()) * inv_bz);
    if (!bound.valid) {
      // Only the top is shared: the rest of the ray from there, on its own.
      hits[k] = trace(ray, TraceHint{t_start, bound.level});
      continue;
    }
    const double t_low = (bound.low_m - a.z()) * inv_bz;
    const double t_end = t_low + kSlabMargin_m + 1e-9 * t_low;
    if (t_start > max_range_m) {
      hits[k] = RayHit{};
      continue;
    }
    const double t1 = std::min(max_range_m, t_end);
    if (!vector) {
      hits[k] = trace_piece(ray, bound, local, t_start, t1);
      continue;
    }
    const PreparedTile* tile = local;
    if (tile == nullptr) {
      const int tx = floor_index((a.x() + ray.direction.x() * t_start) * inv_tile_m_);
      const int ty = floor_index((a.y() + ray.direction.y() * t_start) * inv_tile_m_);
      if (tx < tile_min_.x || tx > tile_max_.x || ty < tile_min_.y || ty > tile_max_.y) {
        hits[k] = trace_piece(ray, bound, nullptr, t_start, t1);
        continue;
      }
      tile =
          last_tile != nullptr && last_tile->x0_m == tx * tile_m && last_tile->y0_m == ty * tile_m
              ? last_tile
              : &prepared(tx, ty);
      last_tile = tile;
    }
    lanes.add(k, *tile, a.data(), ray.direction.data(), t_start, t1);
    if (lanes.in.count == vector_lanes_) {
      flush();
    }
  }
  if (lanes.in.count > 0) {
    flush();
  }
  if (next.in.count > 0) {
    flush_next();
  }
}

RayHit HeightfieldTracer::walk_whole(const Ray& ray) const {
  Clip c;
  return clip(ray, c) ? walk(ray, c, 64) : RayHit{};
}

detail::WalkFrame HeightfieldTracer::kernel_frame() const {
  return {.triangulated = model_ == SurfaceModel::kTriangulated,
          .stride = tile_cells_ + 1,
          .n = tile_cells_,
          .inv_cell = inv_cell_m_,
          .block_dim = kernel_block_dim_};
}

bool HeightfieldTracer::any_origin_below(std::span<const Eigen::Vector3d> origins) const {
  Ray ray;
  RayHit below;
  for (std::size_t k = 0; k < origins.size(); ++k) {
    // Runs of rays share an origin; one above the slab cannot be under the surface.
    if (origins[k].z() <= z_max_m_ && (k == 0 || origins[k] != origins[k - 1])) {
      ray.origin_m = origins[k];
      if (origin_below_surface(ray, below)) {
        return true;
      }
    }
  }
  return false;
}

const HeightfieldTracer::PreparedTile* HeightfieldTracer::bound_tile(
    const BundleBound& bound) const {
  // When the bound's relief is a few cells deep (level <= kMaxCellWalkLevel), every ray's piece
  // [t(Z), t(L)] crosses a few cells: walk them directly, in the tile the box lies in. The kernel's
  // block walk takes pieces of up to ~64 cells in its 16 steps (bench_relief100m at 45 deg: the
  // scan 5 % faster with 6 than with 4; no change on mars_default).
  const int kMaxCellWalkLevel = limits_.vector_block_walk ? 6 : 4;
  if (!bound.valid || bound.level > kMaxCellWalkLevel) {
    return nullptr;
  }
  const int tx0 = floor_index(bound.x0_m * inv_tile_m_);
  const int ty0 = floor_index(bound.y0_m * inv_tile_m_);
  if (tx0 != floor_index(bound.x1_m * inv_tile_m_) ||
      ty0 != floor_index(bound.y1_m * inv_tile_m_) || tx0 < tile_min_.x || tx0 > tile_max_.x ||
      ty0 < tile_min_.y || ty0 > tile_max_.y) {
    return nullptr;
  }
  return &prepared(tx0, ty0);
}

void HeightfieldTracer::trace_bundles(std::span<const Eigen::Vector3d> origins_m,
                                      std::span<const Eigen::Vector3d> directions,
                                      std::span<const BundleBound> bounds, double max_range_m,
                                      std::span<RayHit> hits) const {
  const CallGuard guard(*this);
  require_one_origin_per_ray("trace_bundles", origins_m.size(), directions.size());
  if (hits.size() != directions.size() || bounds.empty() ||
      directions.size() % bounds.size() != 0) {
    throw std::invalid_argument(
        "trace_bundles: hits.size() = " + std::to_string(hits.size()) +
        " must equal directions.size() = " + std::to_string(directions.size()) +
        ", a whole number of rays per bound (bounds.size() = " + std::to_string(bounds.size()) +
        ")");
  }
  validate_bundle(origins_m.data(), 1, directions, max_range_m);
  const std::size_t per = directions.size() / bounds.size();
  // Every bound's pieces in one and the same tile, no origin on or below the surface: all the
  // rays through the kernel together, each lane with its own bound's heights.
  const PreparedTile* tile = vector_lanes_ > 0 ? bound_tile(bounds[0]) : nullptr;
  for (std::size_t b = 1; b < bounds.size() && tile != nullptr; ++b) {
    if (bound_tile(bounds[b]) != tile) {
      tile = nullptr;
    }
  }
  if (tile != nullptr && !any_origin_below(origins_m)) {
    trace_bundle_in_tile(origins_m.data(), 1, directions, max_range_m, bounds, per, *tile, hits);
    return;
  }
  if (directions.empty()) {
    return;
  }
  // Each ray with its own bound (its bound's tile where the box lies in one), the kernel's lanes
  // filled across the bundles.
  trace_rays_bounded(origins_m.data(), 1, directions, max_range_m, bounds, per, hits);
}

void HeightfieldTracer::trace_bundle_in_tile(const Eigen::Vector3d* origins,
                                             std::size_t origin_stride,
                                             std::span<const Eigen::Vector3d> directions,
                                             double max_range_m,
                                             std::span<const BundleBound> bounds,
                                             std::size_t rays_per_bound, const PreparedTile& tile,
                                             std::span<RayHit> hits) const {
  static_assert(sizeof(Eigen::Vector3d) == 3 * sizeof(double), "xyz packed, as the kernel reads");
  const detail::WalkFrame frame = kernel_frame();
  detail::BoundedLanes in{.origins = nullptr,
                          .origin_step = static_cast<int>(origin_stride),
                          .dirs = nullptr,
                          .count = 0,
                          .top_m = &bounds[0].top_m,
                          .low_m = &bounds[0].low_m,
                          .bound_step = 0,
                          .max_range_m = max_range_m,
                          .slab_margin_m = kSlabMargin_m,
                          .h = tile.h,
                          .block_max = tile.block_max(),
                          .x0_m = tile.x0_m,
                          .y0_m = tile.y0_m};
  Ray ray{origins[0], directions[0], max_range_m};
  const auto lanes = static_cast<std::size_t>(vector_lanes_);
  // Several bounds: each lane's heights from its ray's bound.
  std::array<double, detail::kMaxLanes> top{};
  std::array<double, detail::kMaxLanes> low{};
  if (bounds.size() > 1) {
    in.top_m = top.data();
    in.low_m = low.data();
    in.bound_step = 1;
  }
  for (std::size_t k0 = 0; k0 < directions.size(); k0 += lanes) {
    in.origins = origins[k0 * origin_stride].data();
    in.dirs = directions[k0].data();
    in.count = static_cast<int>(std::min(lanes, directions.size() - k0));
    if (bounds.size() > 1) {
      for (int l = 0; l < in.count; ++l) {
        const BundleBound& b = bounds[(k0 + static_cast<std::size_t>(l)) / rays_per_bound];
        top[static_cast<std::size_t>(l)] = b.top_m;
        low[static_cast<std::size_t>(l)] = b.low_m;
      }
    }
    detail::PieceHits got;  // NOLINT(cppcoreguidelines-pro-type-member-init): the kernel fills it
    run_cell_walk(vector_kernel_, vector_lanes_, frame, in, got);
    for (int l = 0; l < in.count; ++l) {
      const std::size_t k = k0 + static_cast<std::size_t>(l);
      const unsigned bit = 1U << static_cast<unsigned>(l);
      RayHit& hit = hits[k];
      if ((got.resolved & bit) != 0) {
        hit = kernel_hit(got, l);
        continue;
      }
      ray.origin_m = origins[k * origin_stride];
      ray.direction = directions[k];
      if ((got.upward & bit) != 0) {
        hit = walk_whole(ray);
      } else if ((got.beyond & bit) != 0) {
        hit = RayHit{};
      } else {
        hit = trace_piece(ray, bounds[k / rays_per_bound], &tile,
                          std::max(got.t0[l], got.t_resume[l]), got.t1[l]);
      }
    }
  }
}

RayHit HeightfieldTracer::trace_piece(const Ray& ray, const BundleBound& bound,
                                      const PreparedTile* local, double t0, double t1) const {
  bool left_tile = true;
  RayHit hit;
  if (local != nullptr) {
    hit = walk_cells(ray, *local, t0, t1, left_tile);
  }
  if (left_tile) {
    Clip c;
    c.t0 = t0;
    c.t1 = t1;
    hit = walk(ray, c, std::min(bound.level, 2));
  }
  if (!hit.hit() && t1 < ray.max_range_m) {
    // Never expected (the ray meets the terrain by t_low inside the box); rounding at the box's
    // rim can only be caught here, by the full walk.
    hit = walk_whole(ray);
  }
  return hit;
}

RayHit HeightfieldTracer::trace_reference(const Ray& ray) const {
  const CallGuard guard(*this);
  validate(ray);
  RayHit below;
  if (origin_below_surface(ray, below)) {
    return below;
  }
  Clip c;
  if (!clip(ray, c)) {
    return {};
  }
  const double ax = ray.origin_m.x();
  const double ay = ray.origin_m.y();
  const double az = ray.origin_m.z();
  const double bx = ray.direction.x();
  const double by = ray.direction.y();
  const double bz = ray.direction.z();
  const int n = tile_cells_;
  const int gx_min = tile_min_.x * n;
  const int gx_max = (tile_max_.x + 1) * n - 1;
  const int gy_min = tile_min_.y * n;
  const int gy_max = (tile_max_.y + 1) * n - 1;
  int gi = std::clamp(entry_index((ax + bx * c.t0) / cell_m_, bx), gx_min, gx_max);
  int gj = std::clamp(entry_index((ay + by * c.t0) / cell_m_, by), gy_min, gy_max);
  double t = c.t0;
  for (;;) {
    const double tx_exit = exit_param(gi * cell_m_, (gi + 1) * cell_m_, ax, bx);
    const double ty_exit = exit_param(gj * cell_m_, (gj + 1) * cell_m_, ay, by);
    double t_exit = std::min(std::min(tx_exit, ty_exit), c.t1);
    if (t_exit < t) {
      t_exit = t;
    }
    const int tx = static_cast<int>(std::floor(static_cast<double>(gi) / n));
    const int ty = static_cast<int>(std::floor(static_cast<double>(gj) / n));
    const PreparedTile& tile = prepared(tx, ty);
    const int ci = gi - tx * n;
    const int cj = gj - ty * n;
    CellSegment seg;
    seg.u0 = std::clamp((ax + bx * t) / cell_m_ - gi, 0.0, 1.0);
    seg.v0 = std::clamp((ay + by * t) / cell_m_ - gj, 0.0, 1.0);
    seg.z0 = az + bz * t;
    seg.du = bx / cell_m_;
    seg.dv = by / cell_m_;
    seg.dz = bz;
    seg.length_m = t_exit - t;
    const double s = intersect_cell(tile.corners(ci, cj), seg, model_);
    if (s >= 0.0) {
      return finish_hit(ray, c, tile, ci, cj, t + s);
    }
    if (t_exit >= c.t1) {
      return {};
    }
    if (tx_exit <= ty_exit) {
      gi += bx > 0.0 ? 1 : -1;
      if (gi < gx_min || gi > gx_max) {
        return {};
      }
    } else {
      gj += by > 0.0 ? 1 : -1;
      if (gj < gy_min || gj > gy_max) {
        return {};
      }
    }
    t = t_exit;
  }
}

}  // namespace lidar_hil::lidar
