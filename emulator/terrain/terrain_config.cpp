#include "emulator/terrain/terrain_config.hpp"

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

#include "emulator/terrain/coarse_dem.hpp"

namespace lidar_hil::terrain {
namespace {

[[noreturn]] void fail(const std::string& field, double value, const std::string& range) {
  std::ostringstream message;
  message << "terrain config: " << field << " = " << value << " is outside " << range;
  throw std::invalid_argument(message.str());
}

// Closed interval [lo, hi]; NaN fails.
void check(const std::string& field, double value, double lo, double hi) {
  if (!(value >= lo && value <= hi)) {
    std::ostringstream range;
    range << "[" << lo << ", " << hi << "]";
    fail(field, value, range.str());
  }
}

// Half-open (lo, hi].
void check_open_low(const std::string& field, double value, double lo, double hi) {
  if (!(value > lo && value <= hi)) {
    std::ostringstream range;
    range << "(" << lo << ", " << hi << "]";
    fail(field, value, range.str());
  }
}

}  // namespace

double golombek_rapp_q(double rock_density) {
  constexpr double kQ0 = 1.79;   // [1/m]
  constexpr double kQ1 = 0.152;  // [1/m]
  return kQ0 + kQ1 / rock_density;
}

void validate(const TerrainConfig& c) {
  check("cell_m", c.cell_m, 0.01, 10.0);
  check("tile_cells", c.tile_cells, 8, 4096);
  check_open_low("size_x_m", c.size_x_m, 0.0, 1.0e5);
  check_open_low("size_y_m", c.size_y_m, 0.0, 1.0e5);
  const double tile_m = c.cell_m * c.tile_cells;
  const double tiles = std::ceil(c.size_x_m / tile_m) * std::ceil(c.size_y_m / tile_m);
  check("size_x_m * size_y_m in tiles", tiles, 1.0, 4.0e6);
  const double tile_bytes = 2.0 * sizeof(float) * (c.tile_cells + 1.0) * (c.tile_cells + 1.0);
  check("cache_bytes", static_cast<double>(c.cache_bytes), tile_bytes, 1.0e15);

  const FractalConfig& f = c.fractal;
  check("fractal.hurst", f.hurst, 0.1, 1.0);
  check("fractal.rms_slope", f.rms_slope, 0.0, 1.0);
  check("fractal.min_wavelength_m", f.min_wavelength_m, 2.0 * c.cell_m, 1.0e4);
  check("fractal.max_wavelength_m", f.max_wavelength_m, f.min_wavelength_m, 1.0e4);
  check("fractal.rms_slope_baseline_m", f.rms_slope_baseline_m, 2.0 * c.cell_m, f.max_wavelength_m);

  const CraterConfig& k = c.craters;
  check("craters.sfd_coefficient", k.sfd_coefficient, 0.0, 1.54);
  check("craters.sfd_exponent", k.sfd_exponent, 1.0, 4.0);
  check("craters.min_diameter_m", k.min_diameter_m, 4.0 * c.cell_m, 1000.0);
  check("craters.max_diameter_m", k.max_diameter_m, k.min_diameter_m, 1000.0);
  check_open_low("craters.depth_to_diameter", k.depth_to_diameter, 0.0, 0.5);
  check("craters.rim_height_to_diameter", k.rim_height_to_diameter, 0.0, 0.2);
  check("craters.degraded_depth_to_diameter", k.degraded_depth_to_diameter, 0.0,
        k.depth_to_diameter);
  check("craters.ejecta_extent_radii", k.ejecta_extent_radii, 1.2, 5.0);
  check("craters.epochs", k.epochs, 1, 16);

  const RockConfig& r = c.rocks;
  check("rocks.rock_density", r.rock_density, 0.0, 0.5);
  check("rocks.min_diameter_m", r.min_diameter_m, c.cell_m, 10.0);
  check("rocks.max_diameter_m", r.max_diameter_m, r.min_diameter_m, 10.0);
  check_open_low("rocks.height_to_diameter", r.height_to_diameter, 0.0, 1.0);
  check("rocks.height_scatter", r.height_scatter, 0.0, 0.9);
  check_open_low("rocks.min_aspect", r.min_aspect, 0.0, 1.0);
  check("rocks.max_burial", r.max_burial, 0.0, 0.9);
  check("rocks.cycles", r.cycles, 1, 16);
  check("rocks.survival_per_cycle", r.survival_per_cycle, 0.0, 1.0);
  check("rocks.burial_per_cycle", r.burial_per_cycle, 0.0, 0.9);
  check("rocks.breakdown_per_cycle", r.breakdown_per_cycle, 0.0, 0.5);
  check("rocks.rounding_per_cycle", r.rounding_per_cycle, 0.0, 1.0);
  check("rocks.ejecta_share", r.ejecta_share, 0.0, 0.9);
  check("rocks.ejecta_min_crater_m", r.ejecta_min_crater_m, 0.0, 1000.0);

  if (c.dem) {
    validate(*c.dem);
  }
}

TerrainConfig default_scene() {
  TerrainConfig config;
  config.seed = 20070901;  // any fixed value; the paper's issue date
  config.cell_m = 0.1;
  config.tile_cells = 256;
  config.size_x_m = 500.0;
  config.size_y_m = 500.0;
  config.rocks.rock_density = 0.1;  // Table 1
  config.dem = builtin_coarse_dem(config.seed);
  validate(config);
  return config;
}

}  // namespace lidar_hil::terrain
