// hazard_maps: one lidar scan of a scene through the flight software's hazard detection, and the
// paper's Fig. 8 pictures (elevation, smooth surface, incidence, roughness, cost, safe map).
//
//   hazard_maps --out DIR [--scene emulator|synthetic] [--variant NAME|all] [--samples N]
//               [--altitude M] [--noise M] [--seed S] [--rock-density K] [--scale PX]
//
// Prints the result of each variant as one JSON object per line.

#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "fsw_under_test/hazard/hazard_detector.hpp"
#include "hil_bridge/hazard_eval/emulated_scan.hpp"
#include "hil_bridge/hazard_eval/hazard_render.hpp"
#include "hil_bridge/hazard_eval/scene_setup.hpp"

namespace {

using namespace lidar_hil;

constexpr const char* kUsage =
    "usage: hazard_maps --out DIR [--scene emulator|synthetic] [--variant "
    "paper_coarse_grid|per_cell_robust|least_squares|all]\n"
    "                   [--samples N (4..1000)] [--altitude M (10..2000)] [--noise M (0..1)]\n"
    "                   [--seed S] [--rock-density K (0..0.5)] [--scale PX (1..16)]\n";

struct Options {
  std::string out;
  std::string scene = "emulator";
  std::string variant = "all";
  int samples = 100;
  double altitude_m = 500.0;
  double noise_m = 0.02;
  std::uint64_t seed = 1;
  double rock_density = 0.1;
  int scale = 0;
};

double number(const std::string& flag, const std::string& text, double lo, double hi) {
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (end == text.c_str() || *end != '\0' || !(v >= lo && v <= hi)) {
    char range[64];
    std::snprintf(range, sizeof range, "[%g, %g]", lo, hi);
    throw std::invalid_argument(flag + " = '" + text + "' is not a number in " + range);
  }
  return v;
}

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string flag = argv[i];
    if (flag == "--help" || flag == "-h") {
      std::fputs(kUsage, stdout);
      std::exit(0);
    }
    if (i + 1 >= argc) {
      throw std::invalid_argument(flag + " needs a value");
    }
    const std::string value = argv[++i];
    if (flag == "--out") {
      o.out = value;
    } else if (flag == "--scene") {
      o.scene = value;
    } else if (flag == "--variant") {
      o.variant = value;
    } else if (flag == "--samples") {
      o.samples = static_cast<int>(number(flag, value, 4, 1000));
    } else if (flag == "--altitude") {
      o.altitude_m = number(flag, value, 10, 2000);
    } else if (flag == "--noise") {
      o.noise_m = number(flag, value, 0, 1);
    } else if (flag == "--seed") {
      o.seed = static_cast<std::uint64_t>(number(flag, value, 0, 1e15));
    } else if (flag == "--rock-density") {
      o.rock_density = number(flag, value, 0, 0.5);
    } else if (flag == "--scale") {
      o.scale = static_cast<int>(number(flag, value, 1, 16));
    } else {
      throw std::invalid_argument("unknown option " + flag);
    }
  }
  if (o.out.empty()) {
    throw std::invalid_argument("--out DIR is required");
  }
  return o;
}

std::vector<hazard::PlaneFitVariant> variants_of(const std::string& name) {
  const hazard::PlaneFitVariant all[] = {hazard::PlaneFitVariant::paper_coarse_grid,
                                         hazard::PlaneFitVariant::per_cell_robust,
                                         hazard::PlaneFitVariant::least_squares};
  std::vector<hazard::PlaneFitVariant> out;
  for (const auto v : all) {
    if (name == "all" || name == hazard::to_string(v)) {
      out.push_back(v);
    }
  }
  if (out.empty()) {
    throw std::invalid_argument(
        "--variant '" + name +
        "' is not one of paper_coarse_grid, per_cell_robust, least_squares, all");
  }
  return out;
}

int run(const Options& o) {
  const auto variants = variants_of(o.variant);
  std::filesystem::create_directories(o.out);
  hazard_eval::Scene scene = hazard_eval::make_scene(o.scene, o.seed, o.rock_density);
  const double ground = scene.tracer->height_at(scene.centre_x_m, scene.centre_y_m);
  const hazard::SensorPose pose =
      hazard_eval::nadir_pose(0.0, {scene.centre_x_m, scene.centre_y_m, ground + o.altitude_m});
  hazard_eval::ScanSpec spec;
  spec.samples_across = o.samples;
  spec.range_noise_m = o.noise_m;
  spec.seed = o.seed;
  // The lander descends at 20 m/s during the 1 s scan (the detector interpolates the pose).
  hazard::SensorPose end = pose;
  end.time_s = spec.scan_duration_s;
  end.position_m.z() -= 20.0 * spec.scan_duration_s;
  const auto samples = hazard_eval::emulate_scan(*scene.tracer, pose, end, spec);
  hazard::PoseHistory poses(2);
  if (poses.append(pose) != hazard::PoseStatus::ok || poses.append(end) != hazard::PoseStatus::ok) {
    throw std::runtime_error("pose history rejected the scan's poses");
  }
  const hazard::SiteXY previous{scene.centre_x_m, scene.centre_y_m};
  for (const auto v : variants) {
    hazard::HazardConfig config;
    config.samples_across = o.samples;
    config.grid_cells = o.samples + o.samples / 10;
    config.max_samples = o.samples * o.samples;
    config.variant = v;
    hazard::HazardDetector detector;
    const hazard::ConfigError error = detector.initialise(config);
    if (!error.ok()) {
      throw std::invalid_argument(std::string(error.field) + " must be in " +
                                  std::string(error.allowed));
    }
    hazard::HazardResult result;
    const hazard::ScanStatus status = detector.process_scan(samples, poses, &previous, result);
    const int scale = o.scale > 0 ? o.scale : std::max(1, 440 / config.grid_cells);
    const auto maps = hazard_eval::render_maps(detector, result, previous, scale);
    const std::string prefix = std::string(o.scene) + "_" + std::string(hazard::to_string(v));
    hazard_eval::write_maps(maps, o.out, prefix);
    const terrain::SiteTruth truth = scene.truth->at(result.site_m.x(), result.site_m.y());
    std::printf(
        "{\"tool\": \"hazard_maps\", \"variant\": \"%s\", \"status\": \"%s\", \"any_safe\": %s, "
        "\"site_x_m\": %.3f, \"site_y_m\": %.3f, \"site_z_m\": %.3f, \"site_cost\": %.4f, "
        "\"truth_safe\": %s, \"truth_slope_deg\": %.2f, \"truth_roughness_m\": %.3f, "
        "\"cell_size_m\": %.4f, \"footprint_cells\": %d, \"cells_safe\": %d, \"cells_hazard\": %d, "
        "\"cells_unknown\": %d, \"samples_used\": %d, \"png_prefix\": \"%s/%s\"}\n",
        std::string(hazard::to_string(v)).c_str(), hazard::to_string(status),
        result.any_safe ? "true" : "false", result.site_m.x(), result.site_m.y(), result.site_m.z(),
        result.site_smoothed_cost, truth.safe ? "true" : "false", truth.slope_rad * 180.0 / M_PI,
        truth.roughness_m, result.cell_size_m, result.footprint_cells, result.cells_safe,
        result.cells_hazard, result.cells_unknown, result.samples_used, o.out.c_str(),
        prefix.c_str());
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(parse(argc, argv));
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "hazard_maps: %s\n%s", e.what(), kUsage);
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "hazard_maps: %s\n", e.what());
    return 1;
  }
}
