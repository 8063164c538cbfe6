// The four- and eight-lane builds of the vector cell walk (cell_walk_kernel.hpp): AVX2 and FMA.
// Compiled with -mavx2 -mfma (CMakeLists.txt); called only where the CPU has both.
#include <immintrin.h>

#include "emulator/lidar/cell_walk_simd.hpp"

namespace lidar_hil::lidar::detail {
namespace {

struct Avx2 {
  static constexpr int kW = 4;
  using V = __m256d;
  using M = __m256d;  // all-ones lanes
  static V set1(double x) { return _mm256_set1_pd(x); }
  static V zero() { return _mm256_setzero_pd(); }
  static V load(const double* p) { return _mm256_loadu_pd(p); }
  static V load_strided(const double* p, int step, int count) {
    // Built in registers: four scalar stores read back as one vector would stall forwarding.
    const auto at = [&](int k) { return k < count ? p[static_cast<long>(k) * step] : 0.0; };
    return _mm256_set_pd(at(3), at(2), at(1), at(0));
  }
  static void store(double* p, V v) { _mm256_storeu_pd(p, v); }
  static V add(V a, V b) { return _mm256_add_pd(a, b); }
  static V sub(V a, V b) { return _mm256_sub_pd(a, b); }
  static V mul(V a, V b) { return _mm256_mul_pd(a, b); }
  static V div(V a, V b) { return _mm256_div_pd(a, b); }
  static V sqrt(V a) { return _mm256_sqrt_pd(a); }
  static V min(V a, V b) { return _mm256_min_pd(a, b); }
  static V max(V a, V b) { return _mm256_max_pd(a, b); }
  static V floor(V a) { return _mm256_floor_pd(a); }
  static V ceil(V a) { return _mm256_ceil_pd(a); }
  static V neg(V a) { return _mm256_xor_pd(a, _mm256_set1_pd(-0.0)); }
  static V with_sign_of(V m, V s) {
    return _mm256_or_pd(m, _mm256_and_pd(s, _mm256_set1_pd(-0.0)));
  }
  static M lt(V a, V b) { return _mm256_cmp_pd(a, b, _CMP_LT_OQ); }
  static M le(V a, V b) { return _mm256_cmp_pd(a, b, _CMP_LE_OQ); }
  static M gt(V a, V b) { return _mm256_cmp_pd(a, b, _CMP_GT_OQ); }
  static M ge(V a, V b) { return _mm256_cmp_pd(a, b, _CMP_GE_OQ); }
  static M eq(V a, V b) { return _mm256_cmp_pd(a, b, _CMP_EQ_OQ); }
  static M ngt(V a, V b) { return _mm256_cmp_pd(a, b, _CMP_NGT_UQ); }
  static M mand(M a, M b) { return _mm256_and_pd(a, b); }
  static M mor(M a, M b) { return _mm256_or_pd(a, b); }
  static M mandnot(M a, M b) { return _mm256_andnot_pd(b, a); }
  static unsigned bits(M m) { return static_cast<unsigned>(_mm256_movemask_pd(m)); }
  static M lanes(unsigned b) {
    return _mm256_castsi256_pd(_mm256_set_epi64x(
        -static_cast<long long>(b >> 3U & 1U), -static_cast<long long>(b >> 2U & 1U),
        -static_cast<long long>(b >> 1U & 1U), -static_cast<long long>(b & 1U)));
  }
  static V select(M m, V a, V b) { return _mm256_blendv_pd(b, a, m); }
  static M mselect(M m, M a, M b) { return _mm256_blendv_pd(b, a, m); }
  // Each lane's four corners as one float quadruple (two 8-byte row loads), then a transpose:
  // one vector per corner. Idle lanes read the first active lane's cell.
  struct Cells {
    const float* h[4];      // each lane's tile
    const float* block[4];  // its block maxima
    unsigned long stride;
    unsigned long block_dim;
    Cells(const WalkFrame& f, const PieceLanes& in, int first = 0)
        : h{in.h[first], in.h[first + 1], in.h[first + 2], in.h[first + 3]},
          block{in.block_max[first], in.block_max[first + 1], in.block_max[first + 2],
                in.block_max[first + 3]},
          stride(static_cast<unsigned long>(f.stride)),
          block_dim(static_cast<unsigned long>(f.block_dim)) {}
    Cells(const WalkFrame& f, const float* tile, const float* block_max)
        : h{tile, tile, tile, tile},
          block{block_max, block_max, block_max, block_max},
          stride(static_cast<unsigned long>(f.stride)),
          block_dim(static_cast<unsigned long>(f.block_dim)) {}
    V block_max(V bi, V bj, unsigned active) const {
      alignas(32) double bid[4];
      alignas(32) double bjd[4];
      _mm256_store_pd(bid, bi);
      _mm256_store_pd(bjd, bj);
      const auto at = [&](int k) {
        return (active >> static_cast<unsigned>(k) & 1U) != 0
                   ? static_cast<double>(block[k][static_cast<unsigned long>(bjd[k]) * block_dim +
                                                  static_cast<unsigned long>(bid[k])])
                   : 0.0;
      };
      return _mm256_set_pd(at(3), at(2), at(1), at(0));
    }
    void corners(V ci, V cj, unsigned active, V& h00, V& h10, V& h01, V& h11) const {
      alignas(32) double cid[4];
      alignas(32) double cjd[4];
      _mm256_store_pd(cid, ci);
      _mm256_store_pd(cjd, cj);
      const int any = __builtin_ctz(active);
      __m128 quad[4];
      for (int k = 0; k < 4; ++k) {
        const int lane = (active >> static_cast<unsigned>(k) & 1U) != 0 ? k : any;
        const float* row0 = h[lane] + static_cast<unsigned long>(cjd[lane]) * stride +
                            static_cast<unsigned long>(cid[lane]);
        const __m128 r0 = _mm_castsi128_ps(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(row0)));
        quad[k] = _mm_loadh_pi(r0, reinterpret_cast<const __m64*>(row0 + stride));
      }
      _MM_TRANSPOSE4_PS(quad[0], quad[1], quad[2], quad[3]);
      h00 = _mm256_cvtps_pd(quad[0]);
      h10 = _mm256_cvtps_pd(quad[1]);
      h01 = _mm256_cvtps_pd(quad[2]);
      h11 = _mm256_cvtps_pd(quad[3]);
    }
  };
};

}  // namespace

void cell_walk_avx2(const WalkFrame& frame, const PieceLanes& in, PieceHits& out) {
  cell_walk<Avx2>(frame, in, out);
  _mm256_zeroupper();  // see cell_walk_kernel.hpp
}

void cell_walk_avx2_x2(const WalkFrame& frame, const PieceLanes& in, PieceHits& out) {
  cell_walk<Twice<Avx2>>(frame, in, out);
  _mm256_zeroupper();  // see cell_walk_kernel.hpp
}

void cell_walk_avx2(const WalkFrame& frame, const BoundedLanes& in, PieceHits& out) {
  cell_walk_bounded<Avx2>(frame, in, out);
  _mm256_zeroupper();  // see cell_walk_kernel.hpp
}

void cell_walk_avx2_x2(const WalkFrame& frame, const BoundedLanes& in, PieceHits& out) {
  cell_walk_bounded<Twice<Avx2>>(frame, in, out);
  _mm256_zeroupper();  // see cell_walk_kernel.hpp
}

std::uint64_t range_ranks_avx2(const double* r, int count, int padded, std::uint8_t* rank) {
  // Eight ranks at a time in two vectors, each range r[j] against all eight (padding +inf is
  // below nothing, so j stops at count): a true compare is all ones (-1).
  for (int i = 0; i < padded; i += 8) {
    const __m256d ri_a = _mm256_loadu_pd(r + i);
    const __m256d ri_b = _mm256_loadu_pd(r + i + 4);
    __m256i below_a = _mm256_setzero_si256();
    __m256i below_b = _mm256_setzero_si256();
    for (int j = 0; j < count; ++j) {
      const __m256d rj = _mm256_broadcast_sd(r + j);
      below_a = _mm256_sub_epi64(below_a, _mm256_castpd_si256(_mm256_cmp_pd(rj, ri_a, _CMP_LT_OQ)));
      below_b = _mm256_sub_epi64(below_b, _mm256_castpd_si256(_mm256_cmp_pd(rj, ri_b, _CMP_LT_OQ)));
    }
    alignas(32) long long counts[8];
    _mm256_store_si256(reinterpret_cast<__m256i*>(counts), below_a);
    _mm256_store_si256(reinterpret_cast<__m256i*>(counts + 4), below_b);
    for (int k = 0; k < 8; ++k) {
      rank[i + k] = static_cast<std::uint8_t>(counts[k]);
    }
  }
  _mm256_zeroupper();  // see cell_walk_kernel.hpp
  std::uint64_t placed = 0;
  for (int i = 0; i < count; ++i) {
    placed |= std::uint64_t{1} << rank[i];
  }
  return placed;
}

}  // namespace lidar_hil::lidar::detail
