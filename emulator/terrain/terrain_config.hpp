#pragma once
// Configuration of the synthetic Mars terrain generator (paper: "Mars Terrain" and "Synthetic
// Terrain Map Generation"; ERRATA item 6 for the rock density). The generator applies, in
// sequence and each as its own unit:
//   1. a coarse input DEM (orbiter topography), refined by a cubic B-spline  (coarse_dem.hpp)
//   2. a fractal base filling in the scales below the DEM                    (fractal_base.hpp)
//   3. craters from a size-frequency distribution over several epochs       (crater_field.hpp)
//   4. rocks from the Golombek-Rapp model                                    (rock_field.hpp)
// The smooth surface (1-3) and the rock layer (4) are kept apart so that ground truth is exact
// (truth_evaluator.hpp).
//
// Every field carries its unit and its allowed range; validate() throws std::invalid_argument
// naming the first field outside its range and the range.

#include <cstddef>
#include <cstdint>
#include <optional>
#include <vector>

namespace lidar_hil::terrain {

// A coarse elevation grid (e.g. orbiter topography). Post (c, r) sits at
// (origin_x_m + c * spacing_m, origin_y_m + r * spacing_m); heights row-major, row r = north-going.
struct CoarseDem {
  int columns = 0;               // >= 4
  int rows = 0;                  // >= 4
  double spacing_m = 0.0;        // [m] post spacing, > 0
  double origin_x_m = 0.0;       // [m] landing frame x of post (0, 0)
  double origin_y_m = 0.0;       // [m]
  std::vector<float> heights_m;  // [m] columns * rows values, row-major
};

// Self-affine base surface: a sum of octaves of smooth value noise whose amplitudes follow a power
// law in wavelength, a_o ∝ λ_o^H (H the Hurst exponent); the RMS slope at one baseline sets the
// overall scale. Power spectral density ∝ f^-(2H + 2).
struct FractalConfig {
  double hurst = 0.75;      // [-] Hurst exponent, in [0.1, 1.0]
  double rms_slope = 0.05;  // [-] RMS of dz/dx at rms_slope_baseline_m, in [0, 1]
  double rms_slope_baseline_m =
      1.0;                         // [m] baseline of rms_slope, in [2 * cell_m, max_wavelength_m]
  double max_wavelength_m = 51.2;  // [m] longest octave, in [min_wavelength_m, 10 000]
  double min_wavelength_m = 0.4;   // [m] shortest octave, >= 2 * cell_m
};

// Craters: cumulative size-frequency distribution N(>D) = c * D^-b per m² (D in m). The default is
// an equilibrium (saturation) law: b = 2, the slope at which small craters saturate, and
// c = 0.077 = 5 % of the geometric saturation density 1.54 D^-2 of Gault (1970), inside the 1-10 %
// of geometric saturation at which Gault's experiments and Hartmann's (1984, Icarus 60) survey of
// the most heavily cratered surfaces find empirical equilibrium. It is the density of an old plain
// whose small craters are saturated (as at Gusev or Meridiani): a conservative, hazardous choice
// for a landing site. A production function (e.g. Hartmann's isochrons) is a matter of setting c,
// b.
struct CraterConfig {
  bool enabled = true;
  double sfd_coefficient = 0.077;        // [m^(b-2)] c in N(>D) = c D^-b per m², in [0, 1.54]
  double sfd_exponent = 2.0;             // [-] b, in [1.0, 4.0]
  double min_diameter_m = 1.0;           // [m] in [4 * cell_m, max_diameter_m]
  double max_diameter_m = 64.0;          // [m] in [min_diameter_m, 1000]
  double depth_to_diameter = 0.2;        // [-] fresh simple crater, rim crest to floor, in (0, 0.5]
  double rim_height_to_diameter = 0.04;  // [-] fresh rim above the pre-impact surface, in [0, 0.2]
  double degraded_depth_to_diameter = 0.05;  // [-] fully degraded crater, in [0, depth_to_diameter]
  double ejecta_extent_radii = 2.0;  // [-] rim and ejecta reach this many radii, in [1.2, 5]
  // Epochs of cratering: epoch e (0 oldest) of n gets degradation g = (n - 1 - e) / n, each epoch
  // a 1/n share of the SFD, so the youngest craters are fresh and the oldest nearly filled in.
  int epochs = 3;  // [-] in [1, 16]
};

// Rocks: the Golombek-Rapp model (Golombek & Rapp 1997, JGR 102(E2)), cumulative fractional area
// F_k(D) = k exp(-q(k) D), q(k) = 1.79 + 0.152 / k, D in m (ERRATA item 6).
// Rock height defaults to half the diameter: Golombek & Rapp (1997) and Golombek et al. (2003,
// JGR 108(E12), MER landing-site rock hazards) measured rock heights at the Viking and Pathfinder
// sites of about 0.5 D.
struct RockConfig {
  double rock_density = 0.1;        // [-] k, cumulative fractional area, in [0, 0.5]
  double min_diameter_m = 0.1;      // [m] in [cell_m, max_diameter_m]
  double max_diameter_m = 3.0;      // [m] in [min_diameter_m, 10]
  double height_to_diameter = 0.5;  // [-] mean height / diameter, in (0, 1]
  double height_scatter = 0.2;      // [-] height uniform in mean * [1 - s, 1 + s], s in [0, 0.9]
  double min_aspect = 0.6;          // [-] footprint minor/major axis uniform in [a, 1], a in (0, 1]
  double max_burial = 0.5;          // [-] buried fraction of the ellipsoid's vertical semi-axis,
                                    //     uniform in [0, b], b in [0, 0.9], fresh rocks
  // Rock cycles (rock_field.hpp, "Generations"): the exposed rocks are `cycles` generations,
  // generation 0 emplaced in the latest cycle and generation g survived g more cycles of burial,
  // breakdown and rounding. The SUM of the exposed generations is the Golombek-Rapp law above
  // (that is what the landers counted); the defaults put one rock generation on each crater epoch
  // (craters.epochs = 3). There are no published per-cycle rates for such an abstract cycle: the
  // rates are engineering defaults that make the oldest generation visibly lower, rounder, smaller
  // and fewer, as the partly buried, wind-rounded rocks at the Viking, Pathfinder and Spirit sites
  // are (Golombek & Rapp 1997; Golombek et al. 2006, JGR 111, E02S07), while keeping the fresh
  // blocks the most numerous. cycles = 1 is the single fresh population.
  int cycles = 3;                     // [-] rock generations, in [1, 16]
  double survival_per_cycle = 0.5;    // [-] exposed rocks of generation g + 1 per rock of
                                      //     generation g at the smallest diameter, in [0, 1]
  double burial_per_cycle = 0.25;     // [-] fraction of a rock's exposed height buried by one
                                      //     cycle (the ground rises around it), in [0, 0.9]
  double breakdown_per_cycle = 0.15;  // [-] fraction by which one cycle shrinks a generation's
                                      //     sizes (q_g = q / (1 - b)^g), in [0, 0.5]
  double rounding_per_cycle = 0.3;    // [-] fraction of the footprint's elongation 1 - aspect
                                      //     removed by one cycle, in [0, 1]
  // Ejecta blocks: generation g is emplaced with crater epoch (craters.epochs - 1 - g), and this
  // share of its rocks lies on the ejecta blankets of that epoch's craters of diameter at least
  // ejecta_min_crater_m, at an areal density falling as (R / r)^3 from the rim (r = R) to the
  // end of the ejecta (r = E R), like the ejecta thickness; the rest is background. Blocks come
  // from craters that dig through the regolith into coherent rock; a crater excavates to about
  // a tenth of its diameter (Melosh 1989, "Impact Cratering"), so with about a metre of
  // regolith (engineering default) craters of 10 m and more throw blocks. The share 0.3 keeps the
  // background the larger part. The expected density over any area is unchanged by the
  // clustering, so the rock law holds over large areas. 0 = all background. Without craters (or
  // for generations older than the oldest epoch) every rock is background.
  double ejecta_share = 0.3;          // [-] in [0, 0.9]
  double ejecta_min_crater_m = 10.0;  // [m] in [0, 1000]
};

struct TerrainConfig {
  std::uint64_t seed = 1;
  double cell_m = 0.1;      // [m] node spacing, in [0.01, 10]
  int tile_cells = 256;     // [-] cells per tile side, in [8, 4096]
  double size_x_m = 500.0;  // [m] map extent east from x = 0, in (0, 100 000]; rounded up to tiles
  double size_y_m = 500.0;  // [m] map extent north from y = 0, same range
  std::optional<CoarseDem> dem;  // none: the fractal base sits on the datum z = 0
  FractalConfig fractal;
  CraterConfig craters;
  RockConfig rocks;
  std::size_t cache_bytes = std::size_t{512} << 20U;  // [B] tile cache cap, >= one tile
};

// Throws std::invalid_argument naming the first bad field, e.g.
// "rocks.rock_density = -0.1 is outside [0, 0.5]".
void validate(const TerrainConfig& config);

// q(k) of the Golombek-Rapp model; k > 0.
[[nodiscard]] double golombek_rapp_q(double rock_density);

// The main job's scene, validated: 500 m x 500 m at 0.1 m, Table 1's rock density 0.1, craters
// over three epochs, on the built-in coarse DEM (builtin_coarse_dem()) so that the "refine an
// orbiter DEM" path is the default one.
[[nodiscard]] TerrainConfig default_scene();

}  // namespace lidar_hil::terrain
