#pragma once
// The vector cell walk (cell_walk_kernel.hpp) written once over an instruction set's vector
// operations S (cell_walk_avx2.cpp, cell_walk_avx512.cpp). Include it only from a translation
// unit compiled for S's instruction set; everything here has internal linkage, and it includes
// no standard header (an inline function of one, compiled here for a wider instruction set, could
// be the copy the linker keeps for every translation unit).
//
// S provides: V (kW doubles) and M (a lane mask); set1, zero, load, store; add, sub, mul, div,
// sqrt, min, max (the second operand where either is NaN, as the SSE family), floor, ceil, neg,
// with_sign_of(m, s) (m >= 0 with the sign of s); the ordered comparisons lt, le, gt, ge, eq and
// the unordered ngt (!(a > b)), each giving M; mand, mor, mandnot (a and not b), bits (lane k to
// bit k) and lanes (the inverse); select(m, a, b) (a where m, else b) for V and mselect for M;
// load_strided(p, step, count) (p[k step] in lanes k < count, zeros above; step 0 broadcasts);
// and Cells, made once a call from (frame, in) (each lane's tile) or (frame, h) (one tile for
// all), whose corners(ci, cj, active, h00, h10, h01, h11) gives the node heights of each active
// lane's cell (ci, cj) in its tile and block_max(bi, bj, active) the maximum of each active lane's
// block (bi, bj) at kBlockLevel (Cells reads WalkFrame::block_dim and the block_max arrays).

#include "emulator/lidar/cell_walk_kernel.hpp"

namespace lidar_hil::lidar::detail {
namespace {

// entry_index(p, dir) in every lane: floor(p) where `forward` (dir >= 0), else ceil(p) - 1.
template <class S>
inline typename S::V entry_cell(typename S::V p, typename S::M forward) {
  return S::select(forward, S::floor(p), S::sub(S::ceil(p), S::set1(1.0)));
}

// 0 <= c < lim in every lane.
template <class S>
inline typename S::M inside(typename S::V c, typename S::V lim) {
  return S::mand(S::ge(c, S::zero()), S::lt(c, lim));
}

template <class S>
inline typename S::V clamp01(typename S::V x) {
  return S::min(S::max(x, S::zero()), S::set1(1.0));
}

// intersect_bilinear() in every lane: s in [0, len] where `hit`; `hand_back` where the scalar
// code bisects (the closed form outside its bracket with f(len) <= 0).
template <class S>
inline void bilinear_cell(typename S::V h00, typename S::V h10, typename S::V h01,
                          typename S::V h11, typename S::V u0, typename S::V v0, typename S::V z0,
                          typename S::V bxs, typename S::V bys, typename S::V bz, typename S::V len,
                          typename S::V& s, typename S::M& hit, typename S::M& hand_back) {
  using V = typename S::V;
  using M = typename S::M;
  const V zero = S::zero();
  const V one = S::set1(1.0);
  const V ex = S::sub(h10, h00);
  const V ey = S::sub(h01, h00);
  const V kk = S::add(S::sub(S::sub(h00, h10), h01), h11);
  const V a = S::mul(S::neg(kk), S::mul(bxs, bys));
  const V b = S::sub(bz, S::add(S::add(S::mul(ex, bxs), S::mul(ey, bys)),
                                S::mul(kk, S::add(S::mul(u0, bys), S::mul(v0, bxs)))));
  const V c0 = S::sub(
      z0, S::add(S::add(h00, S::mul(ex, u0)), S::add(S::mul(ey, v0), S::mul(kk, S::mul(u0, v0)))));
  const M linear = S::eq(a, zero);
  // Linear: s = -c0 / b when b < 0. Quadratic: q = -(b + sign(b) sqrt(disc)) / 2, roots q / a
  // and c0 / q, the smaller non-negative one.
  const V disc = S::sub(S::mul(b, b), S::mul(S::set1(4.0), S::mul(a, c0)));
  const V sq = S::sqrt(S::max(disc, zero));
  const V q = S::mul(S::set1(-0.5), S::add(b, S::with_sign_of(sq, b)));
  const M q_zero = S::eq(q, zero);
  const V r1 = S::div(S::select(linear, S::neg(c0), q), S::select(linear, b, a));
  const V r2 = S::select(S::mor(q_zero, linear), r1, S::div(c0, S::select(q_zero, one, q)));
  const V lo = S::min(r1, r2);
  const V hi = S::max(r1, r2);
  const V root = S::select(S::ge(lo, zero), lo, hi);
  const M has_root = S::mselect(linear, S::lt(b, zero), S::ge(disc, zero));
  const M in_bracket = S::mand(has_root, S::mand(S::ge(root, zero), S::le(root, len)));
  // f(len) <= 0 with no root in the bracket: the scalar code bisects; leave the lane to it.
  const V f_end = S::add(S::mul(S::add(S::mul(a, len), b), len), c0);
  const M bisects = S::mandnot(S::le(f_end, zero), in_bracket);
  const M starts_below = S::ngt(c0, zero);  // !(c0 > 0): s = 0
  s = S::select(starts_below, zero, root);
  hit = S::mor(starts_below, in_bracket);
  hand_back = S::mandnot(bisects, hit);
}

// z(x) - (p0 + pu u(x) + pv v(x)) in every lane: the ray's height above a plane at x.
template <class S>
inline typename S::V plane_gap(typename S::V u0, typename S::V v0, typename S::V z0,
                               typename S::V bxs, typename S::V bys, typename S::V bz,
                               typename S::V p0, typename S::V pu, typename S::V pv,
                               typename S::V x) {
  return S::sub(S::add(z0, S::mul(bz, x)),
                S::add(p0, S::add(S::mul(pu, S::add(u0, S::mul(bxs, x))),
                                  S::mul(pv, S::add(v0, S::mul(bys, x))))));
}

// One planar piece of intersect_triangulated() in every lane, heights p0 + pu u + pv v on
// [sa, sb]: s where `hit`.
template <class S>
inline void plane_piece(typename S::V u0, typename S::V v0, typename S::V z0, typename S::V bxs,
                        typename S::V bys, typename S::V bz, typename S::V p0, typename S::V pu,
                        typename S::V pv, typename S::V sa, typename S::V sb, typename S::V& s,
                        typename S::M& hit) {
  using V = typename S::V;
  using M = typename S::M;
  const V zero = S::zero();
  const V fa = plane_gap<S>(u0, v0, z0, bxs, bys, bz, p0, pu, pv, sa);
  const V fb = plane_gap<S>(u0, v0, z0, bxs, bys, bz, p0, pu, pv, sb);
  const M starts_below = S::ngt(fa, zero);
  const M crosses = S::le(fb, zero);
  const V x = S::add(sa, S::mul(S::sub(sb, sa),
                                S::div(fa, S::select(starts_below, S::set1(1.0), S::sub(fa, fb)))));
  s = S::select(starts_below, sa, S::min(S::max(x, sa), sb));
  hit = S::mor(starts_below, crosses);
}

// intersect_triangulated() in every lane (Embree's split along the diagonal from node (1,0) to
// node (0,1)): s in [0, len] where `hit`; it needs no fallback.
template <class S>
inline void triangulated_cell(typename S::V h00, typename S::V h10, typename S::V h01,
                              typename S::V h11, typename S::V u0, typename S::V v0,
                              typename S::V z0, typename S::V bxs, typename S::V bys,
                              typename S::V bz, typename S::V len, typename S::V& s,
                              typename S::M& hit) {
  using V = typename S::V;
  using M = typename S::M;
  const V zero = S::zero();
  const V one = S::set1(1.0);
  const V lo_pu = S::sub(h10, h00);
  const V lo_pv = S::sub(h01, h00);
  const V up_pu = S::sub(h11, h01);
  const V up_pv = S::sub(h11, h10);
  const V up_p0 = S::sub(S::sub(h11, up_pu), up_pv);
  const V w0 = S::sub(S::add(u0, v0), one);
  const V dw = S::add(bxs, bys);
  const M dw_zero = S::eq(dw, zero);
  const V split =
      S::select(dw_zero, S::set1(-1.0), S::div(S::neg(w0), S::select(dw_zero, one, dw)));
  const M has_split = S::mand(S::gt(split, zero), S::lt(split, len));
  // First piece [0, end_a] on the triangle its middle lies in; the second [split, len] on the
  // other one.
  const V end_a = S::select(has_split, split, len);
  const M a_lower = S::le(S::add(w0, S::mul(dw, S::mul(S::set1(0.5), end_a))), zero);
  V s_a;
  M hit_a;
  plane_piece<S>(u0, v0, z0, bxs, bys, bz, S::select(a_lower, h00, up_p0),
                 S::select(a_lower, lo_pu, up_pu), S::select(a_lower, lo_pv, up_pv), zero, end_a,
                 s_a, hit_a);
  V s_b;
  M hit_b;
  plane_piece<S>(u0, v0, z0, bxs, bys, bz, S::select(a_lower, up_p0, h00),
                 S::select(a_lower, up_pu, lo_pu), S::select(a_lower, up_pv, lo_pv), split, len,
                 s_b, hit_b);
  hit_b = S::mand(hit_b, has_split);
  s = S::select(hit_a, s_a, s_b);
  hit = S::mor(hit_a, hit_b);
}

// Two vectors of S as one of twice the lanes (lanes kW .. 2 kW - 1 in `hi`): the two halves'
// operations are independent, so their latencies overlap.
template <class S>
struct Twice {
  static constexpr int kW = 2 * S::kW;
  struct V {
    typename S::V lo;
    typename S::V hi;
  };
  struct M {
    typename S::M lo;
    typename S::M hi;
  };
  static V set1(double x) { return {S::set1(x), S::set1(x)}; }
  static V zero() { return {S::zero(), S::zero()}; }
  static V load(const double* p) { return {S::load(p), S::load(p + S::kW)}; }
  static V load_strided(const double* p, int step, int count) {
    return {S::load_strided(p, step, count < S::kW ? count : S::kW),
            S::load_strided(p + static_cast<long>(S::kW) * step, step,
                            count > S::kW ? count - S::kW : 0)};
  }
  static void store(double* p, V v) {
    S::store(p, v.lo);
    S::store(p + S::kW, v.hi);
  }
  static V add(V a, V b) { return {S::add(a.lo, b.lo), S::add(a.hi, b.hi)}; }
  static V sub(V a, V b) { return {S::sub(a.lo, b.lo), S::sub(a.hi, b.hi)}; }
  static V mul(V a, V b) { return {S::mul(a.lo, b.lo), S::mul(a.hi, b.hi)}; }
  static V div(V a, V b) { return {S::div(a.lo, b.lo), S::div(a.hi, b.hi)}; }
  static V min(V a, V b) { return {S::min(a.lo, b.lo), S::min(a.hi, b.hi)}; }
  static V max(V a, V b) { return {S::max(a.lo, b.lo), S::max(a.hi, b.hi)}; }
  static V with_sign_of(V a, V b) {
    return {S::with_sign_of(a.lo, b.lo), S::with_sign_of(a.hi, b.hi)};
  }
  static V sqrt(V a) { return {S::sqrt(a.lo), S::sqrt(a.hi)}; }
  static V floor(V a) { return {S::floor(a.lo), S::floor(a.hi)}; }
  static V ceil(V a) { return {S::ceil(a.lo), S::ceil(a.hi)}; }
  static V neg(V a) { return {S::neg(a.lo), S::neg(a.hi)}; }
  static M lt(V a, V b) { return {S::lt(a.lo, b.lo), S::lt(a.hi, b.hi)}; }
  static M le(V a, V b) { return {S::le(a.lo, b.lo), S::le(a.hi, b.hi)}; }
  static M gt(V a, V b) { return {S::gt(a.lo, b.lo), S::gt(a.hi, b.hi)}; }
  static M ge(V a, V b) { return {S::ge(a.lo, b.lo), S::ge(a.hi, b.hi)}; }
  static M eq(V a, V b) { return {S::eq(a.lo, b.lo), S::eq(a.hi, b.hi)}; }
  static M ngt(V a, V b) { return {S::ngt(a.lo, b.lo), S::ngt(a.hi, b.hi)}; }
  static M mand(M a, M b) { return {S::mand(a.lo, b.lo), S::mand(a.hi, b.hi)}; }
  static M mor(M a, M b) { return {S::mor(a.lo, b.lo), S::mor(a.hi, b.hi)}; }
  static M mandnot(M a, M b) { return {S::mandnot(a.lo, b.lo), S::mandnot(a.hi, b.hi)}; }
  static unsigned bits(M m) {
    return S::bits(m.lo) | S::bits(m.hi) << static_cast<unsigned>(S::kW);
  }
  static M lanes(unsigned b) {
    constexpr unsigned kHalf = (1U << static_cast<unsigned>(S::kW)) - 1U;
    return {S::lanes(b & kHalf), S::lanes(b >> static_cast<unsigned>(S::kW) & kHalf)};
  }
  static V select(M m, V a, V b) {
    return {S::select(m.lo, a.lo, b.lo), S::select(m.hi, a.hi, b.hi)};
  }
  static M mselect(M m, M a, M b) {
    return {S::mselect(m.lo, a.lo, b.lo), S::mselect(m.hi, a.hi, b.hi)};
  }
  struct Cells {
    typename S::Cells lo;
    typename S::Cells hi;
    Cells(const WalkFrame& f, const PieceLanes& in) : lo(f, in, 0), hi(f, in, S::kW) {}
    Cells(const WalkFrame& f, const float* h, const float* block_max)
        : lo(f, h, block_max), hi(f, h, block_max) {}
    void corners(V ci, V cj, unsigned active, V& h00, V& h10, V& h01, V& h11) const {
      constexpr unsigned kHalf = (1U << static_cast<unsigned>(S::kW)) - 1U;
      const unsigned a_lo = active & kHalf;
      const unsigned a_hi = active >> static_cast<unsigned>(S::kW) & kHalf;
      // A half with no active lane loads nothing (its values are unused).
      if (a_lo != 0) {
        lo.corners(ci.lo, cj.lo, a_lo, h00.lo, h10.lo, h01.lo, h11.lo);
      } else {
        h00.lo = h10.lo = h01.lo = h11.lo = S::zero();
      }
      if (a_hi != 0) {
        hi.corners(ci.hi, cj.hi, a_hi, h00.hi, h10.hi, h01.hi, h11.hi);
      } else {
        h00.hi = h10.hi = h01.hi = h11.hi = S::zero();
      }
    }
    V block_max(V bi, V bj, unsigned active) const {
      constexpr unsigned kHalf = (1U << static_cast<unsigned>(S::kW)) - 1U;
      const unsigned a_lo = active & kHalf;
      const unsigned a_hi = active >> static_cast<unsigned>(S::kW) & kHalf;
      return {a_lo != 0 ? lo.block_max(bi.lo, bj.lo, a_lo) : S::zero(),
              a_hi != 0 ? hi.block_max(bi.hi, bj.hi, a_hi) : S::zero()};
    }
  };
};

// The walk proper, on rays (a, b) with pieces [t0, t1] in lanes `active`, each in its tile
// (corner tile_x0, tile_y0; node heights and block maxima through `cells`).
template <class S>
void walk_pieces(const WalkFrame& f, typename S::V vax, typename S::V vay, typename S::V vaz,
                 typename S::V bx, typename S::V by, typename S::V bz, typename S::V t0,
                 typename S::V t1, typename S::V tile_x0, typename S::V tile_y0,
                 const typename S::Cells& cells, unsigned lanes_in, PieceHits& out) {
  using V = typename S::V;
  using M = typename S::M;
  const V zero = S::zero();
  const V one = S::set1(1.0);
  const V inf = S::set1(__builtin_inf());
  const V vinv = S::set1(f.inv_cell);
  const V lax = S::mul(S::sub(vax, tile_x0), vinv);
  const V lay = S::mul(S::sub(vay, tile_y0), vinv);
  const V vn = S::set1(static_cast<double>(f.n));
  const V bxs = S::mul(bx, vinv);
  const V bys = S::mul(by, vinv);
  const M x_pos = S::gt(bxs, zero);
  const M y_pos = S::gt(bys, zero);
  const M x_still = S::eq(bxs, zero);
  const M y_still = S::eq(bys, zero);
  const V inv_bxs = S::div(one, S::select(x_still, one, bxs));
  const V inv_bys = S::div(one, S::select(y_still, one, bys));
  V ci = entry_cell<S>(S::add(lax, S::mul(bxs, t0)), S::ge(bxs, zero));
  V cj = entry_cell<S>(S::add(lay, S::mul(bys, t0)), S::ge(bys, zero));
  V t = t0;
  V resume = t0;
  unsigned active = S::bits(S::mand(inside<S>(ci, vn), inside<S>(cj, vn))) & lanes_in;
  // Lanes that walk blocks where they can (descending, a piece of many cells), and those at a
  // block now (`coarse`; the others at a cell).
  const M down = S::lt(bz, zero);
  unsigned blocky = 0;
  if (f.block_dim > 0) {
    const V slope = S::max(S::max(bxs, S::neg(bxs)), S::max(bys, S::neg(bys)));
    const V cells_crossed = S::mul(S::max(S::sub(t1, t0), zero), slope);
    blocky = S::bits(S::mand(down, S::ge(cells_crossed, S::set1(kMinBlockWalkCells)))) & active;
  }
  unsigned coarse = blocky;
  const V block = S::set1(static_cast<double>(kBlockCells));
  const V per_block = S::set1(1.0 / kBlockCells);
  const V block_last = S::set1(static_cast<double>(kBlockCells - 1));
  const V last_cell = S::sub(vn, one);
  const V inv_bz = S::div(one, S::select(down, bz, S::set1(-1.0)));
  unsigned resolved = 0;
  V hit_t = zero;
  V hit_ci = zero;
  V hit_cj = zero;
  V hit_h00 = zero;
  V hit_h10 = zero;
  V hit_h01 = zero;
  V hit_h11 = zero;
  for (int step = 0; step < kMaxVectorCells && active != 0; ++step) {
    // The lane's cell, or its block (lower corner x0, y0 in cells, `size` cells a side).
    const M at_block = S::lanes(coarse);
    const V bi = S::floor(S::mul(ci, per_block));
    const V bj = S::floor(S::mul(cj, per_block));
    const V x0 = S::select(at_block, S::mul(bi, block), ci);
    const V y0 = S::select(at_block, S::mul(bj, block), cj);
    const V size = S::select(at_block, block, one);
    // The exit edges (a tile's last block may be narrower).
    const V xb = S::select(x_pos, S::min(S::add(x0, size), vn), x0);
    const V yb = S::select(y_pos, S::min(S::add(y0, size), vn), y0);
    const V tx_exit = S::select(x_still, inf, S::mul(S::sub(xb, lax), inv_bxs));
    const V ty_exit = S::select(y_still, inf, S::mul(S::sub(yb, lay), inv_bys));
    const V t_exit = S::max(S::min(S::min(tx_exit, ty_exit), t1), t);
    const unsigned at_cell = active & ~coarse;
    const unsigned in_block = active & coarse;
    V h00 = zero;
    V h10 = zero;
    V h01 = zero;
    V h11 = zero;
    if (at_cell != 0) {
      cells.corners(ci, cj, at_cell, h00, h10, h01, h11);
    }
    const V block_max = in_block != 0 ? cells.block_max(bi, bj, in_block) : zero;
    const V cell_max = S::max(S::max(h00, h10), S::max(h01, h11));
    const M reaches =
        S::le(S::add(vaz, S::mul(bz, t_exit)), S::select(at_block, block_max, cell_max));
    // Cells and blocks every active lane stays above (most of an oblique piece) need no
    // intersection.
    const unsigned reach_bits = S::bits(reaches) & active;
    const unsigned test_bits = reach_bits & ~coarse;
    const unsigned enter_bits = reach_bits & coarse;
    unsigned hit_bits = 0;
    unsigned bisect_bits = 0;
    if (test_bits != 0) {
      const V u0 = clamp01<S>(S::sub(S::add(lax, S::mul(bxs, t)), ci));
      const V v0 = clamp01<S>(S::sub(S::add(lay, S::mul(bys, t)), cj));
      const V z0 = S::add(vaz, S::mul(bz, t));
      const V len = S::max(S::sub(t_exit, t), zero);
      V s_cell;
      M hit_cell;
      M hand_back = S::lanes(0U);
      if (f.triangulated) {
        triangulated_cell<S>(h00, h10, h01, h11, u0, v0, z0, bxs, bys, bz, len, s_cell, hit_cell);
      } else {
        bilinear_cell<S>(h00, h10, h01, h11, u0, v0, z0, bxs, bys, bz, len, s_cell, hit_cell,
                         hand_back);
      }
      hit_bits = S::bits(hit_cell) & test_bits;
      bisect_bits = S::bits(hand_back) & test_bits & ~hit_bits;
      if (hit_bits != 0) {
        const M m = S::lanes(hit_bits);
        hit_t = S::select(m, S::add(t, s_cell), hit_t);
        hit_ci = S::select(m, ci, hit_ci);
        hit_cj = S::select(m, cj, hit_cj);
        hit_h00 = S::select(m, h00, hit_h00);
        hit_h10 = S::select(m, h10, hit_h10);
        hit_h01 = S::select(m, h01, hit_h01);
        hit_h11 = S::select(m, h11, hit_h11);
        resolved |= hit_bits;
      }
    }
    active &= ~(hit_bits | bisect_bits);
    // Step to the next cell or block; a lane whose piece ends here (no hit: not expected) goes to
    // the scalar path from this cell or block, one leaving the tile from where it leaves.
    const unsigned moving = active & ~enter_bits;
    const unsigned ends = S::bits(S::ge(t_exit, t1)) & moving;
    active &= ~ends;
    const M x_step = S::le(tx_exit, ty_exit);
    V ci_next = S::select(x_step, S::select(x_pos, xb, S::sub(xb, one)), ci);
    V cj_next = S::select(x_step, cj, S::select(y_pos, yb, S::sub(yb, one)));
    V t_next = t_exit;
    if (enter_bits != 0) {
      // Into the block, where the ray comes down to its maximum: the cell there.
      const M m = S::lanes(enter_bits);
      const V t_in = S::min(S::max(t, S::mul(S::sub(block_max, vaz), inv_bz)), t_exit);
      const V ci_in =
          S::min(S::max(entry_cell<S>(S::add(lax, S::mul(bxs, t_in)), S::ge(bxs, zero)), x0),
                 S::min(S::add(x0, block_last), last_cell));
      const V cj_in =
          S::min(S::max(entry_cell<S>(S::add(lay, S::mul(bys, t_in)), S::ge(bys, zero)), y0),
                 S::min(S::add(y0, block_last), last_cell));
      ci_next = S::select(m, ci_in, ci_next);
      cj_next = S::select(m, cj_in, cj_next);
      t_next = S::select(m, t_in, t_next);
      coarse &= ~enter_bits;
    }
    if (blocky != 0) {
      // A cell walk stepping into the next block goes back to blocks.
      const unsigned same_block = S::bits(S::mand(S::eq(S::floor(S::mul(ci_next, per_block)), bi),
                                                  S::eq(S::floor(S::mul(cj_next, per_block)), bj)));
      coarse |= blocky & moving & ~coarse & ~same_block;
    }
    ci = ci_next;
    cj = cj_next;
    const unsigned stays = S::bits(S::mand(inside<S>(ci, vn), inside<S>(cj, vn)));
    resume = S::select(S::lanes(bisect_bits | ends), t, resume);
    resume = S::select(S::lanes(active & ~stays), t_exit, resume);
    active &= stays;
    t = t_next;
  }
  resume = S::select(S::lanes(active), t, resume);  // out of steps: the next one's start
  S::store(out.t_resume, resume);
  out.resolved = resolved;
  if (resolved == 0) {
    return;
  }
  // finish_hit(): the point, its cell coordinates and the bilinear normal there.
  const V px = S::add(vax, S::mul(hit_t, bx));
  const V py = S::add(vay, S::mul(hit_t, by));
  const V pz = S::add(vaz, S::mul(hit_t, bz));
  const V u = clamp01<S>(S::sub(S::mul(S::sub(px, tile_x0), vinv), hit_ci));
  const V v = clamp01<S>(S::sub(S::mul(S::sub(py, tile_y0), vinv), hit_cj));
  // surface_gradient(): bilinear ex + k v, ey + k u; triangulated the lower triangle's where
  // u + v <= 1, else the upper one's.
  V dh_du;
  V dh_dv;
  if (f.triangulated) {
    const M lower = S::le(S::add(u, v), one);
    dh_du = S::select(lower, S::sub(hit_h10, hit_h00), S::sub(hit_h11, hit_h01));
    dh_dv = S::select(lower, S::sub(hit_h01, hit_h00), S::sub(hit_h11, hit_h10));
  } else {
    const V k = S::add(S::sub(S::sub(hit_h00, hit_h10), hit_h01), hit_h11);
    dh_du = S::add(S::sub(hit_h10, hit_h00), S::mul(k, v));
    dh_dv = S::add(S::sub(hit_h01, hit_h00), S::mul(k, u));
  }
  const V gx = S::mul(dh_du, vinv);
  const V gy = S::mul(dh_dv, vinv);
  const V inv_norm = S::div(one, S::sqrt(S::add(one, S::add(S::mul(gx, gx), S::mul(gy, gy)))));
  S::store(out.t, hit_t);
  S::store(out.px, px);
  S::store(out.py, py);
  S::store(out.pz, pz);
  S::store(out.nx, S::mul(S::neg(gx), inv_norm));
  S::store(out.ny, S::mul(S::neg(gy), inv_norm));
  S::store(out.nz, inv_norm);
}

// The lanes of PieceLanes: each ray's origin, piece and tile given.
template <class S>
void cell_walk(const WalkFrame& f, const PieceLanes& in, PieceHits& out) {
  const typename S::Cells cells(f, in);
  walk_pieces<S>(f, S::load(in.ax), S::load(in.ay), S::load(in.az), S::load(in.bx), S::load(in.by),
                 S::load(in.bz), S::load(in.t0), S::load(in.t1), S::load(in.x0_m), S::load(in.y0_m),
                 cells, (1U << static_cast<unsigned>(in.count)) - 1U, out);
}

// The lanes of BoundedLanes: rays straight from the caller's arrays (strided gathers), their
// pieces from the bound, all in one tile.
template <class S>
void cell_walk_bounded(const WalkFrame& f, const BoundedLanes& in, PieceHits& out) {
  using V = typename S::V;
  using M = typename S::M;
  const int ostep = 3 * in.origin_step;
  const V ax = S::load_strided(in.origins, ostep, in.count);
  const V ay = S::load_strided(in.origins + 1, ostep, in.count);
  const V az = S::load_strided(in.origins + 2, ostep, in.count);
  const V bx = S::load_strided(in.dirs, 3, in.count);
  const V by = S::load_strided(in.dirs + 1, 3, in.count);
  const V bz = S::load_strided(in.dirs + 2, 3, in.count);
  const unsigned lanes = (1U << static_cast<unsigned>(in.count)) - 1U;
  // trace_bundle's piece: from t(Z) (not before the origin) to t(L) and a margin, within range.
  const M down = S::lt(bz, S::zero());
  const V inv_bz = S::div(S::set1(1.0), S::select(down, bz, S::set1(-1.0)));
  const V top = S::load_strided(in.top_m, in.bound_step, in.count);
  const V low = S::load_strided(in.low_m, in.bound_step, in.count);
  const V t_start = S::max(S::zero(), S::mul(S::sub(top, az), inv_bz));
  const V t_low = S::mul(S::sub(low, az), inv_bz);
  const V t_end = S::add(S::add(t_low, S::set1(in.slab_margin_m)), S::mul(S::set1(1e-9), t_low));
  const V max_range = S::set1(in.max_range_m);
  const V t1 = S::min(max_range, t_end);
  const unsigned upward = ~S::bits(down) & lanes;
  const unsigned beyond = S::bits(S::gt(t_start, max_range)) & lanes & ~upward;
  S::store(out.t0, t_start);
  S::store(out.t1, t1);
  out.upward = upward;
  out.beyond = beyond;
  const typename S::Cells cells(f, in.h, in.block_max);
  walk_pieces<S>(f, ax, ay, az, bx, by, bz, t_start, t1, S::set1(in.x0_m), S::set1(in.y0_m), cells,
                 lanes & ~(upward | beyond), out);
}

}  // namespace
}  // namespace lidar_hil::lidar::detail
