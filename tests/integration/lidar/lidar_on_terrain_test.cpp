// The lidar model scanning the generated Mars terrain (emulator_terrain), end to end: the points
// it reports lie on the terrain's own surface, it asks only for the tiles its beams reach, and the
// CLI writes a point cloud and a range image a user can open.

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <string>

#include <gtest/gtest.h>

#include "emulator/lidar/heightfield_tracer.hpp"
#include "emulator/lidar/scan_output.hpp"
#include "emulator/lidar/scanning_lidar.hpp"
#include "emulator/terrain/terrain_config.hpp"
#include "emulator/terrain/tiled_terrain.hpp"
#include "imaging/image.hpp"

namespace lidar_hil {
namespace {

terrain::TerrainConfig scene(double rock_density) {
  terrain::TerrainConfig c = terrain::default_scene();
  c.rocks.rock_density = rock_density;
  return c;
}

// The terrain's surface at (x, y) from its tiles, interpolated here independently of the lidar
// code: bilinear between the four nodes (docs/conventions.md, "Terrain heights").
double truth_height(const terrain::HeightSource& src, double x, double y) {
  const double s = src.cell_m();
  const int n = src.tile_cells();
  const double gi = std::floor(x / s);
  const double gj = std::floor(y / s);
  const int tx = static_cast<int>(std::floor(gi / n));
  const int ty = static_cast<int>(std::floor(gj / n));
  const auto tile = src.tile({tx, ty});
  const int i = static_cast<int>(gi) - tx * n;
  const int j = static_cast<int>(gj) - ty * n;
  const double u = x / s - gi;
  const double v = y / s - gj;
  return (1 - u) * (1 - v) * tile->surface_at(i, j) + u * (1 - v) * tile->surface_at(i + 1, j) +
         (1 - u) * v * tile->surface_at(i, j + 1) + u * v * tile->surface_at(i + 1, j + 1);
}

lidar::PoseFunction descending_nadir(Eigen::Vector3d start, double rate_m_s) {
  const Eigen::Quaterniond q(Eigen::AngleAxisd(std::numbers::pi, Eigen::Vector3d::UnitX()));
  return [=](double t) {
    return lidar::SensorPose{start + t * Eigen::Vector3d(1.0, 0.5, -rate_m_s), q};
  };
}

TEST(LidarOnTerrain, IdealSamplesLieOnTheGeneratedSurface) {
  auto terrain = std::make_shared<terrain::TiledTerrain>(scene(0.15));
  auto tracer = std::make_shared<lidar::HeightfieldTracer>(terrain);
  lidar::LidarConfig c;
  c.pattern.samples_per_line = 60;
  c.pattern.lines = 60;
  c.bundle_rays = 1;
  c.range_noise_sigma_m = 0.0;
  c.range_resolution_m = 0.0;
  c.pointing_sigma_theta_rad = 0.0;
  c.pointing_sigma_phi_rad = 0.0;
  c.encoder_step_theta_rad = 0.0;
  c.encoder_step_phi_rad = 0.0;
  const lidar::ScanningLidar lidar(tracer, c);
  const lidar::Scan s = lidar.scan(descending_nadir({250.0, 250.0, 300.0}, 30.0), 5.0, 1);
  const auto pts = lidar::sample_points(s);
  int valid = 0;
  for (const auto& p : pts) {
    ASSERT_TRUE(p.allFinite());
    ++valid;
    // Heights are floats: ~1e-5 m at these heights.
    EXPECT_NEAR(p.z(), truth_height(*terrain, p.x(), p.y()), 2e-4);
  }
  EXPECT_EQ(valid, 3600);
}

struct Scatter {
  double mean_m;
  double rms_m;
  int points;
};

Scatter height_scatter(lidar::Discriminator discriminator) {
  auto terrain = std::make_shared<terrain::TiledTerrain>(scene(0.1));
  auto tracer = std::make_shared<lidar::HeightfieldTracer>(terrain);
  lidar::LidarConfig c;  // Table 1: 19 rays, 0.1 deg divergence, 2 cm noise and resolution
  c.pattern.samples_per_line = 50;
  c.pattern.lines = 50;
  c.discriminator = discriminator;
  const lidar::ScanningLidar lidar(tracer, c);
  const lidar::Scan s = lidar.scan(descending_nadir({200.0, 300.0, 450.0}, 20.0), 0.0, 2);
  const auto pts = lidar::sample_points(s);
  double sum = 0.0;
  double sum2 = 0.0;
  int n = 0;
  for (const auto& p : pts) {
    if (!p.allFinite()) continue;
    const double e = p.z() - truth_height(*terrain, p.x(), p.y());
    sum += e;
    sum2 += e * e;
    ++n;
  }
  return {sum / n, std::sqrt(sum2 / n), n};
}

TEST(LidarOnTerrain, NoisyBundleSamplesScatterAsConfigured) {
  // A 50 % constant-fraction discriminator: unbiased to first order; the scatter is the 2 cm
  // range noise (+ 0.58 cm of 2 cm quantisation) plus the footprint's spread (0.8 m wide at
  // 450 m) over rocks and slopes: centimetres, not decimetres.
  const Scatter cfd = height_scatter(lidar::Discriminator::kConstantFraction);
  ASSERT_EQ(cfd.points, 2500);
  EXPECT_GT(cfd.rms_m, 0.015);
  EXPECT_LT(cfd.rms_m, 0.10);
  EXPECT_LT(std::abs(cfd.mean_m), 0.02);
  // The paper's threshold detector fires on the leading edge: the first few percent of the
  // energy at 450 m (the link closes with ~20x margin), so it reports the nearest part of the
  // footprint and the points sit above the surface on average, by less than the footprint's relief.
  const Scatter thr = height_scatter(lidar::Discriminator::kThreshold);
  EXPECT_GT(thr.mean_m, 0.01);
  EXPECT_LT(thr.mean_m, 0.3);
}

TEST(LidarOnTerrain, OnlyTilesUnderTheBeamsAreGenerated) {
  auto terrain = std::make_shared<terrain::TiledTerrain>(scene(0.2));
  auto tracer = std::make_shared<lidar::HeightfieldTracer>(terrain);
  lidar::LidarConfig c;
  c.pattern.samples_per_line = 40;
  c.pattern.lines = 40;
  c.bundle_rays = 7;
  const lidar::ScanningLidar lidar(tracer, c);
  const lidar::Scan s = lidar.scan(descending_nadir({120.0, 380.0, 150.0}, 10.0), 0.0, 3);
  // The footprint of a 10 deg field from ~150 m is ~26 m wide: with 25.6 m tiles it covers at
  // most 2 x 2 tiles, 3 x 3 with the height slab's lateral reach; the map has 20 x 20.
  const auto st = terrain->stats();
  EXPECT_LE(st.generated, 9U);
  EXPECT_GE(st.generated, 1U);
  const auto total = static_cast<std::size_t>(terrain->tile_max().x - terrain->tile_min().x + 1) *
                     static_cast<std::size_t>(terrain->tile_max().y - terrain->tile_min().y + 1);
  EXPECT_EQ(total, 400U);
}

TEST(LidarOnTerrain, CliWritesACloudAndARangeImageAndRejectsBadInput) {
  const auto dir = std::filesystem::temp_directory_path() / "lidar_hil_cli_test";
  std::filesystem::create_directories(dir);
  const std::string ply = (dir / "scan.ply").string();
  const std::string png = (dir / "scan.png").string();
  const std::string cli = LIDAR_HIL_SCAN_CLI;
  const std::string relief = (dir / "relief.png").string();
  const std::string ok = cli + " --ply " + ply + " --png " + png + " --relief " + relief +
                         " --samples 40 --lines 30 --upscale 2 --off-nadir 20 --json > " +
                         (dir / "out.json").string();
  ASSERT_EQ(std::system(ok.c_str()), 0);
  const imaging::Image img = imaging::read_png(png);
  EXPECT_EQ(img.width(), 80);
  EXPECT_EQ(img.height(), 60);
  const imaging::Image rel = imaging::read_png(relief);
  EXPECT_EQ(rel.width(), 80);
  EXPECT_EQ(rel.height(), 60);
  EXPECT_NE(rel.at(0, 0), img.at(0, 0));  // an oblique view: the range image's corner is its trend
  std::ifstream in(ply, std::ios::binary);
  std::string magic;
  std::getline(in, magic);
  EXPECT_EQ(magic, "ply");
  std::ifstream js((dir / "out.json").string());
  const std::string summary((std::istreambuf_iterator<char>(js)), std::istreambuf_iterator<char>());
  EXPECT_NE(summary.find("\"samples\": 1200"), std::string::npos) << summary;
  // Bad input: exit status 2 (std::system returns the wait status).
  for (const std::string bad :
       {" --ply x.ply --rays 0", " --bogus 1", " --ply x.ply --fov abc", " --ply x.ply --x -500"}) {
    const std::string cmd = cli + bad + " 2> /dev/null";
    const int status = std::system(cmd.c_str());
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 2) << bad;
  }
  // The message names the option, the value and its range as a user would write them.
  const std::string err = (dir / "err.txt").string();
  ASSERT_NE(std::system((cli + " --ply x.ply --fov -3 2> " + err).c_str()), 0);
  std::ifstream e(err);
  std::string first;
  std::getline(e, first);
  EXPECT_EQ(first, "lidar-hil-scan: --fov = -3 is outside [0.01, 90]");
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace lidar_hil
