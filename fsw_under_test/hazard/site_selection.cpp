#include "fsw_under_test/hazard/site_selection.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace lidar_hil::hazard {
namespace {

// The running choice of select() and ranked_sites(): least cost, costs within a float's
// resolution tied (the maps are float) and ties to the least distance; among equal ones the
// first offered (the scan goes row by row, column by column).
struct BestCell {
  double cost = std::numeric_limits<double>::infinity();
  double distance = std::numeric_limits<double>::infinity();
  GridCell cell;
  bool any = false;

  void offer(double c, double d, GridCell at) {
    constexpr double kTie = 1e-6;
    if (c < cost - kTie || (c <= cost + kTie && d < distance)) {
      cost = std::min(cost, c);
      distance = d;
      cell = at;
      any = true;
    }
  }
};

}  // namespace

void SiteSelector::allocate(int cells_per_side) {
  n_ = cells_per_side;
  class_.allocate(n_, n_, SafeClass::unknown);
  cost_.allocate(n_, n_, 1.0F);
  smoothed_.allocate(n_, n_, 1.0F);
  hazards_.allocate(n_, n_);
  costs_.allocate(n_, n_);
}

void SiteSelector::select(const Grid<std::uint8_t>& valid, const Grid<float>& roughness_m,
                          const Grid<float>& incidence_rad, const SiteSettings& settings,
                          const GridCell* previous, SiteChoice& choice) {
  choice = SiteChoice{};
  const auto r_max = static_cast<float>(settings.max_roughness_m);
  const auto a_max = static_cast<float>(settings.max_incidence_rad);
  // Eq. (8), with unknown cells as hazards. The negated comparisons send NaN to the hazard side.
  for (int r = 0; r < n_; ++r) {
    for (int c = 0; c < n_; ++c) {
      SafeClass k = SafeClass::unknown;
      if (valid.at(r, c) != 0U) {
        const float rough = roughness_m.at(r, c);
        const float incidence = incidence_rad.at(r, c);
        k = (rough <= r_max && incidence <= a_max) ? SafeClass::safe : SafeClass::hazard;
      }
      class_.at(r, c) = k;
      choice.unknown_cells += k == SafeClass::unknown ? 1 : 0;
      choice.hazard_cells += k == SafeClass::hazard ? 1 : 0;
    }
  }
  hazards_.build(n_, n_,
                 [this](int r, int c) { return class_.at(r, c) == SafeClass::safe ? 0.0 : 1.0; });
  const int b = std::max(settings.buffer_cells, 0);
  const double cost_scale = 1.0 / (settings.max_roughness_m * settings.max_incidence_rad);
  for (int r = 0; r < n_; ++r) {
    for (int c = 0; c < n_; ++c) {
      if (class_.at(r, c) != SafeClass::safe) {
        cost_.at(r, c) = 1.0F;
        continue;
      }
      const CellWindow w = centred_window(r, c, b, n_, n_);
      const bool clipped = w.cells() < (2 * b + 1) * (2 * b + 1);
      if (clipped || hazards_.sum(w) > 0.5) {
        class_.at(r, c) = SafeClass::buffer;
        cost_.at(r, c) = 1.0F;
        continue;
      }
      const double product =
          static_cast<double>(roughness_m.at(r, c)) * static_cast<double>(incidence_rad.at(r, c));
      cost_.at(r, c) = static_cast<float>(std::min(product * cost_scale, 1.0));
    }
  }
  costs_.build(n_, n_, [this](int r, int c) { return static_cast<double>(cost_.at(r, c)); });
  const int h = std::max(settings.smoothing_half_width, 1);
  const int full = (2 * h + 1) * (2 * h + 1);
  const double inv_full = 1.0 / static_cast<double>(full);
  target_r_ = previous != nullptr ? previous->row : 0.5 * (n_ - 1);
  target_c_ = previous != nullptr ? previous->col : 0.5 * (n_ - 1);
  BestCell best;
  for (int r = 0; r < n_; ++r) {
    for (int c = 0; c < n_; ++c) {
      const CellWindow w = centred_window(r, c, h, n_, n_);
      const double outside = static_cast<double>(full - w.cells());
      const double smoothed = (costs_.sum(w) + outside) * inv_full;
      smoothed_.at(r, c) = static_cast<float>(smoothed);
      if (class_.at(r, c) != SafeClass::safe) {
        continue;
      }
      ++choice.safe_cells;
      const double dr = r - target_r_;
      const double dc = c - target_c_;
      // The map's (float) value, as ranked_sites() sees it.
      best.offer(static_cast<double>(smoothed_.at(r, c)), dr * dr + dc * dc, {r, c});
    }
  }
  choice.cell = best.cell;
  choice.any_safe = choice.safe_cells > 0;
  if (choice.any_safe) {
    choice.smoothed_cost = static_cast<double>(smoothed_.at(choice.cell.row, choice.cell.col));
    choice.cost = static_cast<double>(cost_.at(choice.cell.row, choice.cell.col));
  }
  if (previous != nullptr && class_.contains(previous->row, previous->col)) {
    choice.previous_in_map = true;
    choice.previous_safe = class_.at(previous->row, previous->col) == SafeClass::safe;
    choice.previous_smoothed_cost = static_cast<double>(smoothed_.at(previous->row, previous->col));
    const CellWindow w = centred_window(previous->row, previous->col, b, n_, n_);
    for (int r = w.r0; r < w.r1 && !choice.previous_near_hazard; ++r) {
      for (int c = w.c0; c < w.c1; ++c) {
        if (class_.at(r, c) == SafeClass::hazard) {
          choice.previous_near_hazard = true;
          break;
        }
      }
    }
  }
}

int SiteSelector::ranked_sites(SiteOrder order, int spacing, std::span<GridCell> out,
                               int taken) const {
  const int capacity = static_cast<int>(out.size());
  int count = std::clamp(taken, 0, capacity);
  for (; count < capacity; ++count) {
    BestCell best;
    for (int r = 0; r < n_; ++r) {
      for (int c = 0; c < n_; ++c) {
        if (class_.at(r, c) != SafeClass::safe) {
          continue;
        }
        bool apart = true;
        for (int k = 0; k < count && apart; ++k) {
          const GridCell& o = out[static_cast<std::size_t>(k)];
          apart = std::abs(o.row - r) >= spacing || std::abs(o.col - c) >= spacing;
        }
        if (!apart) {
          continue;
        }
        const double dr = r - target_r_;
        const double dc = c - target_c_;
        const double cost =
            order == SiteOrder::cost ? static_cast<double>(smoothed_.at(r, c)) : 0.0;
        best.offer(cost, dr * dr + dc * dc, {r, c});
      }
    }
    if (!best.any) {
      break;
    }
    out[static_cast<std::size_t>(count)] = best.cell;
  }
  return count;
}

}  // namespace lidar_hil::hazard
