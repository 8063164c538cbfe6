#include "imaging/image.hpp"

#include <cmath>
#include <filesystem>
#include <limits>
#include <vector>

#include <gtest/gtest.h>

namespace lidar_hil::imaging {
namespace {

TEST(Image, RejectsBadSizesWithTheirValues) {
  EXPECT_THROW(Image(0, 5), std::invalid_argument);
  EXPECT_THROW(Image(5, 70000), std::invalid_argument);
  try {
    Image(-3, 2);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("-3 x 2"), std::string::npos);
  }
}

TEST(Colormap, EndsAndClampingAndNan) {
  EXPECT_EQ(colormap(Colormap::gray, 0.0), (Rgb{0, 0, 0}));
  EXPECT_EQ(colormap(Colormap::gray, 1.0), (Rgb{255, 255, 255}));
  EXPECT_EQ(colormap(Colormap::gray, 0.5), (Rgb{128, 128, 128}));  // lround(127.5)
  EXPECT_EQ(colormap(Colormap::gray, 7.0), colormap(Colormap::gray, 1.0));
  EXPECT_EQ(colormap(Colormap::viridis, -1.0), (Rgb{68, 1, 84}));
  EXPECT_EQ(colormap(Colormap::viridis, std::nan("")), (Rgb{68, 1, 84}));
  EXPECT_EQ(colormap(Colormap::viridis, 0.5), (Rgb{33, 145, 140}));
}

TEST(RenderField, RowZeroIsTheBottomAndNanHasItsColour) {
  // 2 x 2 field: south row (0, 1), north row (NaN, 1).
  const std::vector<float> v{0.0F, 1.0F, std::numeric_limits<float>::quiet_NaN(), 1.0F};
  const Rgb red{255, 0, 0};
  const Image img = render_field(v, 2, 2, 0.0, 1.0, Colormap::gray, red);
  EXPECT_EQ(img.at(0, 1), (Rgb{0, 0, 0}));        // south-west, bottom-left
  EXPECT_EQ(img.at(1, 1), (Rgb{255, 255, 255}));  // south-east
  EXPECT_EQ(img.at(0, 0), red);                   // north-west NaN
  EXPECT_THROW((void)render_field(v, 3, 2, 0.0, 1.0, Colormap::gray), std::invalid_argument);
  EXPECT_THROW((void)render_field(v, 2, 2, 1.0, 1.0, Colormap::gray), std::invalid_argument);
}

TEST(Marks, PlusAndXHitTheirPixelsAndClipAtEdges) {
  Image img(9, 9);
  draw_plus(img, 4, 4, 2, kBlack);
  EXPECT_EQ(img.at(2, 4), kBlack);
  EXPECT_EQ(img.at(4, 6), kBlack);
  EXPECT_EQ(img.at(3, 3), kWhite);
  draw_x(img, 0, 0, 3, kBlack);  // mostly off the image: must not crash
  EXPECT_EQ(img.at(3, 3), kBlack);
  EXPECT_EQ(img.at(1, 1), kBlack);
}

TEST(Png, WritesAndReadsBackByteExact) {
  Image img(17, 5);
  for (int y = 0; y < img.height(); ++y) {
    for (int x = 0; x < img.width(); ++x) {
      img.at(x, y) = {static_cast<std::uint8_t>(x * 15), static_cast<std::uint8_t>(y * 50), 7};
    }
  }
  const auto path = std::filesystem::temp_directory_path() / "lidar_hil_image_test.png";
  write_png(path.string(), img);
  const Image back = read_png(path.string());
  ASSERT_EQ(back.width(), 17);
  ASSERT_EQ(back.height(), 5);
  EXPECT_EQ(back.pixels(), img.pixels());
  std::filesystem::remove(path);
  EXPECT_THROW(write_png("/nonexistent-dir/x.png", img), std::runtime_error);
  EXPECT_THROW((void)read_png("/nonexistent-dir/x.png"), std::runtime_error);
}

TEST(Paste, CopiesAndClips) {
  Image dst(4, 3);
  Image src(2, 2, kBlack);
  paste(dst, src, 3, 2);  // only (3, 2) lies inside
  EXPECT_EQ(dst.at(3, 2), kBlack);
  EXPECT_EQ(dst.at(2, 2), kWhite);
  EXPECT_EQ(dst.at(3, 1), kWhite);
}

TEST(Upscale, RepeatsPixels) {
  Image img(2, 1);
  img.at(1, 0) = kBlack;
  const Image big = upscale(img, 3);
  ASSERT_EQ(big.width(), 6);
  EXPECT_EQ(big.at(2, 2), kWhite);
  EXPECT_EQ(big.at(3, 0), kBlack);
  EXPECT_THROW((void)upscale(img, 0), std::invalid_argument);
}

}  // namespace
}  // namespace lidar_hil::imaging
