#pragma once
// Craters: a Poisson population per epoch from the size-frequency distribution
// N(>D) = c D^-b per m² (terrain_config.hpp, CraterConfig), with a simple-crater profile.
//
// Profile of a crater of diameter D = 2R, depth d (rim crest to floor) and rim height h above the
// pre-impact surface, as a function of ρ = r / R, E = ejecta_extent_radii:
//   interior  f_in(ρ)  = h - d + d ρ²                                   (parabolic bowl)
//   exterior  f_out(ρ) = h (ρ^-3 - E^-3 + 3 E^-4 (ρ - E)) / (1 - E^-3 + 3 E^-4 (1 - E))
//             (ejecta thickness falling as r^-3, McGetchin et al. 1973, bent to reach 0 with zero
//              slope at ρ = E so there is no crease where the ejecta ends)
//   profile   = smin(f_in, f_out; k) for ρ < E, 0 beyond,
// where smin(a, b; k) = min(a, b) - max(k - |a - b|, 0)² / (4k) is the polynomial smooth minimum.
// A fresh crater (degradation g = 0) has k = 0: a sharp rim crest at ρ = 1, depth exactly
// d = depth_to_diameter D, rim exactly h = rim_height_to_diameter D. Degradation g in [0, 1]
// (diffusive infill and rim erosion) interpolates depth to degraded_depth_to_diameter D, lowers
// the rim as h (1 - g) and rounds the crest with k = g d / 2.
//
// Placement: for epoch e and diameter bin [D_lo, 2 D_lo), the plane is cut into square feature
// cells of side max(4 * 2 D_lo, 8 m); each cell holds Poisson(n_bin * cell²) craters, centres
// uniform in the cell, diameters from the truncated power law inside the bin, all drawn from the
// counter RNG keyed by (seed, epoch * 64 + bin, cell). Any region sees the same craters.
//
// Superposition: the crater layer is the sum of the profiles (later craters on older ones),
// summed in a canonical order (epoch, bin, cell y, cell x, index) and only where ρ < E, so a node
// gets the same bits from any tile. The sum is clamped to [-max_depth_m(), max_rim_m()] — the
// envelope of the largest possible single crater — which bounds the layer without generating
// anything (overlapping rims piling above the largest crater's rim are clamped, rare and
// physically implausible).

#include <cstdint>
#include <vector>

#include "emulator/terrain/terrain_config.hpp"

namespace lidar_hil::terrain {

struct Crater {
  double x_m = 0.0;           // [m] centre, landing frame
  double y_m = 0.0;           // [m]
  double diameter_m = 0.0;    // [m] rim crest diameter
  double depth_m = 0.0;       // [m] rim crest to floor
  double rim_height_m = 0.0;  // [m] rim crest above the pre-impact surface
  double degradation = 0.0;   // [-] 0 fresh .. 1 fully degraded
  int epoch = 0;              // 0 the oldest
  std::uint64_t id = 0;       // a key unique to the crater (its feature cell and index): the
                              // counter RNG key of features tied to it (its ejecta blocks)
};

struct Box {
  double x_min_m = 0.0;
  double y_min_m = 0.0;
  double x_max_m = 0.0;
  double y_max_m = 0.0;
};

// The box spanned by the nodes (i0 + i, j0 + j), 0 <= i < nx, 0 <= j < ny, at spacing cell_m.
[[nodiscard]] Box node_box(long i0, long j0, int nx, int ny, double cell_m);

// Local indices [first, last] of the nodes k0 + k, 0 <= k < n, at spacing cell_m whose coordinate
// lies within [centre - reach, centre + reach]; first > last if there are none. Used to visit the
// nodes a feature can touch.
struct NodeSpan {
  long first = 0;
  long last = -1;
};
[[nodiscard]] NodeSpan node_span(double centre_m, double reach_m, double cell_m, long k0, int n);

class CraterField {
 public:
  CraterField(const CraterConfig& config, std::uint64_t seed);

  // Craters whose centre lies in [x_min, x_max) x [y_min, y_max), canonical order.
  [[nodiscard]] std::vector<Crater> centred_in(const Box& box) const;
  // Craters whose area of influence (radius E R) overlaps the box, canonical order.
  [[nodiscard]] std::vector<Crater> touching(const Box& box) const;

  // [m] height change of one crater at distance r_m from its centre (0 for r >= E R).
  [[nodiscard]] double profile_m(const Crater& crater, double r_m) const;
  [[nodiscard]] double influence_radius_m(const Crater& crater) const {
    return 0.5 * crater.diameter_m * config_.ejecta_extent_radii;
  }

  // Adds the crater layer of nodes (i0 + i, j0 + j) at spacing cell_m to out[j * nx + i].
  void add_to(long i0, long j0, int nx, int ny, double cell_m, double* out) const;

  [[nodiscard]] double max_depth_m() const;  // [m] deepest floor below the pre-impact surface
  [[nodiscard]] double max_rim_m() const;    // [m] highest rim above it
  // Expected craters per m² with diameter in [d_lo, d_hi), all epochs.
  [[nodiscard]] double expected_density_per_m2(double d_lo_m, double d_hi_m) const;
  [[nodiscard]] const CraterConfig& config() const { return config_; }

 private:
  struct Bin {
    int epoch = 0;
    double d_lo_m = 0.0;
    double d_hi_m = 0.0;
    double cell_m = 0.0;
    double mean_per_cell = 0.0;
    std::uint64_t stream = 0;
  };
  void collect(const Box& box, double margin_factor, bool by_centre,
               std::vector<Crater>& out) const;
  // One crater's profile terms, so a node costs a few multiplies (and a square root outside
  // ρ = 1/2): profile_m and add_to evaluate the same terms, so they agree bit for bit at the
  // same squared distance.
  struct Terms {
    double inv_radius2 = 0.0;   // [1/m²]
    double floor_m = 0.0;       // h - d
    double depth_m = 0.0;       // d
    double rim_scaled_m = 0.0;  // h / norm
    double blend_m = 0.0;       // k = g d / 2
    double inv_4blend = 0.0;    // [1/m] 1 / (4 k), 0 if k = 0
  };
  [[nodiscard]] Terms terms_of(const Crater& crater) const;
  [[nodiscard]] double profile_at(const Terms& t, double r2_m2) const;
  CraterConfig config_;
  double extent2_ = 0.0;    // E²
  double ejecta_c0_ = 0.0;  // -E^-3 - 3 E^-4 E: f_out / (h / norm) = ρ^-3 + c1 ρ + c0
  double ejecta_c1_ = 0.0;  // 3 E^-4
  double inv_norm_ = 0.0;   // 1 / (1 - E^-3 + 3 E^-4 (1 - E))
  std::uint64_t seed_;
  std::vector<Bin> bins_;
};

}  // namespace lidar_hil::terrain
