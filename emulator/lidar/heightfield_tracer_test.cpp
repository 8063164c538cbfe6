#include "emulator/lidar/heightfield_tracer.hpp"

#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <ostream>
#include <random>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include "emulator/terrain/function_height_source.hpp"

namespace lidar_hil::lidar {

// gtest (and ctest's test list) print a kernel parameter by its name, not as its byte. Here, not
// in the unnamed namespace, so that argument-dependent lookup finds it.
void PrintTo(VectorKernel kernel, std::ostream* os) { *os << to_string(kernel); }

namespace {

using terrain::FunctionHeightSource;

using Eigen::Vector3d;
using terrain::TileIndex;

std::shared_ptr<FunctionHeightSource> make_source(FunctionHeightSource::HeightFn fn, double cell_m,
                                                  int tile_cells, TileIndex lo, TileIndex hi,
                                                  double zmin, double zmax) {
  return std::make_shared<FunctionHeightSource>(std::move(fn), cell_m, tile_cells, lo, hi, zmin,
                                                zmax);
}

Ray make_ray(Vector3d origin, Vector3d dir,
             double max_range = std::numeric_limits<double>::infinity()) {
  return Ray{origin, dir.normalized(), max_range};
}

// A rough heightfield with rocks: hash noise per node plus sphere caps, heights in [0, 3] m.
double hash_unit(std::int64_t i, std::int64_t j) {
  auto x = static_cast<std::uint64_t>(i * 73856093LL) ^ static_cast<std::uint64_t>(j * 19349663LL);
  x ^= x >> 33U;
  x *= 0xff51afd7ed558ccdULL;
  x ^= x >> 33U;
  x *= 0xc4ceb9fe1a85ec53ULL;
  x ^= x >> 33U;
  return static_cast<double>(x >> 11U) * 0x1.0p-53;
}

double rough(double x, double y) {
  const double cell = 0.1;
  const auto i = static_cast<std::int64_t>(std::llround(x / cell));
  const auto j = static_cast<std::int64_t>(std::llround(y / cell));
  double h = 1.0 + 0.5 * std::sin(0.3 * x) * std::cos(0.2 * y) + 0.05 * hash_unit(i, j);
  // Rocks: a cap of radius 0.6 m on a 3 m lattice.
  const double cx = std::round(x / 3.0) * 3.0;
  const double cy = std::round(y / 3.0) * 3.0;
  const double r2 = (x - cx) * (x - cx) + (y - cy) * (y - cy);
  if (r2 < 0.36) {
    h += std::sqrt(0.36 - r2);
  }
  return h;
}

TEST(HeightfieldTracer, FlatPlaneRangeIsHeightOverCosine) {
  // 80 degrees off nadir from 10 m above lands 57 m away: the map spans +-102 m.
  auto src =
      make_source([](double, double) { return 10.0; }, 0.1, 128, {-8, -8}, {7, 7}, 10.0, 10.0);
  const HeightfieldTracer tracer(src);
  for (const double off_nadir_deg : {0.0, 1.0, 5.0, 30.0, 60.0, 80.0}) {
    for (const double azimuth_deg : {0.0, 17.0, 45.0, 90.0, 200.0}) {
      const double a = off_nadir_deg * M_PI / 180.0;
      const double az = azimuth_deg * M_PI / 180.0;
      const Vector3d dir(std::sin(a) * std::cos(az), std::sin(a) * std::sin(az), -std::cos(a));
      const RayHit hit = tracer.trace(make_ray({0.3, -0.2, 20.0}, dir));
      ASSERT_EQ(hit.kind, HitKind::kSurface) << off_nadir_deg << " " << azimuth_deg;
      EXPECT_NEAR(hit.range_m, 10.0 / std::cos(a), 1e-9);
      EXPECT_NEAR(hit.point_m.z(), 10.0, 1e-9);
      EXPECT_NEAR(hit.normal.z(), 1.0, 1e-12);
    }
  }
}

TEST(HeightfieldTracer, TiltedPlaneMatchesRayPlaneClosedForm) {
  // z = 0.25 x - 0.5 y + 3 on a dyadic grid: node heights are exact in float; a plane is its own
  // bilinear and triangulated interpolant.
  auto src = make_source([](double x, double y) { return 0.25 * x - 0.5 * y + 3.0; }, 0.125, 32,
                         {-8, -8}, {7, 7}, -60.0, 70.0);
  const Vector3d n = Vector3d(-0.25, 0.5, 1.0).normalized();
  const Vector3d p0(0.0, 0.0, 3.0);
  for (const auto model : {SurfaceModel::kBilinear, SurfaceModel::kTriangulated}) {
    const HeightfieldTracer tracer(src, model);
    std::mt19937_64 rng(7);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (int k = 0; k < 500; ++k) {
      const Vector3d origin(3.0 * u(rng), 3.0 * u(rng), 25.0 + 5.0 * u(rng));
      const Vector3d dir = Vector3d(0.6 * u(rng), 0.6 * u(rng), -1.0).normalized();
      const double t = n.dot(p0 - origin) / n.dot(dir);
      const RayHit hit = tracer.trace(make_ray(origin, dir));
      ASSERT_EQ(hit.kind, HitKind::kSurface);
      EXPECT_NEAR(hit.range_m, t, 1e-9 * t);
      EXPECT_NEAR(hit.normal.dot(n), 1.0, 1e-12);
    }
  }
}

TEST(HeightfieldTracer, SphereCapRockMatchesRaySphereWithinDiscretisation) {
  // A cap of the sphere of radius R centred at (cx, cy, -d), on flat ground z = 0. Bilinear
  // interpolation over a cell of size s errs by at most s^2/8 (|h_xx| + |h_yy|) vertically
  // (the u v term is reproduced exactly); with w = sqrt(R^2 - r^2): h_xx = -(R^2 - dy^2) / w^3,
  // h_yy = -(R^2 - dx^2) / w^3. A vertical error e moves the hit by e / |b_z - grad h . b_xy|.
  const double r = 1.0;
  const double d = 0.3;
  const double cx = 2.0;
  const double cy = 2.0;
  const double s = 0.02;
  auto src = make_source(
      [=](double x, double y) {
        const double r2 = (x - cx) * (x - cx) + (y - cy) * (y - cy);
        return r2 < r * r ? std::max(0.0, std::sqrt(r * r - r2) - d) : 0.0;
      },
      s, 100, {0, 0}, {1, 1}, 0.0, 1.0);
  const HeightfieldTracer tracer(src);
  const Vector3d centre(cx, cy, -d);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int checked = 0;
  for (int k = 0; k < 400; ++k) {
    const Vector3d origin(cx + 0.5 * u(rng), cy + 0.5 * u(rng), 10.0);
    const Vector3d dir = Vector3d(0.1 * u(rng), 0.1 * u(rng), -1.0).normalized();
    const Vector3d oc = origin - centre;
    const double b = oc.dot(dir);
    const double disc = b * b - (oc.squaredNorm() - r * r);
    if (disc <= 0.0) {
      continue;
    }
    const double t = -b - std::sqrt(disc);
    const Vector3d p = origin + t * dir;
    if (p.z() < 0.2) {
      continue;  // near the rim the cap meets the ground in a kink
    }
    const double dx = p.x() - cx;
    const double dy = p.y() - cy;
    const double w = p.z() + d;
    // Curvature bound over the cell, with margin for its variation across one cell.
    const double curv = 1.2 * ((r * r - dy * dy) + (r * r - dx * dx)) / (w * w * w);
    const double e_vertical = s * s / 8.0 * curv + 1e-6;  // + float rounding of the heights
    const double slope_rate = std::abs(dir.z() + (dx * dir.x() + dy * dir.y()) / w);
    const RayHit hit = tracer.trace(make_ray(origin, dir));
    ASSERT_EQ(hit.kind, HitKind::kSurface);
    EXPECT_NEAR(hit.range_m, t, e_vertical / slope_rate) << k;
    // Concave-down surface: the interpolant lies below it, so the hit is never early.
    EXPECT_GT(hit.range_m, t - 1e-6);
    ++checked;
  }
  EXPECT_GT(checked, 100);
}

TEST(HeightfieldTracer, StepAndVerticalWallAreRampsOverOneCell) {
  // Nodes at x < 5 are 0, at x >= 5 are H: the surface is a ramp over the cell [4.9, 5.0].
  // A horizontal ray at height z meets it at x = 4.9 + 0.1 z / H.
  for (const double wall_m : {1.0, 10.0, 100.0}) {
    auto src = make_source([=](double x, double) { return x >= 5.0 - 1e-9 ? wall_m : 0.0; }, 0.1,
                           25, {0, 0}, {3, 3}, 0.0, wall_m);
    const HeightfieldTracer tracer(src);
    for (const double z : {0.25 * wall_m, 0.5 * wall_m, 0.999 * wall_m}) {
      const RayHit hit = tracer.trace(make_ray({1.0, 3.33, z}, {1.0, 0.0, 0.0}));
      ASSERT_EQ(hit.kind, HitKind::kSurface);
      EXPECT_NEAR(hit.point_m.x(), 4.9 + 0.1 * z / wall_m, 1e-9);
      EXPECT_NEAR(hit.range_m, 3.9 + 0.1 * z / wall_m, 1e-9);
      EXPECT_NEAR(std::abs(hit.normal.x()), wall_m / std::hypot(wall_m, 0.1), 1e-9);
    }
    // Just above the wall top the ray flies over it and leaves the map.
    EXPECT_FALSE(tracer.trace(make_ray({1.0, 3.33, wall_m * 1.0001}, {1.0, 0.0, 0.0})).hit());
  }
}

TEST(HeightfieldTracer, RandomRaysAgreeWithReferenceMarch) {
  auto src = make_source(rough, 0.1, 48, {-2, -2}, {2, 2}, 0.0, 3.2);
  for (const auto model : {SurfaceModel::kBilinear, SurfaceModel::kTriangulated}) {
    const HeightfieldTracer tracer(src, model);
    std::mt19937_64 rng(11);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    std::uniform_int_distribution<int> pick(0, 5);
    int hits = 0;
    for (int k = 0; k < 20000; ++k) {
      Vector3d origin(9.0 * u(rng), 9.0 * u(rng), 3.5 + 6.0 * (0.5 + 0.5 * u(rng)));
      Vector3d dir;
      switch (pick(rng)) {
        case 0:  // near nadir
          dir = Vector3d(0.1 * u(rng), 0.1 * u(rng), -1.0);
          break;
        case 1:  // grazing
          dir = Vector3d(u(rng), u(rng), -1e-3 * (0.5 + 0.5 * u(rng)));
          origin.z() = 3.0 + 0.3 * u(rng);
          break;
        case 2:  // along the x grid axis, on a node line
          dir = Vector3d(u(rng) > 0 ? 1.0 : -1.0, 0.0, -0.05 - 0.5 * (0.5 + 0.5 * u(rng)));
          origin.y() = 0.1 * std::round(origin.y() / 0.1);
          break;
        case 3:  // along the y axis, through cell centres
          dir = Vector3d(0.0, u(rng) > 0 ? 1.0 : -1.0, -0.3);
          origin.x() = 0.1 * std::round(origin.x() / 0.1) + 0.05;
          break;
        case 4:  // diagonal through node corners
          origin.x() = 0.1 * std::round(origin.x() / 0.1);
          origin.y() = 0.1 * std::round(origin.y() / 0.1);
          dir = Vector3d(u(rng) > 0 ? 1.0 : -1.0, u(rng) > 0 ? 1.0 : -1.0,
                         -0.7 * (0.5 + 0.5 * u(rng)));
          break;
        default:  // anything, including upward rays
          dir = Vector3d(u(rng), u(rng), u(rng));
          break;
      }
      const Ray ray = make_ray(origin, dir);
      const RayHit fast = tracer.trace(ray);
      const RayHit ref = tracer.trace_reference(ray);
      ASSERT_EQ(fast.kind, ref.kind) << "k=" << k;
      if (ref.hit()) {
        ++hits;
        ASSERT_TRUE(std::isfinite(fast.range_m));
        EXPECT_NEAR(fast.range_m, ref.range_m, 1e-9 * (1.0 + ref.range_m)) << "k=" << k;
        EXPECT_TRUE(fast.point_m.allFinite());
        EXPECT_TRUE(fast.normal.allFinite());
        // A surface hit lies on the surface.
        if (fast.kind == HitKind::kSurface) {
          EXPECT_NEAR(fast.point_m.z(), tracer.height_at(fast.point_m.x(), fast.point_m.y()), 1e-6);
        }
      }
    }
    EXPECT_GT(hits, 6000);
  }
}

TEST(HeightfieldTracer, StartHintAtAnyLevelGivesTheSameHit) {
  // A hint is a promise that nothing is hit before t_start; the walk may then start in blocks of
  // any level. Promise a point just before the reference hit (or anywhere on a miss).
  auto src = make_source(rough, 0.1, 48, {-2, -2}, {2, 2}, 0.0, 3.2);
  const HeightfieldTracer tracer(src);
  std::mt19937_64 rng(13);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::uniform_int_distribution<int> level(0, 8);
  std::uniform_real_distribution<double> frac(0.0, 1.0);
  int hits = 0;
  for (int k = 0; k < 5000; ++k) {
    const Vector3d origin(9.0 * u(rng), 9.0 * u(rng), 3.5 + 6.0 * (0.5 + 0.5 * u(rng)));
    const Vector3d dir = Vector3d(u(rng), u(rng), -0.05 - (0.5 + 0.5 * u(rng))).normalized();
    const Ray ray = make_ray(origin, dir);
    const RayHit ref = tracer.trace_reference(ray);
    HeightfieldTracer::TraceHint hint;
    hint.t_start = ref.hit() ? frac(rng) * ref.range_m : 5.0 * frac(rng);
    hint.start_level = level(rng);
    const RayHit got = tracer.trace(ray, hint);
    ASSERT_EQ(got.kind == HitKind::kMiss, ref.kind == HitKind::kMiss) << k;
    if (ref.kind == HitKind::kSurface) {
      ++hits;
      EXPECT_NEAR(got.range_m, ref.range_m, 1e-9 * (1.0 + ref.range_m)) << k;
    }
  }
  EXPECT_GT(hits, 2000);
}

TEST(HeightfieldTracer, BundlesGiveTheReferenceHitOfEveryRay) {
  // Bundles of near-parallel rays from one origin (lidar beams of 1-20 mrad, and packets of
  // raster neighbours), nadir to grazing, over rocks and across tile borders (48-cell tiles):
  // every ray's hit is the reference march's.
  auto src = make_source(rough, 0.1, 48, {-2, -2}, {2, 2}, 0.0, 3.2);
  for (const auto model : {SurfaceModel::kBilinear, SurfaceModel::kTriangulated}) {
    const HeightfieldTracer tracer(src, model);
    std::mt19937_64 rng(17);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    int hits = 0;
    int bounded = 0;
    for (int b = 0; b < 1500; ++b) {
      const Vector3d origin(8.0 * u(rng), 8.0 * u(rng), 3.3 + 12.0 * (0.5 + 0.5 * u(rng)));
      const double off = (b % 4 == 3 ? 1.4 : 0.9) * (0.5 + 0.5 * u(rng));  // up to ~80 deg
      const double az = M_PI * u(rng);
      const Vector3d axis(std::sin(off) * std::cos(az), std::sin(off) * std::sin(az),
                          -std::cos(off));
      const Vector3d ex = axis.unitOrthogonal();
      const Vector3d ey = axis.cross(ex);
      const double spread = 0.02 * (0.5 + 0.5 * u(rng));  // [rad]
      std::vector<Vector3d> dirs;
      for (int k = 0; k < 19; ++k) {
        dirs.push_back((axis + spread * (u(rng) * ex + u(rng) * ey)).normalized());
      }
      const BundleBound bound = tracer.bound_bundle(origin, dirs);
      bounded += bound.valid ? 1 : 0;
      std::vector<RayHit> got(dirs.size());
      tracer.trace_bundle(origin, dirs, 500.0, bound, got);
      for (std::size_t k = 0; k < dirs.size(); ++k) {
        const RayHit ref = tracer.trace_reference(Ray{origin, dirs[k], 500.0});
        ASSERT_EQ(got[k].kind, ref.kind) << "bundle " << b << " ray " << k;
        if (ref.hit()) {
          ++hits;
          ASSERT_NEAR(got[k].range_m, ref.range_m, 1e-9 * (1.0 + ref.range_m)) << b << " " << k;
          EXPECT_NEAR(got[k].normal.dot(ref.normal), 1.0, 1e-9);
        }
      }
    }
    EXPECT_GT(hits, 15000);
    EXPECT_GT(bounded, 800);  // most share a bound; the rest (paths off the map) go alone
  }
}

// The vector kernels of trace_bundle (four lanes, AVX2/FMA; eight, AVX-512) against the scalar
// path and the reference march, on both surfaces, on the cases they must get right or hand back:
// flat cells (the linear branch), vertical rays (du = dv = 0) on nodes and cell edges, rays along
// grid lines, pieces crossing several cells (oblique bundles), origins just above the surface,
// rocks, tile borders, the kernel's block walk (long oblique pieces; tiles of 50 cells, whose last
// block column is two cells wide); 19-ray bundles, so the last call of each width has idle lanes.
class VectorBundles : public ::testing::TestWithParam<VectorKernel> {};

TEST_P(VectorBundles, GiveTheScalarAndReferenceHits) {
  const VectorKernel kernel = GetParam();
  const auto terraces = [](double x, double y) {
    // Flat 0.5 m terraces with 0.1 m steps every 0.8 m, and a dyadic tilted strip.
    return x < 2.0 ? 0.1 * std::floor(x / 0.8) + 0.5 : 0.25 * x - 0.125 * y + 0.5;
  };
  const std::vector<std::shared_ptr<FunctionHeightSource>> sources = {
      make_source(rough, 0.1, 48, {-2, -2}, {2, 2}, 0.0, 3.2),
      make_source(terraces, 0.125, 32, {-2, -2}, {1, 1}, -1.0, 4.0),
      make_source(rough, 0.1, 50, {-2, -2}, {2, 2}, 0.0, 3.2)};
  TracerLimits scalar_limits;
  scalar_limits.vector_bundles = false;
  TracerLimits vector_limits;
  vector_limits.vector_kernel = kernel;
  std::mt19937_64 rng(23);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int rays = 0;
  for (const auto& [src, model] : {std::pair{sources[0], SurfaceModel::kBilinear},
                                   std::pair{sources[1], SurfaceModel::kBilinear},
                                   std::pair{sources[2], SurfaceModel::kBilinear},
                                   std::pair{sources[0], SurfaceModel::kTriangulated},
                                   std::pair{sources[1], SurfaceModel::kTriangulated},
                                   std::pair{sources[2], SurfaceModel::kTriangulated}}) {
    const HeightfieldTracer vec(src, model, vector_limits);
    const HeightfieldTracer sca(src, model, scalar_limits);
    if (vec.vector_kernel() != kernel) {
      GTEST_SKIP() << "this CPU has no " << to_string(kernel) << " kernel (it takes "
                   << to_string(vec.vector_kernel()) << ")";
    }
    EXPECT_FALSE(sca.vector_bundles_active());
    EXPECT_EQ(sca.vector_lanes(), 0);
    const double cell = src->cell_m();
    for (int b = 0; b < 1200; ++b) {
      const int kind = b % 6;
      // Origins on nodes (kinds 0, 1), on cell edges (2), anywhere (3-5); heights from just
      // above the surface to 20 m.
      Vector3d origin(cell * std::round(30.0 * u(rng)), cell * std::round(30.0 * u(rng)), 0.0);
      if (kind == 2) {
        origin.y() += 0.5 * cell * u(rng);
      } else if (kind >= 3) {
        origin.x() += cell * u(rng);
        origin.y() += cell * u(rng);
      }
      const double ground = vec.height_at(origin.x(), origin.y());
      origin.z() =
          ground + (b % 12 < 6 ? 1e-6 + 0.05 * (0.5 + 0.5 * u(rng)) : 20.0 * (0.5 + 0.5 * u(rng)));
      // Vertical (0), along x (1: b_y = 0), near nadir (2, 3), oblique up to ~60 deg (4, 5).
      Vector3d axis(0.0, 0.0, -1.0);
      if (kind == 1) {
        axis = Vector3d(0.3 * u(rng), 0.0, -1.0).normalized();
      } else if (kind == 2 || kind == 3) {
        axis = Vector3d(0.1 * u(rng), 0.1 * u(rng), -1.0).normalized();
      } else if (kind >= 4) {
        axis = Vector3d(1.7 * u(rng), 1.7 * u(rng), -1.0).normalized();
      }
      std::vector<Vector3d> dirs{axis};
      const double spread = kind <= 1 ? 0.0 : 0.003 * (0.5 + 0.5 * u(rng));
      for (int k = 1; k < 19; ++k) {
        dirs.push_back(kind == 1 ? Vector3d(axis.x() + spread * u(rng), 0.0, axis.z()).normalized()
                                 : (axis + spread * Vector3d(u(rng), u(rng), 0.0)).normalized());
      }
      const BundleBound bound = vec.bound_bundle(origin, dirs);
      std::vector<RayHit> got(dirs.size());
      std::vector<RayHit> want(dirs.size());
      vec.trace_bundle(origin, dirs, 100.0, bound, got);
      sca.trace_bundle(origin, dirs, 100.0, sca.bound_bundle(origin, dirs), want);
      for (std::size_t k = 0; k < dirs.size(); ++k) {
        const RayHit ref = vec.trace_reference(Ray{origin, dirs[k], 100.0});
        ASSERT_EQ(got[k].kind, want[k].kind) << "bundle " << b << " ray " << k;
        ASSERT_EQ(got[k].kind, ref.kind) << "bundle " << b << " ray " << k;
        if (!ref.hit()) {
          continue;
        }
        ++rays;
        EXPECT_NEAR(got[k].range_m, want[k].range_m, 1e-9 * (1.0 + ref.range_m)) << b << " " << k;
        EXPECT_NEAR(got[k].range_m, ref.range_m, 1e-9 * (1.0 + ref.range_m)) << b << " " << k;
        EXPECT_LT((got[k].point_m - want[k].point_m).norm(), 1e-9 * (1.0 + ref.range_m));
        // A hit on a cell edge or node (a vertical ray down a grid line) lies in two or four
        // cells, whose normals differ; which one a path takes depends on rounding.
        const auto on_grid_line = [&](double p) {
          return std::abs(p / cell - std::round(p / cell)) < 1e-9 * (1.0 + ref.range_m);
        };
        if (!on_grid_line(got[k].point_m.x()) && !on_grid_line(got[k].point_m.y())) {
          EXPECT_NEAR(got[k].normal.dot(want[k].normal), 1.0, 1e-12) << b << " " << k;
        }
        EXPECT_NEAR(got[k].normal.norm(), 1.0, 1e-12);
      }
    }
  }
  EXPECT_GT(rays, 120000);
}

INSTANTIATE_TEST_SUITE_P(HeightfieldTracer, VectorBundles,
                         ::testing::Values(VectorKernel::kAvx2x4, VectorKernel::kAvx2x8,
                                           VectorKernel::kAvx512x8, VectorKernel::kAvx512x16),
                         [](const ::testing::TestParamInfo<VectorKernel>& p) {
                           return std::string(to_string(p.param));
                         });

// The kernel's block walk skips a 4 x 4-cell block only as far as the block reaches: a tile of 50
// cells ends in a block two cells wide, and just past it, in the next tile, a wall rises from
// node x = 5.0 m (height 0) to x = 5.1 m (1.5 m). An oblique ray passing above that last block
// (its maximum is 0) must stop at the tile edge, not at the block's nominal edge at 5.2 m: there
// it would already be inside the wall. Expected hit by hand: the ray z = 6 - x (from (3, y, 3),
// 45 deg in +x) meets the ramp z = 15 (x - 5) at x = 81 / 16 = 5.0625 m; the same along +y.
TEST(HeightfieldTracer, VectorBlockWalkStopsAtTheTileEdge) {
  const auto wall = [](double x, double y) {
    const double w = std::max(x, y);  // the wall along both tile edges
    return w > 5.05 && w < 5.35 ? 1.5 : 0.0;
  };
  const auto src = make_source(wall, 0.1, 50, {0, 0}, {1, 1}, 0.0, 1.5);
  int checked = 0;
  for (const VectorKernel kernel : {VectorKernel::kAvx2x4, VectorKernel::kAvx2x8,
                                    VectorKernel::kAvx512x8, VectorKernel::kAvx512x16}) {
    TracerLimits limits;
    limits.vector_kernel = kernel;
    const HeightfieldTracer tracer(src, SurfaceModel::kBilinear, limits);
    if (tracer.vector_kernel() != kernel) {
      continue;  // not on this CPU
    }
    for (const bool along_x : {true, false}) {
      for (int b = 0; b < 8; ++b) {
        const double across = 1.03 + 0.37 * b;  // [m] the other coordinate, inside tile 0
        const Vector3d origin = along_x ? Vector3d(3.0, across, 3.0) : Vector3d(across, 3.0, 3.0);
        const Vector3d axis =
            (along_x ? Vector3d(1.0, 0.0, -1.0) : Vector3d(0.0, 1.0, -1.0)).normalized();
        std::vector<Vector3d> dirs(16, axis);  // one full call of the widest kernel
        const BundleBound bound = tracer.bound_bundle(origin, dirs);
        std::vector<RayHit> hits(dirs.size());
        tracer.trace_bundle(origin, dirs, 100.0, bound, hits);
        for (const RayHit& h : hits) {
          ASSERT_TRUE(h.hit()) << to_string(kernel);
          EXPECT_NEAR(along_x ? h.point_m.x() : h.point_m.y(), 81.0 / 16.0, 1e-9)
              << to_string(kernel) << (along_x ? " along x " : " along y ") << b;
          ++checked;
        }
      }
    }
  }
  if (checked == 0) {
    GTEST_SKIP() << "no vector kernel on this CPU";
  }
}

TEST(HeightfieldTracer, VectorKernelChoiceAndNames) {
  auto src = make_source(rough, 0.1, 48, {-2, -2}, {2, 2}, 0.0, 3.2);
  TracerLimits bad;
  bad.vector_kernel = static_cast<VectorKernel>(17);
  EXPECT_THROW(HeightfieldTracer(src, SurfaceModel::kBilinear, bad), std::invalid_argument);
  TracerLimits off;
  off.vector_bundles = false;
  EXPECT_EQ(HeightfieldTracer(src, SurfaceModel::kBilinear, off).vector_kernel(),
            VectorKernel::kNone);
  const HeightfieldTracer widest(src);
  EXPECT_NE(widest.vector_kernel(), VectorKernel::kWidest);  // the one chosen is named
  const int lanes = widest.vector_lanes();
  EXPECT_TRUE(lanes == 0 || lanes == 8 || lanes == 16) << lanes;
  for (const VectorKernel k :
       {VectorKernel::kWidest, VectorKernel::kAvx2x4, VectorKernel::kAvx2x8,
        VectorKernel::kAvx512x8, VectorKernel::kAvx512x16, VectorKernel::kNone}) {
    VectorKernel parsed = VectorKernel::kNone;
    ASSERT_TRUE(parse_vector_kernel(to_string(k), parsed)) << to_string(k);
    EXPECT_EQ(parsed, k);
  }
  VectorKernel unchanged = VectorKernel::kAvx2x4;
  EXPECT_FALSE(parse_vector_kernel("avx1024", unchanged));
  EXPECT_EQ(unchanged, VectorKernel::kAvx2x4);
}

TEST(HeightfieldTracer, BundleBoundHoldsEveryHitBetweenItsHeights) {
  auto src = make_source(rough, 0.1, 48, {-2, -2}, {2, 2}, 0.0, 3.2);
  const HeightfieldTracer tracer(src);
  std::mt19937_64 rng(19);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int b = 0; b < 300; ++b) {
    const Vector3d origin(3.0 * u(rng), 3.0 * u(rng), 8.0 + 4.0 * u(rng));
    const Vector3d axis = Vector3d(0.15 * u(rng), 0.15 * u(rng), -1.0).normalized();
    std::vector<Vector3d> dirs;
    for (int k = 0; k < 7; ++k) {
      dirs.push_back((axis + 0.002 * Vector3d(u(rng), u(rng), 0.0)).normalized());
    }
    const BundleBound bound = tracer.bound_bundle(origin, dirs);
    ASSERT_TRUE(bound.valid);
    for (const Vector3d& d : dirs) {
      const RayHit ref = tracer.trace_reference(Ray{origin, d});
      ASSERT_EQ(ref.kind, HitKind::kSurface);
      EXPECT_LE(ref.point_m.z(), bound.top_m + 1e-9);
      EXPECT_GE(ref.point_m.z(), bound.low_m - 1e-9);
      EXPECT_GE(ref.point_m.x(), bound.x0_m - 1e-9);
      EXPECT_LE(ref.point_m.x(), bound.x1_m + 1e-9);
      EXPECT_GE(ref.point_m.y(), bound.y0_m - 1e-9);
      EXPECT_LE(ref.point_m.y(), bound.y1_m + 1e-9);
    }
  }
}

// Four 19-ray beams of consecutive pulses: beam g from o + g step, its axis 2 mrad further along
// (1, 0.5, 0) than the last, its rays within ~3 mrad of it; appended to origins and dirs.
void add_four_beams(std::mt19937_64& rng, const Vector3d& o, const Vector3d& axis,
                    const Vector3d& step, std::vector<Vector3d>& origins,
                    std::vector<Vector3d>& dirs) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int g = 0; g < 4; ++g) {
    const Vector3d beam = (axis + 0.002 * g * Vector3d(1.0, 0.5, 0.0)).normalized();
    for (int k = 0; k < 19; ++k) {
      origins.push_back(o + g * step);
      dirs.push_back((beam + 0.003 * Vector3d(u(rng), u(rng), 0.0)).normalized());
    }
  }
}

// A ray's reference hit `ref` and its hit `got` traced with `bound`: the same hit, at or below
// the bound's top, and at or above its low and inside its box where the bound is valid.
void expect_hit_within_bound(const RayHit& got, const RayHit& ref, const BundleBound& bound) {
  ASSERT_EQ(got.kind, ref.kind);
  if (!ref.hit()) {
    return;
  }
  EXPECT_NEAR(got.range_m, ref.range_m, 1e-9 * (1.0 + ref.range_m));
  EXPECT_LE(ref.point_m.z(), bound.top_m + 1e-9);
  if (bound.valid) {
    EXPECT_GE(ref.point_m.z(), bound.low_m - 1e-9);
    EXPECT_GE(ref.point_m.x(), bound.x0_m - 1e-9);
    EXPECT_LE(ref.point_m.x(), bound.x1_m + 1e-9);
    EXPECT_GE(ref.point_m.y(), bound.y0_m - 1e-9);
    EXPECT_LE(ref.point_m.y(), bound.y1_m + 1e-9);
  }
}

TEST(HeightfieldTracer, BundlesFromSeveralOriginsShareOneBound) {
  // Four 19-ray beams from four origins up to ~1 m apart (consecutive pulses of a moving
  // sensor), near nadir and oblique: the one bound holds every ray's reference hit, and each
  // ray traced from its own origin finds it.
  auto src = make_source(rough, 0.1, 48, {-2, -2}, {2, 2}, 0.0, 3.2);
  for (const auto model : {SurfaceModel::kBilinear, SurfaceModel::kTriangulated}) {
    const HeightfieldTracer tracer(src, model);
    std::mt19937_64 rng(29);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    int valid = 0;
    for (int b = 0; b < 300; ++b) {
      const Vector3d o(3.0 * u(rng), 3.0 * u(rng), 8.0 + 4.0 * u(rng));
      const double tilt = b % 2 == 0 ? 0.15 : 0.8;
      const Vector3d axis = Vector3d(tilt * u(rng), tilt * u(rng), -1.0).normalized();
      const Vector3d step = (b % 3 == 0 ? 0.3 : 0.002) * Vector3d(u(rng), u(rng), u(rng));
      std::vector<Vector3d> origins;
      std::vector<Vector3d> dirs;
      add_four_beams(rng, o, axis, step, origins, dirs);
      const BundleBound bound = tracer.bound_bundle(origins, dirs);
      ASSERT_TRUE(bound.has_top) << b;
      valid += bound.valid ? 1 : 0;
      std::vector<RayHit> got(dirs.size());
      tracer.trace_bundle(origins, dirs, 100.0, bound, got);
      for (std::size_t k = 0; k < dirs.size(); ++k) {
        SCOPED_TRACE("bundle " + std::to_string(b) + ", ray " + std::to_string(k));
        expect_hit_within_bound(got[k], tracer.trace_reference(Ray{origins[k], dirs[k], 100.0}),
                                bound);
      }
    }
    EXPECT_GT(valid, 250);
  }
  const HeightfieldTracer tracer(src);
  const std::vector<Vector3d> two_origins(2, Vector3d(0.0, 0.0, 5.0));
  const std::vector<Vector3d> three_dirs(3, Vector3d(0.0, 0.0, -1.0));
  std::vector<RayHit> hits(3);
  EXPECT_THROW((void)tracer.bound_bundle(two_origins, three_dirs), std::invalid_argument);
  EXPECT_THROW(tracer.trace_bundle(two_origins, three_dirs, 10.0, BundleBound{}, hits),
               std::invalid_argument);
  // Every ray's origin and direction is checked, an upward ray's too.
  std::vector<Vector3d> origins(3, Vector3d(0.0, 0.0, 5.0));
  std::vector<Vector3d> dirs = {Vector3d(0.0, 0.0, -1.0), Vector3d(0.0, 0.0, 1.0),
                                Vector3d(0.0, 0.0, -1.0)};
  origins[1].x() = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW((void)tracer.bound_bundle(origins, dirs), std::invalid_argument);
  EXPECT_THROW(tracer.trace_bundle(origins, dirs, 10.0, BundleBound{}, hits),
               std::invalid_argument);
  origins[1].x() = 0.0;
  dirs[2] = Vector3d(0.0, 0.1, -1.0);  // not unit
  EXPECT_THROW((void)tracer.bound_bundle(origins, dirs), std::invalid_argument);
  EXPECT_THROW(tracer.trace_bundle(origins, dirs, 10.0, BundleBound{}, hits),
               std::invalid_argument);
  dirs[2] = Vector3d(0.0, 0.0, -1.0);
  EXPECT_THROW(tracer.trace_bundle(origins, dirs, -1.0, BundleBound{}, hits),
               std::invalid_argument);
  EXPECT_NO_THROW(
      tracer.trace_bundle(origins, dirs, 10.0, tracer.bound_bundle(origins, dirs), hits));
  EXPECT_EQ(hits[1].kind, HitKind::kMiss);  // upward: the map has no ceiling
  EXPECT_EQ(hits[0].kind, HitKind::kSurface);
}

TEST(HeightfieldTracer, ObliqueBundlesMarchToTheirBoundFromOnAndOffTheMap) {
  // Oblique bundles (30 to 80 deg off nadir), from origins on the map and off it (entering over
  // the map's side, some below the edge's height: map-edge hits), 8 x 8 packets and 19-ray
  // beams: the march's top holds for every ray (no reference hit above it), the full bound holds
  // where it is valid, and every ray's hit is the reference march's. Map: x, y in [-9.6, 14.4] m.
  auto src = make_source(rough, 0.1, 48, {-2, -2}, {2, 2}, 0.0, 3.2);
  for (const auto model : {SurfaceModel::kBilinear, SurfaceModel::kTriangulated}) {
    const HeightfieldTracer tracer(src, model);
    std::mt19937_64 rng(23);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    int with_top = 0;
    int valid = 0;
    int edge_hits = 0;
    int hits = 0;
    for (int b = 0; b < 600; ++b) {
      const bool off_map = b % 2 == 0;
      const Vector3d origin =
          off_map ? Vector3d(-14.0 + 3.0 * u(rng), 2.0 + 8.0 * u(rng),
                             (b % 6 == 0 ? 2.0 : 4.0) + 3.0 * (1.0 + u(rng)))
                  : Vector3d(2.0 + 8.0 * u(rng), 2.0 + 8.0 * u(rng), 4.0 + 6.0 * (1.0 + u(rng)));
      const double off = (55.0 + 25.0 * u(rng)) * M_PI / 180.0;
      const double az = off_map ? 0.4 * u(rng) : M_PI * u(rng);  // off the map: toward +x
      const Vector3d axis(std::sin(off) * std::cos(az), std::sin(off) * std::sin(az),
                          -std::cos(off));
      const Vector3d ex = axis.unitOrthogonal();
      const Vector3d ey = axis.cross(ex);
      const double spread = (b % 3 == 0 ? 0.02 : 0.002) * (0.5 + 0.5 * u(rng));  // [rad]
      std::vector<Vector3d> dirs;
      const int count = b % 4 == 1 ? 19 : 64;
      for (int k = 0; k < count; ++k) {
        const double i = count == 64 ? (k % 8) / 7.0 - 0.5 : 0.5 * u(rng);
        const double j = count == 64 ? (k / 8) / 7.0 - 0.5 : 0.5 * u(rng);
        dirs.push_back((axis + spread * (i * ex + j * ey)).normalized());
      }
      const BundleBound bound = tracer.bound_bundle(origin, dirs);
      with_top += bound.has_top ? 1 : 0;
      valid += bound.valid ? 1 : 0;
      std::vector<RayHit> got(dirs.size());
      tracer.trace_bundle(origin, dirs, 500.0, bound, got);
      for (std::size_t k = 0; k < dirs.size(); ++k) {
        const RayHit ref = tracer.trace_reference(Ray{origin, dirs[k], 500.0});
        ASSERT_EQ(got[k].kind, ref.kind) << "bundle " << b << " ray " << k;
        if (!ref.hit()) {
          continue;
        }
        ++hits;
        edge_hits += ref.kind == HitKind::kMapEdge ? 1 : 0;
        ASSERT_NEAR(got[k].range_m, ref.range_m, 1e-9 * (1.0 + ref.range_m)) << b << " " << k;
        EXPECT_NEAR(got[k].normal.dot(ref.normal), 1.0, 1e-9);
        if (bound.has_top) {
          ASSERT_LE(ref.point_m.z(), bound.top_m + 1e-9) << b << " " << k;
        }
        if (bound.valid) {
          ASSERT_GE(ref.point_m.z(), bound.low_m - 1e-9) << b << " " << k;
          EXPECT_GE(ref.point_m.x(), bound.x0_m - 1e-9);
          EXPECT_LE(ref.point_m.x(), bound.x1_m + 1e-9);
          EXPECT_GE(ref.point_m.y(), bound.y0_m - 1e-9);
          EXPECT_LE(ref.point_m.y(), bound.y1_m + 1e-9);
        }
      }
    }
    EXPECT_EQ(with_top, 600);  // every bundle here descends
    EXPECT_GT(valid, 250);     // the rest end near the map's side or pass over its far edge
    EXPECT_GT(edge_hits, 100);
    EXPECT_GT(hits, 18000);
  }
}

TEST(HeightfieldTracer, BundleOfUpwardOrBelowSurfaceRaysIsTracedAlone) {
  auto src = make_source(rough, 0.1, 48, {-2, -2}, {2, 2}, 0.0, 3.2);
  const HeightfieldTracer tracer(src);
  const std::vector<Vector3d> mixed = {Vector3d(0.0, 0.0, -1.0), Vector3d(0.6, 0.0, 0.8)};
  const BundleBound none = tracer.bound_bundle({0.2, 0.3, 6.0}, mixed);
  EXPECT_FALSE(none.valid);
  std::vector<RayHit> got(2);
  tracer.trace_bundle({0.2, 0.3, 6.0}, mixed, 100.0, none, got);
  EXPECT_EQ(got[0].kind, HitKind::kSurface);
  EXPECT_EQ(got[1].kind, HitKind::kMiss);
  // An origin under the surface: every ray reports it.
  const std::vector<Vector3d> down = {Vector3d(0.0, 0.0, -1.0), Vector3d(0.0, 0.6, -0.8)};
  tracer.trace_bundle({0.2, 0.3, 0.5}, down, 100.0, tracer.bound_bundle({0.2, 0.3, 0.5}, down),
                      got);
  EXPECT_EQ(got[0].kind, HitKind::kOriginBelowSurface);
  EXPECT_EQ(got[1].kind, HitKind::kOriginBelowSurface);
  std::vector<RayHit> wrong(1);
  EXPECT_THROW(tracer.trace_bundle({0.0, 0.0, 6.0}, down, 100.0, none, wrong),
               std::invalid_argument);
  const std::vector<Vector3d> not_unit = {Vector3d(0.0, 0.0, -2.0)};
  EXPECT_THROW((void)tracer.bound_bundle({0.0, 0.0, 6.0}, not_unit), std::invalid_argument);
}

TEST(HeightfieldTracer, BeamBoundsMarchedFromTheirGroupsBoundHoldEveryHit) {
  // Four 19-ray beams of consecutive pulses bounded together, then each beam from the group's
  // bound (bound_bundle(origin, beam, group)) and narrowed to the beam's box between the group's
  // heights (narrow_bound): near nadir and oblique (up to ~70 deg), on rough ground and on hills
  // with 20 m of relief. Each beam's bound is within the group's heights, its narrowed box within
  // the group's box, each holds every reference hit of its rays, and trace_bundle and
  // trace_bundles with them find them.
  const auto hills = [](double x, double y) {
    return 10.0 + 10.0 * std::sin(0.25 * x) * std::cos(0.2 * y) + rough(x, y);
  };
  for (const bool hilly : {false, true}) {
    auto src = hilly ? make_source(hills, 0.1, 48, {-2, -2}, {2, 2}, -1.0, 22.5)
                     : make_source(rough, 0.1, 48, {-2, -2}, {2, 2}, 0.0, 3.2);
    const HeightfieldTracer tracer(src);
    std::mt19937_64 rng(37);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    int valid = 0;
    int tighter = 0;
    int narrower = 0;
    for (int b = 0; b < 200; ++b) {
      const Vector3d o(3.0 * u(rng), 3.0 * u(rng), (hilly ? 30.0 : 8.0) + 4.0 * u(rng));
      const double tilt = b % 2 == 0 ? 0.15 : 2.5;
      const Vector3d axis = Vector3d(tilt * u(rng), tilt * u(rng), -1.0).normalized();
      const Vector3d step = (b % 3 == 0 ? 0.3 : 0.02) * Vector3d(u(rng), u(rng), 0.1 * u(rng));
      std::vector<Vector3d> origins;
      std::vector<Vector3d> dirs;
      add_four_beams(rng, o, axis, step, origins, dirs);
      const BundleBound group = tracer.bound_bundle(origins, dirs);
      ASSERT_TRUE(group.has_top) << b;
      std::vector<BundleBound> beams(4);
      for (std::size_t g = 0; g < 4; ++g) {
        const std::span<const Vector3d> beam = std::span(dirs).subspan(19 * g, 19);
        const BundleBound& bound = beams[g] = tracer.bound_bundle(origins[19 * g], beam, group);
        ASSERT_TRUE(bound.has_top) << b << " " << g;
        EXPECT_LE(bound.top_m, group.top_m) << b << " " << g;
        if (group.valid) {
          EXPECT_GE(bound.low_m, group.low_m) << b << " " << g;
        }
        valid += bound.valid ? 1 : 0;
        tighter += bound.top_m < group.top_m - 1e-6 ? 1 : 0;
        // The group's heights over this beam's own box: no march.
        const BundleBound narrow = tracer.narrow_bound(origins[19 * g], beam, group);
        ASSERT_EQ(narrow.valid, group.valid) << b << " " << g;
        if (narrow.valid) {
          EXPECT_EQ(narrow.top_m, group.top_m);
          EXPECT_EQ(narrow.low_m, group.low_m);
          EXPECT_GE(narrow.x0_m, group.x0_m);
          EXPECT_LE(narrow.x1_m, group.x1_m);
          EXPECT_GE(narrow.y0_m, group.y0_m);
          EXPECT_LE(narrow.y1_m, group.y1_m);
          narrower += (narrow.x1_m - narrow.x0_m) * (narrow.y1_m - narrow.y0_m) <
                              0.5 * (group.x1_m - group.x0_m) * (group.y1_m - group.y0_m)
                          ? 1
                          : 0;
        }
        std::vector<RayHit> got(19);
        std::vector<RayHit> got_narrow(19);
        tracer.trace_bundle(origins[19 * g], beam, 100.0, bound, got);
        tracer.trace_bundle(origins[19 * g], beam, 100.0, narrow, got_narrow);
        for (std::size_t k = 0; k < 19; ++k) {
          SCOPED_TRACE("group " + std::to_string(b) + ", beam " + std::to_string(g) + ", ray " +
                       std::to_string(k));
          const RayHit ref = tracer.trace_reference(Ray{origins[19 * g], beam[k], 100.0});
          expect_hit_within_bound(got[k], ref, bound);
          if (narrow.valid) {
            expect_hit_within_bound(got_narrow[k], ref, narrow);
          }
        }
      }
      std::vector<RayHit> all(dirs.size());
      tracer.trace_bundles(origins, dirs, beams, 100.0, all);
      for (std::size_t k = 0; k < dirs.size(); ++k) {
        const RayHit ref = tracer.trace_reference(Ray{origins[k], dirs[k], 100.0});
        ASSERT_EQ(all[k].kind, ref.kind) << b << " " << k;
        if (ref.hit()) {
          EXPECT_NEAR(all[k].range_m, ref.range_m, 1e-9 * (1.0 + ref.range_m)) << b << " " << k;
        }
      }
    }
    EXPECT_GT(valid, 350) << hilly;     // of 800; the others leave the map
    EXPECT_GT(tighter, 200) << hilly;   // the beams' own marches go on below the group's top
    EXPECT_GT(narrower, 100) << hilly;  // a beam's box is well inside the group's
    std::printf(
        "%s: %d of 800 beam bounds valid, %d below the group's top, %d narrowed boxes "
        "under half the group's\n",
        hilly ? "hills" : "rough", valid, tighter, narrower);
  }
  // narrow_bound needs a valid bound and descending rays from at or above its top.
  const HeightfieldTracer tracer(make_source(rough, 0.1, 48, {-2, -2}, {2, 2}, 0.0, 3.2));
  const std::vector<Vector3d> down = {Vector3d(0.0, 0.0, -1.0),
                                      Vector3d(0.01, 0.0, -1.0).normalized()};
  const BundleBound bound = tracer.bound_bundle(Vector3d(0.0, 0.0, 8.0), down);
  ASSERT_TRUE(bound.valid);
  EXPECT_TRUE(tracer.narrow_bound(Vector3d(0.0, 0.0, 8.0), down, bound).valid);
  EXPECT_FALSE(tracer.narrow_bound(Vector3d(0.0, 0.0, 8.0), down, BundleBound{}).valid);
  EXPECT_FALSE(tracer.narrow_bound(Vector3d(0.0, 0.0, bound.top_m - 0.5), down, bound).valid);
  const std::vector<Vector3d> up = {Vector3d(0.0, 0.0, -1.0), Vector3d(0.0, 0.6, 0.8)};
  EXPECT_FALSE(tracer.narrow_bound(Vector3d(0.0, 0.0, 8.0), up, bound).valid);
  const std::vector<Vector3d> bad = {Vector3d(0.0, 0.0, -1.0), Vector3d(0.0, 0.0, -2.0)};
  EXPECT_THROW((void)tracer.narrow_bound(Vector3d(0.0, 0.0, 8.0), bad, bound),
               std::invalid_argument);
}

TEST(HeightfieldTracer, BundlesWithTheirOwnBoundsGiveEachBundlesOwnHits) {
  // trace_bundles on 1 to 6 consecutive 19-ray beams at once, each with its own bound, over
  // 4.8 m tiles: near nadir and oblique, beams far apart (their bounds in different tiles or
  // spanning several), some with an upward ray (no shared start), some from below the surface.
  // Every hit is, bit for bit, the one trace_bundle finds for that beam with its bound alone,
  // and the reference march's.
  auto src = make_source(rough, 0.1, 48, {-2, -2}, {2, 2}, 0.0, 3.2);
  for (const auto model : {SurfaceModel::kBilinear, SurfaceModel::kTriangulated}) {
    const HeightfieldTracer tracer(src, model);
    std::mt19937_64 rng(31);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    int several_tiles = 0;
    for (int g = 0; g < 240; ++g) {
      const std::size_t beams = 1 + static_cast<std::size_t>(g % 6);
      const double tilt = g % 3 == 0 ? 0.1 : 1.0;
      const double apart = g % 4 == 0 ? 3.0 : 0.05;  // [m] between consecutive beams
      const Vector3d o(6.0 * u(rng), 6.0 * u(rng), 5.0 + 2.0 * u(rng));
      const Vector3d axis = Vector3d(tilt * u(rng), tilt * u(rng), -1.0).normalized();
      std::vector<Vector3d> origins;
      std::vector<Vector3d> dirs;
      std::vector<BundleBound> bounds;
      for (std::size_t b = 0; b < beams; ++b) {
        Vector3d origin = o + apart * static_cast<double>(b) * Vector3d(1.0, 0.3, 0.0);
        if (g % 10 == 7 && b == beams - 1) {
          origin.z() = 0.5;  // under the surface (which is above 0.5 m everywhere)
        }
        std::vector<Vector3d> beam;
        for (int k = 0; k < 19; ++k) {
          beam.push_back((axis + 0.004 * Vector3d(u(rng), u(rng), 0.0)).normalized());
        }
        if (g % 10 == 3 && b == 0) {
          beam[5] = Vector3d(0.3, 0.0, 1.0).normalized();  // upward
        }
        bounds.push_back(tracer.bound_bundle(origin, beam));
        for (const Vector3d& d : beam) {
          origins.push_back(origin);
          dirs.push_back(d);
        }
      }
      std::vector<RayHit> got(dirs.size());
      tracer.trace_bundles(origins, dirs, bounds, 100.0, got);
      bool tiles_differ = false;
      for (std::size_t b = 0; b < beams; ++b) {
        const std::span<const Vector3d> beam = std::span(dirs).subspan(19 * b, 19);
        std::vector<RayHit> alone(19);
        tracer.trace_bundle(origins[19 * b], beam, 100.0, bounds[b], alone);
        for (std::size_t k = 0; k < 19; ++k) {
          const RayHit& h = got[19 * b + k];
          SCOPED_TRACE("group " + std::to_string(g) + ", beam " + std::to_string(b) + ", ray " +
                       std::to_string(k));
          ASSERT_EQ(h.kind, alone[k].kind);
          EXPECT_EQ(h.range_m, alone[k].range_m);
          EXPECT_EQ(h.point_m, alone[k].point_m);
          EXPECT_EQ(h.normal, alone[k].normal);
          const RayHit ref = tracer.trace_reference(Ray{origins[19 * b], beam[k], 100.0});
          ASSERT_EQ(h.kind, ref.kind);
          if (ref.hit()) {
            EXPECT_NEAR(h.range_m, ref.range_m, 1e-9 * (1.0 + ref.range_m));
          }
        }
        tiles_differ =
            tiles_differ || std::floor(bounds[b].x0_m / 4.8) != std::floor(bounds[0].x0_m / 4.8);
      }
      several_tiles += tiles_differ ? 1 : 0;
    }
    EXPECT_GT(several_tiles, 40);  // the groups whose beams' boxes start in different tiles
  }
}

TEST(HeightfieldTracer, EveryRayOfABundleIsValidatedWhereverItIs) {
  // The bundle checks run two values at a time with a tail: a bad origin or direction at any
  // place of bundles of odd and even sizes is found by every bundle call.
  auto src = make_source(rough, 0.1, 48, {-2, -2}, {2, 2}, 0.0, 3.2);
  const HeightfieldTracer tracer(src);
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const Vector3d good_origin(0.2, 0.3, 6.0);
  const Vector3d good_dir = Vector3d(0.1, -0.2, -1.0).normalized();
  const std::vector<Vector3d> bad_origins = {Vector3d(nan, 0.3, 6.0), Vector3d(0.2, inf, 6.0),
                                             Vector3d(0.2, 0.3, -inf)};
  const std::vector<Vector3d> bad_dirs = {Vector3d(0.0, 0.0, nan), 1.001 * good_dir,
                                          0.999 * good_dir, Vector3d::Zero(),
                                          Vector3d(inf, 0.0, -1.0)};
  for (std::size_t n : {1U, 2U, 3U, 4U, 5U, 8U, 19U}) {
    for (std::size_t k = 0; k < n; ++k) {
      SCOPED_TRACE("bundle of " + std::to_string(n) + ", ray " + std::to_string(k));
      std::vector<RayHit> hits(n);
      const std::vector<BundleBound> bounds(1);
      for (const Vector3d& bad : bad_origins) {
        std::vector<Vector3d> origins(n, good_origin);
        const std::vector<Vector3d> dirs(n, good_dir);
        origins[k] = bad;
        EXPECT_THROW((void)tracer.bound_bundle(origins, dirs), std::invalid_argument);
        EXPECT_THROW(tracer.trace_bundle(origins, dirs, 10.0, BundleBound{}, hits),
                     std::invalid_argument);
        EXPECT_THROW(tracer.trace_bundles(origins, dirs, bounds, 10.0, hits),
                     std::invalid_argument);
      }
      for (const Vector3d& bad : bad_dirs) {
        const std::vector<Vector3d> origins(n, good_origin);
        std::vector<Vector3d> dirs(n, good_dir);
        dirs[k] = bad;
        EXPECT_THROW((void)tracer.bound_bundle(good_origin, dirs), std::invalid_argument);
        EXPECT_THROW((void)tracer.bound_bundle(origins, dirs), std::invalid_argument);
        EXPECT_THROW(tracer.trace_bundle(good_origin, dirs, 10.0, BundleBound{}, hits),
                     std::invalid_argument);
        EXPECT_THROW(tracer.trace_bundle(origins, dirs, 10.0, BundleBound{}, hits),
                     std::invalid_argument);
        EXPECT_THROW(tracer.trace_bundles(origins, dirs, bounds, 10.0, hits),
                     std::invalid_argument);
      }
      // The good bundle passes (directions within 1e-6 of unit length too).
      const std::vector<Vector3d> origins(n, good_origin);
      std::vector<Vector3d> dirs(n, good_dir);
      dirs[k] *= 1.0 + 0.9e-6;
      EXPECT_NO_THROW(
          tracer.trace_bundle(origins, dirs, 10.0, tracer.bound_bundle(origins, dirs), hits));
      EXPECT_NO_THROW(tracer.trace_bundles(origins, dirs, bounds, 10.0, hits));
    }
  }
}

TEST(HeightfieldTracer, TileMemoryStaysUnderItsCapAndResultsDoNotChange) {
  // 10 x 10 tiles of 48 cells; a cap of ~3 tiles. Rays sweep the whole map, so tiles are dropped
  // and rebuilt; after every call the held bytes are within the cap, and every hit is the one an
  // uncapped tracer finds.
  auto src = make_source(rough, 0.1, 48, {-5, -5}, {4, 4}, 0.0, 3.2);
  const HeightfieldTracer uncapped(src);
  (void)uncapped.trace(make_ray({0.0, 0.0, 5.0}, {0.0, 0.0, -1.0}));
  const std::size_t one_tile = uncapped.held_bytes();
  ASSERT_GT(one_tile, 49U * 49U * sizeof(float));
  const HeightfieldTracer capped(src, SurfaceModel::kBilinear, TracerLimits{3 * one_tile + 100});
  std::mt19937_64 rng(23);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int k = 0; k < 3000; ++k) {
    const Vector3d origin(23.0 * u(rng), 23.0 * u(rng), 4.0 + 3.0 * (0.5 + 0.5 * u(rng)));
    const Ray ray = make_ray(origin, {u(rng), u(rng), -0.2 - 0.5 * (0.5 + 0.5 * u(rng))});
    const RayHit a = capped.trace(ray);
    const RayHit b = uncapped.trace(ray);
    ASSERT_EQ(a.kind, b.kind) << k;
    if (b.hit()) {
      ASSERT_EQ(a.range_m, b.range_m) << k;
    }
    ASSERT_LE(capped.held_bytes(), 3 * one_tile + 100) << k;
    ASSERT_LE(capped.tiles_prepared(), 3U);
  }
  EXPECT_GT(capped.tiles_evicted(), 100U);
  EXPECT_GT(capped.tiles_built(), 100U);
  EXPECT_EQ(uncapped.tiles_evicted(), 0U);
  // A cap below one tile still works: one tile at a time.
  const HeightfieldTracer tiny(src, SurfaceModel::kBilinear, TracerLimits{1});
  const Ray across = make_ray({-23.0, 0.5, 3.4}, {1.0, 0.0, -0.002});
  EXPECT_EQ(tiny.trace(across).range_m, uncapped.trace(across).range_m);
  EXPECT_LE(tiny.held_bytes(), one_tile);
  EXPECT_THROW(HeightfieldTracer(src, SurfaceModel::kBilinear, TracerLimits{0}),
               std::invalid_argument);
}

// A source that breaks the HeightSource contract at one node of tile (0, 0): a height it did
// not declare (NaN, or above its max_height_m).
class BadNodeSource : public terrain::HeightSource {
 public:
  explicit BadNodeSource(float bad) : bad_(bad) {}
  double cell_m() const override { return 0.5; }
  int tile_cells() const override { return 8; }
  TileIndex tile_min() const override { return {0, 0}; }
  TileIndex tile_max() const override { return {1, 0}; }
  float min_height_m() const override { return 0.0F; }
  float max_height_m() const override { return 1.0F; }
  std::shared_ptr<const terrain::TileHeights> tile(TileIndex index) const override {
    auto t = std::make_shared<terrain::TileHeights>();
    t->index = index;
    t->cells = 8;
    t->cell_m = 0.5;
    t->surface_m.assign(81, 0.5F);
    if (index.x == 0) {
      t->surface_m[3 * 9 + 5] = bad_;  // node (5, 3)
    }
    t->smooth_m = t->surface_m;
    t->min_m = 0.5F;
    t->max_m = 0.5F;
    return t;
  }

 private:
  float bad_;
};

TEST(HeightfieldTracer, RefusesATileWithAHeightItsSourceDidNotDeclare) {
  // The marches clip to the declared bounds and the hierarchy skips a NaN, so such a node would
  // be traced wrongly without a word (each case fails with the check taken out).
  for (const float bad : {std::numeric_limits<float>::quiet_NaN(), 7.0F, -0.5F}) {
    const HeightfieldTracer tracer(std::make_shared<BadNodeSource>(bad));
    // Tile (1, 0) is good and traces; tile (0, 0) is refused, naming the tile and the node.
    EXPECT_NEAR(tracer.trace(make_ray({6.0, 2.0, 10.0}, {0.0, 0.0, -1.0})).range_m, 9.5, 1e-9);
    try {
      (void)tracer.trace(make_ray({2.6, 1.6, 10.0}, {0.0, 0.0, -1.0}));
      ADD_FAILURE() << "no throw for height " << bad;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("tile (0, 0) node (5, 3)"), std::string::npos)
          << e.what();
    }
  }
}

TEST(HeightfieldTracer, CappedTracerSharedByThreadsGivesTheUncappedHits) {
  // Two threads trace through one tracer whose cap holds ~2 tiles, so tiles are dropped while the
  // other thread may be walking them (retired, freed only when no call is in flight).
  auto src = make_source(rough, 0.1, 48, {-5, -5}, {4, 4}, 0.0, 3.2);
  const HeightfieldTracer uncapped(src);
  (void)uncapped.trace(make_ray({0.0, 0.0, 5.0}, {0.0, 0.0, -1.0}));
  const std::size_t one_tile = uncapped.held_bytes();
  const HeightfieldTracer capped(src, SurfaceModel::kBilinear, TracerLimits{2 * one_tile});
  std::vector<Ray> rays;
  std::mt19937_64 rng(29);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int k = 0; k < 4000; ++k) {
    const Vector3d origin(23.0 * u(rng), 23.0 * u(rng), 4.0 + 3.0 * (0.5 + 0.5 * u(rng)));
    rays.push_back(make_ray(origin, {u(rng), u(rng), -0.2 - 0.5 * (0.5 + 0.5 * u(rng))}));
  }
  std::vector<double> got(rays.size());
  const auto work = [&](std::size_t first) {
    for (std::size_t k = first; k < rays.size(); k += 2) {
      got[k] = capped.trace(rays[k]).range_m;
    }
  };
  std::thread a(work, 0);
  std::thread b(work, 1);
  a.join();
  b.join();
  for (std::size_t k = 0; k < rays.size(); ++k) {
    ASSERT_EQ(got[k], uncapped.trace(rays[k]).range_m) << k;
  }
  EXPECT_GT(capped.tiles_evicted(), 100U);
  // Both calls have returned: every dropped tile is freed, the live ones fit the cap.
  EXPECT_LE(capped.held_bytes(), 2 * one_tile);
}

TEST(HeightfieldTracer, FootprintPlaneOfATiltedPlaneIsExactAndBoundsRoughness) {
  // A plane (dyadic grid, exact in float) is its own fit: zero deviation, gradient bounds equal to
  // its slopes. Adding +-a bumps on the nodes gives a deviation of at most a (plus the fit's
  // shift).
  const double sx = 0.25;
  const double sy = -0.375;
  auto plane = make_source([&](double x, double y) { return sx * x + sy * y + 10.0; }, 0.125, 32,
                           {-4, -4}, {3, 3}, -20.0, 40.0);
  const HeightfieldTracer tracer(plane);
  const std::vector<Vector3d> dirs = {Vector3d(0.0, 0.0, -1.0),
                                      Vector3d(0.01, 0.0, -1.0).normalized(),
                                      Vector3d(0.0, 0.01, -1.0).normalized()};
  const BundleBound bound = tracer.bound_bundle({1.3, -0.7, 100.0}, dirs);
  ASSERT_TRUE(bound.valid);
  const FootprintPlane fp = tracer.footprint_plane(bound);
  ASSERT_TRUE(fp.valid);
  EXPECT_NEAR(fp.slope_x, sx, 1e-12);
  EXPECT_NEAR(fp.slope_y, sy, 1e-12);
  EXPECT_NEAR(fp.z_c_m, sx * fp.x_c_m + sy * fp.y_c_m + 10.0, 1e-9);
  EXPECT_LT(fp.deviation_m, 1e-8);
  EXPECT_NEAR(fp.grad_x_lo, sx, 1e-9);
  EXPECT_NEAR(fp.grad_x_hi, sx, 1e-9);
  EXPECT_NEAR(fp.grad_y_lo, sy, 1e-9);
  EXPECT_NEAR(fp.grad_y_hi, sy, 1e-9);

  // Checkerboard bumps of +-0.01 m: the fitted plane stays the tilted one (the bumps average out
  // over an even grid, or shift it by at most 0.01), so the deviation is in [0.01, 0.02].
  auto bumpy = make_source(
      [&](double x, double y) {
        const auto i = static_cast<long>(std::lround(x / 0.125));
        const auto j = static_cast<long>(std::lround(y / 0.125));
        return sx * x + sy * y + 10.0 + ((i + j) % 2 == 0 ? 0.01 : -0.01);
      },
      0.125, 32, {-4, -4}, {3, 3}, -20.0, 40.0);
  const HeightfieldTracer tb(bumpy);
  const FootprintPlane fb = tb.footprint_plane(tb.bound_bundle({1.3, -0.7, 100.0}, dirs));
  ASSERT_TRUE(fb.valid);
  EXPECT_GE(fb.deviation_m, 0.01 - 1e-6);
  EXPECT_LE(fb.deviation_m, 0.02 + 1e-6);
  // Edge differences are sx * 0.125 +- 0.02: gradients sx +- 0.16.
  // The anchored one-pass variant: the plane itself gives exactly the bump amplitude, and a
  // smaller allowed deviation rejects it.
  const BundleBound bb = tb.bound_bundle({1.3, -0.7, 100.0}, dirs);
  const Vector3d anchor(1.3, -0.7, sx * 1.3 + sy * -0.7 + 10.0);
  const FootprintPlane fa = tb.footprint_plane(bb, anchor, sx, sy, 1.0);
  ASSERT_TRUE(fa.valid);
  EXPECT_NEAR(fa.deviation_m, 0.01, 1e-5);
  EXPECT_NEAR(fa.grad_x_lo, fb.grad_x_lo, 1e-12);
  EXPECT_FALSE(tb.footprint_plane(bb, anchor, sx, sy, 0.005).valid);
  const FootprintPlane exact = tracer.footprint_plane(bound, anchor, sx, sy, 1e-3);
  ASSERT_TRUE(exact.valid);
  EXPECT_LT(exact.deviation_m, 1e-8);
  // (float node heights near 10 m: ~1e-6 m steps, 1e-5 in gradient)
  EXPECT_NEAR(fb.grad_x_lo, sx - 0.16, 2e-5);
  EXPECT_NEAR(fb.grad_x_hi, sx + 0.16, 2e-5);
}

TEST(HeightfieldTracer, PrefetchChangesNothing) {
  auto src = make_source(rough, 0.1, 48, {-2, -2}, {2, 2}, 0.0, 3.2);
  const HeightfieldTracer tracer(src);
  const Ray ray = make_ray({0.3, 0.2, 8.0}, {0.1, 0.05, -1.0});
  const RayHit before = tracer.trace(ray);
  tracer.prefetch(-1.0, -1.0, 1.0, 1.0);
  tracer.prefetch(-100.0, -100.0, 100.0, 100.0);  // too large: ignored
  tracer.prefetch(50.0, 50.0, 60.0, 60.0);        // off the map
  EXPECT_EQ(tracer.trace(ray).range_m, before.range_m);
}

TEST(HeightfieldTracer, ReferenceAgreesWithFineRayMarch) {
  // An independent check of both tracers: march in steps of 1 mm and find the first point at or
  // below the surface height.
  auto src = make_source(rough, 0.1, 48, {-1, -1}, {0, 0}, 0.0, 3.2);
  const HeightfieldTracer tracer(src);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int k = 0; k < 60; ++k) {
    const Vector3d origin(-2.4 + 1.5 * u(rng), -2.4 + 1.5 * u(rng), 3.3);
    const Vector3d dir = Vector3d(u(rng), u(rng), -0.3 - 0.5 * (0.5 + 0.5 * u(rng))).normalized();
    const RayHit hit = tracer.trace(make_ray(origin, dir));
    double expected = -1.0;
    for (double t = 0.0; t < 30.0; t += 1e-3) {
      const Vector3d p = origin + t * dir;
      const double h = tracer.height_at(p.x(), p.y());
      if (std::isnan(h)) {
        break;
      }
      if (p.z() <= h) {
        expected = t;
        break;
      }
    }
    if (expected < 0.0) {
      EXPECT_FALSE(hit.hit()) << k;
    } else {
      ASSERT_TRUE(hit.hit()) << k;
      EXPECT_LE(hit.range_m, expected + 1e-9) << k;
      EXPECT_GT(hit.range_m, expected - 1e-3 - 1e-9) << k;
    }
  }
}

class FlatMap : public ::testing::Test {
 protected:
  std::shared_ptr<FunctionHeightSource> src_ =
      make_source([](double, double) { return 2.0; }, 0.1, 16, {0, 0}, {3, 3}, 2.0, 2.0);
  HeightfieldTracer tracer_{src_};
};

TEST_F(FlatMap, GrazingRayHitsFarAway) {
  // Descends 1e-6 m per metre from 2 micrometres above the plane: hits 2 m further.
  const Vector3d dir = Vector3d(1.0, 0.3, -1e-6).normalized();
  const RayHit hit = tracer_.trace(make_ray({0.5, 0.5, 2.0 + 2e-6}, dir));
  ASSERT_EQ(hit.kind, HitKind::kSurface);
  EXPECT_NEAR(hit.range_m, 2e-6 / -dir.z(), 1e-6);
}

TEST_F(FlatMap, HorizontalRayAboveMissesAndOnSurfaceHitsAtZero) {
  EXPECT_FALSE(tracer_.trace(make_ray({0.5, 0.5, 2.001}, {1.0, 0.0, 0.0})).hit());
  const RayHit on = tracer_.trace(make_ray({0.5, 0.5, 2.0}, {1.0, 0.0, 0.0}));
  EXPECT_EQ(on.kind, HitKind::kOriginBelowSurface);
  EXPECT_EQ(on.range_m, 0.0);
}

TEST_F(FlatMap, OriginBelowSurfaceReportsZeroRange) {
  for (const Vector3d& dir : {Vector3d(0, 0, 1), Vector3d(0, 0, -1), Vector3d(1, 0, 0)}) {
    const RayHit hit = tracer_.trace(make_ray({3.0, 3.0, 1.0}, dir));
    EXPECT_EQ(hit.kind, HitKind::kOriginBelowSurface);
    EXPECT_EQ(hit.range_m, 0.0);
  }
}

TEST_F(FlatMap, RayEnteringFromOutsideBelowTheEdgeHitsTheMapEdge) {
  const RayHit hit = tracer_.trace(make_ray({-5.0, 3.0, 1.0}, {1.0, 0.0, 0.0}));
  ASSERT_EQ(hit.kind, HitKind::kMapEdge);
  EXPECT_NEAR(hit.range_m, 5.0, 1e-12);
  EXPECT_EQ(hit.normal, Vector3d(-1.0, 0.0, 0.0));
}

TEST_F(FlatMap, RaysLeavingOrMissingTheMapMiss) {
  EXPECT_FALSE(tracer_.trace(make_ray({3.0, 3.0, 5.0}, {1.0, 0.0, 0.1})).hit());
  EXPECT_FALSE(tracer_.trace(make_ray({-1.0, 3.0, 5.0}, {-1.0, 0.0, -0.1})).hit());
  EXPECT_FALSE(tracer_.trace(make_ray({3.0, 3.0, 5.0}, {1.0, 0.0, -0.1})).hit());  // exits at x=6.4
}

TEST_F(FlatMap, MaxRangeShortOfTheSurfaceMisses) {
  EXPECT_FALSE(tracer_.trace(make_ray({3.0, 3.0, 5.0}, {0.0, 0.0, -1.0}, 2.9)).hit());
  EXPECT_TRUE(tracer_.trace(make_ray({3.0, 3.0, 5.0}, {0.0, 0.0, -1.0}, 3.0)).hit());
}

TEST_F(FlatMap, VerticalRaysOnNodesAndEdgesHit) {
  for (const auto& [x, y] : {std::pair{0.0, 0.0}, std::pair{0.1, 0.2}, std::pair{6.4, 6.4},
                             std::pair{1.6, 0.05}, std::pair{0.05, 1.6}}) {
    const RayHit hit = tracer_.trace(make_ray({x, y, 7.0}, {0.0, 0.0, -1.0}));
    ASSERT_EQ(hit.kind, HitKind::kSurface) << x << " " << y;
    EXPECT_NEAR(hit.range_m, 5.0, 1e-12);
  }
}

TEST(HeightfieldTracer, VeryLongRayFromFarAwayHits) {
  auto src = make_source(rough, 0.1, 32, {-3, -3}, {2, 2}, 0.0, 3.2);
  const HeightfieldTracer tracer(src);
  const Vector3d target(0.37, -0.41, 1.0);
  const Vector3d origin(-1.0e5, 4.0e4, 2.0e4);
  const Vector3d dir = (target - origin).normalized();
  const RayHit fast = tracer.trace(make_ray(origin, dir));
  const RayHit ref = tracer.trace_reference(make_ray(origin, dir));
  ASSERT_TRUE(fast.hit());
  EXPECT_NEAR(fast.range_m, ref.range_m, 1e-7);
  EXPECT_GT(fast.range_m, 1.0e5);
}

TEST(HeightfieldTracer, BadRaysAreRejectedWithTheFieldNamed) {
  auto src = make_source([](double, double) { return 0.0; }, 0.1, 8, {0, 0}, {0, 0}, 0.0, 0.0);
  const HeightfieldTracer tracer(src);
  try {
    (void)tracer.trace(Ray{{0, 0, 1}, {0, 0, -2}, 10.0});
    FAIL() << "expected std::invalid_argument";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("direction"), std::string::npos);
  }
  EXPECT_THROW((void)tracer.trace(Ray{{NAN, 0, 1}, {0, 0, -1}, 10.0}), std::invalid_argument);
  EXPECT_THROW((void)tracer.trace(Ray{{0, 0, 1}, {0, 0, -1}, -1.0}), std::invalid_argument);
  EXPECT_THROW(HeightfieldTracer(nullptr), std::invalid_argument);
}

TEST(HeightfieldTracer, PreparesOnlyTilesTheRaysReach) {
  auto src =
      make_source([](double, double) { return 0.0; }, 0.1, 50, {-50, -50}, {49, 49}, 0.0, 1.0);
  const HeightfieldTracer tracer(src);
  for (int k = 0; k < 100; ++k) {
    const double a = 0.0002 * (k - 50);
    (void)tracer.trace(make_ray({2.5, 2.5, 100.0}, {a, -a, -1.0}));
  }
  // All rays land within 1 m of (2.5, 2.5): the one tile holding that point.
  EXPECT_EQ(src->tiles_generated(), 1U);
  EXPECT_EQ(tracer.tiles_prepared(), 1U);
}

TEST(HeightfieldTracer, HeightBoundsContainEveryNodeInTheBox) {
  auto src = make_source(rough, 0.1, 48, {-2, -2}, {2, 2}, 0.0, 3.2);
  const HeightfieldTracer tracer(src);
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> u(-9.0, 9.0);
  std::uniform_real_distribution<double> w(0.0, 3.0);
  for (int k = 0; k < 50; ++k) {
    const double x0 = u(rng);
    const double y0 = u(rng);
    const double x1 = x0 + w(rng);
    const double y1 = y0 + w(rng);
    const HeightBounds b = tracer.height_bounds(x0, y0, x1, y1);
    ASSERT_TRUE(b.inside_map);
    double lo = 1e9;
    double hi = -1e9;
    for (double y = y0; y <= y1; y += 0.01) {
      for (double x = x0; x <= x1; x += 0.01) {
        const double h = tracer.height_at(x, y);
        lo = std::min(lo, h);
        hi = std::max(hi, h);
      }
    }
    EXPECT_LE(b.min_m, lo + 1e-6);
    EXPECT_GE(b.max_m, hi - 1e-6);
    // Not absurdly loose: within the relief of a few blocks.
    EXPECT_LT(b.max_m - b.min_m, 3.3);
  }
}

}  // namespace
}  // namespace lidar_hil::lidar
