#pragma once
// Ray casting against the terrain heightfield served by a terrain::HeightSource.
//
// The surface is the patch over each cell between its four nodes (bilinear by default, or the
// two-triangle split Embree uses; patch_intersection.hpp), in the landing frame L
// (docs/conventions.md). A ray r(t) = a + b t, |b| = 1, t in [0, max_range_m] returns the first t
// at which r(t) is on or below the surface: t is the range [m].
//
// Acceleration (Tevs, Ihrke, Seidel 2008, "Maximum mipmaps for fast, accurate, and scalable
// dynamic height field rendering"): each tile, when a ray first needs it, gets a quadtree of
// per-block maximum (and minimum) node heights, levels 1..top with block size 2^l cells, top the
// whole tile. A ray walks the map tile by tile (integer DDA, clipped to the map and to the global
// height slab [min_height_m, max_height_m]); inside a tile it descends the quadtree wherever its
// lowest point over a block's footprint is not above the block's maximum and steps to the
// neighbour block otherwise, going up a level whenever it crosses into a new parent. Level 0 is
// the exact patch intersection. The walk is integer-stepped, so it terminates on every ray
// (rays along grid lines, through node corners, vertical, or grazing) after at most
// (levels + 1) x (cells crossed) steps, and it skips a block only when the ray is provably above
// every patch in it: no surface is missed.
//
// trace_reference() is the paper's slab-clipped march ("Range Measurement Model"): clip the ray
// to the height slab, then visit every cell along its projected segment in order; it uses the same
// exact per-cell intersection and serves as the reference for tests.
//
// Special results: a ray whose origin lies on or below the surface inside the map returns range 0
// (kind kOriginBelowSurface). A ray entering the map from outside below the surface height at the
// map's edge returns the entry point (kind kMapEdge; outside the map there is no surface, so the
// edge is a cliff). Thread-safe: several threads may trace with one tracer.
//
// Bundles (trace_bundle): rays sharing one origin and nearly one direction (a lidar pulse's beam
// divergence, or a packet of neighbouring raster rays) are bounded together first
// (bound_bundle), by a march down their paths: the box holding every ray's path between heights
// z and z - dz gives, from the hierarchy, the terrain's max and min in it. Where the max is
// below z - dz the rays cross the interval clear (step down, double dz); where it is below z
// they are clear down to it; where it reaches z a ray may meet the terrain there, and a shorter
// interval is looked at, until a shorter one would not shrink the box (its travel within the
// bundle's own width, or 4 cells). That gives Z: no ray meets the terrain above it (top_m,
// has_top). A box wholly on the map whose terrain is all at or above a height in its interval
// gives L: every ray has met the terrain by the time it comes down to it (low_m; then valid).
// Near-vertical bundles take the whole slab in one interval (the march is then the fixed-point
// rounds Z' = max, L' = min over the box of [Z, L]); oblique ones home in on the stretch of their
// path that comes near the terrain, from on or off the map (off the map there is no surface). Each
// ray then walks only its piece [t(Z), t(L)] (or from t(Z) on its own when only Z holds), with
// the validation, clipping and slab entry done once for the bundle. Same hits as trace() (the
// same exact cell intersection, started a little further along the ray: ranges agree to
// rounding, ~1e-12 m). Pieces go several rays at a time through one vector kernel
// (cell_walk_kernel.hpp: 16 lanes with AVX-512, 8 with AVX2/FMA, as the CPU has them;
// TracerLimits::vector_bundles, vector_kernel): each lane's cell walk, up to 16 cells in the
// tile its piece starts in, the cell intersection of either surface (skipped on cells every lane
// clears), hit point and normal; a lane it cannot settle (more cells, leaving the tile, a
// bilinear closed form outside its bracket) takes the scalar path from where the kernel left it.
//
// Memory: prepared tiles (the terrain's node heights, kept alive through the tile's shared_ptr,
// and the hierarchy) are held under a cap of their own, TracerLimits::max_bytes; past it the
// least recently used tiles are dropped and rebuilt if a ray comes back. A dropped tile still in
// use by a call in flight is retired and freed when no call is in flight, so between calls the
// tracer holds at most max(max_bytes, one tile).

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <mutex>
#include <span>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "emulator/lidar/patch_intersection.hpp"
#include "emulator/terrain/height_source.hpp"

namespace lidar_hil::lidar {

namespace detail {
struct WalkFrame;  // cell_walk_kernel.hpp
}  // namespace detail

struct Ray {
  Eigen::Vector3d origin_m = Eigen::Vector3d::Zero();            // [m] in L
  Eigen::Vector3d direction = Eigen::Vector3d(0.0, 0.0, -1.0);   // unit vector in L
  double max_range_m = std::numeric_limits<double>::infinity();  // [m]
};

enum class HitKind : std::uint8_t { kMiss, kSurface, kOriginBelowSurface, kMapEdge };

struct RayHit {
  HitKind kind = HitKind::kMiss;
  double range_m = std::numeric_limits<double>::infinity();  // [m] along the ray; inf on a miss
  Eigen::Vector3d point_m = Eigen::Vector3d::Zero();         // [m] hit point in L
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();         // unit surface normal, facing up

  [[nodiscard]] bool hit() const { return kind != HitKind::kMiss; }
};

// Conservative bounds of the surface height over an axis-aligned box [m].
struct HeightBounds {
  double min_m = 0.0;
  double max_m = 0.0;
  bool inside_map = false;  // false when the box misses the map entirely
};

// The vector kernels of trace_bundle (cell_walk_kernel.hpp): lanes of doubles, in one or two
// vectors (two overlap their latencies).
enum class VectorKernel : std::uint8_t {
  kWidest,     // the widest the CPU has: kAvx512x16, else kAvx2x8
  kAvx2x4,     // AVX2/FMA, one vector of 4
  kAvx2x8,     // AVX2/FMA, two of 4
  kAvx512x8,   // AVX-512 (F, VL, DQ), one vector of 8; without AVX-512, kAvx2x8
  kAvx512x16,  // AVX-512, two of 8; without AVX-512, kAvx2x8
  kNone,       // no vector kernel (vector_bundles false, or a CPU without AVX2/FMA)
};

// "widest", "avx2x4", "avx2x8", "avx512x8", "avx512x16", "none"; parse returns false (and
// leaves `out`) on any other name.
[[nodiscard]] const char* to_string(VectorKernel k);
[[nodiscard]] bool parse_vector_kernel(std::string_view name, VectorKernel& out);

struct TracerLimits {
  // [bytes] prepared tiles (node heights and hierarchy) kept alive at most; >= 1. 256 MiB holds
  // ~380 tiles of 250 x 250 cells, the whole 500 m map at 0.1 m with both height layers.
  std::size_t max_bytes = std::size_t{256} << 20U;
  // Bundles on either surface: trace several rays at a time with a vector kernel when the CPU
  // has AVX2 and FMA (checked at run time; the build stays at the x86-64 baseline). false forces
  // the scalar path everywhere. The two agree to rounding (the kernels fuse multiply-adds): tests
  // compare them.
  bool vector_bundles = true;
  // Which vector kernel (tests and benchmarks compare them); kWidest suits every use.
  VectorKernel vector_kernel = VectorKernel::kWidest;
  // The vector kernel's rays with long pieces (oblique views) skip 4 x 4-cell blocks they pass
  // above. false: every lane walks cell by cell (tests and benchmarks compare them; the hits
  // agree to rounding).
  bool vector_block_walk = true;
};

// The shared bound of a bundle of rays from one origin (see the header comment).
struct BundleBound {
  // true: both heights and the box hold. false: no shared bound below (an upward ray, a box
  // leaving the map); the rays are then traced on their own, from top_m when has_top.
  bool valid = false;
  bool has_top = false;  // top_m holds (always when valid)
  double top_m = 0.0;    // [m] Z: no ray meets the terrain above this height
  double low_m = 0.0;    // [m] L: the terrain in the box is at or above this height
  int level = 0;         // hierarchy level to start the walks at
  double x0_m = 0.0;     // [m] the box holding every ray's path from Z down to L
  double y0_m = 0.0;
  double x1_m = 0.0;
  double y1_m = 0.0;
};

// A plane fitted (least squares on the nodes) to the terrain under a bundle bound's box, how far
// the surface strays from it there, and the range of the surface gradient there.
struct FootprintPlane {
  bool valid = false;  // false: no bound, or the box spans more than 63 cells on a side
  double x_c_m = 0.0;  // [m] the plane is z = z_c + slope_x (x - x_c) + slope_y (y - y_c)
  double y_c_m = 0.0;
  double z_c_m = 0.0;
  double slope_x = 0.0;      // [m/m]
  double slope_y = 0.0;      // [m/m]
  double deviation_m = 0.0;  // [m] max |surface - plane| over every cell meeting the box (exact:
                             // surface minus plane is bilinear per cell, extreme at its nodes)
  double grad_x_lo = 0.0;    // [m/m] bounds of dh/dx and dh/dy of the surface over those cells
  double grad_x_hi = 0.0;
  double grad_y_lo = 0.0;
  double grad_y_hi = 0.0;
};

class HeightfieldTracer {
 public:
  // Throws std::invalid_argument when the source is null or reports a cell size, tile size or
  // extent outside their allowed ranges (cell_m > 0, tile_cells in [1, 65536], min <= max), or
  // limits.max_bytes is 0.
  explicit HeightfieldTracer(std::shared_ptr<const terrain::HeightSource> source,
                             SurfaceModel model = SurfaceModel::kBilinear,
                             TracerLimits limits = TracerLimits{});
  ~HeightfieldTracer();
  HeightfieldTracer(const HeightfieldTracer&) = delete;
  HeightfieldTracer& operator=(const HeightfieldTracer&) = delete;

  // Accelerated trace. Throws std::invalid_argument when the direction is not a finite unit
  // vector (|1 - |b|| <= 1e-6) or the origin is not finite or max_range_m is negative or NaN.
  [[nodiscard]] RayHit trace(const Ray& ray) const { return trace(ray, TraceHint{}); }
  // The same with a start hint: the caller guarantees that the ray meets no surface before
  // hint.t_start [m] (e.g. from height_bounds over the box its path crosses); the walk then starts
  // there, in blocks of level hint.start_level (any level is correct; a low one suits rays that
  // start just above the surface). A wrong guarantee can only lose hits before t_start.
  struct TraceHint {
    double t_start = 0.0;  // [m]
    int start_level = 64;  // clamped to the tile's top level
  };
  [[nodiscard]] RayHit trace(const Ray& ray, const TraceHint& hint) const;
  // The shared bound of rays from `origin_m` along unit `directions` (all must descend, b_z < 0,
  // or the bound is invalid). Throws like trace() on a non-finite origin or non-unit direction.
  [[nodiscard]] BundleBound bound_bundle(const Eigen::Vector3d& origin_m,
                                         std::span<const Eigen::Vector3d> directions) const;
  // The bound of some of the rays `within` was made for (bound_bundle() of several origins, e.g.
  // a group of consecutive pulses), from one of its origins: the march starts from within's
  // heights, which hold for these rays too, instead of the map's, and takes fewer steps. The
  // caller guarantees the rays are among within's; a wrong guarantee can only lose hits. A
  // `within` without a top (has_top false, e.g. BundleBound{}) gives bound_bundle(origin_m,
  // directions).
  [[nodiscard]] BundleBound bound_bundle(const Eigen::Vector3d& origin_m,
                                         std::span<const Eigen::Vector3d> directions,
                                         const BundleBound& within) const;
  // The same heights as `within` (valid) for some of its rays from one of its origins, with the
  // box of these rays' paths alone between them: no march, so no hierarchy query. The caller
  // guarantees the rays are among within's (their paths between its heights then lie in its box,
  // so both heights hold for them); a wrong guarantee can only lose hits. Invalid where within
  // is, for upward rays, or for an origin below within's top. Throws like bound_bundle().
  [[nodiscard]] BundleBound narrow_bound(const Eigen::Vector3d& origin_m,
                                         std::span<const Eigen::Vector3d> directions,
                                         const BundleBound& within) const;
  // Traces every ray from `origin_m` along `directions` up to max_range_m into hits (same size),
  // using `bound` from bound_bundle() on the same origin and a superset of the directions (an
  // invalid bound traces each ray alone). Each hit is the one trace() finds. Throws like trace().
  void trace_bundle(const Eigen::Vector3d& origin_m, std::span<const Eigen::Vector3d> directions,
                    double max_range_m, const BundleBound& bound, std::span<RayHit> hits) const;
  // The same for rays from several origins, one per direction (e.g. the beams of consecutive
  // pulses of a scan, each from the sensor's position at its own time): one bound for them all,
  // then each ray traced from its own origin. Throws std::invalid_argument when the sizes differ,
  // and like trace() on a non-finite origin or non-unit direction.
  [[nodiscard]] BundleBound bound_bundle(std::span<const Eigen::Vector3d> origins_m,
                                         std::span<const Eigen::Vector3d> directions) const;
  void trace_bundle(std::span<const Eigen::Vector3d> origins_m,
                    std::span<const Eigen::Vector3d> directions, double max_range_m,
                    const BundleBound& bound, std::span<RayHit> hits) const;
  // Several bundles at once, each with its own bound (e.g. consecutive pulses of a scan, each
  // bounded on its own): ray k from origins_m[k] is bundle k / (directions.size() /
  // bounds.size())'s and takes bounds[that]. Each hit is the one trace_bundle finds with that
  // bound; the rays share the vector kernel's calls (fuller lanes). Throws std::invalid_argument
  // when the sizes do not match (one origin and one hit per ray, a whole number of rays per
  // bound), and like trace() on a non-finite origin or non-unit direction.
  void trace_bundles(std::span<const Eigen::Vector3d> origins_m,
                     std::span<const Eigen::Vector3d> directions,
                     std::span<const BundleBound> bounds, double max_range_m,
                     std::span<RayHit> hits) const;
  // The least-squares plane and its deviation over the cells meeting bound's box.
  [[nodiscard]] FootprintPlane footprint_plane(const BundleBound& bound) const;
  // The same for a given plane through anchor_m with slopes (dz/dx, dz/dy) [m/m], in one pass
  // over the nodes; invalid as soon as the deviation passes max_deviation_m [m] (a cheap
  // rejection for the adaptive bundle, which anchors the plane at the beam axis' hit).
  [[nodiscard]] FootprintPlane footprint_plane(const BundleBound& bound,
                                               const Eigen::Vector3d& anchor_m, double slope_x,
                                               double slope_y, double max_deviation_m) const;
  // The paper's slab-clipped cell march, for tests: same result, no hierarchy.
  [[nodiscard]] RayHit trace_reference(const Ray& ray) const;

  // Surface height at (x, y) [m]; NaN outside the map.
  [[nodiscard]] double height_at(double x_m, double y_m) const;
  // Conservative min/max of the surface over [x0, x1] x [y0, y1] [m], from the hierarchy: exact
  // node bounds over a cover of at most a few blocks per tile.
  [[nodiscard]] HeightBounds height_bounds(double x0_m, double y0_m, double x1_m,
                                           double y1_m) const;

  // Hint to the memory system that rays are about to land in [x0, x1] x [y0, y1]: prefetches the
  // node rows there (of tiles already prepared). Changes no result; it overlaps the cache misses
  // of a beam bundle's rays instead of taking them one after another.
  void prefetch(double x0_m, double y0_m, double x1_m, double y1_m) const;

  [[nodiscard]] SurfaceModel surface_model() const { return model_; }
  [[nodiscard]] const terrain::HeightSource& source() const { return *source_; }
  // Tiles prepared and held now, and the bytes their hierarchies take.
  [[nodiscard]] std::size_t tiles_prepared() const;
  [[nodiscard]] std::size_t hierarchy_bytes() const;
  // Bytes held for prepared tiles now (node heights kept alive plus hierarchies), including
  // dropped tiles not yet freed because a call was in flight; tiles built and dropped so far.
  [[nodiscard]] std::size_t held_bytes() const;
  [[nodiscard]] std::size_t tiles_built() const;
  [[nodiscard]] std::size_t tiles_evicted() const;
  [[nodiscard]] const TracerLimits& limits() const { return limits_; }
  // True when trace_bundle uses a vector kernel (limits().vector_bundles and the CPU has AVX2
  // and FMA); which one (never kWidest), and its lanes (0 for kNone).
  [[nodiscard]] bool vector_bundles_active() const { return vector_lanes_ > 0; }
  [[nodiscard]] VectorKernel vector_kernel() const { return vector_kernel_; }
  [[nodiscard]] int vector_lanes() const { return vector_lanes_; }

  struct PreparedTile;

 private:
  struct Clip {
    double t0 = 0.0;
    double t1 = 0.0;
    bool entered_from_side = false;  // t0 is where the ray crosses the map's side boundary
    int side_axis = 0;               // 0: x, 1: y (valid when entered_from_side)
  };
  [[nodiscard]] bool clip(const Ray& ray, Clip& out) const;
  [[nodiscard]] RayHit walk(const Ray& ray, const Clip& c, int first_level) const;
  struct PlaneAnchor {
    Eigen::Vector3d point_m;
    double slope_x;
    double slope_y;
    double max_deviation_m;
  };
  [[nodiscard]] FootprintPlane footprint_plane_impl(const BundleBound& bound,
                                                    const PlaneAnchor* anchor) const;
  // The bundle calls with ray k's origin at origins[k * origin_stride] (stride 0: one origin).
  [[nodiscard]] BundleBound bound_bundle_impl(const Eigen::Vector3d* origins,
                                              std::size_t origin_stride,
                                              std::span<const Eigen::Vector3d> directions,
                                              const BundleBound* within) const;
  void trace_bundle_impl(const Eigen::Vector3d* origins, std::size_t origin_stride,
                         std::span<const Eigen::Vector3d> directions, double max_range_m,
                         const BundleBound& bound, std::span<RayHit> hits) const;
  // The rays of trace_bundle_impl and trace_bundles past their checks and shortcuts: ray k with
  // bounds[k / rays_per_bound], the vector kernel's lanes filled across the bounds.
  void trace_rays_bounded(const Eigen::Vector3d* origins, std::size_t origin_stride,
                          std::span<const Eigen::Vector3d> directions, double max_range_m,
                          std::span<const BundleBound> bounds, std::size_t rays_per_bound,
                          std::span<RayHit> hits) const;
  // clip() and walk() of the whole ray from where it enters the slab (no shared bound).
  [[nodiscard]] RayHit walk_whole(const Ray& ray) const;
  // The vector kernel's view of the surface and the tiles' layout.
  [[nodiscard]] detail::WalkFrame kernel_frame() const;
  // True when one of the origins (runs of equal ones looked at once) is on or below the surface.
  [[nodiscard]] bool any_origin_below(std::span<const Eigen::Vector3d> origins) const;
  // The tile every piece under `bound` lies in, when its relief is a few cells deep; else null.
  [[nodiscard]] const PreparedTile* bound_tile(const BundleBound& bound) const;
  // trace_bundle's rays (ray k takes bounds[k / rays_per_bound]) when every piece lies in `tile`
  // and no origin is on or below the surface: the vector kernel finds the pieces itself.
  void trace_bundle_in_tile(const Eigen::Vector3d* origins, std::size_t origin_stride,
                            std::span<const Eigen::Vector3d> directions, double max_range_m,
                            std::span<const BundleBound> bounds, std::size_t rays_per_bound,
                            const PreparedTile& tile, std::span<RayHit> hits) const;
  [[nodiscard]] RayHit walk_cells(const Ray& ray, const PreparedTile& tile, double t0, double t1,
                                  bool& left_tile) const;
  // A bundle ray's piece [t0, t1] inside `bound` (the scalar path of trace_bundle).
  [[nodiscard]] RayHit trace_piece(const Ray& ray, const BundleBound& bound,
                                   const PreparedTile* local, double t0, double t1) const;
  [[nodiscard]] HeightBounds height_bounds_impl(double x0_m, double y0_m, double x1_m, double y1_m,
                                                int blocks_per_span) const;
  // Counts a public call in flight, so dropped tiles are freed only when none is.
  class CallGuard;
  void evict_locked(const PreparedTile* keep) const;
  void free_retired() const;
  [[nodiscard]] const PreparedTile& prepared(int tx, int ty) const;
  [[nodiscard]] RayHit finish_hit(const Ray& ray, const Clip& c, const PreparedTile& tile, int ci,
                                  int cj, double t) const;
  [[nodiscard]] bool origin_below_surface(const Ray& ray, RayHit& out) const;
  void validate(const Ray& ray) const;

  std::shared_ptr<const terrain::HeightSource> source_;
  SurfaceModel model_;
  double cell_m_;
  double inv_cell_m_;
  double inv_tile_m_;
  int tile_cells_;
  terrain::TileIndex tile_min_;
  terrain::TileIndex tile_max_;
  int tiles_x_;
  int tiles_y_;
  double z_min_m_;
  double z_max_m_;
  double map_x0_m_, map_x1_m_, map_y0_m_, map_y1_m_;

  TracerLimits limits_;
  VectorKernel vector_kernel_ = VectorKernel::kNone;
  int vector_lanes_ = 0;
  int kernel_block_dim_ = 0;  // the kernel's blocks per tile side (WalkFrame::block_dim); 0: none
  mutable std::mutex build_mutex_;
  mutable std::vector<std::unique_ptr<PreparedTile>> owned_;    // live tiles
  mutable std::vector<std::unique_ptr<PreparedTile>> retired_;  // dropped, maybe still in use
  std::unique_ptr<std::atomic<const PreparedTile*>[]> slots_;
  mutable std::atomic<std::size_t> hierarchy_bytes_{0};
  mutable std::atomic<std::size_t> held_bytes_{0};
  mutable std::atomic<std::size_t> retired_count_{0};
  mutable std::atomic<std::size_t> in_flight_{0};
  mutable std::atomic<std::uint64_t> epoch_{0};  // tiles built so far: the LRU clock
  mutable std::size_t tiles_built_ = 0;
  mutable std::size_t tiles_evicted_ = 0;
};

}  // namespace lidar_hil::lidar
