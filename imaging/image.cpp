#include "imaging/image.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <memory>
#include <stdexcept>

#include <png.h>

namespace lidar_hil::imaging {
namespace {

constexpr int kMaxSide = 65535;

struct Stop {
  double t;
  Rgb colour;
};

// Piecewise-linear colour maps. Viridis stops are matplotlib's at t = 0, 0.25, 0.5, 0.75, 1.
constexpr std::array<Stop, 5> kViridis{{{0.00, {68, 1, 84}},
                                        {0.25, {59, 82, 139}},
                                        {0.50, {33, 145, 140}},
                                        {0.75, {94, 201, 98}},
                                        {1.00, {253, 231, 37}}}};
constexpr std::array<Stop, 5> kTerrain{{{0.00, {40, 80, 110}},
                                        {0.25, {80, 150, 110}},
                                        {0.50, {200, 180, 100}},
                                        {0.75, {150, 110, 80}},
                                        {1.00, {250, 250, 250}}}};
constexpr std::array<Stop, 4> kMars{
    {{0.00, {40, 16, 8}}, {0.35, {130, 60, 30}}, {0.70, {200, 130, 80}}, {1.00, {250, 215, 170}}}};

template <std::size_t N>
Rgb interpolate(const std::array<Stop, N>& stops, double t) {
  for (std::size_t i = 1; i < N; ++i) {
    if (t <= stops[i].t) {
      const Stop& a = stops[i - 1];
      const Stop& b = stops[i];
      const double u = (t - a.t) / (b.t - a.t);
      auto mix = [u](std::uint8_t lo, std::uint8_t hi) {
        return static_cast<std::uint8_t>(std::lround(lo + u * (hi - lo)));
      };
      return {mix(a.colour.r, b.colour.r), mix(a.colour.g, b.colour.g),
              mix(a.colour.b, b.colour.b)};
    }
  }
  return stops[N - 1].colour;
}

void stamp(Image& image, int x, int y, int thickness, Rgb colour) {
  const int lo = -(thickness - 1) / 2;
  const int hi = thickness / 2;
  for (int dy = lo; dy <= hi; ++dy) {
    for (int dx = lo; dx <= hi; ++dx) {
      image.plot(x + dx, y + dy, colour);
    }
  }
}

struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};

}  // namespace

Image::Image(int width, int height, Rgb fill) : width_(width), height_(height) {
  if (width < 1 || height < 1 || width > kMaxSide || height > kMaxSide) {
    throw std::invalid_argument("Image: width and height must be in [1, 65535], got " +
                                std::to_string(width) + " x " + std::to_string(height));
  }
  pixels_.assign(static_cast<std::size_t>(width) * static_cast<std::size_t>(height), fill);
}

Rgb colormap(Colormap map, double t) {
  if (std::isnan(t)) {
    t = 0.0;
  }
  t = std::clamp(t, 0.0, 1.0);
  switch (map) {
    case Colormap::gray: {
      const auto v = static_cast<std::uint8_t>(std::lround(255.0 * t));
      return {v, v, v};
    }
    case Colormap::viridis:
      return interpolate(kViridis, t);
    case Colormap::terrain:
      return interpolate(kTerrain, t);
    case Colormap::mars:
      return interpolate(kMars, t);
  }
  return kBlack;
}

Image render_field(std::span<const float> values, int width, int height, double lo, double hi,
                   Colormap map, Rgb nan_colour) {
  if (width < 1 || height < 1 ||
      values.size() != static_cast<std::size_t>(width) * static_cast<std::size_t>(height)) {
    throw std::invalid_argument("render_field: values has " + std::to_string(values.size()) +
                                " entries, expected width * height = " +
                                std::to_string(static_cast<long long>(width) * height));
  }
  if (!(hi > lo)) {
    throw std::invalid_argument("render_field: need hi > lo, got lo = " + std::to_string(lo) +
                                ", hi = " + std::to_string(hi));
  }
  Image image(width, height);
  const double scale = 1.0 / (hi - lo);
  for (int row = 0; row < height; ++row) {
    const int y = height - 1 - row;  // row 0 (south) is the bottom of the picture
    for (int col = 0; col < width; ++col) {
      const float v = values[static_cast<std::size_t>(row) * static_cast<std::size_t>(width) +
                             static_cast<std::size_t>(col)];
      image.at(col, y) = std::isnan(v) ? nan_colour : colormap(map, (v - lo) * scale);
    }
  }
  return image;
}

void draw_line(Image& image, double x0, double y0, double x1, double y1, Rgb colour,
               int thickness) {
  const double dx = x1 - x0;
  const double dy = y1 - y0;
  const double length = std::max(std::abs(dx), std::abs(dy));
  // Bounded: a line longer than the image's diagonal is clipped by plot(); cap the step count.
  const int steps = static_cast<int>(std::min(std::ceil(length), 4.0 * kMaxSide));
  for (int i = 0; i <= steps; ++i) {
    const double u = steps == 0 ? 0.0 : static_cast<double>(i) / steps;
    stamp(image, static_cast<int>(std::lround(x0 + u * dx)),
          static_cast<int>(std::lround(y0 + u * dy)), thickness, colour);
  }
}

void draw_x(Image& image, int x, int y, int half_size, Rgb colour, int thickness) {
  draw_line(image, x - half_size, y - half_size, x + half_size, y + half_size, colour, thickness);
  draw_line(image, x - half_size, y + half_size, x + half_size, y - half_size, colour, thickness);
}

void draw_plus(Image& image, int x, int y, int half_size, Rgb colour, int thickness) {
  draw_line(image, x - half_size, y, x + half_size, y, colour, thickness);
  draw_line(image, x, y - half_size, x, y + half_size, colour, thickness);
}

void paste(Image& dst, const Image& src, int x0, int y0) {
  for (int y = 0; y < src.height(); ++y) {
    for (int x = 0; x < src.width(); ++x) {
      dst.plot(x0 + x, y0 + y, src.at(x, y));
    }
  }
}

Image upscale(const Image& image, int factor) {
  if (factor < 1 || static_cast<long long>(image.width()) * factor > kMaxSide ||
      static_cast<long long>(image.height()) * factor > kMaxSide) {
    throw std::invalid_argument("upscale: factor " + std::to_string(factor) +
                                " must be >= 1 and keep the image within 65535 pixels");
  }
  Image out(image.width() * factor, image.height() * factor);
  for (int y = 0; y < out.height(); ++y) {
    for (int x = 0; x < out.width(); ++x) {
      out.at(x, y) = image.at(x / factor, y / factor);
    }
  }
  return out;
}

void write_png(const std::string& path, const Image& image) {
  std::unique_ptr<std::FILE, FileCloser> file(std::fopen(path.c_str(), "wb"));
  if (!file) {
    throw std::runtime_error("write_png: cannot open '" + path + "' for writing");
  }
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png ? png_create_info_struct(png) : nullptr;
  if (!png || !info) {
    png_destroy_write_struct(&png, &info);
    throw std::runtime_error("write_png: libpng could not start for '" + path + "'");
  }
  std::vector<png_bytep> rows(static_cast<std::size_t>(image.height()));
  // libpng reports errors by longjmp; nothing with a destructor lives between here and the end.
  if (setjmp(png_jmpbuf(png))) {  // NOLINT(cert-err52-cpp): libpng's error model
    png_destroy_write_struct(&png, &info);
    throw std::runtime_error("write_png: libpng failed while writing '" + path + "'");
  }
  png_init_io(png, file.get());
  png_set_IHDR(png, info, static_cast<png_uint_32>(image.width()),
               static_cast<png_uint_32>(image.height()), 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  auto* base = const_cast<Rgb*>(image.pixels().data());  // libpng's API is not const-correct
  for (int y = 0; y < image.height(); ++y) {
    rows[static_cast<std::size_t>(y)] = reinterpret_cast<png_bytep>(
        base + static_cast<std::size_t>(y) * static_cast<std::size_t>(image.width()));
  }
  png_set_rows(png, info, rows.data());
  png_write_png(png, info, PNG_TRANSFORM_IDENTITY, nullptr);
  png_destroy_write_struct(&png, &info);
  if (std::fflush(file.get()) != 0) {
    throw std::runtime_error("write_png: cannot write '" + path + "'");
  }
}

Image read_png(const std::string& path) {
  png_image png{};
  png.version = PNG_IMAGE_VERSION;
  if (png_image_begin_read_from_file(&png, path.c_str()) == 0) {
    throw std::runtime_error("read_png: cannot read '" + path + "': " + png.message);
  }
  png.format = PNG_FORMAT_RGB;
  std::vector<std::uint8_t> buffer(PNG_IMAGE_SIZE(png));
  if (png_image_finish_read(&png, nullptr, buffer.data(), 0, nullptr) == 0) {
    png_image_free(&png);
    throw std::runtime_error("read_png: cannot decode '" + path + "': " + png.message);
  }
  Image image(static_cast<int>(png.width), static_cast<int>(png.height));
  for (int y = 0; y < image.height(); ++y) {
    for (int x = 0; x < image.width(); ++x) {
      const std::size_t i =
          3 * (static_cast<std::size_t>(y) * png.width + static_cast<std::size_t>(x));
      image.at(x, y) = {buffer[i], buffer[i + 1], buffer[i + 2]};
    }
  }
  return image;
}

}  // namespace lidar_hil::imaging
