// The adaptive mode's plane model (plane_model_rays.hpp) built for AVX-512 F, VL and DQ, eight rays
// a vector. Compiled with -mavx512f -mavx512vl -mavx512dq -ffp-contract=off (CMakeLists.txt: no
// fused multiply-adds, so the bits are the baseline build's); called only where the CPU has them.
#include <immintrin.h>

#include "emulator/lidar/plane_model_rays.hpp"

namespace lidar_hil::lidar::detail {

void plane_model_rays_avx512(const PlaneModelInput& in, const PlaneModelOutput& out) {
  plane_model_rays_body(in, out);
  _mm256_zeroupper();  // see cell_walk_kernel.hpp
}

}  // namespace lidar_hil::lidar::detail
