#include "emulator/terrain/coarse_dem.hpp"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace lidar_hil::terrain {
namespace {

CoarseDem ramp(double gx, double gy, double c0) {
  CoarseDem dem;
  dem.columns = 8;
  dem.rows = 6;
  dem.spacing_m = 10.0;
  dem.origin_x_m = -5.0;
  dem.origin_y_m = 3.0;
  for (int r = 0; r < dem.rows; ++r) {
    for (int c = 0; c < dem.columns; ++c) {
      dem.heights_m.push_back(static_cast<float>(c0 + gx * (dem.origin_x_m + c * 10.0) +
                                                 gy * (dem.origin_y_m + r * 10.0)));
    }
  }
  return dem;
}

std::string temp_path(const std::string& name) { return ::testing::TempDir() + "/" + name; }

TEST(CoarseDem, BSplineReproducesALinearRampAwayFromTheEdges) {
  // The uniform cubic B-spline reproduces polynomials up to degree 1 exactly (its weights sum to
  // one and have centre t): inside, the refined surface IS the plane through the posts.
  const DemSurface dem(ramp(0.02, -0.01, 3.0));
  for (double x = 10.0; x <= 40.0; x += 1.7) {
    for (double y = 18.0; y <= 35.0; y += 2.3) {
      EXPECT_NEAR(dem.height_m(x, y), 3.0 + 0.02 * x - 0.01 * y, 1e-6) << x << "," << y;
    }
  }
}

TEST(CoarseDem, BlockFillIsBitIdenticalToPointEvaluationAndWithinBounds) {
  const DemSurface dem(builtin_coarse_dem(42));
  std::vector<double> block(37 * 23, 0.0);
  dem.add_to(1200, 3400, 37, 23, 0.1, block.data());
  for (int j = 0; j < 23; ++j) {
    for (int i = 0; i < 37; ++i) {
      const double h = dem.height_m((1200 + i) * 0.1, (3400 + j) * 0.1);
      EXPECT_EQ(block[static_cast<std::size_t>(j * 37 + i)], h);
      EXPECT_GE(h, dem.min_m());
      EXPECT_LE(h, dem.max_m());
    }
  }
}

TEST(CoarseDem, EsriAsciiGridRoundTripsWithNorthFirstRows) {
  const std::string path = temp_path("dem.asc");
  {
    std::ofstream f(path);
    f << "ncols 4\nnrows 5\nxllcorner 100\nyllcorner 200\ncellsize 25\nNODATA_value -9999\n";
    for (int file_row = 0; file_row < 5; ++file_row) {
      for (int c = 0; c < 4; ++c) {
        f << (10 * (4 - file_row) + c) << " ";  // value = 10 * south-first row + column
      }
      f << "\n";
    }
  }
  const CoarseDem dem = load_esri_ascii_grid(path);
  EXPECT_EQ(dem.columns, 4);
  EXPECT_EQ(dem.rows, 5);
  EXPECT_DOUBLE_EQ(dem.spacing_m, 25.0);
  EXPECT_DOUBLE_EQ(dem.origin_x_m, 112.5);  // corner + half a cell: posts at cell centres
  EXPECT_DOUBLE_EQ(dem.origin_y_m, 212.5);
  EXPECT_FLOAT_EQ(dem.heights_m[0], 0.0F);           // south-west
  EXPECT_FLOAT_EQ(dem.heights_m[4 * 4 + 3], 43.0F);  // north-east
}

TEST(CoarseDem, BadGridFilesAreRejectedNamingTheFault) {
  const auto expect_error = [](const std::string& text, const std::string& needle) {
    const std::string path = temp_path("bad.asc");
    {
      std::ofstream f(path);
      f << text;
    }
    try {
      (void)load_esri_ascii_grid(path);
      ADD_FAILURE() << "accepted: " << text;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  const std::string header = "ncols 4\nnrows 4\nxllcenter 0\nyllcenter 0\ncellsize 10\n";
  expect_error(header + "1 2 3 4\n", "stopped at row 1");
  expect_error(
      "ncols 4\nnrows 4\nxllcenter 0\nyllcenter 0\ncellsize 10\nNODATA_value -9\n"
      "1 2 3 4 1 2 3 4 1 -9 3 4 1 2 3 4\n",
      "NODATA at row 2 column 1");
  expect_error("ncols 2\nnrows 4\nxllcenter 0\nyllcenter 0\ncellsize 10\n1 2 3 4 5 6 7 8\n",
               "at least 4");
  expect_error("ncols 4\nnrows 4\nfoo 3\n", "unknown header keyword foo");
  expect_error(header + std::string(16 * 2, ' ') + "1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 1 9\n",
               "more values");
  expect_error("\x89PNG\r\n\x1a\n 7", "its header is not text");  // a PNG, not echoed
  EXPECT_THROW((void)load_esri_ascii_grid(temp_path("missing.asc")), std::runtime_error);
  try {
    (void)load_esri_ascii_grid(std::filesystem::temp_directory_path().string());
    ADD_FAILURE() << "a directory was read";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("is a directory"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace lidar_hil::terrain
