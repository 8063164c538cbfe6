#include "emulator/terrain/terrain_config.hpp"

#include <cmath>
#include <functional>
#include <limits>
#include <string>

#include <gtest/gtest.h>

namespace lidar_hil::terrain {
namespace {

// Expects validate() to reject the config with a message naming `field`.
void expect_rejected(const std::function<void(TerrainConfig&)>& change, const std::string& field) {
  TerrainConfig c = default_scene();
  change(c);
  try {
    validate(c);
    ADD_FAILURE() << field << ": accepted";
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find(field), std::string::npos) << what;
    EXPECT_NE(what.find("outside"), std::string::npos) << what;
  }
}

TEST(TerrainConfig, DefaultSceneIsTable1AndValid) {
  const TerrainConfig c = default_scene();
  EXPECT_NO_THROW(validate(c));
  EXPECT_DOUBLE_EQ(c.size_x_m, 500.0);
  EXPECT_DOUBLE_EQ(c.size_y_m, 500.0);
  EXPECT_DOUBLE_EQ(c.cell_m, 0.1);
  EXPECT_DOUBLE_EQ(c.rocks.rock_density, 0.1);
  EXPECT_TRUE(c.craters.enabled);
  ASSERT_TRUE(c.dem.has_value());  // the "refine an orbiter DEM" path is the default one
  EXPECT_GE(c.dem->origin_x_m, -c.dem->spacing_m);
  EXPECT_GE(c.dem->origin_x_m + (c.dem->columns - 1) * c.dem->spacing_m, 500.0);
}

TEST(TerrainConfig, GolombekRappQ) {
  // q(k) = 1.79 + 0.152 / k: 4.83 at 0.05, 3.31 at 0.10, 2.55 at 0.20.
  EXPECT_NEAR(golombek_rapp_q(0.05), 4.83, 1e-12);
  EXPECT_NEAR(golombek_rapp_q(0.10), 3.31, 1e-12);
  EXPECT_NEAR(golombek_rapp_q(0.20), 2.55, 1e-12);
}

TEST(TerrainConfig, NegativeOrAbsurdParametersNameTheFieldAndRange) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  expect_rejected([](TerrainConfig& c) { c.rocks.rock_density = -0.1; }, "rocks.rock_density");
  expect_rejected([](TerrainConfig& c) { c.rocks.rock_density = 0.9; }, "rocks.rock_density");
  expect_rejected([&](TerrainConfig& c) { c.rocks.rock_density = nan; }, "rocks.rock_density");
  expect_rejected([](TerrainConfig& c) { c.cell_m = 0.0; }, "cell_m");
  expect_rejected([](TerrainConfig& c) { c.cell_m = -0.1; }, "cell_m");
  expect_rejected([](TerrainConfig& c) { c.tile_cells = 3; }, "tile_cells");
  expect_rejected([](TerrainConfig& c) { c.size_x_m = -5.0; }, "size_x_m");
  expect_rejected([](TerrainConfig& c) { c.size_y_m = 1.0e9; }, "size_y_m");
  expect_rejected([](TerrainConfig& c) { c.fractal.hurst = 1.5; }, "fractal.hurst");
  expect_rejected([](TerrainConfig& c) { c.fractal.rms_slope = -0.01; }, "fractal.rms_slope");
  expect_rejected([](TerrainConfig& c) { c.fractal.min_wavelength_m = 0.1; },
                  "fractal.min_wavelength_m");  // below 2 cells
  expect_rejected([](TerrainConfig& c) { c.craters.depth_to_diameter = 0.0; },
                  "craters.depth_to_diameter");
  expect_rejected([](TerrainConfig& c) { c.craters.sfd_exponent = -2.0; }, "craters.sfd_exponent");
  expect_rejected([](TerrainConfig& c) { c.craters.max_diameter_m = 0.5; },
                  "craters.max_diameter_m");
  expect_rejected([](TerrainConfig& c) { c.craters.epochs = 0; }, "craters.epochs");
  expect_rejected([](TerrainConfig& c) { c.rocks.max_diameter_m = 50.0; }, "rocks.max_diameter_m");
  expect_rejected([](TerrainConfig& c) { c.rocks.height_to_diameter = 0.0; },
                  "rocks.height_to_diameter");
  expect_rejected([](TerrainConfig& c) { c.rocks.max_burial = 1.0; }, "rocks.max_burial");
  expect_rejected([](TerrainConfig& c) { c.rocks.cycles = 0; }, "rocks.cycles");
  expect_rejected([](TerrainConfig& c) { c.rocks.cycles = 17; }, "rocks.cycles");
  expect_rejected([](TerrainConfig& c) { c.rocks.survival_per_cycle = -0.1; },
                  "rocks.survival_per_cycle");
  expect_rejected([&](TerrainConfig& c) { c.rocks.survival_per_cycle = nan; },
                  "rocks.survival_per_cycle");
  expect_rejected([](TerrainConfig& c) { c.rocks.burial_per_cycle = 1.0; },
                  "rocks.burial_per_cycle");
  expect_rejected([](TerrainConfig& c) { c.rocks.breakdown_per_cycle = 0.6; },
                  "rocks.breakdown_per_cycle");
  expect_rejected([](TerrainConfig& c) { c.rocks.rounding_per_cycle = 1.5; },
                  "rocks.rounding_per_cycle");
  expect_rejected([](TerrainConfig& c) { c.rocks.ejecta_share = 0.95; }, "rocks.ejecta_share");
  expect_rejected([](TerrainConfig& c) { c.rocks.ejecta_min_crater_m = -1.0; },
                  "rocks.ejecta_min_crater_m");
  expect_rejected([](TerrainConfig& c) { c.cache_bytes = 10; }, "cache_bytes");
  expect_rejected([](TerrainConfig& c) { c.dem->spacing_m = -1.0; }, "dem.spacing_m");
  expect_rejected([](TerrainConfig& c) { c.dem->heights_m.pop_back(); }, "dem.heights_m");
}

}  // namespace
}  // namespace lidar_hil::terrain
