#include "fsw_under_test/hazard/elevation_map.hpp"

#include <cmath>

namespace lidar_hil::hazard {

namespace {
constexpr std::int32_t kUnvisited = 0;
constexpr std::int32_t kVisited = -1;
// Weights below this are rounding, not a contribution (a point exactly on a cell's far edge).
constexpr double kMinWeight = 1e-12;
constexpr int kNeighbourRows[8] = {-1, -1, -1, 0, 0, 1, 1, 1};
constexpr int kNeighbourCols[8] = {-1, 0, 1, -1, 1, -1, 0, 1};
}  // namespace

void ElevationMap::allocate(int cells_per_side) {
  n_ = cells_per_side;
  half_ = 0.5 * static_cast<double>(n_ - 1);
  acc_.allocate(n_, n_, Accumulator{});
  z_.allocate(n_, n_, 0.0F);
  dx_.allocate(n_, n_, 0.0F);
  dy_.allocate(n_, n_, 0.0F);
  state_.allocate(n_, n_, CellState::unknown);
  label_.allocate(n_, n_, kUnvisited);
  queue_.allocate(n_, n_, 0);
}

void ElevationMap::begin(double cell_size_m, double centre_x_m, double centre_y_m,
                         double reference_z_m) {
  cell_m_ = cell_size_m;
  x0_ = centre_x_m;
  y0_ = centre_y_m;
  z_ref_ = reference_z_m;
  measured_ = 0;
  // A scan that begins without finishing the last leaves accumulations behind: clear them.
  if (!finished_) {
    acc_.fill(Accumulator{});
  }
  finished_ = false;
}

bool ElevationMap::splat(double x_local_m, double y_local_m, double z_local_m) {
  const double c = x_local_m / cell_m_ + half_;
  const double r = y_local_m / cell_m_ + half_;
  const double top = static_cast<double>(n_ - 1);
  if (!(c >= 0.0 && c <= top && r >= 0.0 && r <= top) || !std::isfinite(z_local_m)) {
    return false;
  }
  const double rf = std::floor(r);
  const double cf = std::floor(c);
  const double p = r - rf;
  const double q = c - cf;
  const int r0 = static_cast<int>(rf);
  const int c0 = static_cast<int>(cf);
  // On the last row or column p or q is 0, and the cell beyond does not exist.
  const int r1 = r0 + 1 < n_ ? r0 + 1 : r0;
  const int c1 = c0 + 1 < n_ ? c0 + 1 : c0;
  const double w00 = (1.0 - p) * (1.0 - q);
  const double w10 = p * (1.0 - q);
  const double w01 = (1.0 - p) * q;
  const double w11 = p * q;
  // Offsets of the point from each of the four cell centres [m].
  const double dx0 = q * cell_m_;
  const double dx1 = (q - 1.0) * cell_m_;
  const double dy0 = p * cell_m_;
  const double dy1 = (p - 1.0) * cell_m_;
  const auto add = [&](int rr, int cc, double w, double dx, double dy) {
    Accumulator& a = acc_.at(rr, cc);
    a.e += w * z_local_m;
    a.w += w;
    a.ex += w * dx;
    a.ey += w * dy;
  };
  add(r0, c0, w00, dx0, dy0);
  add(r1, c0, w10, dx0, r1 == r0 ? dy0 : dy1);
  add(r0, c1, w01, c1 == c0 ? dx0 : dx1, dy0);
  add(r1, c1, w11, c1 == c0 ? dx0 : dx1, r1 == r0 ? dy0 : dy1);
  return true;
}

int ElevationMap::finish(int max_hole_cells) {
  measured_ = 0;
  finished_ = true;
  for (int r = 0; r < n_; ++r) {
    for (int c = 0; c < n_; ++c) {
      Accumulator& a = acc_.at(r, c);
      const double w = a.w;
      const double e = a.e;
      const double ex = a.ex;
      const double ey = a.ey;
      a = Accumulator{};  // ready for the next scan
      dx_.at(r, c) = 0.0F;
      dy_.at(r, c) = 0.0F;
      if (w > kMinWeight) {
        z_.at(r, c) = static_cast<float>(e / w);
        dx_.at(r, c) = static_cast<float>(ex / w);
        dy_.at(r, c) = static_cast<float>(ey / w);
        state_.at(r, c) = CellState::measured;
        ++measured_;
      } else {
        z_.at(r, c) = 0.0F;
        state_.at(r, c) = CellState::unknown;
      }
      label_.at(r, c) = kUnvisited;
    }
  }
  if (max_hole_cells <= 0) {
    return 0;
  }
  // Connected components of unknown cells (4-connected), breadth first. Every cell enters the
  // queue at most once over the whole map, so the work is O(N^2).
  std::int32_t* queue = queue_.values().data();
  int filled = 0;
  for (int r = 0; r < n_; ++r) {
    for (int c = 0; c < n_; ++c) {
      if (state_.at(r, c) != CellState::unknown || label_.at(r, c) != kUnvisited) {
        continue;
      }
      int head = 0;
      int tail = 0;
      bool open = false;
      label_.at(r, c) = kVisited;
      queue[tail++] = r * n_ + c;
      while (head < tail) {
        const int cell = queue[head++];
        const int cr = cell / n_;
        const int cc = cell % n_;
        if (cr == 0 || cc == 0 || cr == n_ - 1 || cc == n_ - 1) {
          open = true;
        }
        const int dr[4] = {-1, 1, 0, 0};
        const int dc[4] = {0, 0, -1, 1};
        for (int k = 0; k < 4; ++k) {
          const int nr = cr + dr[k];
          const int nc = cc + dc[k];
          if (state_.contains(nr, nc) && state_.at(nr, nc) == CellState::unknown &&
              label_.at(nr, nc) == kUnvisited) {
            label_.at(nr, nc) = kVisited;
            queue[tail++] = nr * n_ + nc;
          }
        }
      }
      if (!open && tail <= max_hole_cells) {
        fill_hole(0, tail);
        filled += tail;
      }
    }
  }
  return filled;
}

// Fills the hole whose cells are queue[first, last), outside in. Pass k gives every still-empty
// cell with a neighbour known before pass k the mean of those neighbours; an enclosed hole loses
// at least one cell per pass, so at most (last - first) passes run.
void ElevationMap::fill_hole(int first, int last) {
  const std::int32_t* queue = queue_.values().data();
  int remaining = last - first;
  for (std::int32_t pass = 1; remaining > 0 && pass <= last - first; ++pass) {
    for (int i = first; i < last; ++i) {
      const int r = queue[i] / n_;
      const int c = queue[i] % n_;
      if (state_.at(r, c) != CellState::unknown) {
        continue;
      }
      double sum = 0.0;
      int count = 0;
      for (int k = 0; k < 8; ++k) {
        const int nr = r + kNeighbourRows[k];
        const int nc = c + kNeighbourCols[k];
        if (!state_.contains(nr, nc)) {
          continue;
        }
        const CellState s = state_.at(nr, nc);
        // A cell filled in this same pass does not count yet (label holds its pass number).
        if (s == CellState::measured || (s == CellState::filled && label_.at(nr, nc) < pass)) {
          sum += static_cast<double>(z_.at(nr, nc));
          ++count;
        }
      }
      if (count > 0) {
        z_.at(r, c) = static_cast<float>(sum / count);
        state_.at(r, c) = CellState::filled;
        label_.at(r, c) = pass;
        --remaining;
      }
    }
  }
}

}  // namespace lidar_hil::hazard
