// lidar-hil-scan: scan a synthetic Mars scene with the lidar model and write what it saw.
//
//   lidar-hil-scan --ply FILE.ply --png FILE.png --relief FILE.png [--json] (any of the three)
//                  [scene]  --seed N --rock-density K --size M --cell M
//                  [sensor] --x M --y M (aim point, default the map centre) --altitude M (500)
//                           --off-nadir DEG (0) --descent M/S (0) --drift M/S (0, east)
//                  [lidar]  --fov DEG (10) --samples N (100) --lines N (100) --rate HZ (10000)
//                           --pattern raster|spiral --rays N (19) --divergence DEG (0.1)
//                           --range-noise M (0.02) --range-res M (0.02) --pointing DEG (0.001)
//                           --adaptive-tol M (off) --returns first|last|strongest
//                           --discriminator threshold|cfd
//                  --upscale N (4, range image pixels per sample)
// --png is the range image, --relief the range minus its quadratic trend over the scan (what an
// oblique view's range image spends its colours on), showing rocks and craters at any angle.
// Prints a summary (JSON with --json). Errors name the option and exit with status 2.

#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <limits>
#include <map>
#include <numbers>
#include <stdexcept>
#include <string>
#include <vector>

#include "emulator/cli/option_values.hpp"
#include "emulator/lidar/heightfield_tracer.hpp"
#include "emulator/lidar/scan_output.hpp"
#include "emulator/lidar/scanning_lidar.hpp"
#include "emulator/terrain/terrain_config.hpp"
#include "emulator/terrain/tiled_terrain.hpp"
#include "imaging/image.hpp"

namespace {

using namespace lidar_hil;

constexpr double kDeg = std::numbers::pi / 180.0;

using emulator_cli::UsageError;

constexpr const char* kUsage =
    "usage: lidar-hil-scan --ply FILE.ply --png FILE.png --relief FILE.png (any of them) [--json]\n"
    "                      [options]\n"
    "  scene:  --seed N --rock-density K --size M --cell M\n"
    "  sensor: --x M --y M --altitude M --off-nadir DEG --descent M/S --drift M/S\n"
    "  lidar:  --fov DEG --samples N --lines N --rate HZ --pattern raster|spiral --rays N\n"
    "          --divergence DEG --range-noise M --range-res M --pointing DEG --adaptive-tol M\n"
    "          --returns first|last|strongest --discriminator threshold|cfd --upscale N\n";

const std::vector<std::string> kValueOptions = {"--ply",
                                                "--png",
                                                "--relief",
                                                "--seed",
                                                "--rock-density",
                                                "--size",
                                                "--cell",
                                                "--x",
                                                "--y",
                                                "--altitude",
                                                "--off-nadir",
                                                "--descent",
                                                "--drift",
                                                "--fov",
                                                "--samples",
                                                "--lines",
                                                "--rate",
                                                "--pattern",
                                                "--rays",
                                                "--divergence",
                                                "--range-noise",
                                                "--range-res",
                                                "--pointing",
                                                "--adaptive-tol",
                                                "--returns",
                                                "--discriminator",
                                                "--upscale"};

struct Args {
  emulator_cli::OptionValues values;
  bool json = false;
};

Args parse(int argc, char** argv) {
  Args a;
  for (int i = 1; i < argc; ++i) {
    const std::string opt = argv[i];
    if (opt == "--json") {
      a.json = true;
      continue;
    }
    if (opt == "--help" || opt == "-h") {
      std::fputs(kUsage, stdout);
      std::exit(0);
    }
    bool known = false;
    for (const auto& k : kValueOptions) {
      known = known || k == opt;
    }
    if (!known) {
      throw UsageError("unknown option '" + opt + "'");
    }
    if (i + 1 >= argc) {
      throw UsageError("option " + opt + " needs a value");
    }
    a.values[opt] = argv[++i];
  }
  return a;
}

// The option's value as a number in [lo, hi] (a whole number: decimal digits only), or
// `fallback` where it is not given.
double number(const Args& a, const std::string& opt, double fallback, double lo, double hi) {
  return emulator_cli::number_or(a.values, opt, fallback, lo, hi);
}
std::uint64_t whole(const Args& a, const std::string& opt, std::uint64_t fallback, std::uint64_t lo,
                    std::uint64_t hi) {
  return emulator_cli::whole_or(a.values, opt, fallback, lo, hi);
}

std::string text(const Args& a, const std::string& opt, const std::string& fallback,
                 const std::vector<std::string>& allowed) {
  const auto it = a.values.find(opt);
  if (it == a.values.end()) {
    return fallback;
  }
  for (const auto& v : allowed) {
    if (v == it->second) {
      return v;
    }
  }
  std::string list;
  for (const auto& v : allowed) {
    list += (list.empty() ? "" : "|") + v;
  }
  throw UsageError(opt + " = '" + it->second + "' must be one of " + list);
}

int run(const Args& a) {
  if (a.values.count("--ply") == 0U && a.values.count("--png") == 0U &&
      a.values.count("--relief") == 0U) {
    throw UsageError("give --ply FILE, --png FILE or --relief FILE (or several)");
  }
  terrain::TerrainConfig scene = terrain::default_scene();
  scene.seed = whole(a, "--seed", scene.seed, 0, std::numeric_limits<std::uint64_t>::max());
  scene.rocks.rock_density = number(a, "--rock-density", scene.rocks.rock_density, 0.0, 0.5);
  scene.cell_m = number(a, "--cell", scene.cell_m, 0.01, 10.0);
  const double size = number(a, "--size", scene.size_x_m, 10.0, 1.0e5);
  scene.size_x_m = size;
  scene.size_y_m = size;
  auto terrain = std::make_shared<terrain::TiledTerrain>(scene);
  auto tracer = std::make_shared<lidar::HeightfieldTracer>(terrain);

  lidar::LidarConfig c;
  c.pattern.fov_rad = number(a, "--fov", 10.0, 0.01, 90.0) * kDeg;
  c.pattern.samples_per_line = static_cast<int>(whole(a, "--samples", 100, 1, 4000));
  c.pattern.lines = static_cast<int>(whole(a, "--lines", 100, 1, 4000));
  c.pattern.sample_rate_hz = number(a, "--rate", 10000.0, 1.0, 1.0e7);
  c.pattern.kind = text(a, "--pattern", "raster", {"raster", "spiral"}) == "spiral"
                       ? lidar::ScanKind::kSpiral
                       : lidar::ScanKind::kRaster;
  c.bundle_rays = static_cast<int>(whole(a, "--rays", 19, 1, 10000));
  if (!lidar::is_hexagonal_count(c.bundle_rays)) {
    c.bundle_layout = lidar::BundleLayout::kSunflower;
  }
  c.divergence_rad = number(a, "--divergence", 0.1, 0.0, 5.0) * kDeg;
  c.range_noise_sigma_m = number(a, "--range-noise", 0.02, 0.0, 100.0);
  c.range_resolution_m = number(a, "--range-res", 0.02, 0.0, 100.0);
  const double pointing = number(a, "--pointing", 0.001, 0.0, 5.0) * kDeg;
  c.pointing_sigma_theta_rad = pointing;
  c.pointing_sigma_phi_rad = pointing;
  if (a.values.count("--adaptive-tol") != 0U) {
    c.adaptive_bundle = true;
    c.adaptive_tolerance_m = number(a, "--adaptive-tol", 0.01, 0.0, 100.0);
  }
  const std::string ret = text(a, "--returns", "first", {"first", "last", "strongest"});
  c.return_selection = ret == "last"        ? lidar::ReturnSelection::kLast
                       : ret == "strongest" ? lidar::ReturnSelection::kStrongest
                                            : lidar::ReturnSelection::kFirst;
  c.discriminator = text(a, "--discriminator", "threshold", {"threshold", "cfd"}) == "cfd"
                        ? lidar::Discriminator::kConstantFraction
                        : lidar::Discriminator::kThreshold;
  c.seed = scene.seed;
  const lidar::ScanningLidar lidar(tracer, c);

  // Pose: aim the boresight at (x, y) on the ground from `altitude` above it, tilted toward +x.
  const double map_x = (terrain->tile_max().x + 1) * terrain->tile_cells() * terrain->cell_m();
  const double map_y = (terrain->tile_max().y + 1) * terrain->tile_cells() * terrain->cell_m();
  const double x = number(a, "--x", 0.5 * map_x, -1e6, 1e6);
  const double y = number(a, "--y", 0.5 * map_y, -1e6, 1e6);
  const double altitude = number(a, "--altitude", 500.0, 1.0, 1.0e5);
  const double off = number(a, "--off-nadir", 0.0, 0.0, 80.0) * kDeg;
  const double descent = number(a, "--descent", 0.0, -1000.0, 1000.0);
  const double drift = number(a, "--drift", 0.0, -1000.0, 1000.0);
  const double ground = tracer->height_at(x, y);
  if (std::isnan(ground)) {
    using emulator_cli::shortest;
    throw UsageError("--x/--y = (" + shortest(x) + ", " + shortest(y) +
                     ") is outside the map [0, " + shortest(map_x) + "] x [0, " + shortest(map_y) +
                     "]");
  }
  const Eigen::Vector3d boresight(std::sin(off), 0.0, -std::cos(off));
  const Eigen::Vector3d start =
      Eigen::Vector3d(x, y, ground) - (altitude / std::cos(off)) * boresight;
  Eigen::Matrix3d r;
  r.col(2) = boresight;
  r.col(1) = Eigen::Vector3d(0.0, -1.0, 0.0);  // nadir: the default mount, 180 deg about x
  r.col(0) = r.col(1).cross(r.col(2));
  const Eigen::Quaterniond q(r);
  const lidar::PoseFunction pose = [=](double t) {
    return lidar::SensorPose{start + t * Eigen::Vector3d(drift, 0.0, -descent), q};
  };

  const int up = static_cast<int>(whole(a, "--upscale", 4, 1, 64));  // checked before the scan
  const auto t0 = std::chrono::steady_clock::now();
  const lidar::Scan scan = lidar.scan(pose, 0.0, 0);
  const double wall_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

  std::size_t valid = 0;
  for (const auto& s : scan.samples) {
    valid += (s.flags & lidar::kSampleValid) != 0 ? 1U : 0U;
  }
  std::size_t points = 0;
  if (a.values.count("--ply") != 0U) {
    points = lidar::write_ply(a.values.at("--ply"), scan);
  }
  if (a.values.count("--png") != 0U) {
    imaging::write_png(a.values.at("--png"), lidar::range_image(scan, up));
  }
  if (a.values.count("--relief") != 0U) {
    imaging::write_png(a.values.at("--relief"), lidar::relief_image(scan, up));
  }
  const auto st = terrain->stats();
  if (a.json) {
    std::printf(
        "{\"samples\": %zu, \"valid\": %zu, \"points_written\": %zu, \"scan_wall_s\": %.4f, "
        "\"tiles_generated\": %zu, \"tiles_traced\": %zu, \"sensor_z_m\": %.3f}\n",
        scan.samples.size(), valid, points, wall_s, st.generated, tracer->tiles_prepared(),
        start.z());
  } else {
    std::printf(
        "scan: %zu samples, %zu with a return, %zu points written; %.3f s wall; "
        "%zu tiles generated, %zu traced; sensor at z = %.1f m\n",
        scan.samples.size(), valid, points, wall_s, st.generated, tracer->tiles_prepared(),
        start.z());
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(parse(argc, argv));
  } catch (const UsageError& e) {
    if (e.what()[0] != '\0') {
      std::fprintf(stderr, "lidar-hil-scan: %s\n", e.what());
    }
    std::fputs(kUsage, stderr);
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "lidar-hil-scan: %s\n", e.what());
    return 2;
  }
}
