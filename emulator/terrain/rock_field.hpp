#pragma once
// Rocks: the Golombek-Rapp model (Golombek & Rapp 1997; ERRATA item 6). The cumulative fractional
// area covered by rocks of diameter >= D is F_k(D) = k exp(-q D), q = 1.79 + 0.152 / k. Its
// derivative gives the number density of rocks per m² per m of diameter,
//   n(D) = -F'(D) / (π D² / 4) = 4 k q exp(-q D) / (π D²),
// which is sampled on [min_diameter_m, max_diameter_m]: per feature cell (side kRockCell_m) a
// Poisson count of mean N cell² with N = ∫ n(D) dD, diameters by rejection from the 1/D² envelope
// (inverse CDF in closed form, accepted with probability exp(-q (D - D_min))).
//
// Shape: an ellipsoid cap standing on the smooth surface. The footprint is an ellipse of semi-axes
// a = D / (2 sqrt(α)), b = D sqrt(α) / 2 (area π D² / 4, so the fractional-area law holds for the
// footprints), α the aspect uniform in [min_aspect, 1], at a uniform random azimuth. The height
// above the smooth surface at footprint coordinate ρ (ρ = 1 on the footprint ellipse) is
//   h(ρ) = H (sqrt(1 - (1 - β²) ρ²) - β) / (1 - β),
// the part above ground of an ellipsoid buried to a fraction β of its vertical semi-axis: β = 0 is
// a half-ellipsoid with vertical walls at the footprint, larger β a lower-sided dome. H is
// height_to_diameter D scattered uniformly by ±height_scatter, β uniform in [0, max_burial].
// Where rocks overlap, the highest wins (max), which is order independent and exact.
//
// Generations (rock cycles; RockConfig::cycles = G, survival p, burial c, breakdown b, rounding r).
// The exposed rocks are G independent Poisson populations, generation 0 emplaced in the latest
// cycle (fresh ejecta blocks) and generation g >= 1 older by g cycles. The contract is on the
// exposed population, which is what the landers counted: the generations' number densities add up
// to the Golombek-Rapp n(D) exactly, so the sum of their fractional areas is k exp(-q D).
//   Shares at the smallest diameter: w_g = p^g / sum_j p^j (j < G): among the smallest exposed
//   rocks, each older generation has p times the rocks of the next younger one.
//   Breakdown: one cycle shrinks a generation's sizes by (1 - b); a size law ∝ exp(-q D) / D²
//   scaled by s becomes ∝ exp(-(q / s) D) / D², so an old generation is Golombek-Rapp-shaped
//   with q_g = q / (1 - b)^g: F_g(D) = k_g exp(-q_g D) with k_g q_g = w_g k q exp((q_g - q) D_min)
//   (matching n_g(D_min) = w_g n(D_min)).
//   The fresh generation is the rest, n_0(D) = n(D) - sum_{g>=1} n_g(D)
//     = n(D) (1 - sum_g w_g exp(-(q_g - q)(D - D_min))) >= w_0 n(D) >= 0,
//   since q_g >= q; it is sampled by rejection with that bracket as an extra acceptance factor.
//   Burial: a cycle raises the ground around a rock by the fraction c of its exposed height. The
//   rock's body is the fresh ellipsoid, so the exposed cap stays one of the family above with
//   1 - β_g = (1 - β_0)(1 - c)^g and H_g = H_0 (1 - c)^g; its footprint shrinks by
//   sqrt(1 - β_g²) / sqrt(1 - β_0²). Generation g is sampled by its exposed diameter D (the law is
//   on D), so at a given D its height is
//     H = height_to_diameter D (1 ± scatter) (1 - c)^g sqrt(1 - β_0²) / sqrt(1 - β_g²),
//   lower than a fresh rock's (H / D falls with g) and lower-sided (β_g grows with g).
//   Rounding: the elongation 1 - α of the footprint falls as (1 - r)^g.
// With G = 1 (or p = 0) the field is the single fresh population of the plain model.
//
// Ejecta blocks (RockConfig::ejecta_share f, given a CraterField): generation g goes with crater
// epoch e = epochs - 1 - g. Its rocks are two independent Poisson populations with the same size
// law and shapes: background, uniform at (1 - f) n_g, and blocks around each crater of epoch e
// with D >= ejecta_min_crater_m, at areal density Λ_g (R / r)^3 for R <= r < E R. With the
// crater SFD n_e(D) = (c b / epochs) D^(-b-1), one crater's blocks integrate to
// Λ_g 2π R² (1 - 1/E), so the expected block density over the plane is Λ_g C_e with
// C_e = ∫ n_e(D) 2π (D/2)² (1 - 1/E) dD over [D_b, D_max]; Λ_g = f n_g / C_e makes it f n_g and
// the generation's expected density (hence its fractional-area law) is unchanged. Blocks are
// drawn per (crater, rock cell) with the crater's own key, candidates uniform at Λ_g in the cell
// and kept with probability (R / r)^3 inside the blanket, so a tile finds the same blocks as its
// neighbours.

#include <cstdint>
#include <optional>
#include <vector>

#include "emulator/terrain/counter_rng.hpp"
#include "emulator/terrain/crater_field.hpp"
#include "emulator/terrain/terrain_config.hpp"

namespace lidar_hil::terrain {

struct Rock {
  double x_m = 0.0;           // [m] centre
  double y_m = 0.0;           // [m]
  double diameter_m = 0.0;    // [m] equivalent footprint diameter (area π D²/4)
  double height_m = 0.0;      // [m] top above the smooth surface
  double semi_major_m = 0.0;  // [m] footprint
  double semi_minor_m = 0.0;  // [m]
  double cos_azimuth = 1.0;   // major axis direction (east = 1, 0)
  double sin_azimuth = 0.0;
  double burial = 0.0;  // [-] β
  int generation = 0;   // [-] 0 the freshest (emplaced in the latest cycle)
};

// One generation's law and shape parameters (see "Generations" above).
struct RockGeneration {
  double q_per_m = 0.0;                // [1/m] q_g
  double share_at_min = 0.0;           // [-] w_g, share of the exposed rocks at D_min
  double amplitude = 0.0;              // [-] k_g of F_g = k_g exp(-q_g D); generation 0: the rest
  double number_density_per_m2 = 0.0;  // [1/m²] rocks in [D_min, D_max]
  double exposed_height_kept = 1.0;    // [-] (1 - c)^g
  double elongation_kept = 1.0;        // [-] (1 - r)^g
  double burial_lo = 0.0;              // [-] β_g of a rock emplaced with β_0 = 0
  double burial_hi = 0.0;              // [-] β_g of a rock emplaced with β_0 = max_burial
  double mean_per_cell = 0.0;          // background rocks per feature cell
  int crater_epoch = -1;               // the crater epoch whose ejecta hold its blocks; -1 none
  double ejecta_rim_density_per_m2 = 0.0;  // [1/m²] Λ_g, block density at the rim
};

class RockField {
 public:
  // `craters` (optional; copied) holds the ejecta blocks' craters.
  RockField(const RockConfig& config, std::uint64_t seed, const CraterField* craters = nullptr);

  [[nodiscard]] std::vector<Rock> centred_in(const Box& box) const;
  // Rocks whose footprint's bounding circle (radius semi_major_m) overlaps the box.
  [[nodiscard]] std::vector<Rock> touching(const Box& box) const;

  // [m] height of the rock above the smooth surface at offset (dx, dy) from its centre; 0 outside.
  [[nodiscard]] static double height_above_m(const Rock& rock, double dx_m, double dy_m);

  // Raises layer[j * nx + i] to the highest rock at node (i0 + i, j0 + j).
  void max_into(long i0, long j0, int nx, int ny, double cell_m, double* layer) const;

  [[nodiscard]] double q_per_m() const { return q_; }
  // F(D) of the model truncated at max_diameter_m: k (exp(-q D) - exp(-q D_max)), all generations.
  [[nodiscard]] double cumulative_fractional_area(double d_m) const;
  // The share of one generation in it (sums to cumulative_fractional_area over the generations).
  [[nodiscard]] double generation_fractional_area(int generation, double d_m) const;
  [[nodiscard]] double number_density_per_m2() const { return number_density_; }
  [[nodiscard]] const std::vector<RockGeneration>& generations() const { return generations_; }
  [[nodiscard]] double max_height_m() const;  // [m] tallest possible rock
  [[nodiscard]] double max_reach_m() const;   // [m] largest possible semi-major axis

 private:
  void collect(const Box& box, bool by_centre, std::vector<Rock>& out) const;
  // Draws one rock's diameter and shape after its position; true if it is kept for the box.
  bool finish_rock(CounterRng& rng, std::size_t generation, const Box& box, bool by_centre,
                   Rock& rock) const;
  // n_0(D) / n(D) for the fresh generation, 1 - sum_{g>=1} w_g exp(-(q_g - q)(D - D_min)).
  [[nodiscard]] double fresh_fraction(double d_m) const;
  RockConfig config_;
  std::optional<CraterField> craters_;
  std::vector<RockGeneration> generations_;
  std::uint64_t seed_;
  double q_ = 0.0;
  double number_density_ = 0.0;  // [1/m²] rocks in [D_min, D_max], all generations
};

}  // namespace lidar_hil::terrain
