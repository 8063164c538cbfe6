#include "emulator/lidar/scan_output.hpp"

#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>

#include <gtest/gtest.h>

#include "emulator/terrain/function_height_source.hpp"

namespace lidar_hil::lidar {
namespace {

using terrain::FunctionHeightSource;

Scan flat_scan() {
  // A 4 x 3 scan over flat ground at z = 1 from (0, 0, 101), with the far corner of the field of
  // view off the map (no return there).
  auto src = std::make_shared<FunctionHeightSource>([](double, double) { return 1.0; }, 0.5, 20,
                                                    terrain::TileIndex{-1, -1},
                                                    terrain::TileIndex{0, 0}, 1.0, 1.0);
  LidarConfig c;
  c.pattern.samples_per_line = 4;
  c.pattern.lines = 3;
  c.pattern.fov_rad = 0.3;
  c.bundle_rays = 1;
  c.range_noise_sigma_m = 0.0;
  c.range_resolution_m = 0.0;
  c.pointing_sigma_theta_rad = 0.0;
  c.pointing_sigma_phi_rad = 0.0;
  c.encoder_step_theta_rad = 0.0;
  c.encoder_step_phi_rad = 0.0;
  const ScanningLidar lidar(std::make_shared<HeightfieldTracer>(src), c);
  const Eigen::Quaterniond nadir(Eigen::AngleAxisd(std::numbers::pi, Eigen::Vector3d::UnitX()));
  return lidar.scan(
      [&](double) {
        return SensorPose{Eigen::Vector3d(-0.5, 0.5, 101.0), nadir};
      },
      0.0, 4);
}

TEST(ScanOutput, PointsLieOnTheGroundAndMissesAreNaN) {
  const Scan s = flat_scan();
  const auto pts = sample_points(s);
  int valid = 0;
  for (std::size_t k = 0; k < pts.size(); ++k) {
    if (s.samples[k].flags & kSampleValid) {
      ++valid;
      EXPECT_NEAR(pts[k].z(), 1.0, 1e-9);
    } else {
      EXPECT_TRUE(pts[k].hasNaN());
    }
  }
  EXPECT_GT(valid, 0);
  EXPECT_LT(valid, 12);  // the map spans +-10 m, the field of view +-15 m on the ground
}

TEST(ScanOutput, PlyHeaderAndBinaryBodyReadBack) {
  const Scan s = flat_scan();
  const auto path =
      (std::filesystem::temp_directory_path() / "lidar_hil_scan_output_test.ply").string();
  const std::size_t n = write_ply(path, s);
  std::ifstream in(path, std::ios::binary);
  std::string line;
  std::size_t declared = 0;
  int properties = 0;
  while (std::getline(in, line) && line != "end_header") {
    if (line.rfind("element vertex ", 0) == 0) {
      declared = std::stoul(line.substr(15));
    }
    properties += line.rfind("property ", 0) == 0 ? 1 : 0;
  }
  EXPECT_EQ(declared, n);
  EXPECT_EQ(properties, 11);
  // 7 floats + 1 double + 3 ushorts per vertex.
  const std::size_t record = 7 * 4 + 8 + 3 * 2;
  const auto body_start = in.tellg();
  in.seekg(0, std::ios::end);
  EXPECT_EQ(static_cast<std::size_t>(in.tellg() - body_start), n * record);
  // The first vertex is the first valid sample.
  in.seekg(body_start);
  float xyz[3];
  in.read(reinterpret_cast<char*>(xyz), sizeof xyz);
  const auto pts = sample_points(s);
  for (std::size_t k = 0; k < pts.size(); ++k) {
    if (s.samples[k].flags & kSampleValid) {
      EXPECT_FLOAT_EQ(xyz[0], static_cast<float>(pts[k].x()));
      EXPECT_FLOAT_EQ(xyz[2], 1.0F);
      break;
    }
  }
  std::filesystem::remove(path);
  EXPECT_THROW((void)write_ply("/nonexistent-dir/x.ply", s), std::runtime_error);
}

TEST(ScanOutput, RangeImageHasOneBlockPerSampleAndBlackHoles) {
  const Scan s = flat_scan();
  const imaging::Image img = range_image(s, 3);
  EXPECT_EQ(img.width(), 12);
  EXPECT_EQ(img.height(), 9);
  for (const LidarSample& m : s.samples) {
    // Line j at the bottom-up row; each sample a 3 x 3 block.
    const imaging::Rgb px = img.at(3 * m.column + 1, 3 * (s.rows - 1 - m.row) + 1);
    if (m.flags & kSampleValid) {
      EXPECT_NE(px, imaging::kBlack);
    } else {
      EXPECT_EQ(px, imaging::kBlack);
    }
  }
  EXPECT_THROW((void)range_image(s, 0), std::invalid_argument);
}

// A raster scan's grid with ranges given as a function of (column, line).
template <class F>
Scan synthetic_scan(int columns, int rows, F range) {
  Scan s;
  s.columns = columns;
  s.rows = rows;
  for (int j = 0; j < rows; ++j) {
    for (int i = 0; i < columns; ++i) {
      LidarSample m;
      m.column = static_cast<std::uint16_t>(i);
      m.row = static_cast<std::uint16_t>(j);
      m.range_m = range(i, j);
      m.flags = m.range_m > 0.0 ? kSampleValid : kSampleNoReturn;
      s.samples.push_back(m);
    }
  }
  return s;
}

double viridis_position(imaging::Rgb px) {
  // The t in [0, 1] whose viridis colour is nearest (the map is monotone in green).
  double best = 0.0;
  int best_d = 1 << 30;
  for (int k = 0; k <= 1000; ++k) {
    const imaging::Rgb c = imaging::colormap(imaging::Colormap::viridis, k / 1000.0);
    const int d =
        (c.r - px.r) * (c.r - px.r) + (c.g - px.g) * (c.g - px.g) + (c.b - px.b) * (c.b - px.b);
    if (d < best_d) {
      best_d = d;
      best = k / 1000.0;
    }
  }
  return best;
}

TEST(ScanOutput, ReliefImageTakesOutTheQuadraticTrendAndShowsWhatStandsOut) {
  // Ranges 700 m +- 40 m across an oblique scan (a quadratic in column and line), a rock of 3 x 2
  // samples 0.5 m nearer at (12..14, 7..8), a pit of 2 x 2 samples 0.3 m farther at (3..4,
  // 14..15), and one sample without a return.
  const auto trend = [](int i, int j) {
    return 700.0 + 2.0 * i - 1.5 * j + 0.01 * i * i + 0.02 * i * j - 0.005 * j * j;
  };
  const auto rock = [](int i, int j) { return i >= 12 && i <= 14 && j >= 7 && j <= 8; };
  const auto pit = [](int i, int j) { return i >= 3 && i <= 4 && j >= 14 && j <= 15; };
  const Scan s = synthetic_scan(20, 18, [&](int i, int j) {
    if (i == 5 && j == 5) {
      return 0.0;
    }
    return trend(i, j) - (rock(i, j) ? 0.5 : 0.0) + (pit(i, j) ? 0.3 : 0.0);
  });
  const imaging::Image relief = relief_image(s);
  ASSERT_EQ(relief.width(), 20);
  ASSERT_EQ(relief.height(), 18);
  const auto at = [&](const imaging::Image& img, int i, int j) {
    return img.at(i, s.rows - 1 - j);  // first line at the bottom
  };
  EXPECT_EQ(at(relief, 5, 5), imaging::kBlack);
  // The robust fit leaves the rock and the pit out and finds the trend to rounding. The colour
  // range is +-r, r the 99th percentile of |residual|: the 5th largest of 359, a rock sample's
  // 0.5 m. So the ground sits at the map's middle, the rock at its low end and the pit at
  // (0.3 / 0.5 + 1) / 2 = 0.8 (the 256-step map: +-0.005).
  for (int j = 7; j <= 8; ++j) {
    for (int i = 12; i <= 14; ++i) {
      EXPECT_LT(viridis_position(at(relief, i, j)), 0.005) << i << " " << j;
    }
  }
  EXPECT_NEAR(viridis_position(at(relief, 3, 14)), 0.8, 0.005);
  EXPECT_NEAR(viridis_position(at(relief, 4, 15)), 0.8, 0.005);
  int ground = 0;
  for (int j = 0; j < s.rows; ++j) {
    for (int i = 0; i < s.columns; ++i) {
      if (rock(i, j) || pit(i, j) || (i == 5 && j == 5)) {
        continue;
      }
      EXPECT_NEAR(viridis_position(at(relief, i, j)), 0.5, 0.005) << i << " " << j;
      ++ground;
    }
  }
  EXPECT_EQ(ground, 20 * 18 - 11);
  // The range image spends its colours on the trend: the two ends of the scan differ by far more
  // than the rock does.
  const imaging::Image range = range_image(s);
  EXPECT_GT(std::abs(viridis_position(at(range, 19, 0)) - viridis_position(at(range, 0, 17))), 0.5);
  // A pure trend leaves residuals of rounding only (~1e-12 m): the 1 mm floor of the colour range
  // keeps every sample at the middle.
  const Scan plane = synthetic_scan(7, 5, trend);
  const imaging::Image flat = relief_image(plane, 2);
  ASSERT_EQ(flat.width(), 14);
  for (int y = 0; y < flat.height(); ++y) {
    for (int x = 0; x < flat.width(); ++x) {
      EXPECT_NEAR(viridis_position(flat.at(x, y)), 0.5, 0.005);
    }
  }
  // Two lines do not determine the quadratic: the trend is a plane, taken out to rounding.
  const Scan two = synthetic_scan(9, 2, [](int i, int j) { return 100.0 + 3.0 * i - 2.0 * j; });
  const imaging::Image t = relief_image(two);
  for (int y = 0; y < t.height(); ++y) {
    for (int x = 0; x < t.width(); ++x) {
      EXPECT_NEAR(viridis_position(t.at(x, y)), 0.5, 0.005) << x << " " << y;
    }
  }
  // One line leaves only the mean: 1 m nearer and 1 m farther at its ends.
  const Scan line = synthetic_scan(3, 1, [](int i, int) { return 100.0 + i; });
  const imaging::Image l = relief_image(line);
  EXPECT_LT(viridis_position(l.at(0, 0)), 0.005);
  EXPECT_NEAR(viridis_position(l.at(1, 0)), 0.5, 0.005);
  EXPECT_GT(viridis_position(l.at(2, 0)), 0.995);
  // No return anywhere: all black.
  const imaging::Image none = relief_image(synthetic_scan(4, 3, [](int, int) { return 0.0; }));
  for (int y = 0; y < none.height(); ++y) {
    for (int x = 0; x < none.width(); ++x) {
      EXPECT_EQ(none.at(x, y), imaging::kBlack);
    }
  }
  EXPECT_THROW((void)relief_image(s, 0), std::invalid_argument);
  EXPECT_THROW((void)relief_image(Scan{}), std::invalid_argument);
}

TEST(ScanOutput, SpiralRangeImageBinsByAngleInsideTheInscribedDisc) {
  auto src = std::make_shared<FunctionHeightSource>([](double, double) { return 0.0; }, 0.5, 40,
                                                    terrain::TileIndex{-2, -2},
                                                    terrain::TileIndex{1, 1}, 0.0, 0.0);
  LidarConfig c;
  c.pattern.kind = ScanKind::kSpiral;
  c.pattern.samples_per_line = 20;
  c.pattern.lines = 20;
  c.bundle_rays = 1;
  const ScanningLidar lidar(std::make_shared<HeightfieldTracer>(src), c);
  const Eigen::Quaterniond nadir(Eigen::AngleAxisd(std::numbers::pi, Eigen::Vector3d::UnitX()));
  const Scan s = lidar.scan(
      [&](double) {
        return SensorPose{Eigen::Vector3d(0.0, 0.0, 100.0), nadir};
      },
      0.0, 0);
  const imaging::Image img = range_image(s);
  ASSERT_EQ(img.width(), 20);
  int lit = 0;
  int disc = 0;
  for (int y = 0; y < 20; ++y) {
    for (int x = 0; x < 20; ++x) {
      const double r = std::hypot(x + 0.5 - 10.0, y + 0.5 - 10.0);
      disc += r <= 10.0 ? 1 : 0;
      if (img.at(x, y) != imaging::kBlack) {
        ++lit;
        // Pixel centres of lit bins lie within the disc (radius 10 px, plus a bin's diagonal).
        EXPECT_LE(r, 10.0 + 0.75) << x << " " << y;
      }
    }
  }
  // The 400 samples bin into ~60 % of the disc's bins; the gaps between the arms are filled.
  EXPECT_GE(lit, disc * 95 / 100) << disc;
}

TEST(ScanOutput, SpiralGapsFillFromTheNearestSampleButNotWhereAPulseHadNoReturn) {
  // A hand-made spiral scan on a 10 x 10 grid over a 1 rad field of view: samples at the bin
  // centres of the even columns (range 100 + column), an odd column's bin at (5, 5) where a pulse
  // had no return, and nothing outside.
  Scan s;
  s.kind = ScanKind::kSpiral;
  s.columns = 10;
  s.rows = 10;
  s.fov_rad = 1.0;
  const auto angle = [](int k) { return (k + 0.5) / 10.0 - 0.5; };
  for (int j = 0; j < 10; ++j) {
    for (int i = 0; i < 10; i += 2) {
      LidarSample m;
      m.theta_rad = angle(i);
      m.phi_rad = angle(j);
      m.range_m = 100.0 + i;
      m.flags = kSampleValid;
      s.samples.push_back(m);
    }
  }
  LidarSample miss;
  miss.theta_rad = angle(5);
  miss.phi_rad = angle(5);
  miss.flags = kSampleNoReturn;
  s.samples.push_back(miss);
  const imaging::Image img = range_image(s, 1, 99.0, 110.0);
  const auto at = [&](int i, int j) { return img.at(i, 9 - j); };
  EXPECT_EQ(at(5, 5), imaging::kBlack);  // the pulse without a return
  // An odd column's bin takes its nearer even neighbour's range: the left one at equal distance
  // (row-major order), so (3, 4) shows column 2's range, 102.
  const imaging::Rgb want = imaging::colormap(imaging::Colormap::viridis, (102.0 - 99.0) / 11.0);
  EXPECT_EQ(at(3, 4), want);
  EXPECT_NE(at(3, 4), at(4, 4));  // column 4's own range, 104
  // Corners lie outside the scanned disc: black although samples are within two bins.
  EXPECT_EQ(at(9, 9), imaging::kBlack);
  EXPECT_EQ(at(9, 0), imaging::kBlack);
  // The corner samples themselves (column 0) are drawn.
  EXPECT_NE(at(0, 0), imaging::kBlack);
}

}  // namespace
}  // namespace lidar_hil::lidar
