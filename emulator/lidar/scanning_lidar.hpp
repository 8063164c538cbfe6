#pragma once
// The scanning lidar: a time-of-flight dual-axis gimbaled-mirror lidar after the paper's
// "Lidar Model" (Principle of Operation, Range Measurement Model, Scanning Model).
//
// Per pulse k of a scan (scan_pattern.hpp):
//  1. Time t_k = t_start + k / rate; the sensor pose (p_S, q_LS) at t_k comes from the pose
//     function, so a moving lander scans a smeared pattern. (Light time of flight, < 14 us at
//     2 km, is neglected: the sensor moves < 1 mm in it at 50 m/s.)
//  2. Pointing: actual angles (theta_off, phi_off) = commanded + G(sigma_theta, sigma_phi).
//  3. Beam: the divergence bundle (beam_bundle.hpp) around d = q_LS (R_x(phi_off) R_y(theta_off)
//     e_z), each ray traced against the terrain (heightfield_tracer.hpp).
//  4. Link budget per ray (Lambertian target, monostatic):
//       E_k = W_k E_pulse eta T^2 rho max(0, cos i_k) A_rx / (pi R_k^2)          [J]
//     with W_k the ray's energy weight, eta the optics efficiency, T the one-way atmospheric
//     transmission, rho the reflectance, i_k the incidence angle, A_rx the receiver area, R_k the
//     ray's range. Rays beyond max_range_m are gated out.
//  5. Returns: rays sorted by range are split into returns wherever consecutive ranges differ by
//     more than return_separation_m (the pulse length c tau / 2). In each return the energies are
//     added nearest first; the detected range is the range of the ray at which the cumulative
//     energy first reaches the detection level: the detector threshold E_th (kThreshold, the
//     paper's model: leading-edge detection, so the bias on slopes grows with range and
//     divergence) or max(E_th, f * return energy) (kConstantFraction). A return whose total stays
//     below E_th is not detected. The first, last or strongest detected return is reported.
//  6. Noise: rho_n + G(sigma_rho), then quantised to delta_rho; angles reported quantised to the
//     encoder steps (delta_theta, delta_phi): the commanded angles as in the paper
//     (kCommanded: the pointing error is unobserved), or the actual ones (kActual).
//
// Adaptive bundles ("model only what a scene needs"): the bundle's paths are first bounded with
// the tracer's min-max hierarchy (HeightfieldTracer::bound_bundle): no ray meets the terrain
// above Z, and inside the box B holding every path from Z down to L the terrain is at or above L,
// so every hit lies in B. A plane P is fitted to the nodes of the cells meeting B
// (footprint_plane); the surface minus P is bilinear per cell, so its largest |deviation| delta
// over B is attained at a node and is exact, and the surface gradient over B lies in the box
// spanned by the cells' edge differences. For ray k (unit b_k, origin a):
//   range on the plane     t_k = (P(a_xy) - a_z) / D_k,   D_k = b_kz - s_x b_kx - s_y b_ky < 0,
//   true range             in [lo_k, hi_k] = [max(t_k - e_k, t_k(Z)), min(t_k + e_k, t_k(L))],
//                          e_k = delta / |D_k|  (the terrain lies between P - delta and P + delta),
//   true energy            in [E_lo,k, E_hi,k] from W_k K cos(i) / R^2 with R in [lo_k, hi_k] and
//                          cos(i) bounded over the gradient box.
// The detected range is where the cumulative energy, nearest first, reaches the level, so it lies
// in [t_lo, t_hi]: t_lo the crossing of (lo_k, E_hi,k), t_hi that of (hi_k, E_lo,k) (for the
// constant-fraction rule with the level's own bounds). When detection is certain (sum E_lo
// reaches the level), all ranges fit in one return (no gap between neighbours can pass
// return_separation_m s: max hi - min lo <= s, or, on steeper footprints, every window
// (c, c + s) across [min lo, max hi] holds some whole [lo_k, hi_k], so some range must fall in
// it) and the stated bound max(t_hi - t_model, t_model - t_lo) is <= adaptive_tolerance_m, the
// pulse reports t_model, the same detector run on the plane's ranges and energies (t_k, plane
// normal), with that bound in PulseTruth::adaptive_bound_m; only the beam axis is traced (for the
// truth). Otherwise the full bundle is traced. A sloped footprint within a few mm of a plane thus
// takes one ray; a rough one (rocks, 0.1 m roughness above the tolerance) keeps the bundle.
// Randomness: each pulse draws from its own generator seeded by (seed, scan_id, pulse index), so
// a scan is bit-reproducible on any thread count.

#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "emulator/lidar/beam_bundle.hpp"
#include "emulator/lidar/heightfield_tracer.hpp"
#include "emulator/lidar/scan_pattern.hpp"

namespace lidar_hil::lidar {

struct SensorPose {
  Eigen::Vector3d position_m = Eigen::Vector3d::Zero();      // p_S in L [m]
  Eigen::Quaterniond q_LS = Eigen::Quaterniond::Identity();  // rotates S vectors into L
};
using PoseFunction = std::function<SensorPose(double time_s)>;

enum class Discriminator : std::uint8_t { kThreshold, kConstantFraction };
enum class ReturnSelection : std::uint8_t { kFirst, kLast, kStrongest };
enum class EncoderReports : std::uint8_t { kCommanded, kActual };

struct LinkBudget {
  double pulse_energy_J = 50e-6;          // [J] E_pulse
  double receiver_area_m2 = 2.0e-3;       // [m^2] A_rx (5 cm aperture)
  double optics_efficiency = 0.5;         // eta, transmit x receive
  double atmosphere_transmission = 0.98;  // T, one way
  double reflectance = 0.25;              // rho, Lambertian (Mars regolith ~ 0.2-0.3 at 1 um)
  // [J] E_th: 0.9 fJ puts the normal-incidence limit at 2.06 km on rho = 0.25 (the paper:
  // "a maximum range of 2 km").
  double detection_threshold_J = 0.9e-15;
};

struct LidarConfig {
  ScanPatternConfig pattern;
  // Pointing and encoders (Table 1: 0.001 deg each).
  double pointing_sigma_theta_rad = 1.7453292519943296e-05;  // [rad]
  double pointing_sigma_phi_rad = 1.7453292519943296e-05;    // [rad]
  double encoder_step_theta_rad = 1.7453292519943296e-05;    // [rad] 0 = no quantisation
  double encoder_step_phi_rad = 1.7453292519943296e-05;      // [rad]
  EncoderReports encoder_reports = EncoderReports::kCommanded;
  // Range (Table 1: divergence 0.1 deg, range error 0.02 m, range resolution 0.02 m).
  double divergence_rad = 1.7453292519943296e-03;  // [rad] full 1/e^2 angle
  int bundle_rays = 19;
  BundleLayout bundle_layout = BundleLayout::kHexagonal;
  double bundle_truncation = 1.5;  // psi_max in units of the 1/e^2 half-angle
  bool adaptive_bundle = false;
  double adaptive_tolerance_m = 0.005;  // [m] largest range error the centre ray may carry
  Discriminator discriminator = Discriminator::kThreshold;
  double constant_fraction = 0.5;  // f for kConstantFraction, in (0, 1]
  ReturnSelection return_selection = ReturnSelection::kFirst;
  double return_separation_m = 0.75;  // [m] c tau / 2 for a 5 ns pulse
  double range_noise_sigma_m = 0.02;  // [m]
  double range_resolution_m = 0.02;   // [m] 0 = no quantisation
  double max_range_m = 2000.0;        // [m]
  // Trace the pattern's aligned groups of consecutive pulses together (ScanningLidar::
  // range_pulses: one tracer bound for the group where the beams are close and steep, else each
  // pulse's own bound in one trace call); false traces every pulse on its own (range_pulse). The
  // two agree to rounding of the ranges.
  bool group_pulses = true;
  LinkBudget link;
  std::uint64_t seed = 1;
};

// Throws std::invalid_argument naming the field and its allowed range.
void validate(const LidarConfig& config);

enum SampleFlags : std::uint16_t {
  kSampleValid = 1U << 0U,               // a return was detected; range_m is meaningful
  kSampleNoReturn = 1U << 1U,            // nothing detected (miss, too weak, or beyond max range)
  kSampleMultipleReturns = 1U << 2U,     // more than one return detected in the pulse
  kSampleAdaptiveSingleRay = 1U << 3U,   // the adaptive mode used the centre ray only
  kSampleSensorBelowSurface = 1U << 4U,  // the sensor was on or under the terrain
  kSampleMapEdge = 1U << 5U,             // the detected return is the map's edge, not terrain
};

// What the lidar reports for one pulse (plain data; the bridge turns it into protocol messages).
struct LidarSample {
  double range_m = 0.0;      // [m] rho, noisy and quantised; 0 without a return
  double theta_rad = 0.0;    // [rad] reported (quantised) fast-axis angle
  double phi_rad = 0.0;      // [rad] reported slow-axis angle
  double intensity_J = 0.0;  // [J] received energy of the reported return
  double time_s = 0.0;       // [s] pulse time
  std::uint32_t index = 0;   // pulse number in the scan
  std::uint16_t column = 0;
  std::uint16_t row = 0;
  std::uint16_t flags = 0;  // SampleFlags
};

// The truth beside each sample, for evaluation.
struct PulseTruth {
  bool boresight_hit = false;
  double boresight_range_m = 0.0;                               // [m] along the actual beam axis
  Eigen::Vector3d boresight_point_m = Eigen::Vector3d::Zero();  // [m] in L
  double detected_range_m = 0.0;  // [m] before noise and quantisation (0 without a return)
  double theta_actual_rad = 0.0;  // [rad] with the pointing error
  double phi_actual_rad = 0.0;    // [rad]
  SensorPose pose;                // at the pulse time
  int rays_traced = 0;
  double adaptive_bound_m = 0.0;  // [m] error bound when the adaptive mode used one ray
};

struct Scan {
  std::uint64_t scan_id = 0;
  double start_time_s = 0.0;
  int columns = 0;
  int rows = 0;
  ScanKind kind = ScanKind::kRaster;
  double fov_rad = 0.0;  // [rad] the pattern's field of view
  std::vector<LidarSample> samples;
  std::vector<PulseTruth> truth;
};

// The outcome of one pulse's range measurement before noise, for tests and the bridge.
struct PulseRange {
  bool detected = false;
  double range_m = 0.0;   // [m] ideal detected range of the reported return
  double energy_J = 0.0;  // [J] energy of the reported return
  int returns = 0;        // detected returns
  int rays_traced = 0;
  bool single_ray = false;  // the adaptive mode used the centre ray only
  double bound_m = 0.0;     // [m] its error bound
  bool map_edge = false;
  RayHit centre;  // the beam axis' own hit
};

class ScanningLidar {
 public:
  // Consecutive pulses traced together (range_pulses); how far apart their beams may be, in
  // bundle radii (BeamBundle::max_offset_rad); how far off nadir, as the horizontal travel per
  // metre of descent (0.5: 26.6 deg), they always share one bound; and, further off, the deepest
  // level of a group bound they still share (its pieces of at most 2^5 = 32 cells; in one process
  // the 19-ray scans at 30, 45 and 60 deg took 0.87, 0.91 and 0.97 of the time on mars_default,
  // 0.95, 0.98 and 1.0 on bench_relief100m, against a bound per pulse).
  static constexpr std::size_t kPulsesPerGroup = 4;
  static constexpr double kMaxGroupSpreadFootprints = 6.0;
  static constexpr double kMaxGroupSlope = 0.5;
  static constexpr int kMaxSharedObliqueLevel = 5;

  ScanningLidar(std::shared_ptr<const HeightfieldTracer> tracer, LidarConfig config);

  // One scan starting at start_time_s [s].
  [[nodiscard]] Scan scan(const PoseFunction& pose, double start_time_s,
                          std::uint64_t scan_id) const;
  // The same scan into `out`, replacing whatever it held but keeping its vectors' capacity: a
  // loop scanning again and again into one Scan allocates (and page-faults) nothing after the
  // first scan. Bit-identical to scan().
  void scan_into(const PoseFunction& pose, double start_time_s, std::uint64_t scan_id,
                 Scan& out) const;
  // The same scan a piece at a time, for a session that knows the pose only up to now:
  // begin_scan() makes the empty scan (or empties `out`, keeping its capacity), scan_pulses()
  // appends pulses [first, first + count) (pulse k fires at start + the pattern's time offset of
  // k). Every pulse draws from its own (seed, scan id, k) generator, and the pulses are traced in
  // the pattern's aligned groups [4 m, 4 m + 4) (range_pulses), so pieces cut at multiples of
  // kPulsesPerGroup pulses are bit-identical to scan(); a cut inside a group traces that group's
  // pulses one by one, which changes their ranges by rounding only (~1e-12 m).
  [[nodiscard]] Scan begin_scan(double start_time_s, std::uint64_t scan_id) const;
  void begin_scan(double start_time_s, std::uint64_t scan_id, Scan& out) const;
  void scan_pulses(const PoseFunction& pose, std::size_t first, std::size_t count,
                   Scan& scan) const;

  // The range model for one pulse from `origin_m` with beam axes (columns: transverse x,
  // transverse y, direction; unit, in L).
  [[nodiscard]] PulseRange range_pulse(const Eigen::Vector3d& origin_m,
                                       const Eigen::Matrix3d& beam_axes_L) const;

  // The range model for consecutive pulses (origins and beam axes as range_pulse, one each)
  // into out, as scan() does for the pattern's aligned groups of kPulsesPerGroup pulses: where
  // the beams are close and steep (or oblique over shallow relief), with one tracer bound over
  // all their rays (true is returned; each outcome is range_pulse's to rounding of the ranges,
  // ~1e-12 m, as a ray's walk starts at another height); else each pulse with its own bound but
  // their rays traced together (false; range_pulse's outcomes, to rounding where the bounds were
  // marched on from the group's, exactly where the beams are far apart). In the adaptive mode a
  // close group's plane tests look at boxes other than range_pulse's (between the group's
  // heights, or marched on from them), so a pulse may keep its bundle that would take the plane
  // alone, or the other way round; each plane pulse is within its stated bound either way.
  // Throws std::invalid_argument when the sizes differ.
  bool range_pulses(std::span<const Eigen::Vector3d> origins_m,
                    std::span<const Eigen::Matrix3d> beam_axes_L, std::span<PulseRange> out) const;

  [[nodiscard]] const LidarConfig& config() const { return config_; }
  [[nodiscard]] const BeamBundle& bundle() const { return bundle_; }
  [[nodiscard]] const std::vector<PatternPoint>& pattern() const { return pattern_; }

 private:
  // Per-thread working arrays of range_pulse (scanning_lidar.cpp): looked up once per
  // scan_pulses() call, not once per pulse and array.
  struct PulseScratch;
  [[nodiscard]] static PulseScratch& thread_scratch();
  [[nodiscard]] PulseRange range_pulse(const Eigen::Vector3d& origin_m,
                                       const Eigen::Matrix3d& beam_axes_L,
                                       PulseScratch& scratch) const;
  // Bundle ray k's direction for beam axes `beam_axes_L` into dirs[k] (bundle_.rays.size()).
  void bundle_directions(const Eigen::Matrix3d& beam_axes_L, Eigen::Vector3d* dirs) const;
  // The link budget, returns and discriminator of a pulse whose bundle rays (directions, hits:
  // bundle_.rays.size() each) are traced; fills out's detection fields and rays_traced.
  void detect(const Eigen::Vector3d* dirs, const RayHit* hits, PulseScratch& scratch,
              PulseRange& out) const;
  // Consecutive pulses traced together, into out[g] each (then each pulse's detection), in one
  // of two ways: close beams, steep ones or oblique ones over shallow relief, share one tracer
  // bound over all their rays (kSharedBound; each ray's hit is range_pulse's to rounding, its
  // walk starting at another height); others are bounded one by one and traced in one
  // trace_bundles call (kOwnBounds; close ones marched on from the group's bound, so each ray's
  // hit is range_pulse's to rounding). The adaptive mode takes the same two ways
  // (range_adaptive_group). kAlone, with nothing done, where neither applies: a bundle whose ray 0
  // is not the axis, or one ray. Close: within kMaxGroupSpreadFootprints bundle radii of each
  // other; steep: within kMaxGroupSlope of nadir; shallow: the group's bound valid and at most
  // kMaxSharedObliqueLevel levels deep.
  enum class GroupTrace : std::uint8_t { kAlone, kOwnBounds, kSharedBound };
  [[nodiscard]] GroupTrace range_pulse_group(const Eigen::Vector3d* origins_m,
                                             const Eigen::Matrix3d* beam_axes_L, std::size_t count,
                                             PulseScratch& scratch, PulseRange* out) const;
  // range_pulse_group's adaptive mode, on the group's directions (PulseScratch::group_dirs) and
  // bound: each pulse's bound and plane test, the rays of every step traced together. Narrowed
  // (close, steep or shallow beams with a valid group bound): each pulse's bound is the group's
  // heights with its own box, and every ray is traced with the group's bound, as the full
  // bundle's rays are; otherwise each pulse's bound is marched on from the group's.
  void range_adaptive_group(const Eigen::Vector3d* origins_m, std::size_t count,
                            const BundleBound& group, bool narrowed, PulseScratch& scratch,
                            PulseRange* out) const;
  // The adaptive single-ray model (header); false when its bound exceeds the tolerance or does
  // not apply, and the bundle is traced instead.
  [[nodiscard]] bool adaptive_from_plane(const Eigen::Vector3d& origin_m,
                                         std::span<const Eigen::Vector3d> dirs,
                                         const BundleBound& bound, PulseScratch& scratch,
                                         PulseRange& out) const;

  std::shared_ptr<const HeightfieldTracer> tracer_;
  LidarConfig config_;
  BeamBundle bundle_;
  std::vector<PatternPoint> pattern_;
  std::vector<Eigen::Vector3d> bundle_offsets_;  // unit (tan ox, tan oy, 1) per ray, beam frame
  // W_k link_k per ray, link_k = E_pulse eta T^2 rho A_rx / pi [J m^2] (the energy's first product,
  // so the energies keep their bits).
  std::vector<double> ray_link_J_m2_;
  bool ray0_is_axis_ = false;  // the bundle's ray 0 is the beam axis (hexagonal, one ray)
};

// Quantise x to the nearest multiple of step (step = 0: unchanged).
[[nodiscard]] double quantize(double x, double step);

namespace detail {
// The adaptive mode's one-return test (internal; tests call it): whether ranges x_k, each
// anywhere in [lo[k], hi[k]], are certain to leave no gap of more than sep_m between neighbours,
// so that the detector sees one return. True where all lie within sep_m of each other, or where
// every window (c, c + s) with c in [min lo, max hi - s] holds some whole interval (lo_k > c and
// hi_k < c + s, i.e. c in (hi_k - s, lo_k)), so that some x_k must fall in it; s is sep_m less a
// 1e-9 m margin for rounding. The windows' c ranges are swept in order of their starts (sorted
// into `windows`, working space). Sufficient, not necessary.
[[nodiscard]] bool one_return_certain(std::span<const double> lo, std::span<const double> hi,
                                      double sep_m,
                                      std::vector<std::pair<double, double>>& windows);
}  // namespace detail

}  // namespace lidar_hil::lidar
