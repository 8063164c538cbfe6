#pragma once
// The vector cell walk of HeightfieldTracer::trace_bundle (internal to emulator/lidar).
//
// walk_cells() plus finish_hit() on either surface, several rays of one bundle at once: each
// lane's piece [t0, t1] is walked cell by cell (at most kMaxVectorCells steps) from its entry
// cell at t0; a cell the ray stays above at the cell's exit (the ray is lowest there) is skipped,
// otherwise the cell's intersection (the scalar formulas of patch_intersection.hpp, lane by lane)
// gives the first s in [0, segment], or s = 0 when the segment starts on or below the surface.
// A lane with a long piece walks the blocks of kBlockCells x kBlockCells cells instead while it
// passes above their maxima (the same test on a block), enters a block it comes down into where
// it reaches the block's maximum (nothing in the block is higher), walks that block's cells, and
// goes back to blocks when it steps into the next block. The hits are those of the cell walk, to
// rounding (a lane entering a block takes the cell at its entry point, not the cell the walk
// stepped to: they differ only where the ray passes through a corner).
// A lane is resolved only by such a hit; any other outcome (more cells, the piece leaving the
// tile or ending without a hit, a bilinear closed form outside its bracket where the scalar code
// bisects) is left to the scalar path, which goes on from PieceHits::t_resume: the end of the
// last cell or block walked clear (more cells, leaving the tile), or the start of the cell or
// block it could not settle. Each lane works in its own tile's frame (PieceLanes::h, block_max,
// x0_m, y0_m; all tiles n cells a side, row stride `stride`).
//
// One kernel (cell_walk_simd.hpp) in four builds: AVX2/FMA with one or two vectors of four lanes,
// AVX-512 (F, VL, DQ) with one or two of eight; each instruction set in its own translation unit
// compiled for it, chosen at run time from the CPU (cpu_has_avx2_fma, cpu_has_avx512). All run the
// same operations in the same order, lane by lane; they agree with the scalar path to rounding (the
// kernels fuse multiply-adds). This header holds plain structs only, so that nothing inline is
// compiled with different instruction sets in different translation units. Each entry point ends
// with vzeroupper, by hand: GCC 12 leaves it out of some of them, and the baseline (SSE) code that
// runs next then pays for the dirty upper register halves on every instruction (measured here:
// the scan's scalar parts two to three times slower).

#include <cstdint>

namespace lidar_hil::lidar::detail {

constexpr int kMaxLanes = 16;
constexpr int kMaxVectorCells = 16;  // iterations of a call (cells or blocks per lane)
// Lanes whose piece crosses at least kMinBlockWalkCells cells walk the blocks of hierarchy level
// kBlockLevel (kBlockCells x kBlockCells cells, maxima in PieceLanes::block_max) where they pass
// above a block's maximum, and its cells where they do not.
constexpr int kBlockLevel = 2;
constexpr int kBlockCells = 1 << kBlockLevel;
constexpr double kMinBlockWalkCells = 4.0;

// The rays of one call (lanes 0 .. count - 1), each with its origin and its piece [t0, t1].
// Lanes past count are loaded but their results unused.
struct PieceLanes {
  double ax[kMaxLanes];  // [m] origin
  double ay[kMaxLanes];
  double az[kMaxLanes];
  double bx[kMaxLanes];
  double by[kMaxLanes];
  double bz[kMaxLanes];
  double t0[kMaxLanes];
  double t1[kMaxLanes];
  const float* h[kMaxLanes];          // each lane's tile: node heights,
  const float* block_max[kMaxLanes];  // its level-kBlockLevel maxima (WalkFrame::block_dim),
  double x0_m[kMaxLanes];             // [m] and its corner
  double y0_m[kMaxLanes];
  int count = 0;
};

// A call whose pieces all come from one bundle bound in one tile (trace_bundle's common case):
// the rays straight from the caller's arrays, each lane's piece [t0, t1] computed as
// trace_bundle does (from t(top_m), not before the origin, to t(low_m) + a margin, within
// max_range_m).
struct BoundedLanes {
  const double* origins = nullptr;  // [m] ray k's origin: xyz at origins + 3 k origin_step
  int origin_step = 0;              // 0: one origin for every ray, 1: one each
  const double* dirs = nullptr;     // ray k's unit direction: xyz at dirs + 3 k
  int count = 0;
  const double* top_m = nullptr;     // [m] ray k's bound's Z and L at top_m[k bound_step] and
  const double* low_m = nullptr;     // low_m[k bound_step]
  int bound_step = 0;                // 0: one bound for every ray, 1: one each
  double max_range_m = 0.0;          // [m]
  double slab_margin_m = 0.0;        // [m] past t(L)
  const float* h = nullptr;          // the tile: node heights,
  const float* block_max = nullptr;  // its level-kBlockLevel maxima (WalkFrame::block_dim),
  double x0_m = 0.0;                 // [m] and its corner
  double y0_m = 0.0;
};

// Written by the kernel, each call (no initialisation: it runs per few rays).
struct PieceHits {
  double t[kMaxLanes];  // [m] range
  double px[kMaxLanes];
  double py[kMaxLanes];
  double pz[kMaxLanes];
  double nx[kMaxLanes];
  double ny[kMaxLanes];
  double nz[kMaxLanes];
  unsigned resolved;  // bit k: lane k's hit is in t, p, n
  // [m] for a lane not resolved: the ray meets no surface before this (the cells before it were
  // walked), so the scalar path goes on from here.
  double t_resume[kMaxLanes];
  // Bounded calls only: each lane's piece, and the lanes not walked: rays not descending
  // (b_z >= 0: the caller traces them alone) and pieces starting past max_range_m (misses).
  double t0[kMaxLanes];
  double t1[kMaxLanes];
  unsigned upward;
  unsigned beyond;
};

// The surface and the tiles' layout.
struct WalkFrame {
  bool triangulated = false;
  int stride = 0;         // nodes per tile row
  int n = 0;              // cells per tile side
  double inv_cell = 0.0;  // [1/m]
  int block_dim = 0;      // blocks per tile side at kBlockLevel; 0: walk cells only
};

// Defined where LIDAR_HIL_HAVE_VECTOR_KERNELS is (x86-64, GCC or Clang); call only when the
// matching cpu_has_* is true. Lanes taken: cell_walk_avx2 4, cell_walk_avx2_x2 8 (two vectors
// of four), cell_walk_avx512 8, cell_walk_avx512_x2 16 (two of eight).
bool cpu_has_avx2_fma();
bool cpu_has_avx512();
void cell_walk_avx2(const WalkFrame& frame, const PieceLanes& in, PieceHits& out);
void cell_walk_avx2_x2(const WalkFrame& frame, const PieceLanes& in, PieceHits& out);
void cell_walk_avx512(const WalkFrame& frame, const PieceLanes& in, PieceHits& out);
void cell_walk_avx512_x2(const WalkFrame& frame, const PieceLanes& in, PieceHits& out);
// The same on BoundedLanes (overloads).
void cell_walk_avx2(const WalkFrame& frame, const BoundedLanes& in, PieceHits& out);
void cell_walk_avx2_x2(const WalkFrame& frame, const BoundedLanes& in, PieceHits& out);
void cell_walk_avx512(const WalkFrame& frame, const BoundedLanes& in, PieceHits& out);
void cell_walk_avx512_x2(const WalkFrame& frame, const BoundedLanes& in, PieceHits& out);

// ScanningLidar's sort of a pulse's returns (scanning_lidar.cpp, range_ranks), in the same
// translation units: rank[i] = #{j < padded : r[j] < r[i]} (ordered compares: a NaN is below
// nothing and nothing is below it) for i < count, r[] holding `padded` values (a multiple of 8,
// the ranges then +inf; rank[] has room for `padded`, the entries past count unspecified);
// returns the mask of ranks taken (bit rank[i] for every i < count), so that count distinct
// ranges give its count lowest bits. Counts <= 64. The same integers as a plain count, eight
// ranks at a time.
std::uint64_t range_ranks_avx2(const double* r, int count, int padded, std::uint8_t* rank);
std::uint64_t range_ranks_avx512(const double* r, int count, int padded, std::uint8_t* rank);

}  // namespace lidar_hil::lidar::detail
