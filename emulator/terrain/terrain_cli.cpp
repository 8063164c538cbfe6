// lidar-hil-terrain: look at the synthetic terrain.
//
//   lidar-hil-terrain hillshade --window X0,Y0,X1,Y1 --out FILE.png [scene] [--pixel M]
//                               [--layer surface|smooth] [--sun-azimuth DEG] [--sun-elevation DEG]
//                               [--exaggeration F] [--zoom N]
//   lidar-hil-terrain raster    --window X0,Y0,X1,Y1 --out FILE.f32 [scene] [--pixel M]
//                               [--layer surface|smooth]        (writes FILE.f32 and FILE.f32.json)
//   lidar-hil-terrain safemap   --window X0,Y0,X1,Y1 --out FILE.png [scene] [--spacing M]
//                               [--footprint M] [--max-roughness M] [--max-slope DEG] [--zoom N]
//   lidar-hil-terrain info      [scene]
//   lidar-hil-terrain serve     [scene] [--port N] [--threads N]  (requests may override cell_m, k)
// scene: [--seed N] [--rock-density K] [--cell M] [--size M] [--dem FILE.asc | --no-dem]
//        [--no-craters] [--epochs N] [--rock-cycles N] [--rock-survival P] [--rock-burial C]
//        [--rock-breakdown B] [--rock-ejecta F]
// Windows are in landing-frame metres (x east, y north), clipped to the map (one that misses it is
// refused). Exit status: 0 done, 2 a bad option or value (named), 1 anything else (a DEM file it
// cannot read, a port in use, a file it cannot write).

#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "emulator/cli/option_values.hpp"
#include "emulator/terrain/coarse_dem.hpp"
#include "emulator/terrain/node_block.hpp"
#include "emulator/terrain/terrain_render.hpp"
#include "emulator/terrain/terrain_server.hpp"
#include "emulator/terrain/tiled_terrain.hpp"
#include "emulator/terrain/truth_evaluator.hpp"
#include "imaging/image.hpp"

namespace {

using namespace lidar_hil::terrain;

using lidar_hil::emulator_cli::UsageError;

constexpr const char* kUsage =
    "usage: lidar-hil-terrain COMMAND [options]\n"
    "  hillshade --window X0,Y0,X1,Y1 --out FILE.png [--pixel M] [--layer surface|smooth]\n"
    "            [--sun-azimuth DEG] [--sun-elevation DEG] [--exaggeration F] [--zoom N]\n"
    "  raster    --window X0,Y0,X1,Y1 --out FILE.f32 [--pixel M] [--layer surface|smooth]\n"
    "  safemap   --window X0,Y0,X1,Y1 --out FILE.png [--spacing M] [--footprint M]\n"
    "            [--max-roughness M] [--max-slope DEG] [--zoom N]\n"
    "  info\n"
    "  serve     [--port N] [--threads N]   (127.0.0.1 only; port 0 picks a free one)\n"
    "scene options: --seed N --rock-density K --cell M --size M --dem FILE.asc --no-dem\n"
    "               --no-craters --epochs N\n"
    "               --rock-cycles N --rock-survival P --rock-burial C --rock-breakdown B\n"
    "               (rock generations, and per cycle: survivors, buried height, size loss)\n"
    "               --rock-ejecta F (share of each generation on its craters' ejecta)\n";

struct Args {
  std::string command;
  lidar_hil::emulator_cli::OptionValues values;
  std::vector<std::string> flags;
};

const std::vector<std::string> kValueOptions = {
    "--window",        "--out",           "--pixel",        "--layer",          "--sun-azimuth",
    "--sun-elevation", "--exaggeration",  "--spacing",      "--footprint",      "--max-roughness",
    "--max-slope",     "--seed",          "--rock-density", "--cell",           "--size",
    "--dem",           "--epochs",        "--port",         "--threads",        "--zoom",
    "--rock-cycles",   "--rock-survival", "--rock-burial",  "--rock-breakdown", "--rock-ejecta"};
const std::vector<std::string> kFlagOptions = {"--no-dem", "--no-craters"};

bool contains(const std::vector<std::string>& v, const std::string& s) {
  return std::find(v.begin(), v.end(), s) != v.end();
}

Args parse(int argc, char** argv) {
  if (argc < 2) {
    throw UsageError("missing COMMAND");
  }
  Args args;
  args.command = argv[1];
  if (args.command == "-h" || args.command == "--help") {
    std::cout << kUsage;
    std::exit(0);
  }
  if (!contains({"hillshade", "raster", "safemap", "info", "serve"}, args.command)) {
    throw UsageError("unknown command '" + args.command + "'");
  }
  for (int a = 2; a < argc; ++a) {
    const std::string opt = argv[a];
    if (opt == "-h" || opt == "--help") {  // after a command too
      std::cout << kUsage;
      std::exit(0);
    }
    if (contains(kFlagOptions, opt)) {
      args.flags.push_back(opt);
    } else if (contains(kValueOptions, opt)) {
      if (a + 1 >= argc) {
        throw UsageError(opt + ": missing value");
      }
      args.values[opt] = argv[++a];
    } else {
      throw UsageError("unknown option '" + opt + "'");
    }
  }
  return args;
}

// The option's value as a number in [lo, hi] (a whole number: decimal digits only), or
// `fallback` where it is not given.
double number(const Args& args, const std::string& opt, double fallback, double lo, double hi) {
  return lidar_hil::emulator_cli::number_or(args.values, opt, fallback, lo, hi);
}
std::uint64_t whole(const Args& args, const std::string& opt, std::uint64_t fallback,
                    std::uint64_t lo, std::uint64_t hi) {
  return lidar_hil::emulator_cli::whole_or(args.values, opt, fallback, lo, hi);
}

std::string text(const Args& args, const std::string& opt, const std::string& fallback = "") {
  const auto it = args.values.find(opt);
  return it == args.values.end() ? fallback : it->second;
}

std::string required(const Args& args, const std::string& opt) {
  const auto it = args.values.find(opt);
  if (it == args.values.end()) {
    throw UsageError(opt + ": required for '" + args.command + "'");
  }
  return it->second;
}

Box window_of(const Args& args) {
  const std::string w = required(args, "--window");
  Box b;
  char extra = 0;
  if (std::sscanf(w.c_str(), "%lf,%lf,%lf,%lf%c", &b.x_min_m, &b.y_min_m, &b.x_max_m, &b.y_max_m,
                  &extra) != 4 ||
      !(b.x_max_m > b.x_min_m) || !(b.y_max_m > b.y_min_m)) {
    throw UsageError("--window: expected X0,Y0,X1,Y1 in metres with X1 > X0 and Y1 > Y0, got '" +
                     w + "'");
  }
  return b;
}

TerrainConfig scene_of(const Args& args) {
  TerrainConfig c = default_scene();
  c.seed = whole(args, "--seed", c.seed, 0, std::numeric_limits<std::uint64_t>::max());
  c.rocks.rock_density = number(args, "--rock-density", c.rocks.rock_density, 0.0, 0.5);
  c.cell_m = number(args, "--cell", c.cell_m, 0.01, 10.0);
  const double size = number(args, "--size", c.size_x_m, 1.0, 1.0e5);
  c.size_x_m = size;
  c.size_y_m = size;
  c.craters.epochs = static_cast<int>(
      whole(args, "--epochs", static_cast<std::uint64_t>(c.craters.epochs), 1, 16));
  c.rocks.cycles = static_cast<int>(
      whole(args, "--rock-cycles", static_cast<std::uint64_t>(c.rocks.cycles), 1, 16));
  c.rocks.survival_per_cycle =
      number(args, "--rock-survival", c.rocks.survival_per_cycle, 0.0, 1.0);
  c.rocks.burial_per_cycle = number(args, "--rock-burial", c.rocks.burial_per_cycle, 0.0, 0.9);
  c.rocks.breakdown_per_cycle =
      number(args, "--rock-breakdown", c.rocks.breakdown_per_cycle, 0.0, 0.5);
  c.rocks.ejecta_share = number(args, "--rock-ejecta", c.rocks.ejecta_share, 0.0, 0.9);
  if (contains(args.flags, "--no-craters")) {
    c.craters.enabled = false;
  }
  if (contains(args.flags, "--no-dem")) {
    c.dem.reset();
  }
  if (args.values.count("--dem") != 0U) {
    c.dem = load_esri_ascii_grid(args.values.at("--dem"));
  }
  validate(c);
  return c;
}

// Nodes of a window, at a stride of `pixel` metres.
struct Grid {
  NodeBlock block;
  int stride = 1;
};

// The window clipped to the map's nodes (its tiles' extent); a UsageError when it misses them.
Box clipped_to_map(const TiledTerrain& terrain, const Box& w) {
  const double span = terrain.tile_cells() * terrain.cell_m();
  const Box map{terrain.tile_min().x * span, terrain.tile_min().y * span,
                (terrain.tile_max().x + 1.0) * span, (terrain.tile_max().y + 1.0) * span};
  const Box c{std::max(w.x_min_m, map.x_min_m), std::max(w.y_min_m, map.y_min_m),
              std::min(w.x_max_m, map.x_max_m), std::min(w.y_max_m, map.y_max_m)};
  if (!(c.x_max_m > c.x_min_m) || !(c.y_max_m > c.y_min_m)) {
    std::ostringstream m;
    m << "--window: " << w.x_min_m << "," << w.y_min_m << "," << w.x_max_m << "," << w.y_max_m
      << " misses the map, which spans [" << map.x_min_m << ", " << map.x_max_m << "] x ["
      << map.y_min_m << ", " << map.y_max_m << "] m";
    throw UsageError(m.str());
  }
  return c;
}

// The nodes of window `w` (on the map: clipped_to_map).
Grid grid_of(const TiledTerrain& terrain, const Box& w, double pixel_m) {
  const double cell = terrain.cell_m();
  const int stride = std::max(1, static_cast<int>(std::lround(pixel_m / cell)));
  const long i0 = static_cast<long>(std::ceil(w.x_min_m / cell - 1e-9));
  const long j0 = static_cast<long>(std::ceil(w.y_min_m / cell - 1e-9));
  const long i1 = static_cast<long>(std::floor(w.x_max_m / cell + 1e-9));
  const long j1 = static_cast<long>(std::floor(w.y_max_m / cell + 1e-9));
  // Every node of the window is read (a pixel's stride is taken from them).
  if (static_cast<double>(i1 - i0 + 1) * static_cast<double>(j1 - j0 + 1) > 0x1p30) {
    std::ostringstream m;
    m << "--window: more than 2^30 nodes of the map at its " << cell
      << " m cell; use a smaller window";
    throw UsageError(m.str());
  }
  const double pixels =
      static_cast<double>((i1 - i0) / stride + 1) * static_cast<double>((j1 - j0) / stride + 1);
  if ((i1 - i0) / stride + 1 > 65535 || (j1 - j0) / stride + 1 > 65535 || pixels > 4.0e8) {
    throw UsageError("--pixel: the window is too large at this pixel size; use a larger --pixel");
  }
  (void)terrain.tiles_covering(w, 2);  // generate the window's tiles on both cores
  Grid g;
  g.block =
      gather_nodes(terrain, i0, j0, static_cast<int>(i1 - i0 + 1), static_cast<int>(j1 - j0 + 1));
  g.stride = stride;
  return g;
}

// --zoom N: nearest-neighbour enlargement for small windows (1..16).
lidar_hil::imaging::Image zoomed(const lidar_hil::imaging::Image& image, const Args& args) {
  const int zoom = static_cast<int>(whole(args, "--zoom", 1, 1, 16));
  if (static_cast<double>(image.width()) * zoom > 65535.0 ||
      static_cast<double>(image.height()) * zoom > 65535.0) {
    throw UsageError("--zoom: the image would exceed 65535 pixels a side");
  }
  return zoom == 1 ? image : lidar_hil::imaging::upscale(image, zoom);
}

double default_pixel(const Box& w, double cell) {
  constexpr double kMaxSide = 2048.0;  // [px]
  const double side = std::max(w.x_max_m - w.x_min_m, w.y_max_m - w.y_min_m);
  return std::max(cell, std::ceil(side / cell / kMaxSide) * cell);
}

int run(const Args& args) {
  const TerrainConfig config = scene_of(args);
  if (args.command == "serve") {
    TerrainServer::Options options;
    options.port = static_cast<std::uint16_t>(whole(args, "--port", 0, 0, 65535));
    options.threads = static_cast<int>(whole(args, "--threads", 2, 1, 64));
    TerrainServer server(config, options);
    std::cout << "lidar-hil-terrain: serving on 127.0.0.1:" << server.port() << std::endl;
    server.run();
    return 0;
  }
  const TiledTerrain terrain(config);
  if (args.command == "info") {
    nlohmann::json j;
    j["seed"] = config.seed;
    j["cell_m"] = config.cell_m;
    j["tile_cells"] = config.tile_cells;
    j["tiles"] = {terrain.tile_max().x + 1, terrain.tile_max().y + 1};
    j["extent_m"] = {(terrain.tile_max().x + 1) * config.tile_cells * config.cell_m,
                     (terrain.tile_max().y + 1) * config.tile_cells * config.cell_m};
    j["rock_density"] = config.rocks.rock_density;
    j["rock_cycles"] = config.rocks.cycles;
    nlohmann::json generations = nlohmann::json::array();
    for (const RockGeneration& g : terrain.generator().rocks().generations()) {
      generations.push_back({{"q_per_m", g.q_per_m},
                             {"share_at_min_diameter", g.share_at_min},
                             {"rocks_per_m2", g.number_density_per_m2},
                             {"burial_range", {g.burial_lo, g.burial_hi}},
                             {"exposed_height_kept", g.exposed_height_kept},
                             {"crater_epoch", g.crater_epoch},
                             {"ejecta_rim_rocks_per_m2", g.ejecta_rim_density_per_m2}});
    }
    j["rock_generations"] = generations;
    j["craters"] = config.craters.enabled;
    j["dem"] = config.dem.has_value();
    j["min_height_m"] = terrain.min_height_m();
    j["max_height_m"] = terrain.max_height_m();
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  const Box w = clipped_to_map(terrain, window_of(args));
  const std::string out = required(args, "--out");
  if (args.command == "safemap") {
    TruthLimits limits;
    limits.footprint_m = number(args, "--footprint", limits.footprint_m, 0.01, 100.0);
    limits.max_roughness_m = number(args, "--max-roughness", limits.max_roughness_m, 0.0, 100.0);
    limits.max_slope_rad =
        number(args, "--max-slope", limits.max_slope_rad * 180.0 / M_PI, 0.0, 89.9) * M_PI / 180.0;
    const double spacing =
        number(args, "--spacing", std::max(config.cell_m, 0.5), config.cell_m, 1000.0);
    (void)terrain.tiles_covering({w.x_min_m - limits.footprint_m, w.y_min_m - limits.footprint_m,
                                  w.x_max_m + limits.footprint_m, w.y_max_m + limits.footprint_m},
                                 2);
    const TruthEvaluator truth(terrain, limits);
    const SafeMap map = truth.safe_map(w, spacing);
    lidar_hil::imaging::write_png(out, zoomed(render_safe_map(map), args));
    std::cout << "wrote " << out << ": " << map.columns << " x " << map.rows << " sites every "
              << spacing << " m, safe fraction " << map.safe_fraction() << "\n";
    return 0;
  }
  const std::string layer = text(args, "--layer", "surface");
  if (layer != "surface" && layer != "smooth") {
    throw UsageError("--layer: expected surface or smooth, got '" + layer + "'");
  }
  const double pixel =
      number(args, "--pixel", default_pixel(w, config.cell_m), config.cell_m, 1000.0);
  const Grid g = grid_of(terrain, w, pixel);
  if (args.command == "hillshade") {
    HillshadeOptions options;
    options.smooth_layer = layer == "smooth";
    options.sun_azimuth_deg = number(args, "--sun-azimuth", options.sun_azimuth_deg, -360.0, 360.0);
    options.sun_elevation_deg =
        number(args, "--sun-elevation", options.sun_elevation_deg, 0.1, 90.0);
    options.vertical_exaggeration = number(args, "--exaggeration", 1.0, 0.01, 1000.0);
    const auto image = zoomed(hillshade(g.block, g.stride, options), args);
    lidar_hil::imaging::write_png(out, image);
    std::cout << "wrote " << out << ": " << image.width() << " x " << image.height() << " px, "
              << g.stride * config.cell_m << " m per pixel\n";
    return 0;
  }
  // raster: float32 little-endian, rows south to north, NaN off the map; sidecar JSON.
  const int cols = (g.block.columns - 1) / g.stride + 1;
  const int rows = (g.block.rows - 1) / g.stride + 1;
  std::vector<float> values;
  values.reserve(static_cast<std::size_t>(cols) * static_cast<std::size_t>(rows));
  const auto& z = layer == "smooth" ? g.block.smooth_m : g.block.surface_m;
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      values.push_back(z[g.block.index(c * g.stride, r * g.stride)]);
    }
  }
  std::ofstream file(out, std::ios::binary);
  file.write(reinterpret_cast<const char*>(values.data()),
             static_cast<std::streamsize>(values.size() * sizeof(float)));
  if (!file) {
    throw std::runtime_error("cannot write " + out);
  }
  nlohmann::json side;
  side["format"] = "float32 little-endian, row-major, row 0 the southernmost, NaN off the map";
  side["layer"] = layer;
  side["columns"] = cols;
  side["rows"] = rows;
  side["x0_m"] = g.block.x_m(0);
  side["y0_m"] = g.block.y_m(0);
  side["spacing_m"] = g.stride * config.cell_m;
  side["frame"] = "landing frame L: x east, y north, z up, metres";
  side["seed"] = config.seed;
  side["rock_density"] = config.rocks.rock_density;
  side["rock_cycles"] = config.rocks.cycles;
  side["craters"] = config.craters.enabled;
  side["dem"] = config.dem.has_value();
  std::ofstream json(out + ".json");
  json << side.dump(2) << "\n";
  if (!json) {
    throw std::runtime_error("cannot write " + out + ".json");
  }
  std::cout << "wrote " << out << " (" << cols << " x " << rows << " float32) and " << out
            << ".json\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    return run(parse(argc, argv));
  } catch (const UsageError& e) {
    std::cerr << "lidar-hil-terrain: " << e.what() << "\n" << kUsage;
    return 2;
  } catch (const std::invalid_argument& e) {
    std::cerr << "lidar-hil-terrain: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "lidar-hil-terrain: " << e.what() << "\n";
    return 1;
  }
}
