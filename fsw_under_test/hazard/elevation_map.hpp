#pragma once
// The elevation map Z(r, c): landing-frame points resampled onto a square grid by bilinear
// splatting (paper Eqs. 2-4, ERRATA items 1 and 5), then small enclosed holes filled from their
// edges inward.
//
// Local coordinates: the map stores heights relative to a reference height z_ref and positions
// relative to a centre (x0, y0), both chosen per scan in double, so that float cells keep 2 cm
// (and far better) at any range. Cell (r, c) has its centre at
//   x = x0 + (c - (N - 1) / 2) s,   y = y0 + (r - (N - 1) / 2) s,
// i.e. the paper's (r, c) = (y / s + h / 2s, x / s + h / 2s) with the grid's centre on the
// centre of a node lattice of N x N cells (N = grid_cells). Row 0 is the southern edge.
//
// Splatting: a point at fractional grid coordinates (r, c), p = r - floor r, q = c - floor c,
// adds (1-p)(1-q), p(1-q), (1-p)q, pq of its height and weight to the four cells around it
// (ERRATA 1: each cell its own weight); Z = E / W. A cell that no point reached is unknown.
// Beyond the paper, the same weights also accumulate x and y: Z is the height at the weighted
// centroid of the cell's samples, not at the cell centre (on a 12 deg slope with one sample per
// cell the two differ by centimetres). Fits that use the centroid (sample_x_m, sample_y_m) see
// a plane exactly; the paper's cell-centre reading is kept for the paper_coarse_grid variant.
//
// Hole filling (paper: "cells surrounded by cells with elevation"): an unknown region is a hole
// when it is enclosed by known cells (it does not reach the map edge) and has at most
// max_hole_cells cells. Holes are filled in passes from the outside in; each pass gives the hole
// cells that touch known cells the mean of their known 8-neighbours. Larger or open unknown
// regions — lost frames, ground outside the scan — stay unknown: they are never made up.
//
// No allocation after allocate(); no exceptions.

#include <cstdint>

#include "fsw_under_test/hazard/grid.hpp"

namespace lidar_hil::hazard {

enum class CellState : std::uint8_t {
  unknown = 0,   // no sample and not a fillable hole
  measured = 1,  // W > 0
  filled = 2,    // inside a hole, interpolated from its neighbours
};

class ElevationMap {
 public:
  // Initialisation: an N x N map.
  void allocate(int cells_per_side);

  // Starts a scan: clears the accumulators and fixes the geometry.
  void begin(double cell_size_m, double centre_x_m, double centre_y_m, double reference_z_m);

  // Adds one point in local coordinates (relative to the centre and z_ref) [m]. Returns false,
  // and adds nothing, if the point falls outside the grid or is not finite.
  bool splat(double x_local_m, double y_local_m, double z_local_m);

  // Z = E / W, then hole filling. Returns the number of cells filled.
  int finish(int max_hole_cells);

  [[nodiscard]] int size() const { return n_; }
  [[nodiscard]] double cell_size_m() const { return cell_m_; }
  [[nodiscard]] double centre_x_m() const { return x0_; }
  [[nodiscard]] double centre_y_m() const { return y0_; }
  [[nodiscard]] double reference_z_m() const { return z_ref_; }
  // Local x of column c / local y of row r [m].
  [[nodiscard]] double local_x_m(double c) const { return (c - half_) * cell_m_; }
  [[nodiscard]] double local_y_m(double r) const { return (r - half_) * cell_m_; }

  // Local x / y of the weighted centroid of cell (r, c)'s samples [m]; the cell centre for
  // filled and unknown cells.
  [[nodiscard]] double sample_x_m(int r, int c) const {
    return local_x_m(c) + static_cast<double>(dx_.at(r, c));
  }
  [[nodiscard]] double sample_y_m(int r, int c) const {
    return local_y_m(r) + static_cast<double>(dy_.at(r, c));
  }

  [[nodiscard]] bool known(int r, int c) const { return state_.at(r, c) != CellState::unknown; }
  [[nodiscard]] CellState state(int r, int c) const { return state_.at(r, c); }
  // Height relative to z_ref [m]; 0 where unknown.
  [[nodiscard]] float height_m(int r, int c) const { return z_.at(r, c); }
  [[nodiscard]] const Grid<float>& heights() const { return z_; }
  [[nodiscard]] const Grid<CellState>& states() const { return state_; }
  // Centroid offsets from the cell centres [m] (0 for filled and unknown cells).
  [[nodiscard]] const Grid<float>& offsets_x_m() const { return dx_; }
  [[nodiscard]] const Grid<float>& offsets_y_m() const { return dy_; }
  [[nodiscard]] int measured_cells() const { return measured_; }

 private:
  void fill_hole(int first, int last);

  int n_ = 0;
  double half_ = 0.0;  // (N - 1) / 2
  double cell_m_ = 1.0;
  double x0_ = 0.0;
  double y0_ = 0.0;
  double z_ref_ = 0.0;
  int measured_ = 0;
  bool finished_ = true;  // the accumulators are all zero (finish() ran after the last begin())
  // The accumulators of one cell together (a splat touches 2 x 2 cells: 2 cache lines, not 8).
  struct Accumulator {
    double e = 0.0;   // elevation E [m]
    double w = 0.0;   // weight W
    double ex = 0.0;  // weighted x offset from the cell centre [m]
    double ey = 0.0;  // weighted y offset from the cell centre [m]
  };
  Grid<Accumulator> acc_;  // all zero between scans: finish() clears what it reads
  Grid<float> z_;
  Grid<float> dx_;  // centroid offset from the cell centre [m]
  Grid<float> dy_;
  Grid<CellState> state_;
  Grid<std::int32_t> label_;  // hole-search visit marks, then fill pass numbers
  Grid<std::int32_t> queue_;  // flat cell indices of the component being searched
};

}  // namespace lidar_hil::hazard
