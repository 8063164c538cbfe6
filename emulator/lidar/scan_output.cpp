#include "emulator/lidar/scan_output.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/QR>

namespace lidar_hil::lidar {
namespace {

template <typename T>
void put(std::ofstream& out, T value) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &value, sizeof(T));  // x86-64 and aarch64 are little endian, like the file
  out.write(bytes, sizeof(T));
}

}  // namespace

std::vector<Eigen::Vector3d> sample_points(const Scan& scan) {
  std::vector<Eigen::Vector3d> out(
      scan.samples.size(), Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()));
  for (std::size_t k = 0; k < scan.samples.size(); ++k) {
    const LidarSample& s = scan.samples[k];
    if ((s.flags & kSampleValid) == 0) {
      continue;
    }
    const SensorPose& p = scan.truth[k].pose;
    out[k] = p.position_m + s.range_m * (p.q_LS * beam_direction_sensor(s.theta_rad, s.phi_rad));
  }
  return out;
}

std::size_t write_ply(const std::string& path, const Scan& scan) {
  const std::vector<Eigen::Vector3d> pts = sample_points(scan);
  std::size_t count = 0;
  for (const auto& p : pts) {
    count += p.allFinite() ? 1U : 0U;
  }
  std::ofstream out(path, std::ios::binary);
  if (!out) {
    throw std::runtime_error("write_ply: cannot open '" + path + "' for writing");
  }
  out << "ply\nformat binary_little_endian 1.0\n"
      << "comment lidar-hil scan " << scan.scan_id
      << ", landing frame L (x east, y north, z up) [m]\n"
      << "element vertex " << count << "\n"
      << "property float x\nproperty float y\nproperty float z\n"
      << "property float range\nproperty float intensity\n"
      << "property float theta\nproperty float phi\nproperty double time\n"
      << "property ushort column\nproperty ushort row\nproperty ushort flags\n"
      << "end_header\n";
  for (std::size_t k = 0; k < pts.size(); ++k) {
    if (!pts[k].allFinite()) {
      continue;
    }
    const LidarSample& s = scan.samples[k];
    put(out, static_cast<float>(pts[k].x()));
    put(out, static_cast<float>(pts[k].y()));
    put(out, static_cast<float>(pts[k].z()));
    put(out, static_cast<float>(s.range_m));
    put(out, static_cast<float>(s.intensity_J * 1e15));
    put(out, static_cast<float>(s.theta_rad));
    put(out, static_cast<float>(s.phi_rad));
    put(out, s.time_s);
    put(out, s.column);
    put(out, s.row);
    put(out, s.flags);
  }
  out.close();
  if (!out) {
    throw std::runtime_error("write_ply: writing '" + path + "' failed");
  }
  return count;
}

namespace {

// A spiral's samples binned on the grid leave empty bins between its arms (it samples more
// densely along an arm than across them). Each empty bin inside the scanned disc takes the range
// of the nearest bin within two that holds a sample (the first such in row-major order at equal
// distance); bins where a sample had no return stay empty, as do bins outside the disc.
void fill_spiral_gaps(const Scan& scan, const std::vector<char>& missed,
                      std::vector<double>& range_m) {
  const int w = scan.columns;
  const int h = scan.rows;
  const auto index = [w](int i, int j) {
    return static_cast<std::size_t>(j) * static_cast<std::size_t>(w) + static_cast<std::size_t>(i);
  };
  const std::vector<double> sampled = range_m;
  const double radius = 0.5 * std::min(w, h);
  constexpr int kReach = 2;
  for (int j = 0; j < h; ++j) {
    for (int i = 0; i < w; ++i) {
      const std::size_t at = index(i, j);
      if (sampled[at] == sampled[at] || missed[at] != 0 ||
          std::hypot(i + 0.5 - 0.5 * w, j + 0.5 - 0.5 * h) > radius) {
        continue;
      }
      int best = kReach * kReach + kReach * kReach + 1;
      for (int dj = -kReach; dj <= kReach; ++dj) {
        for (int di = -kReach; di <= kReach; ++di) {
          const int ni = i + di;
          const int nj = j + dj;
          const int d = di * di + dj * dj;
          if (ni >= 0 && nj >= 0 && ni < w && nj < h && d < best) {
            const double r = sampled[index(ni, nj)];
            if (r == r) {
              best = d;
              range_m[at] = r;
            }
          }
        }
      }
    }
  }
}

// The scan's ranges on its column x line grid (NaN where no valid sample falls), as range_image
// lays them out, and the ranges placed there.
struct RangeField {
  std::vector<double> range_m;  // row-major, columns x rows
  std::vector<double> placed_m;
};

RangeField range_field(const Scan& scan, const char* caller, int upscale) {
  if (scan.columns < 1 || scan.rows < 1) {
    throw std::invalid_argument(std::string(caller) + ": the scan has no columns or rows");
  }
  if (upscale < 1 || upscale > 64) {
    throw std::invalid_argument(std::string(caller) + ": upscale must be in [1, 64]");
  }
  const std::size_t bins =
      static_cast<std::size_t>(scan.columns) * static_cast<std::size_t>(scan.rows);
  const bool spiral = scan.kind == ScanKind::kSpiral && scan.fov_rad > 0.0;
  RangeField out;
  out.range_m.assign(bins, std::numeric_limits<double>::quiet_NaN());
  std::vector<char> missed(spiral ? bins : 0, 0);  // a spiral's bins where a pulse had no return
  for (const LidarSample& s : scan.samples) {
    int col = s.column;
    int row = s.row;
    if (spiral) {
      // A spiral has no rows: bin its samples by beam angle over the field of view.
      col = static_cast<int>(std::floor((s.theta_rad / scan.fov_rad + 0.5) * scan.columns));
      row = static_cast<int>(std::floor((s.phi_rad / scan.fov_rad + 0.5) * scan.rows));
    }
    if (col < 0 || row < 0 || col >= scan.columns || row >= scan.rows) {
      continue;
    }
    const std::size_t at = static_cast<std::size_t>(row) * static_cast<std::size_t>(scan.columns) +
                           static_cast<std::size_t>(col);
    if ((s.flags & kSampleValid) != 0) {
      out.range_m[at] = s.range_m;
      out.placed_m.push_back(s.range_m);
    } else if (spiral) {
      missed[at] = 1;
    }
  }
  if (spiral) {
    fill_spiral_gaps(scan, missed, out.range_m);
  }
  return out;
}

imaging::Image rendered(const std::vector<double>& values, const Scan& scan, int upscale, double lo,
                        double hi) {
  const std::vector<float> field(values.begin(), values.end());
  imaging::Image small = imaging::render_field(field, scan.columns, scan.rows, lo, hi,
                                               imaging::Colormap::viridis, imaging::kBlack);
  return upscale == 1 ? small : imaging::upscale(small, upscale);
}

}  // namespace

imaging::Image range_image(const Scan& scan, int upscale, double lo_m, double hi_m) {
  RangeField f = range_field(scan, "range_image", upscale);
  if (!(hi_m > lo_m)) {
    std::vector<double>& valid = f.placed_m;
    if (valid.empty()) {
      lo_m = 0.0;
      hi_m = 1.0;
    } else {
      std::sort(valid.begin(), valid.end());
      lo_m = valid[valid.size() / 100];
      hi_m = valid[valid.size() - 1 - valid.size() / 100];
      if (!(hi_m > lo_m)) {
        hi_m = lo_m + 1.0;
      }
    }
  }
  return rendered(f.range_m, scan, upscale, lo_m, hi_m);
}

imaging::Image relief_image(const Scan& scan, int upscale) {
  std::vector<double> field = range_field(scan, "relief_image", upscale).range_m;
  const auto at = [&](int col, int row) -> double& {
    return field[static_cast<std::size_t>(row) * static_cast<std::size_t>(scan.columns) +
                 static_cast<std::size_t>(col)];
  };
  // Least squares on the basis 1, u, v, u^2, u v, v^2, with u and v the column and line scaled to
  // [-1, 1] (a well-conditioned 6 x 6 system), by the normal equations; then twice again without
  // the samples off the fit by more than 3 robust sigmas (1.4826 x the median |residual|, at least
  // 1 mm), so that rocks and craters do not bend the trend of the ground around them.
  const auto scaled = [](int k, int n) { return n > 1 ? 2.0 * k / (n - 1) - 1.0 : 0.0; };
  const auto basis = [&](int col, int row) {
    const double u = scaled(col, scan.columns);
    const double v = scaled(row, scan.rows);
    return Eigen::Matrix<double, 6, 1>(1.0, u, v, u * u, u * v, v * v);
  };
  Eigen::Matrix<double, 6, 1> coef = Eigen::Matrix<double, 6, 1>::Zero();
  double keep_m = std::numeric_limits<double>::infinity();
  std::vector<double> size;
  for (int round = 0; round < 3; ++round) {
    Eigen::Matrix<double, 6, 6> ata = Eigen::Matrix<double, 6, 6>::Zero();
    Eigen::Matrix<double, 6, 1> atb = Eigen::Matrix<double, 6, 1>::Zero();
    double sum = 0.0;
    int count = 0;
    for (int row = 0; row < scan.rows; ++row) {
      for (int col = 0; col < scan.columns; ++col) {
        const double r = at(col, row);
        const Eigen::Matrix<double, 6, 1> b = basis(col, row);
        if (r == r && std::abs(r - b.dot(coef)) <= keep_m) {
          ata += b * b.transpose();
          atb += b * r;
          sum += r;
          ++count;
        }
      }
    }
    if (count == 0) {
      break;
    }
    // Rank-revealing: two lines (or columns) leave the quadratic undetermined, then the plane
    // 1, u, v (the leading block); one line leaves that too, then the mean.
    Eigen::Matrix<double, 6, 1> next = Eigen::Matrix<double, 6, 1>::Zero();
    const Eigen::ColPivHouseholderQR<Eigen::Matrix<double, 6, 6>> quadratic(ata);
    const Eigen::ColPivHouseholderQR<Eigen::Matrix3d> plane(ata.topLeftCorner<3, 3>());
    if (quadratic.rank() == 6) {
      next = quadratic.solve(atb);
    } else if (plane.rank() == 3) {
      next.head<3>() = plane.solve(atb.head<3>());
    } else {
      next(0) = sum / count;
    }
    coef = next;
    size.clear();
    for (int row = 0; row < scan.rows; ++row) {
      for (int col = 0; col < scan.columns; ++col) {
        const double r = at(col, row);
        if (r == r) {
          size.push_back(std::abs(r - basis(col, row).dot(coef)));
        }
      }
    }
    const auto mid = size.begin() + static_cast<std::ptrdiff_t>(size.size() / 2);
    std::nth_element(size.begin(), mid, size.end());
    keep_m = std::max(3.0 * 1.4826 * *mid, 1e-3);
  }
  for (int row = 0; row < scan.rows; ++row) {
    for (int col = 0; col < scan.columns; ++col) {
      double& r = at(col, row);
      if (r == r) {
        r -= basis(col, row).dot(coef);
      }
    }
  }
  double span_m = 1e-3;
  if (!size.empty()) {
    const auto p99 = size.begin() + static_cast<std::ptrdiff_t>((size.size() - 1) * 99 / 100);
    std::nth_element(size.begin(), p99, size.end());
    span_m = std::max(span_m, *p99);
  }
  return rendered(field, scan, upscale, -span_m, span_m);
}

}  // namespace lidar_hil::lidar
