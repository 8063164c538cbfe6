// Scan timing and speed against error of the lidar model (DESIGN.md, "Speed against error").
//
// Scenes: the 25 M-cell benchmark terrain (bench_terrain.hpp, ~100 m relief) and the generated
// Mars scene (emulator_terrain's default_scene: 500 m at 0.1 m, rock density 0.1); Table 1 lidar:
// 10 deg field of view, 100 x 100 samples at 10 kHz, 0.1 deg divergence, from 500 m above the
// terrain, descending at 20 m/s and drifting 2 m/s during the scan. Views: nadir and 45 deg off
// nadir. Cases: hexagonal bundles of 1, 7, 19, 37, 61 rays, and the adaptive mode on 19 and 61
// rays, each against a 1000-ray sunflower bundle as the reference. Errors compare the ideal
// detected range (noise and quantisation off, pointing error off) pulse by pulse; time is CPU time
// of one thread per scan, best of --repeats, with tile hierarchies already built (the first scan,
// with the tile preparation, is reported apart) and the scans written into one reused Scan
// (ScanningLidar::scan_into, as a HIL loop does: no per-scan allocation or page faults).
//
// Usage: lidar_scan_bench [--json] [--repeats R] [--scene bench_relief100m|mars_default]
//                         [--case SUBSTRING]   (only the cases whose view/name contains it;
//                                               a final '$' anchors it at the end: bundle_1$)
//                         [--reference-rays N] (default 1000; smaller only for quick profiles)
//                         [--digest]  (also print a 64-bit digest of every field of each case's
//                                      samples and truth: two builds' scans are bit-identical
//                                      when their digests agree)
//                         [--noise]   (keep Table 1's pointing and range noise and quantisation,
//                                      so the digest covers those paths too)
//                         [--kernel K] (the tracer's vector kernel, TracerLimits::
//                                      vector_kernel: widest (default), avx2x4, avx2x8,
//                                      avx512x8, avx512x16, none)
//                         [--no-groups] (every pulse traced on its own:
//                                      LidarConfig::group_pulses = false)
//                         [--no-blocks] (the vector kernel walks cells only:
//                                      TracerLimits::vector_block_walk = false)

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <ctime>
#include <map>
#include <memory>
#include <numbers>
#include <string>
#include <string_view>
#include <vector>

#include "bench/lidar/bench_terrain.hpp"
#include "emulator/lidar/scanning_lidar.hpp"
#include "emulator/terrain/terrain_config.hpp"
#include "emulator/terrain/tiled_terrain.hpp"

namespace {

using namespace lidar_hil;
using lidar::LidarConfig;
using lidar::Scan;
using lidar::ScanningLidar;

bool g_json = false;

double thread_cpu_s() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

void emit(const std::string& bench_case, const std::string& metric, double value,
          const std::string& unit, const std::string& extra = "") {
  if (g_json) {
    std::printf(
        "{\"bench\": \"lidar_scan\", \"case\": \"%s\", \"metric\": \"%s\", \"value\": %.6g, "
        "\"unit\": \"%s\"%s}\n",
        bench_case.c_str(), metric.c_str(), value, unit.c_str(), extra.c_str());
  } else {
    std::printf("%-26s %-30s %12.6g %s%s\n", bench_case.c_str(), metric.c_str(), value,
                unit.c_str(), extra.c_str());
  }
  std::fflush(stdout);
}

// FNV-1a over the fields' bit patterns (not the structs' bytes: padding is unspecified).
class Digest {
 public:
  void add(std::uint64_t v) {
    for (int b = 0; b < 8; ++b) {
      h_ = (h_ ^ ((v >> (8 * b)) & 0xffU)) * 0x100000001b3ULL;
    }
  }
  void add(double v) { add(std::bit_cast<std::uint64_t>(v)); }
  void add(const Eigen::Vector3d& v) {
    add(v.x());
    add(v.y());
    add(v.z());
  }
  [[nodiscard]] std::uint64_t value() const { return h_; }

 private:
  std::uint64_t h_ = 0xcbf29ce484222325ULL;
};

std::uint64_t scan_digest(const Scan& s) {
  Digest d;
  d.add(static_cast<std::uint64_t>(s.samples.size()));
  d.add(static_cast<std::uint64_t>(s.truth.size()));
  for (const lidar::LidarSample& m : s.samples) {
    d.add(m.range_m);
    d.add(m.theta_rad);
    d.add(m.phi_rad);
    d.add(m.intensity_J);
    d.add(m.time_s);
    d.add(static_cast<std::uint64_t>(m.index));
    d.add(static_cast<std::uint64_t>(m.column) | (static_cast<std::uint64_t>(m.row) << 16U) |
          (static_cast<std::uint64_t>(m.flags) << 32U));
  }
  for (const lidar::PulseTruth& t : s.truth) {
    d.add(static_cast<std::uint64_t>(t.boresight_hit ? 1 : 0));
    d.add(t.boresight_range_m);
    d.add(t.boresight_point_m);
    d.add(t.detected_range_m);
    d.add(t.theta_actual_rad);
    d.add(t.phi_actual_rad);
    d.add(t.pose.position_m);
    d.add(t.pose.q_LS.coeffs().head<3>().eval());
    d.add(t.pose.q_LS.w());
    d.add(static_cast<std::uint64_t>(static_cast<std::int64_t>(t.rays_traced)));
    d.add(t.adaptive_bound_m);
  }
  return d.value();
}

// --case: a substring of "view/name", or with a final '$' a suffix of it.
bool case_matches(const std::string& view_name, const std::string& filter) {
  if (filter.empty()) {
    return true;
  }
  if (filter.back() == '$') {
    const std::string_view suffix(filter.data(), filter.size() - 1);
    return std::string_view(view_name).ends_with(suffix);
  }
  return view_name.find(filter) != std::string::npos;
}

void emit_digest(const std::string& bench_case, const Scan& s) {
  const auto h = static_cast<unsigned long long>(scan_digest(s));
  if (g_json) {
    std::printf(
        "{\"bench\": \"lidar_scan\", \"case\": \"%s\", \"metric\": \"digest\", "
        "\"value\": \"%016llx\"}\n",
        bench_case.c_str(), h);
  } else {
    std::printf("%-26s %-30s %016llx\n", bench_case.c_str(), "digest", h);
  }
  std::fflush(stdout);
}

struct Case {
  std::string name;
  int rays;
  lidar::BundleLayout layout;
  bool adaptive;
  double tolerance_m;
};

}  // namespace

int main(int argc, char** argv) {
  int repeats = 3;
  std::string scene_filter;
  std::string case_filter;
  int reference_rays = 1000;
  bool digest = false;
  bool noise = false;
  lidar::TracerLimits limits;
  bool group_pulses = true;
  for (int a = 1; a < argc; ++a) {
    const std::string arg = argv[a];
    if (arg == "--json") {
      g_json = true;
    } else if (arg == "--scene" && a + 1 < argc) {
      scene_filter = argv[++a];
    } else if (arg == "--repeats" && a + 1 < argc) {
      repeats = std::max(1, std::stoi(argv[++a]));
    } else if (arg == "--case" && a + 1 < argc) {
      case_filter = argv[++a];
    } else if (arg == "--reference-rays" && a + 1 < argc) {
      reference_rays = std::clamp(std::stoi(argv[++a]), 1, 100000);
    } else if (arg == "--digest") {
      digest = true;
    } else if (arg == "--noise") {
      noise = true;
    } else if (arg == "--kernel" && a + 1 < argc &&
               lidar_hil::lidar::parse_vector_kernel(argv[a + 1], limits.vector_kernel)) {
      ++a;
    } else if (arg == "--no-groups") {
      group_pulses = false;
    } else if (arg == "--no-blocks") {
      limits.vector_block_walk = false;
    } else {
      std::fprintf(stderr,
                   "usage: %s [--json] [--repeats R] [--scene bench_relief100m|mars_default] "
                   "[--case SUBSTRING] [--reference-rays N] [--digest] [--noise] [--kernel K] "
                   "[--no-groups] [--no-blocks]\n",
                   argv[0]);
      return 2;
    }
  }
  try {
    const std::string only = scene_filter;
    for (const std::string scene : {"bench_relief100m", "mars_default"}) {
      if (!only.empty() && only != scene) {
        continue;
      }
      std::shared_ptr<const terrain::HeightSource> terrain;
      if (scene == "bench_relief100m") {
        terrain = std::make_shared<bench::BenchTerrain>(bench::BenchTerrainConfig{});
      } else {
        terrain = std::make_shared<terrain::TiledTerrain>(terrain::default_scene());
      }
      auto tracer = std::make_shared<lidar::HeightfieldTracer>(
          terrain, lidar::SurfaceModel::kBilinear, limits);
      emit(scene, "vector_lanes", tracer->vector_lanes(), "lanes",
           std::string(", \"kernel\": \"") + lidar::to_string(tracer->vector_kernel()) + "\"");
      const double aim_z = tracer->height_at(250.0, 250.0);

      const std::vector<Case> cases = {
          {"bundle_1", 1, lidar::BundleLayout::kHexagonal, false, 0.0},
          {"bundle_7", 7, lidar::BundleLayout::kHexagonal, false, 0.0},
          {"bundle_19", 19, lidar::BundleLayout::kHexagonal, false, 0.0},
          {"bundle_37", 37, lidar::BundleLayout::kHexagonal, false, 0.0},
          {"bundle_61", 61, lidar::BundleLayout::kHexagonal, false, 0.0},
          {"adaptive_19_tol_5mm", 19, lidar::BundleLayout::kHexagonal, true, 0.005},
          {"adaptive_19_tol_2cm", 19, lidar::BundleLayout::kHexagonal, true, 0.02},
          {"adaptive_37_tol_2cm", 37, lidar::BundleLayout::kHexagonal, true, 0.02},
          {"adaptive_61_tol_2cm", 61, lidar::BundleLayout::kHexagonal, true, 0.02},
          {"adaptive_61_tol_10cm", 61, lidar::BundleLayout::kHexagonal, true, 0.10},
      };
      const std::pair<const char*, double> views[] = {{"nadir", 0.0}, {"oblique_45deg", 45.0}};
      for (const auto& [view, off_deg] : views) {
        const double off = off_deg * std::numbers::pi / 180.0;
        const double slant = 500.0 / std::cos(off);
        const Eigen::Vector3d boresight(std::sin(off), 0.0, -std::cos(off));
        const Eigen::Vector3d start = Eigen::Vector3d(250.0, 250.0, aim_z) - slant * boresight;
        // q_LS: +z_S along the boresight, +y_S along +y_L.
        Eigen::Matrix3d r;
        r.col(2) = boresight;
        r.col(1) = Eigen::Vector3d::UnitY();
        r.col(0) = r.col(1).cross(r.col(2));
        const Eigen::Quaterniond q(r);
        const lidar::PoseFunction pose = [start, q](double t) {
          return lidar::SensorPose{start + t * Eigen::Vector3d(2.0, 0.0, -20.0), q};
        };
        LidarConfig base;
        base.group_pulses = group_pulses;
        if (!noise) {
          base.pointing_sigma_theta_rad = 0.0;
          base.pointing_sigma_phi_rad = 0.0;
          base.range_noise_sigma_m = 0.0;
          base.range_resolution_m = 0.0;
        }

        LidarConfig ref_cfg = base;
        ref_cfg.bundle_rays = reference_rays;
        ref_cfg.bundle_layout = lidar::BundleLayout::kSunflower;
        const ScanningLidar reference(tracer, ref_cfg);
        const double t_ref0 = thread_cpu_s();
        const Scan ref = reference.scan(pose, 0.0, 0);
        const double t_ref = thread_cpu_s() - t_ref0;
        emit(scene + "/" + view + "/reference_" + std::to_string(reference_rays),
             "time_per_scan_incl_tile_prep", t_ref * 1e3, "ms");
        if (digest) {
          emit_digest(scene + "/" + view + "/reference_" + std::to_string(reference_rays), ref);
        }

        std::map<int, Scan> full_by_rays;  // the non-adaptive scans, for the adaptive cases' check
        for (const Case& c : cases) {
          if (!case_matches(std::string(view) + "/" + c.name, case_filter)) {
            continue;
          }
          LidarConfig cfg = base;
          cfg.bundle_rays = c.rays;
          cfg.bundle_layout = c.layout;
          cfg.adaptive_bundle = c.adaptive;
          cfg.adaptive_tolerance_m = c.tolerance_m;
          const ScanningLidar lidar(tracer, cfg);
          // One Scan reused as a HIL loop would: each repeat times one whole scan with all its
          // per-pulse work, without the first scan's allocation and page faults.
          Scan s;
          double best = 1e300;
          for (int k = 0; k < repeats; ++k) {
            const double t0 = thread_cpu_s();
            lidar.scan_into(pose, 0.0, 0, s);
            best = std::min(best, thread_cpu_s() - t0);
          }
          double sum2 = 0.0;
          double max_abs = 0.0;
          double sum_abs = 0.0;
          std::size_t both = 0;
          std::size_t rays = 0;
          std::size_t single = 0;
          double max_bound = 0.0;
          for (std::size_t k = 0; k < s.samples.size(); ++k) {
            rays += static_cast<std::size_t>(s.truth[k].rays_traced);
            if (s.samples[k].flags & lidar::kSampleAdaptiveSingleRay) {
              ++single;
              max_bound = std::max(max_bound, s.truth[k].adaptive_bound_m);
            }
            if ((s.samples[k].flags & lidar::kSampleValid) &&
                (ref.samples[k].flags & lidar::kSampleValid)) {
              const double e = s.truth[k].detected_range_m - ref.truth[k].detected_range_m;
              sum2 += e * e;
              sum_abs += std::abs(e);
              max_abs = std::max(max_abs, std::abs(e));
              ++both;
            }
          }
          const double n = static_cast<double>(std::max<std::size_t>(both, 1));
          const std::string name = scene + "/" + view + "/" + c.name;
          char extra[256];
          std::snprintf(extra, sizeof extra,
                        ", \"rays_per_pulse\": %.3f, \"rms_error_m\": %.6g, \"max_error_m\": %.6g, "
                        "\"single_ray_fraction\": %.4f",
                        static_cast<double>(rays) / static_cast<double>(s.samples.size()),
                        std::sqrt(sum2 / n), max_abs,
                        static_cast<double>(single) / static_cast<double>(s.samples.size()));
          emit(name, "time_per_scan", best * 1e3, "ms", extra);
          if (digest) {
            emit_digest(name, s);
          }
          emit(name, "rms_range_error_vs_1000_rays", std::sqrt(sum2 / n), "m");
          emit(name, "mean_abs_range_error_vs_1000_rays", sum_abs / n, "m");
          emit(name, "max_range_error_vs_1000_rays", max_abs, "m");
          emit(name, "rays_per_pulse",
               static_cast<double>(rays) / static_cast<double>(s.samples.size()), "rays");
          if (!c.adaptive) {
            full_by_rays[c.rays] = s;
          } else {
            emit(name, "single_ray_fraction",
                 static_cast<double>(single) / static_cast<double>(s.samples.size()), "1");
            emit(name, "max_stated_bound_single_ray", max_bound, "m");
            // The stated bound checked live: single-ray pulses against the full bundle.
            if (const auto it = full_by_rays.find(c.rays); it != full_by_rays.end()) {
              double max_err = 0.0;
              std::size_t over = 0;
              for (std::size_t k = 0; k < s.samples.size(); ++k) {
                if (!(s.samples[k].flags & lidar::kSampleAdaptiveSingleRay)) {
                  continue;
                }
                const double e =
                    std::abs(s.truth[k].detected_range_m - it->second.truth[k].detected_range_m);
                max_err = std::max(max_err, e);
                if (e > s.truth[k].adaptive_bound_m + 1e-9) {
                  ++over;
                }
              }
              emit(name, "max_single_ray_error_vs_full_bundle", max_err, "m");
              emit(name, "single_ray_pulses_over_their_bound", static_cast<double>(over), "pulses");
            }
          }
        }
      }
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lidar_scan_bench: %s\n", e.what());
    return 1;
  }
  return 0;
}
