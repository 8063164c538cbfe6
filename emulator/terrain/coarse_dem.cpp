#include "emulator/terrain/coarse_dem.hpp"

#include <algorithm>
#include <array>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "emulator/terrain/counter_rng.hpp"

namespace lidar_hil::terrain {
namespace {

// Uniform cubic B-spline weights of the posts floor(u) - 1 .. floor(u) + 2 at fraction t.
std::array<double, 4> bspline_weights(double t) {
  const double t2 = t * t;
  const double t3 = t2 * t;
  const double s = 1.0 - t;
  return {s * s * s / 6.0, (3.0 * t3 - 6.0 * t2 + 4.0) / 6.0,
          (-3.0 * t3 + 3.0 * t2 + 3.0 * t + 1.0) / 6.0, t3 / 6.0};
}

struct Span {
  int first = 0;  // post index of weight 0 (before clamping)
  std::array<double, 4> w{};
};

Span span_at(double coordinate_m, double origin_m, double spacing_m) {
  const double u = (coordinate_m - origin_m) / spacing_m;
  const double base = std::floor(u);
  Span s;
  s.first = static_cast<int>(base) - 1;
  s.w = bspline_weights(u - base);
  return s;
}

[[noreturn]] void dem_error(const std::string& path, const std::string& what) {
  throw std::runtime_error("coarse DEM " + path + ": " + what);
}

}  // namespace

void validate(const CoarseDem& dem) {
  auto fail = [](const std::string& what) {
    throw std::invalid_argument("terrain config: " + what);
  };
  if (dem.columns < 4 || dem.columns > 100000) {
    fail("dem.columns = " + std::to_string(dem.columns) + " is outside [4, 100000]");
  }
  if (dem.rows < 4 || dem.rows > 100000) {
    fail("dem.rows = " + std::to_string(dem.rows) + " is outside [4, 100000]");
  }
  if (!(dem.spacing_m > 0.0 && dem.spacing_m <= 1.0e5)) {
    fail("dem.spacing_m = " + std::to_string(dem.spacing_m) + " is outside (0, 100000]");
  }
  if (!std::isfinite(dem.origin_x_m) || !std::isfinite(dem.origin_y_m)) {
    fail("dem.origin_x_m/origin_y_m must be finite");
  }
  const auto expected = static_cast<std::size_t>(dem.columns) * static_cast<std::size_t>(dem.rows);
  if (dem.heights_m.size() != expected) {
    fail("dem.heights_m has " + std::to_string(dem.heights_m.size()) +
         " values, outside the required columns * rows = " + std::to_string(expected));
  }
  for (const float h : dem.heights_m) {
    if (!(std::abs(h) <= 1.0e5F)) {
      fail("dem.heights_m holds " + std::to_string(h) + ", outside [-100000, 100000]");
    }
  }
}

CoarseDem builtin_coarse_dem(std::uint64_t seed) {
  constexpr int kPosts = 12;
  constexpr double kSpacing = 50.0;     // [m]
  constexpr double kOrigin = -25.0;     // [m] one post outside the map on each side
  constexpr double kTiltEast = -0.008;  // [-] dz/dx
  constexpr double kTiltNorth = 0.004;  // [-] dz/dy
  constexpr double kRelief = 4.0;       // [m] peak-to-peak of the post noise
  CoarseDem dem;
  dem.columns = kPosts;
  dem.rows = kPosts;
  dem.spacing_m = kSpacing;
  dem.origin_x_m = kOrigin;
  dem.origin_y_m = kOrigin;
  dem.heights_m.resize(static_cast<std::size_t>(kPosts * kPosts));
  for (int r = 0; r < kPosts; ++r) {
    for (int c = 0; c < kPosts; ++c) {
      CounterRng rng(feature_key(seed, Process::dem, 0, c, r));
      const double x = kOrigin + c * kSpacing;
      const double y = kOrigin + r * kSpacing;
      const double h = kTiltEast * x + kTiltNorth * y + kRelief * (rng.uniform() - 0.5);
      dem.heights_m[static_cast<std::size_t>(r * kPosts + c)] = static_cast<float>(h);
    }
  }
  return dem;
}

CoarseDem load_esri_ascii_grid(const std::string& path) {
  std::ifstream in(path);
  if (!in) {
    dem_error(path, "cannot open");
  }
  if (std::filesystem::is_directory(path)) {
    dem_error(path, "is a directory");
  }
  int ncols = -1;
  int nrows = -1;
  double x0 = std::numeric_limits<double>::quiet_NaN();
  double y0 = std::numeric_limits<double>::quiet_NaN();
  bool corner_x = true;
  bool corner_y = true;
  double cellsize = std::numeric_limits<double>::quiet_NaN();
  double nodata = std::numeric_limits<double>::quiet_NaN();
  // Header: keyword value pairs until the first numeric token.
  std::string key;
  std::streampos data_start = in.tellg();
  while (in >> key) {
    if (key.size() > 64 || !std::all_of(key.begin(), key.end(),
                                        [](unsigned char ch) { return std::isprint(ch) != 0; })) {
      dem_error(path, "not an ESRI ASCII grid (its header is not text)");
    }
    std::string lower = key;
    std::transform(lower.begin(), lower.end(), lower.begin(),
                   [](unsigned char ch) { return static_cast<char>(std::tolower(ch)); });
    if (!lower.empty() && (std::isdigit(static_cast<unsigned char>(lower[0])) != 0 ||
                           lower[0] == '-' || lower[0] == '+' || lower[0] == '.')) {
      break;
    }
    double value = 0.0;
    if (!(in >> value)) {
      dem_error(path, "header keyword " + key + " has no numeric value");
    }
    if (lower == "ncols") {
      ncols = static_cast<int>(value);
    } else if (lower == "nrows") {
      nrows = static_cast<int>(value);
    } else if (lower == "xllcorner" || lower == "xllcenter") {
      x0 = value;
      corner_x = lower == "xllcorner";
    } else if (lower == "yllcorner" || lower == "yllcenter") {
      y0 = value;
      corner_y = lower == "yllcorner";
    } else if (lower == "cellsize") {
      cellsize = value;
    } else if (lower == "nodata_value") {
      nodata = value;
    } else {
      dem_error(path, "unknown header keyword " + key);
    }
    data_start = in.tellg();
  }
  if (ncols < 4 || nrows < 4) {
    dem_error(path, "ncols and nrows must both be given and at least 4");
  }
  if (!(cellsize > 0.0) || std::isnan(x0) || std::isnan(y0)) {
    dem_error(path, "cellsize (> 0), xll* and yll* must be given");
  }
  in.clear();
  in.seekg(data_start);
  CoarseDem dem;
  dem.columns = ncols;
  dem.rows = nrows;
  dem.spacing_m = cellsize;
  dem.origin_x_m = corner_x ? x0 + 0.5 * cellsize : x0;
  dem.origin_y_m = corner_y ? y0 + 0.5 * cellsize : y0;
  dem.heights_m.resize(static_cast<std::size_t>(ncols) * static_cast<std::size_t>(nrows));
  for (int file_row = 0; file_row < nrows; ++file_row) {
    const int r = nrows - 1 - file_row;  // the file lists the northernmost row first
    for (int c = 0; c < ncols; ++c) {
      double value = 0.0;
      if (!(in >> value)) {
        dem_error(path, "expected " + std::to_string(ncols * nrows) + " values, stopped at row " +
                            std::to_string(file_row) + " column " + std::to_string(c));
      }
      if (!std::isnan(nodata) && value == nodata) {
        dem_error(path, "NODATA at row " + std::to_string(file_row) + " column " +
                            std::to_string(c) + "; fill holes before refining");
      }
      dem.heights_m[static_cast<std::size_t>(r) * static_cast<std::size_t>(ncols) +
                    static_cast<std::size_t>(c)] = static_cast<float>(value);
    }
  }
  std::string extra;
  if (in >> extra) {
    dem_error(path, "more values than ncols * nrows");
  }
  try {
    validate(dem);
  } catch (const std::invalid_argument& e) {
    dem_error(path, e.what());
  }
  return dem;
}

DemSurface::DemSurface(CoarseDem dem) : dem_(std::move(dem)) {
  validate(dem_);
  const auto [lo, hi] = std::minmax_element(dem_.heights_m.begin(), dem_.heights_m.end());
  min_m_ = *lo;
  max_m_ = *hi;
}

double DemSurface::post(int c, int r) const {
  c = std::clamp(c, 0, dem_.columns - 1);
  r = std::clamp(r, 0, dem_.rows - 1);
  return dem_.heights_m[static_cast<std::size_t>(r) * static_cast<std::size_t>(dem_.columns) +
                        static_cast<std::size_t>(c)];
}

double DemSurface::height_m(double x_m, double y_m) const {
  const Span sx = span_at(x_m, dem_.origin_x_m, dem_.spacing_m);
  const Span sy = span_at(y_m, dem_.origin_y_m, dem_.spacing_m);
  double sum = 0.0;
  for (int a = 0; a < 4; ++a) {
    double column = 0.0;
    for (int b = 0; b < 4; ++b) {
      column += sy.w[static_cast<std::size_t>(b)] * post(sx.first + a, sy.first + b);
    }
    sum += sx.w[static_cast<std::size_t>(a)] * column;
  }
  return sum;
}

void DemSurface::add_to(long i0, long j0, int nx, int ny, double cell_m, double* out) const {
  std::vector<Span> xs(static_cast<std::size_t>(nx));
  int c_lo = std::numeric_limits<int>::max();
  int c_hi = std::numeric_limits<int>::min();
  for (int i = 0; i < nx; ++i) {
    xs[static_cast<std::size_t>(i)] =
        span_at(static_cast<double>(i0 + i) * cell_m, dem_.origin_x_m, dem_.spacing_m);
    c_lo = std::min(c_lo, xs[static_cast<std::size_t>(i)].first);
    c_hi = std::max(c_hi, xs[static_cast<std::size_t>(i)].first + 3);
  }
  std::vector<double> column(static_cast<std::size_t>(c_hi - c_lo + 1));
  for (int j = 0; j < ny; ++j) {
    const Span sy = span_at(static_cast<double>(j0 + j) * cell_m, dem_.origin_y_m, dem_.spacing_m);
    for (int c = c_lo; c <= c_hi; ++c) {
      double v = 0.0;
      for (int b = 0; b < 4; ++b) {
        v += sy.w[static_cast<std::size_t>(b)] * post(c, sy.first + b);
      }
      column[static_cast<std::size_t>(c - c_lo)] = v;
    }
    double* row = out + static_cast<std::ptrdiff_t>(j) * nx;
    for (int i = 0; i < nx; ++i) {
      const Span& sx = xs[static_cast<std::size_t>(i)];
      double sum = 0.0;
      for (int a = 0; a < 4; ++a) {
        sum += sx.w[static_cast<std::size_t>(a)] *
               column[static_cast<std::size_t>(sx.first + a - c_lo)];
      }
      row[i] += sum;
    }
  }
}

}  // namespace lidar_hil::terrain
