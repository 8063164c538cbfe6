// The eight- and sixteen-lane builds of the vector cell walk (cell_walk_kernel.hpp): AVX-512 F,
// VL and DQ.
// Compiled with -mavx512f -mavx512vl -mavx512dq -mavx2 -mfma (CMakeLists.txt); called only where
// the CPU has them.
#if defined(__GNUC__) && !defined(__clang__)
// GCC 12's avx512fintrin.h builds many intrinsics on _mm512_undefined_*() and then warns that
// the undefined value is used (a known false positive of its headers, seen as soon as they
// inline); nothing here reads an uninitialised value.
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
#include <immintrin.h>

#include "emulator/lidar/cell_walk_simd.hpp"

namespace lidar_hil::lidar::detail {
namespace {

struct Avx512 {
  static constexpr int kW = 8;
  using V = __m512d;
  using M = __mmask8;  // bit k: lane k
  static V set1(double x) { return _mm512_set1_pd(x); }
  static V zero() { return _mm512_setzero_pd(); }
  static V load(const double* p) { return _mm512_loadu_pd(p); }
  static V load_strided(const double* p, int step, int count) {
    if (step == 0) {
      return count > 0 ? _mm512_set1_pd(*p) : _mm512_setzero_pd();
    }
    const __m512i index =
        _mm512_mullo_epi64(_mm512_set_epi64(7, 6, 5, 4, 3, 2, 1, 0), _mm512_set1_epi64(step));
    const auto m = static_cast<__mmask8>((1U << static_cast<unsigned>(count)) - 1U);
    return _mm512_mask_i64gather_pd(_mm512_setzero_pd(), m, index, p, 8);
  }
  static void store(double* p, V v) { _mm512_storeu_pd(p, v); }
  static V add(V a, V b) { return _mm512_add_pd(a, b); }
  static V sub(V a, V b) { return _mm512_sub_pd(a, b); }
  static V mul(V a, V b) { return _mm512_mul_pd(a, b); }
  static V div(V a, V b) { return _mm512_div_pd(a, b); }
  static V sqrt(V a) { return _mm512_sqrt_pd(a); }
  static V min(V a, V b) { return _mm512_min_pd(a, b); }
  static V max(V a, V b) { return _mm512_max_pd(a, b); }
  static V floor(V a) { return _mm512_roundscale_pd(a, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC); }
  static V ceil(V a) { return _mm512_roundscale_pd(a, _MM_FROUND_TO_POS_INF | _MM_FROUND_NO_EXC); }
  static V neg(V a) { return _mm512_xor_pd(a, _mm512_set1_pd(-0.0)); }
  static V with_sign_of(V m, V s) {
    return _mm512_or_pd(m, _mm512_and_pd(s, _mm512_set1_pd(-0.0)));
  }
  static M lt(V a, V b) { return _mm512_cmp_pd_mask(a, b, _CMP_LT_OQ); }
  static M le(V a, V b) { return _mm512_cmp_pd_mask(a, b, _CMP_LE_OQ); }
  static M gt(V a, V b) { return _mm512_cmp_pd_mask(a, b, _CMP_GT_OQ); }
  static M ge(V a, V b) { return _mm512_cmp_pd_mask(a, b, _CMP_GE_OQ); }
  static M eq(V a, V b) { return _mm512_cmp_pd_mask(a, b, _CMP_EQ_OQ); }
  static M ngt(V a, V b) { return _mm512_cmp_pd_mask(a, b, _CMP_NGT_UQ); }
  static M mand(M a, M b) { return static_cast<M>(a & b); }
  static M mor(M a, M b) { return static_cast<M>(a | b); }
  static M mandnot(M a, M b) { return static_cast<M>(a & ~b); }
  static unsigned bits(M m) { return m; }
  static M lanes(unsigned b) { return static_cast<M>(b); }
  static V select(M m, V a, V b) { return _mm512_mask_blend_pd(m, b, a); }
  static M mselect(M m, M a, M b) { return static_cast<M>((m & a) | (~m & b)); }
  // Each active lane's two node rows of its cell, one 8-byte float pair each, by two masked
  // gathers at the lanes' own tiles (byte offsets from lane 0's); then the pairs split into
  // their low (node i) and high (node i + 1) floats. Idle lanes load nothing (zeros).
  struct Cells {
    const char* base;
    __m512i tile_offset;  // [bytes] each lane's tile from lane 0's
    __m512d stride;
    __m512i row_bytes;
    const char* block_base;  // the same for the block maxima
    __m512i block_offset;
    __m512d block_dim;
    Cells(const WalkFrame& f, const PieceLanes& in, int first = 0)
        : base(reinterpret_cast<const char*>(in.h[0])),
          stride(_mm512_set1_pd(f.stride)),
          row_bytes(_mm512_set1_epi64(4LL * f.stride)),
          block_base(reinterpret_cast<const char*>(in.block_max[0])),
          block_dim(_mm512_set1_pd(f.block_dim)) {
      alignas(64) long long off[8];
      alignas(64) long long block_off[8];
      for (int k = 0; k < 8; ++k) {
        const int lane = first + k;
        // As integers: the tiles are separate allocations (the gather adds the offset back).
        const bool used = lane < in.count;
        off[k] = used ? offset(in.h[lane], in.h[0]) : 0;
        block_off[k] = used && f.block_dim > 0 ? offset(in.block_max[lane], in.block_max[0]) : 0;
      }
      tile_offset = _mm512_load_si512(off);
      block_offset = _mm512_load_si512(block_off);
    }
    Cells(const WalkFrame& f, const float* tile, const float* block_max)
        : base(reinterpret_cast<const char*>(tile)),
          tile_offset(_mm512_setzero_si512()),
          stride(_mm512_set1_pd(f.stride)),
          row_bytes(_mm512_set1_epi64(4LL * f.stride)),
          block_base(reinterpret_cast<const char*>(block_max)),
          block_offset(_mm512_setzero_si512()),
          block_dim(_mm512_set1_pd(f.block_dim)) {}
    static long long offset(const float* p, const float* from) {
      return static_cast<long long>(reinterpret_cast<__UINTPTR_TYPE__>(p) -
                                    reinterpret_cast<__UINTPTR_TYPE__>(from));
    }
    V block_max(V bi, V bj, unsigned active) const {
      const __m512i k = _mm512_cvttpd_epi64(_mm512_fmadd_pd(bj, block_dim, bi));
      const __m512i at = _mm512_add_epi64(_mm512_slli_epi64(k, 2), block_offset);
      return _mm512_cvtps_pd(_mm512_mask_i64gather_ps(
          _mm256_setzero_ps(), static_cast<__mmask8>(active), at, block_base, 1));
    }
    void corners(V ci, V cj, unsigned active, V& h00, V& h10, V& h01, V& h11) const {
      const __m512i node = _mm512_cvttpd_epi64(_mm512_fmadd_pd(cj, stride, ci));
      const __m512i row0 = _mm512_add_epi64(_mm512_slli_epi64(node, 2), tile_offset);
      const __m512i row1 = _mm512_add_epi64(row0, row_bytes);
      const auto m = static_cast<__mmask8>(active);
      const __m512i zero = _mm512_setzero_si512();
      const __m512i g0 = _mm512_mask_i64gather_epi64(zero, m, row0, base, 1);
      const __m512i g1 = _mm512_mask_i64gather_epi64(zero, m, row1, base, 1);
      h00 = _mm512_cvtps_pd(_mm256_castsi256_ps(_mm512_cvtepi64_epi32(g0)));
      h10 = _mm512_cvtps_pd(_mm256_castsi256_ps(_mm512_cvtepi64_epi32(_mm512_srli_epi64(g0, 32))));
      h01 = _mm512_cvtps_pd(_mm256_castsi256_ps(_mm512_cvtepi64_epi32(g1)));
      h11 = _mm512_cvtps_pd(_mm256_castsi256_ps(_mm512_cvtepi64_epi32(_mm512_srli_epi64(g1, 32))));
    }
  };
};

}  // namespace

void cell_walk_avx512(const WalkFrame& frame, const PieceLanes& in, PieceHits& out) {
  cell_walk<Avx512>(frame, in, out);
  _mm256_zeroupper();  // see cell_walk_kernel.hpp
}

void cell_walk_avx512_x2(const WalkFrame& frame, const PieceLanes& in, PieceHits& out) {
  cell_walk<Twice<Avx512>>(frame, in, out);
  _mm256_zeroupper();  // see cell_walk_kernel.hpp
}

void cell_walk_avx512(const WalkFrame& frame, const BoundedLanes& in, PieceHits& out) {
  cell_walk_bounded<Avx512>(frame, in, out);
  _mm256_zeroupper();  // see cell_walk_kernel.hpp
}

void cell_walk_avx512_x2(const WalkFrame& frame, const BoundedLanes& in, PieceHits& out) {
  cell_walk_bounded<Twice<Avx512>>(frame, in, out);
  _mm256_zeroupper();  // see cell_walk_kernel.hpp
}

std::uint64_t range_ranks_avx512(const double* r, int count, int padded, std::uint8_t* rank) {
  // Eight ranks at a time, each range r[j] against all eight (padding +inf is below nothing,
  // so j stops at count): no reduction across lanes.
  const __m512i one = _mm512_set1_epi64(1);
  for (int i = 0; i < padded; i += 8) {
    const __m512d ri = _mm512_loadu_pd(r + i);
    __m512i below = _mm512_setzero_si512();
    for (int j = 0; j < count; ++j) {
      const __mmask8 lt = _mm512_cmp_pd_mask(_mm512_set1_pd(r[j]), ri, _CMP_LT_OQ);
      below = _mm512_mask_add_epi64(below, lt, below, one);
    }
    _mm_storel_epi64(reinterpret_cast<__m128i*>(rank + i), _mm512_cvtepi64_epi8(below));
  }
  _mm256_zeroupper();  // see cell_walk_kernel.hpp
  std::uint64_t placed = 0;
  for (int i = 0; i < count; ++i) {
    placed |= std::uint64_t{1} << rank[i];
  }
  return placed;
}

}  // namespace lidar_hil::lidar::detail
