// Rays/s of the heightfield tracer against Intel Embree 3 (grid geometry, RTC_SCENE_FLAG_ROBUST)
// on the same 25 M-cell terrain and the same rays, one core, in one binary (DESIGN.md, "Numbers").
//
// Rays: a 10 deg x 10 deg raster from 500 m above the aim point (Table 1), boresight at 0, 45 and
// 60 deg off nadir, aimed near the map centre. Both tracers get identical float-representable ray
// origins and directions. Our tracer runs twice: with the triangulated surface Embree uses (the
// 1 mm agreement check) and with the bilinear patch (the emulator's default surface).
//
// Two ways to trace: one ray at a time (our trace(), Embree's rtcIntersect1), and coherent
// packets of neighbouring raster rays (ours: 8 x 8 rays per bound_bundle + trace_bundle, the next
// packet bounded and its box prefetched ahead where boxes are wide; Embree: rtcIntersect16 on
// 4 x 4 rays with the coherent context flag, four per 8 x 8 block). Both see the same rays in the
// same order. Every packet hit is checked against our single-ray hit.
//
// Usage: lidar_trace_bench [--json] [--rays N] [--repeats R] [--kernel K] [--no-blocks]
//   --kernel: our packets' vector kernel (TracerLimits::vector_kernel): widest (default),
//   avx2x4, avx2x8, avx512x8, avx512x16, none.
//   --no-blocks: the kernel walks cells only (TracerLimits::vector_block_walk = false).

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <numbers>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Geometry>
#include <embree3/rtcore.h>
#include <sys/resource.h>

#include "bench/lidar/bench_terrain.hpp"
#include "emulator/lidar/heightfield_tracer.hpp"

namespace {

constexpr int kPacket = 8;  // our packets: kPacket x kPacket neighbouring rays

using lidar_hil::bench::BenchTerrain;
using lidar_hil::bench::BenchTerrainConfig;
using lidar_hil::lidar::BundleBound;
using lidar_hil::lidar::HeightfieldTracer;
using lidar_hil::lidar::Ray;
using lidar_hil::lidar::RayHit;
using lidar_hil::lidar::SurfaceModel;

constexpr double kDeg = std::numbers::pi / 180.0;
constexpr double kAltitude_m = 500.0;
constexpr double kFov_rad = 10.0 * kDeg;

bool g_json = false;

void emit(const std::string& bench_case, const std::string& metric, double value,
          const std::string& unit, const std::string& extra = "") {
  if (g_json) {
    std::printf(
        "{\"bench\": \"lidar_trace\", \"case\": \"%s\", \"metric\": \"%s\", \"value\": %.6g, "
        "\"unit\": \"%s\"%s}\n",
        bench_case.c_str(), metric.c_str(), value, unit.c_str(), extra.c_str());
  } else {
    std::printf("%-28s %-34s %14.6g %s%s\n", bench_case.c_str(), metric.c_str(), value,
                unit.c_str(), extra.c_str());
  }
  std::fflush(stdout);
}

double peak_rss_mb() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return static_cast<double>(u.ru_maxrss) / 1024.0;
}

struct RaySet {
  std::vector<Eigen::Vector3f> origin;
  std::vector<Eigen::Vector3f> dir;
};

// Raster of n x n beams over the field of view around a boresight `off_nadir` from the vertical,
// tilted toward -x, from a sensor 500 m above the aim point at slant range 500 / cos(off_nadir).
RaySet make_rays(const BenchTerrain& terrain, double off_nadir_rad, int n) {
  const double map_m = terrain.config().cells_per_side * terrain.config().cell_m;
  const double aim_x = 0.5 * map_m;
  const double aim_y = 0.5 * map_m;
  const int ai = static_cast<int>(std::lround(aim_x / terrain.config().cell_m));
  const double aim_z = terrain.node_height(ai, ai);
  const double slant = kAltitude_m / std::cos(off_nadir_rad);
  const Eigen::Vector3d boresight(std::sin(off_nadir_rad), 0.0, -std::cos(off_nadir_rad));
  const Eigen::Vector3d origin = Eigen::Vector3d(aim_x, aim_y, aim_z) - slant * boresight;
  // Sensor frame: z along the boresight, x in the vertical plane of the tilt, y completing it.
  const Eigen::Vector3d ez = boresight;
  const Eigen::Vector3d ey = Eigen::Vector3d::UnitY();
  const Eigen::Vector3d ex = ey.cross(ez);
  RaySet set;
  set.origin.reserve(static_cast<std::size_t>(n) * static_cast<std::size_t>(n));
  set.dir.reserve(set.origin.capacity());
  // Packet order: 8 x 8 blocks of the raster, row-major inside a block, blocks row-major (n is a
  // multiple of 8).
  for (int k = 0; k < n * n; ++k) {
    const int block = k / (kPacket * kPacket);
    const int in = k % (kPacket * kPacket);
    const int blocks_per_row = n / kPacket;
    const int i = (block % blocks_per_row) * kPacket + in % kPacket;
    const int j = (block / blocks_per_row) * kPacket + in / kPacket;
    const double theta = -0.5 * kFov_rad + (i + 0.5) * kFov_rad / n;
    const double phi = -0.5 * kFov_rad + (j + 0.5) * kFov_rad / n;
    // d_S = (sin th, -sin ph cos th, cos ph cos th), docs/conventions.md.
    const Eigen::Vector3d ds(std::sin(theta), -std::sin(phi) * std::cos(theta),
                             std::cos(phi) * std::cos(theta));
    const Eigen::Vector3d d = (ds.x() * ex + ds.y() * ey + ds.z() * ez).normalized();
    set.origin.push_back(origin.cast<float>());
    set.dir.push_back(d.cast<float>());
  }
  return set;
}

struct EmbreeScene {
  RTCDevice device = nullptr;
  RTCScene scene = nullptr;
  ~EmbreeScene() {
    if (scene != nullptr) rtcReleaseScene(scene);
    if (device != nullptr) rtcReleaseDevice(device);
  }
};

void build_embree(EmbreeScene& es, const BenchTerrain& terrain) {
  es.device = rtcNewDevice("threads=1");
  if (es.device == nullptr) {
    throw std::runtime_error("rtcNewDevice failed");
  }
  es.scene = rtcNewScene(es.device);
  rtcSetSceneFlags(es.scene, RTC_SCENE_FLAG_ROBUST);
  RTCGeometry geom = rtcNewGeometry(es.device, RTC_GEOMETRY_TYPE_GRID);
  const int nodes = terrain.config().cells_per_side + 1;
  const double s = terrain.config().cell_m;
  auto* v = static_cast<float*>(
      rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_VERTEX, 0, RTC_FORMAT_FLOAT3, 3 * sizeof(float),
                              static_cast<std::size_t>(nodes) * static_cast<std::size_t>(nodes)));
  // Heights from the tiles, so both tracers see the same floats.
  const int tc = terrain.config().tile_cells;
  const int tiles = terrain.config().cells_per_side / tc;
  for (int ty = 0; ty < tiles; ++ty) {
    for (int tx = 0; tx < tiles; ++tx) {
      const auto tile = terrain.tile({tx, ty});
      for (int j = 0; j <= tc; ++j) {
        for (int i = 0; i <= tc; ++i) {
          const int gi = tx * tc + i;
          const int gj = ty * tc + j;
          const std::size_t k = static_cast<std::size_t>(gj) * static_cast<std::size_t>(nodes) +
                                static_cast<std::size_t>(gi);
          v[3 * k + 0] = static_cast<float>(gi * s);
          v[3 * k + 1] = static_cast<float>(gj * s);
          v[3 * k + 2] = tile->surface_at(i, j);
        }
      }
    }
  }
  auto* grid = static_cast<RTCGrid*>(
      rtcSetNewGeometryBuffer(geom, RTC_BUFFER_TYPE_GRID, 0, RTC_FORMAT_GRID, sizeof(RTCGrid), 1));
  grid->startVertexID = 0;
  grid->stride = static_cast<unsigned>(nodes);
  grid->width = static_cast<unsigned short>(nodes);
  grid->height = static_cast<unsigned short>(nodes);
  rtcCommitGeometry(geom);
  rtcAttachGeometry(es.scene, geom);
  rtcReleaseGeometry(geom);
  rtcCommitScene(es.scene);
  if (rtcGetDeviceError(es.device) != RTC_ERROR_NONE) {
    throw std::runtime_error("Embree reported an error while building the grid scene");
  }
}

double thread_cpu_s() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// Best of `repeats` runs, in CPU time of this thread: the machine is shared, and CPU time is what
// "one core" means; wall time would charge us for other processes' time slices.
template <typename F>
double best_seconds(int repeats, F&& f) {
  double best = 1e300;
  for (int r = 0; r < repeats; ++r) {
    const double t0 = thread_cpu_s();
    f();
    best = std::min(best, thread_cpu_s() - t0);
  }
  return best;
}

}  // namespace

int main(int argc, char** argv) {
  int raster = 1000;
  int repeats = 3;
  lidar_hil::lidar::TracerLimits limits;
  for (int a = 1; a < argc; ++a) {
    const std::string arg = argv[a];
    if (arg == "--json") {
      g_json = true;
    } else if (arg == "--rays" && a + 1 < argc) {
      raster = static_cast<int>(std::lround(std::sqrt(std::stod(argv[++a]))));
      raster = std::max(kPacket, raster / kPacket * kPacket);
    } else if (arg == "--repeats" && a + 1 < argc) {
      repeats = std::stoi(argv[++a]);
    } else if (arg == "--kernel" && a + 1 < argc &&
               lidar_hil::lidar::parse_vector_kernel(argv[a + 1], limits.vector_kernel)) {
      ++a;
    } else if (arg == "--no-blocks") {
      limits.vector_block_walk = false;
    } else {
      std::fprintf(stderr,
                   "usage: %s [--json] [--rays N] [--repeats R] [--kernel K] [--no-blocks]\n",
                   argv[0]);
      return 2;
    }
  }
  if (raster < 1 || repeats < 1) {
    std::fprintf(stderr, "--rays and --repeats must be >= 1\n");
    return 2;
  }
  try {
    auto terrain = std::make_shared<BenchTerrain>(BenchTerrainConfig{});
    const auto t_build0 = std::chrono::steady_clock::now();
    EmbreeScene es;
    build_embree(es, *terrain);
    const double embree_build_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t_build0).count();
    emit("setup", "embree_build_time_incl_terrain", embree_build_s, "s");
    emit("setup", "peak_rss_after_embree", peak_rss_mb(), "MB");

    HeightfieldTracer tri(terrain, SurfaceModel::kTriangulated, limits);
    HeightfieldTracer bil(terrain, SurfaceModel::kBilinear, limits);
    emit("setup", "vector_lanes", tri.vector_lanes(), "lanes",
         std::string(", \"kernel\": \"") + lidar_hil::lidar::to_string(tri.vector_kernel()) + "\"");

    const std::pair<const char*, double> cases[] = {
        {"nadir", 0.0}, {"oblique_45deg", 45.0 * kDeg}, {"oblique_60deg", 60.0 * kDeg}};
    for (const auto& [name, off_nadir] : cases) {
      const RaySet rays = make_rays(*terrain, off_nadir, raster);
      const std::size_t count = rays.origin.size();
      std::vector<double> r_tri(count);
      std::vector<double> r_bil(count);
      std::vector<float> r_emb(count);
      std::vector<Ray> ours(count);
      for (std::size_t k = 0; k < count; ++k) {
        ours[k] = Ray{rays.origin[k].cast<double>(), rays.dir[k].cast<double>(),
                      std::numeric_limits<double>::infinity()};
      }
      // Warm-up: builds the tile hierarchies the rays need (reported separately).
      const double prep_s = best_seconds(1, [&] {
        for (std::size_t k = 0; k < count; ++k) {
          r_tri[k] = tri.trace(ours[k]).range_m;
          r_bil[k] = bil.trace(ours[k]).range_m;
        }
      });
      const double t_tri = best_seconds(repeats, [&] {
        for (std::size_t k = 0; k < count; ++k) r_tri[k] = tri.trace(ours[k]).range_m;
      });
      const double t_bil = best_seconds(repeats, [&] {
        for (std::size_t k = 0; k < count; ++k) r_bil[k] = bil.trace(ours[k]).range_m;
      });
      RTCIntersectContext ctx;
      const double t_emb = best_seconds(repeats, [&] {
        for (std::size_t k = 0; k < count; ++k) {
          rtcInitIntersectContext(&ctx);
          RTCRayHit rh{};
          rh.ray.org_x = rays.origin[k].x();
          rh.ray.org_y = rays.origin[k].y();
          rh.ray.org_z = rays.origin[k].z();
          rh.ray.dir_x = rays.dir[k].x();
          rh.ray.dir_y = rays.dir[k].y();
          rh.ray.dir_z = rays.dir[k].z();
          rh.ray.tnear = 0.0F;
          rh.ray.tfar = std::numeric_limits<float>::infinity();
          rh.ray.mask = 0xFFFFFFFFU;
          rh.ray.flags = 0;
          rh.hit.geomID = RTC_INVALID_GEOMETRY_ID;
          rtcIntersect1(es.scene, &ctx, &rh);
          r_emb[k] = rh.hit.geomID != RTC_INVALID_GEOMETRY_ID
                         ? rh.ray.tfar * rays.dir[k].norm()
                         : std::numeric_limits<float>::infinity();
        }
      });
      // Coherent packets. Ours: one bound per 8 x 8 block, then its rays. Where a packet's bound
      // box is wider than kPrefetchBox_m (oblique views, whose pieces cross many cells), the next
      // packet is bounded before this one is traced and its box prefetched
      // (HeightfieldTracer::prefetch, as the scan prefetches its footprints ahead), so that its
      // node rows arrive while this packet is traced; small boxes (near nadir) go one after
      // another, as bounding ahead cost ~8 % there.
      constexpr double kPrefetchBox_m = 1.0;
      std::vector<double> r_pkt(count);
      std::vector<RayHit> pkt_hits(static_cast<std::size_t>(kPacket * kPacket));
      std::vector<Eigen::Vector3d> pkt_dirs(static_cast<std::size_t>(kPacket * kPacket));
      std::vector<Eigen::Vector3d> next_dirs(pkt_dirs.size());
      const auto run_packets = [&](const HeightfieldTracer& tracer) {
        const std::size_t n = pkt_dirs.size();
        const auto load = [&](std::size_t b, std::vector<Eigen::Vector3d>& dirs) {
          for (std::size_t k = 0; k < n; ++k) {
            dirs[k] = ours[b + k].direction;
          }
        };
        bool have_next = false;
        BundleBound next;
        for (std::size_t b = 0; b < count; b += n) {
          const Eigen::Vector3d& o = ours[b].origin_m;
          BundleBound bound;
          if (have_next) {
            std::swap(pkt_dirs, next_dirs);
            bound = next;
          } else {
            load(b, pkt_dirs);
            bound = tracer.bound_bundle(o, pkt_dirs);
          }
          have_next = bound.valid && b + n < count &&
                      std::max(bound.x1_m - bound.x0_m, bound.y1_m - bound.y0_m) > kPrefetchBox_m;
          if (have_next) {
            load(b + n, next_dirs);
            next = tracer.bound_bundle(ours[b + n].origin_m, next_dirs);
            if (next.valid) {
              tracer.prefetch(next.x0_m, next.y0_m, next.x1_m, next.y1_m);
            }
          }
          tracer.trace_bundle(o, pkt_dirs, std::numeric_limits<double>::infinity(), bound,
                              pkt_hits);
          for (std::size_t k = 0; k < n; ++k) {
            r_pkt[b + k] = pkt_hits[k].range_m;
          }
        }
      };
      std::size_t pkt_mismatch = 0;
      const auto check_packets = [&](const std::vector<double>& single) {
        for (std::size_t k = 0; k < count; ++k) {
          const bool same = std::isfinite(single[k]) == std::isfinite(r_pkt[k]) &&
                            (!std::isfinite(single[k]) ||
                             std::abs(single[k] - r_pkt[k]) <= 1e-9 * (1.0 + single[k]));
          pkt_mismatch += same ? 0 : 1;
        }
      };
      const double t_tri_pkt = best_seconds(repeats, [&] { run_packets(tri); });
      check_packets(r_tri);
      const double t_bil_pkt = best_seconds(repeats, [&] { run_packets(bil); });
      check_packets(r_bil);
      // Embree: rtcIntersect16 on 4 x 4 rays of each 8 x 8 block.
      std::vector<float> r_emb_pkt(count);
      const double t_emb_pkt = best_seconds(repeats, [&] {
        alignas(64) RTCRayHit16 rh;
        alignas(64) int valid[16];
        RTCIntersectContext pctx;
        for (std::size_t b = 0; b < count; b += kPacket * kPacket) {
          for (int q = 0; q < 4; ++q) {
            const int qi = (q % 2) * 4;
            const int qj = (q / 2) * 4;
            rtcInitIntersectContext(&pctx);
            pctx.flags = RTC_INTERSECT_CONTEXT_FLAG_COHERENT;
            std::size_t idx[16];
            for (int m = 0; m < 16; ++m) {
              idx[m] = b + static_cast<std::size_t>((qj + m / 4) * kPacket + qi + m % 4);
              const std::size_t k = idx[m];
              valid[m] = -1;
              rh.ray.org_x[m] = rays.origin[k].x();
              rh.ray.org_y[m] = rays.origin[k].y();
              rh.ray.org_z[m] = rays.origin[k].z();
              rh.ray.dir_x[m] = rays.dir[k].x();
              rh.ray.dir_y[m] = rays.dir[k].y();
              rh.ray.dir_z[m] = rays.dir[k].z();
              rh.ray.tnear[m] = 0.0F;
              rh.ray.tfar[m] = std::numeric_limits<float>::infinity();
              rh.ray.time[m] = 0.0F;
              rh.ray.mask[m] = 0xFFFFFFFFU;
              rh.ray.id[m] = static_cast<unsigned>(m);
              rh.ray.flags[m] = 0;
              rh.hit.geomID[m] = RTC_INVALID_GEOMETRY_ID;
            }
            rtcIntersect16(valid, es.scene, &pctx, &rh);
            for (int m = 0; m < 16; ++m) {
              r_emb_pkt[idx[m]] = rh.hit.geomID[m] != RTC_INVALID_GEOMETRY_ID
                                      ? rh.ray.tfar[m] * rays.dir[idx[m]].norm()
                                      : std::numeric_limits<float>::infinity();
            }
          }
        }
      });
      std::size_t emb_pkt_mismatch = 0;
      for (std::size_t k = 0; k < count; ++k) {
        const bool same = std::isfinite(r_emb[k]) == std::isfinite(r_emb_pkt[k]) &&
                          (!std::isfinite(r_emb[k]) || std::abs(r_emb[k] - r_emb_pkt[k]) <= 1e-3F);
        emb_pkt_mismatch += same ? 0 : 1;
      }

      // Agreement.
      std::size_t both = 0;
      std::size_t hit_mismatch = 0;
      std::size_t over_1mm = 0;
      std::size_t over_1mm_ill_conditioned = 0;
      double max_diff = 0.0;
      double max_diff_bil = 0.0;
      std::vector<double> diffs_bil;
      for (std::size_t k = 0; k < count; ++k) {
        const bool a = std::isfinite(r_tri[k]);
        const bool b = std::isfinite(r_emb[k]);
        if (a != b) {
          ++hit_mismatch;
          continue;
        }
        if (a) {
          ++both;
          const double d = std::abs(r_tri[k] - static_cast<double>(r_emb[k]));
          max_diff = std::max(max_diff, d);
          if (d > 1e-3) {
            ++over_1mm;
            // Is the ray ill-conditioned (a silhouette: rock edge or hill crest seen at grazing
            // incidence), where Embree's single-precision ray setup (~1e-4 m at these ranges)
            // decides which side it falls? Perturb our ray's origin by 1e-4 m and see whether the
            // range spread reaches Embree's.
            double lo = r_tri[k];
            double hi = r_tri[k];
            for (int p = 0; p < 6; ++p) {
              Ray q = ours[k];
              q.origin_m[p / 2] += (p % 2 == 0 ? 1e-4 : -1e-4);
              const double r = tri.trace(q).range_m;
              lo = std::min(lo, r);
              hi = std::max(hi, r);
            }
            const double e = static_cast<double>(r_emb[k]);
            if (e >= lo - 1e-3 && e <= hi + 1e-3) {
              ++over_1mm_ill_conditioned;
            }
          }
          const double db = std::abs(r_bil[k] - static_cast<double>(r_emb[k]));
          max_diff_bil = std::max(max_diff_bil, db);
          diffs_bil.push_back(db);
        }
      }
      std::sort(diffs_bil.begin(), diffs_bil.end());
      const double n = static_cast<double>(count);
      const double emb_rate = n / t_emb;
      const auto cmp = [&](double ours_rate) {
        char buf[200];
        std::snprintf(buf, sizeof buf,
                      ", \"ours\": %.6g, \"embree\": %.6g, \"ratio\": %.3f, \"rays\": %zu",
                      ours_rate, emb_rate, ours_rate / emb_rate, count);
        return std::string(buf);
      };
      emit(name, "rays_per_s_triangulated_vs_embree", n / t_tri, "rays/s", cmp(n / t_tri));
      emit(name, "rays_per_s_bilinear_vs_embree", n / t_bil, "rays/s", cmp(n / t_bil));
      emit(name, "rays_per_s_embree", emb_rate, "rays/s");
      const double emb_pkt_rate = n / t_emb_pkt;
      const auto cmp_pkt = [&](double ours_rate) {
        char buf[260];
        std::snprintf(buf, sizeof buf,
                      ", \"ours\": %.6g, \"embree\": %.6g, \"ratio\": %.3f, \"rays\": %zu, "
                      "\"embree_single_ray\": %.6g, \"ratio_vs_embree_single_ray\": %.3f",
                      ours_rate, emb_pkt_rate, ours_rate / emb_pkt_rate, count, emb_rate,
                      ours_rate / emb_rate);
        return std::string(buf);
      };
      emit(name, "rays_per_s_packets_triangulated_vs_embree_packets", n / t_tri_pkt, "rays/s",
           cmp_pkt(n / t_tri_pkt));
      emit(name, "rays_per_s_packets_bilinear_vs_embree_packets", n / t_bil_pkt, "rays/s",
           cmp_pkt(n / t_bil_pkt));
      emit(name, "rays_per_s_embree_packets16", emb_pkt_rate, "rays/s");
      emit(name, "packet_hits_differing_from_single_ray_ours", static_cast<double>(pkt_mismatch),
           "rays");
      emit(name, "packet_hits_differing_from_single_ray_embree_over_1mm",
           static_cast<double>(emb_pkt_mismatch), "rays");
      emit(name, "first_pass_incl_tile_prep_s", prep_s, "s");
      emit(name, "hit_fraction", static_cast<double>(both) / n, "1");
      emit(name, "hit_miss_disagreements", static_cast<double>(hit_mismatch), "rays");
      emit(name, "max_range_diff_triangulated_vs_embree", max_diff, "m");
      emit(name, "rays_over_1mm_triangulated_vs_embree", static_cast<double>(over_1mm), "rays");
      emit(name, "rays_over_1mm_explained_by_1e-4m_origin_shift",
           static_cast<double>(over_1mm_ill_conditioned), "rays");
      if (!diffs_bil.empty()) {
        emit(name, "median_range_diff_bilinear_vs_embree", diffs_bil[diffs_bil.size() / 2], "m");
        emit(name, "max_range_diff_bilinear_vs_embree", max_diff_bil, "m");
      }
    }
    emit("setup", "tiles_prepared", static_cast<double>(bil.tiles_prepared()), "tiles");
    emit("setup", "hierarchy_bytes_per_tracer", static_cast<double>(bil.hierarchy_bytes()) / 1e6,
         "MB");
    emit("setup", "peak_rss", peak_rss_mb(), "MB");
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lidar_trace_bench: %s\n", e.what());
    return 1;
  }
  return 0;
}
