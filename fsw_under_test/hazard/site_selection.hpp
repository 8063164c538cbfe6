#pragma once
// Safe-site selection (paper, "Safe Site Selection"): hazards, keep-out buffers, the landing cost
// map, its l x l smoothing and its minimum.
//
//  - A cell is a hazard when R > R_max or A > A_max (Eq. 8), and also when its hazard maps are
//    unknown (no data, no plane): an unseen cell is never assumed safe.
//  - Cost C = 1 on hazards and within the buffer (Chebyshev distance <= b cells, b = ceil(buffer /
//    s)) of any hazard, and where that buffer reaches beyond the map; elsewhere
//    C = R A / (R_max A_max).
//  - The smoothed cost is the mean of C over the (2w + 1)^2 window centred on the cell, w =
//    max(floor(l / 2), 1), cells beyond the map counting 1. Both the buffer and the smoothing use
//    integral images: constant time per cell.
//  - The site is the safe cell (C < 1) of least smoothed cost; ties go to the cell nearest the
//    previous site (or the map centre when there is none), then to the lower row, lower column.
//  - For the previous site: whether it is in the map, safe, and whether an observed hazard lies
//    at or within the buffer of it (the executive keeps a site that no hazard was seen near).
//  - After select(), ranked_sites() lists further safe cells, best first or nearest the previous
//    site first, each a given distance from those before it: the sites the executive tries in
//    turn when guidance cannot reach the best one.
//
// No allocation after allocate(); no exceptions.

#include <cstdint>
#include <span>

#include "fsw_under_test/hazard/grid.hpp"

namespace lidar_hil::hazard {

enum class SafeClass : std::uint8_t {
  unknown = 0,  // no data or no plane (counts as a hazard)
  hazard = 1,   // violates Eq. (8)
  buffer = 2,   // within the keep-out distance of a hazard or unknown cell, or of the map edge
  safe = 3,
};

struct SiteSettings {
  double max_roughness_m = 0.5;    // [m] R_max
  double max_incidence_rad = 0.0;  // [rad] A_max
  int buffer_cells = 3;            // b
  int smoothing_half_width = 1;    // w
};

struct GridCell {
  int row = 0;
  int col = 0;
};

struct SiteChoice {
  bool any_safe = false;
  GridCell cell;               // the selected cell (meaningful when any_safe)
  double smoothed_cost = 1.0;  // at the selected cell
  double cost = 1.0;           // C at the selected cell
  int safe_cells = 0;
  int hazard_cells = 0;  // Eq. (8) violations
  int unknown_cells = 0;
  bool previous_in_map = false;
  bool previous_safe = false;  // the previous site's cell is safe in this scan
  // An observed hazard (Eq. 8) at the previous site's cell or within the buffer of it in this
  // map: evidence against the site. Unknown cells and the map's edge are not (they are reasons
  // not to choose a site there, not observations of one).
  bool previous_near_hazard = false;
  double previous_smoothed_cost = 1.0;
};

// The order of ranked_sites(): select()'s (least smoothed cost, ties to the cell nearest the
// previous site, then the lower row, lower column), or nearest the previous site first (then the
// lower row, lower column).
enum class SiteOrder : std::uint8_t { cost, nearness };

class SiteSelector {
 public:
  void allocate(int cells_per_side);

  // valid, roughness and incidence are N x N. previous: the previous site's cell, or null.
  void select(const Grid<std::uint8_t>& valid, const Grid<float>& roughness_m,
              const Grid<float>& incidence_rad, const SiteSettings& settings,
              const GridCell* previous, SiteChoice& choice);

  // After select(): fills out[taken ..] with safe cells in `order`, each at least `spacing` cells
  // (Chebyshev distance) from every cell in out[0 .. k) before it, the cells already in
  // out[0 .. taken) included; returns how many out holds then. In order `cost`, the first cell
  // of an empty list is select()'s. Bounded: out.size() passes over the map.
  [[nodiscard]] int ranked_sites(SiteOrder order, int spacing, std::span<GridCell> out,
                                 int taken) const;

  [[nodiscard]] const Grid<SafeClass>& safe_map() const { return class_; }
  [[nodiscard]] const Grid<float>& cost() const { return cost_; }
  [[nodiscard]] const Grid<float>& smoothed_cost() const { return smoothed_; }

 private:
  int n_ = 0;
  Grid<SafeClass> class_;
  Grid<float> cost_;
  Grid<float> smoothed_;
  SummedArea hazards_;
  SummedArea costs_;
  // select()'s previous site (or the map centre), in cells: its tie-break.
  double target_r_ = 0.0;
  double target_c_ = 0.0;
};

}  // namespace lidar_hil::hazard
