#include "emulator/lidar/scanning_lidar.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <numbers>
#include <random>
#include <span>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "emulator/lidar/cell_walk_kernel.hpp"
#include "emulator/lidar/plane_model_rays.hpp"
#include "emulator/terrain/function_height_source.hpp"

namespace lidar_hil::lidar {
namespace {

using terrain::FunctionHeightSource;

using Eigen::Vector3d;

std::shared_ptr<HeightfieldTracer> tracer_for(FunctionHeightSource::HeightFn fn, double zmin,
                                              double zmax, double cell_m = 0.1, int tile = 100,
                                              int tiles = 30) {
  auto src = std::make_shared<FunctionHeightSource>(
      std::move(fn), cell_m, tile, terrain::TileIndex{-tiles, -tiles},
      terrain::TileIndex{tiles - 1, tiles - 1}, zmin, zmax);
  return std::make_shared<HeightfieldTracer>(src);
}

// Looking straight down: +z_S = -z_L (180 deg about x, the default mount on an erect lander).
const Eigen::Quaterniond kNadir(Eigen::AngleAxisd(std::numbers::pi, Vector3d::UnitX()));

PoseFunction hover(Vector3d p, Eigen::Quaterniond q = kNadir) {
  return [p, q](double) { return SensorPose{p, q}; };
}

// One scan hovering at `at` with the adaptive mode on (c's tolerance) and the same with the full
// bundle.
struct AdaptiveAndFull {
  Scan adaptive;
  Scan full;
};
AdaptiveAndFull adaptive_and_full(const std::shared_ptr<HeightfieldTracer>& tracer, LidarConfig c,
                                  const Vector3d& at) {
  c.adaptive_bundle = true;
  const Scan a = ScanningLidar(tracer, c).scan(hover(at), 0.0, 0);
  c.adaptive_bundle = false;
  return {a, ScanningLidar(tracer, c).scan(hover(at), 0.0, 0)};
}

// An ideal lidar: one ray, no noise, no quantisation.
LidarConfig ideal(int n = 20) {
  LidarConfig c;
  c.pattern.samples_per_line = n;
  c.pattern.lines = n;
  c.pointing_sigma_theta_rad = 0.0;
  c.pointing_sigma_phi_rad = 0.0;
  c.encoder_step_theta_rad = 0.0;
  c.encoder_step_phi_rad = 0.0;
  c.bundle_rays = 1;
  c.range_noise_sigma_m = 0.0;
  c.range_resolution_m = 0.0;
  return c;
}

TEST(ScanningLidar, FlatGroundRangeIsAltitudeOverCosine) {
  const ScanningLidar lidar(tracer_for([](double, double) { return 0.0; }, 0.0, 0.0), ideal());
  const Scan s = lidar.scan(hover({1.0, 2.0, 500.0}), 10.0, 0);
  ASSERT_EQ(s.samples.size(), 400U);
  for (const LidarSample& m : s.samples) {
    ASSERT_TRUE(m.flags & kSampleValid);
    EXPECT_NEAR(m.range_m, 500.0 / (std::cos(m.theta_rad) * std::cos(m.phi_rad)), 1e-7);
    // Reconstruct the point from (rho, theta, phi) and the pose: it lies on the ground.
    const Vector3d p = Vector3d(1.0, 2.0, 500.0) +
                       m.range_m * (kNadir * beam_direction_sensor(m.theta_rad, m.phi_rad));
    EXPECT_NEAR(p.z(), 0.0, 1e-7);
  }
  EXPECT_DOUBLE_EQ(s.samples[0].time_s, 10.0);
  EXPECT_DOUBLE_EQ(s.samples[399].time_s, 10.0 + 399.0 / 10000.0);
}

TEST(ScanningLidar, DescendingDriftingSensorScansASmearedPattern) {
  // z = 0.1 x plane; the sensor descends at 40 m/s and drifts east at 10 m/s during the scan:
  // every pulse sees the pose at its own time.
  LidarConfig c = ideal();
  c.pattern.sample_rate_hz = 400.0;  // the 400 pulses take 1 s
  const ScanningLidar lidar(tracer_for([](double x, double) { return 0.1 * x; }, -400.0, 400.0), c);
  const PoseFunction pose = [](double t) {
    return SensorPose{Vector3d(10.0 * t, 0.0, 300.0 - 40.0 * t), kNadir};
  };
  const Scan s = lidar.scan(pose, 0.0, 0);
  const Vector3d n = Vector3d(-0.1, 0.0, 1.0).normalized();
  for (const LidarSample& m : s.samples) {
    const Vector3d o(10.0 * m.time_s, 0.0, 300.0 - 40.0 * m.time_s);
    const Vector3d d = kNadir * beam_direction_sensor(m.theta_rad, m.phi_rad);
    const double expected = -n.dot(o) / n.dot(d);  // ray-plane, plane through the origin
    // Node heights are floats: 0.1 x rounds by up to ~2e-6 m over this map.
    EXPECT_NEAR(m.range_m, expected, 1e-5);
  }
  // The last pulse is ~40 m closer than the first.
  EXPECT_LT(s.samples.back().range_m, s.samples.front().range_m - 35.0);
}

TEST(ScanningLidar, ScanInPiecesIsBitIdenticalToOneScan) {
  LidarConfig c = ideal();
  c.range_noise_sigma_m = 0.05;  // noise and pointing error: the per-pulse generators matter
  c.pointing_sigma_theta_rad = 1e-4;
  c.range_resolution_m = 0.02;
  const ScanningLidar lidar(
      tracer_for([](double x, double y) { return 0.1 * x - 0.05 * y; }, -400.0, 400.0), c);
  const PoseFunction pose = [](double t) {
    return SensorPose{Vector3d(5.0 * t, 0.0, 200.0 - 20.0 * t), kNadir};
  };
  const Scan whole = lidar.scan(pose, 3.0, 17);
  Scan pieces = lidar.begin_scan(3.0, 17);
  for (std::size_t first = 0; first < 400; first += 130) {
    lidar.scan_pulses(pose, first, std::min<std::size_t>(130, 400 - first), pieces);
  }
  ASSERT_EQ(pieces.samples.size(), whole.samples.size());
  for (std::size_t k = 0; k < whole.samples.size(); ++k) {
    EXPECT_EQ(pieces.samples[k].range_m, whole.samples[k].range_m) << k;
    EXPECT_EQ(pieces.samples[k].theta_rad, whole.samples[k].theta_rad) << k;
    EXPECT_EQ(pieces.samples[k].time_s, whole.samples[k].time_s) << k;
    EXPECT_EQ(pieces.truth[k].theta_actual_rad, whole.truth[k].theta_actual_rad) << k;
  }
  EXPECT_THROW(lidar.scan_pulses(pose, 390, 20, pieces), std::invalid_argument);
}

// Every field of two scans, bit for bit.
void expect_bit_identical(const Scan& a, const Scan& b) {
  const auto bits = [](double x) { return std::bit_cast<std::uint64_t>(x); };
  EXPECT_EQ(a.scan_id, b.scan_id);
  EXPECT_EQ(bits(a.start_time_s), bits(b.start_time_s));
  EXPECT_EQ(a.columns, b.columns);
  EXPECT_EQ(a.rows, b.rows);
  EXPECT_EQ(a.kind, b.kind);
  EXPECT_EQ(bits(a.fov_rad), bits(b.fov_rad));
  ASSERT_EQ(a.samples.size(), b.samples.size());
  ASSERT_EQ(a.truth.size(), b.truth.size());
  for (std::size_t k = 0; k < a.samples.size(); ++k) {
    const LidarSample& p = a.samples[k];
    const LidarSample& q = b.samples[k];
    EXPECT_EQ(bits(p.range_m), bits(q.range_m)) << k;
    EXPECT_EQ(bits(p.theta_rad), bits(q.theta_rad)) << k;
    EXPECT_EQ(bits(p.phi_rad), bits(q.phi_rad)) << k;
    EXPECT_EQ(bits(p.intensity_J), bits(q.intensity_J)) << k;
    EXPECT_EQ(bits(p.time_s), bits(q.time_s)) << k;
    EXPECT_EQ(p.index, q.index) << k;
    EXPECT_EQ(p.column, q.column) << k;
    EXPECT_EQ(p.row, q.row) << k;
    EXPECT_EQ(p.flags, q.flags) << k;
    const PulseTruth& t = a.truth[k];
    const PulseTruth& u = b.truth[k];
    EXPECT_EQ(t.boresight_hit, u.boresight_hit) << k;
    EXPECT_EQ(bits(t.boresight_range_m), bits(u.boresight_range_m)) << k;
    for (int i = 0; i < 3; ++i) {
      EXPECT_EQ(bits(t.boresight_point_m[i]), bits(u.boresight_point_m[i])) << k;
      EXPECT_EQ(bits(t.pose.position_m[i]), bits(u.pose.position_m[i])) << k;
    }
    for (int i = 0; i < 4; ++i) {
      EXPECT_EQ(bits(t.pose.q_LS.coeffs()[i]), bits(u.pose.q_LS.coeffs()[i])) << k;
    }
    EXPECT_EQ(bits(t.detected_range_m), bits(u.detected_range_m)) << k;
    EXPECT_EQ(bits(t.theta_actual_rad), bits(u.theta_actual_rad)) << k;
    EXPECT_EQ(bits(t.phi_actual_rad), bits(u.phi_actual_rad)) << k;
    EXPECT_EQ(t.rays_traced, u.rays_traced) << k;
    EXPECT_EQ(bits(t.adaptive_bound_m), bits(u.adaptive_bound_m)) << k;
  }
}

TEST(ScanningLidar, ScanIntoAReusedScanIsBitIdenticalToAFreshOne) {
  // A bigger, different scan first (other pattern, scan id, start time, bundle), then this
  // lidar's scan into the same Scan: nothing of the first may survive, and no reallocation.
  const auto tracer = tracer_for(
      [](double x, double y) { return 0.3 * std::sin(2.0 * x) * std::cos(1.5 * y); }, -0.3, 0.3);
  LidarConfig big_cfg;  // Table 1 noise, 19 rays
  big_cfg.pattern.samples_per_line = 30;
  big_cfg.pattern.lines = 25;
  big_cfg.bundle_rays = 7;
  LidarConfig cfg;
  cfg.pattern.samples_per_line = 20;
  cfg.pattern.lines = 12;
  cfg.pattern.kind = ScanKind::kSpiral;
  const ScanningLidar big(tracer, big_cfg);
  const ScanningLidar lidar(tracer, cfg);
  const PoseFunction pose = [](double t) {
    return SensorPose{Vector3d(2.0 * t, -1.0 * t, 150.0 - 20.0 * t), kNadir};
  };
  Scan reused;
  big.scan_into(pose, 1.0, 99, reused);
  expect_bit_identical(reused, big.scan(pose, 1.0, 99));
  ASSERT_EQ(reused.samples.size(), 750U);
  const LidarSample* samples_before = reused.samples.data();
  const PulseTruth* truth_before = reused.truth.data();

  lidar.scan_into(pose, 4.0, 5, reused);
  const Scan fresh = lidar.scan(pose, 4.0, 5);
  ASSERT_EQ(fresh.samples.size(), 240U);
  expect_bit_identical(reused, fresh);
  EXPECT_EQ(reused.samples.data(), samples_before);  // the capacity was kept
  EXPECT_EQ(reused.truth.data(), truth_before);

  // In pieces into a reused Scan, too.
  lidar.begin_scan(4.0, 5, reused);
  EXPECT_TRUE(reused.samples.empty());
  lidar.scan_pulses(pose, 0, 100, reused);
  lidar.scan_pulses(pose, 100, 140, reused);
  expect_bit_identical(reused, fresh);
  // A bad start time leaves the Scan as it was.
  EXPECT_THROW(lidar.scan_into(pose, std::nan(""), 6, reused), std::invalid_argument);
  expect_bit_identical(reused, fresh);
}

// Rough ground with 0.3 m rocks every 0.8 m.
double rocks_on_rough_ground(double x, double y) {
  const double cx = std::round(x / 0.8) * 0.8;
  const double cy = std::round(y / 0.8) * 0.8;
  const double r2 = (x - cx) * (x - cx) + (y - cy) * (y - cy);
  return 0.05 * std::sin(3.7 * x) * std::cos(2.3 * y) + (r2 < 0.09 ? std::sqrt(0.09 - r2) : 0.0);
}

TEST(ScanningLidar, PulsesTracedTogetherGiveEachPulsesOwnOutcome) {
  // Four consecutive pulses of a raster line (Table 1's 0.1 deg spacing, 19-ray bundles), from
  // 50-150 m, 0-23 deg off nadir (and 30-60 deg further down), over rocks; the sensor moving 2 mm
  // to 0.4 m between pulses (the group's bound must cover every origin's rays). range_pulses traces
  // them together and each pulse's outcome is range_pulse's, to rounding.
  const auto tracer = tracer_for(rocks_on_rough_ground, -0.05, 0.36);
  const ScanningLidar lidar(tracer, LidarConfig{});
  constexpr double kDeg = std::numbers::pi / 180.0;
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const auto expect_same = [](const PulseRange& got, const PulseRange& want, int trial,
                              std::size_t g) {
    EXPECT_EQ(got.detected, want.detected) << trial << " " << g;
    EXPECT_EQ(got.returns, want.returns) << trial << " " << g;
    EXPECT_EQ(got.rays_traced, want.rays_traced) << trial << " " << g;
    EXPECT_EQ(got.map_edge, want.map_edge) << trial << " " << g;
    EXPECT_EQ(got.centre.kind, want.centre.kind) << trial << " " << g;
    EXPECT_NEAR(got.range_m, want.range_m, 1e-9 * (1.0 + want.range_m)) << trial << " " << g;
    EXPECT_NEAR(got.energy_J, want.energy_J, 1e-9 * want.energy_J) << trial << " " << g;
    EXPECT_NEAR(got.centre.range_m, want.centre.range_m, 1e-9 * (1.0 + want.centre.range_m));
  };
  int stretched = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const double off = 18.0 * kDeg * (0.5 + 0.5 * u(rng)) * (trial % 2);
    const Eigen::Quaterniond q =
        Eigen::Quaterniond(Eigen::AngleAxisd(off, Vector3d::UnitY())) * kNadir;
    const double theta0 = 5.0 * kDeg * u(rng);
    const double phi = 5.0 * kDeg * u(rng);
    const Vector3d o(10.0 * u(rng), 10.0 * u(rng), 100.0 + 50.0 * u(rng));
    const Vector3d step = (trial % 4 < 2 ? 0.002 : 0.4) * Vector3d(u(rng), u(rng), u(rng));
    std::array<Vector3d, 4> origins;
    std::array<Eigen::Matrix3d, 4> axes;
    for (std::size_t g = 0; g < 4; ++g) {
      origins[g] = o + static_cast<double>(g) * step;
      axes[g] = q.toRotationMatrix() *
                beam_axes_sensor(theta0 + 0.1 * kDeg * static_cast<double>(g), phi);
    }
    std::array<PulseRange, 4> together;
    ASSERT_TRUE(lidar.range_pulses(origins, axes, together)) << trial;
    for (std::size_t g = 0; g < 4; ++g) {
      const PulseRange alone = lidar.range_pulse(origins[g], axes[g]);
      expect_same(together[g], alone, trial, g);
      stretched += std::abs(alone.range_m - alone.centre.range_m) > 0.01 ? 1 : 0;
    }
  }
  // On rock flanks the detected range is another ray's than the axis' (pulse stretching).
  EXPECT_GT(stretched, 100);

  // Beams 3 deg apart are not grouped: traced one by one, exactly range_pulse's.
  std::array<Vector3d, 4> origins;
  std::array<Eigen::Matrix3d, 4> axes;
  for (std::size_t g = 0; g < 4; ++g) {
    origins[g] = Vector3d(0.0, 0.0, 100.0);
    axes[g] =
        kNadir.toRotationMatrix() * beam_axes_sensor(3.0 * kDeg * static_cast<double>(g), 0.0);
  }
  std::array<PulseRange, 4> apart;
  EXPECT_FALSE(lidar.range_pulses(origins, axes, apart));
  for (std::size_t g = 0; g < 4; ++g) {
    EXPECT_EQ(apart[g].range_m, lidar.range_pulse(origins[g], axes[g]).range_m);
  }
  // Beams 30 to 60 deg off nadir share a bound over this shallow ground (the group's bound a few
  // levels deep) and keep one each over 20 m hills; either way each pulse's outcome is
  // range_pulse's, to rounding. One-ray bundles are not grouped; adaptive ones share the group's
  // heights (AdaptivePulsesTracedTogetherKeepEveryPulseWithinItsBound).
  const auto hills_tracer = tracer_for(
      [](double x, double y) {
        return 10.0 * std::sin(0.25 * x) * std::cos(0.2 * y) + rocks_on_rough_ground(x, y);
      },
      -10.1, 10.4);
  const ScanningLidar on_hills(hills_tracer, LidarConfig{});
  int shared_on_rocks = 0;
  int shared_on_hills = 0;
  for (int trial = 0; trial < 40; ++trial) {
    const double off = (30.0 + 30.0 * (0.5 + 0.5 * u(rng))) * kDeg;
    const Eigen::Quaterniond tilted =
        Eigen::Quaterniond(Eigen::AngleAxisd(off, Vector3d::UnitY())) * kNadir;
    const Vector3d o(10.0 * u(rng), 10.0 * u(rng), 100.0 + 50.0 * u(rng));
    for (std::size_t g = 0; g < 4; ++g) {
      origins[g] = o + 0.01 * static_cast<double>(g) * Vector3d::UnitX();
      axes[g] =
          tilted.toRotationMatrix() * beam_axes_sensor(0.1 * kDeg * static_cast<double>(g), 0.0);
    }
    shared_on_rocks += lidar.range_pulses(origins, axes, apart) ? 1 : 0;
    for (std::size_t g = 0; g < 4; ++g) {
      expect_same(apart[g], lidar.range_pulse(origins[g], axes[g]), trial, g);
    }
    shared_on_hills += on_hills.range_pulses(origins, axes, apart) ? 1 : 0;
    for (std::size_t g = 0; g < 4; ++g) {
      expect_same(apart[g], on_hills.range_pulse(origins[g], axes[g]), trial, g);
    }
  }
  EXPECT_EQ(shared_on_rocks, 40);
  EXPECT_LT(shared_on_hills, 20);  // 14 of 40: most groups over the hills keep a bound each
  for (std::size_t g = 0; g < 4; ++g) {
    origins[g] = Vector3d(0.0, 0.0, 100.0);
  }
  LidarConfig adaptive;
  adaptive.adaptive_bundle = true;
  LidarConfig one_ray;
  one_ray.bundle_rays = 1;
  for (std::size_t g = 0; g < 4; ++g) {
    axes[g] =
        kNadir.toRotationMatrix() * beam_axes_sensor(0.1 * kDeg * static_cast<double>(g), 0.0);
  }
  EXPECT_TRUE(lidar.range_pulses(origins, axes, apart));
  EXPECT_TRUE(ScanningLidar(tracer, adaptive).range_pulses(origins, axes, apart));
  EXPECT_FALSE(ScanningLidar(tracer, one_ray).range_pulses(origins, axes, apart));
  EXPECT_THROW(lidar.range_pulses(origins, std::span(axes).first(3), apart), std::invalid_argument);
}

TEST(ScanningLidar, BundleScanInPiecesIsBitIdenticalWhenCutAtGroupsAndElseToRounding) {
  // 19-ray bundles, Table 1 noise, over rocks: pieces cut at multiples of kPulsesPerGroup trace
  // what one scan traces; a cut inside a group changes that group's ranges by rounding only.
  LidarConfig c;
  c.pattern.samples_per_line = 20;
  c.pattern.lines = 20;
  c.pattern.fov_rad = 2.0 * std::numbers::pi / 180.0;  // 0.1 deg apart: grouped
  c.range_resolution_m = 0.0;  // so that rounding is not hidden by the quantisation
  const ScanningLidar lidar(tracer_for(rocks_on_rough_ground, -0.05, 0.36), c);
  const PoseFunction pose = [](double t) {
    return SensorPose{Vector3d(2.0 * t, -1.0 * t, 120.0 - 20.0 * t), kNadir};
  };
  const Scan whole = lidar.scan(pose, 0.5, 3);
  static_assert(ScanningLidar::kPulsesPerGroup == 4);
  Scan aligned = lidar.begin_scan(0.5, 3);
  for (std::size_t first = 0; first < 400; first += 128) {
    lidar.scan_pulses(pose, first, std::min<std::size_t>(128, 400 - first), aligned);
  }
  expect_bit_identical(aligned, whole);
  Scan cut = lidar.begin_scan(0.5, 3);
  for (std::size_t first = 0; first < 400; first += 130) {
    lidar.scan_pulses(pose, first, std::min<std::size_t>(130, 400 - first), cut);
  }
  ASSERT_EQ(cut.samples.size(), whole.samples.size());
  int differ = 0;
  for (std::size_t k = 0; k < whole.samples.size(); ++k) {
    const double want = whole.samples[k].range_m;
    EXPECT_NEAR(cut.samples[k].range_m, want, 1e-9 * (1.0 + want)) << k;
    EXPECT_EQ(cut.samples[k].flags, whole.samples[k].flags) << k;
    EXPECT_NEAR(cut.truth[k].boresight_range_m, whole.truth[k].boresight_range_m, 1e-9 * want);
    differ += cut.samples[k].range_m != want ? 1 : 0;
  }
  EXPECT_LE(differ, 8);  // at most the two split groups' pulses
}

TEST(ScanningLidar, RangeNoiseHasTheConfiguredSigma) {
  LidarConfig c = ideal(100);
  c.range_noise_sigma_m = 0.05;
  const ScanningLidar lidar(tracer_for([](double, double) { return 0.0; }, 0.0, 0.0), c);
  const Scan s = lidar.scan(hover({0.0, 0.0, 200.0}), 0.0, 3);
  double sum = 0.0;
  double sum2 = 0.0;
  for (std::size_t k = 0; k < s.samples.size(); ++k) {
    const double e = s.samples[k].range_m - s.truth[k].detected_range_m;
    sum += e;
    sum2 += e * e;
  }
  const double n = static_cast<double>(s.samples.size());
  const double mean = sum / n;
  const double sd = std::sqrt(sum2 / n - mean * mean);
  EXPECT_NEAR(mean, 0.0, 4.0 * 0.05 / std::sqrt(n));      // 4 standard errors
  EXPECT_NEAR(sd / 0.05, 1.0, 4.0 / std::sqrt(2.0 * n));  // 4 standard errors of a sigma estimate
}

TEST(ScanningLidar, ZeroSigmasSkipTheirDrawsAndLeaveTheOtherNumbersAsTheyWere) {
  // A zero pointing sigma skips its two draws; the range noise must still be the third normal
  // of the pulse's stream. Against a pointing sigma of 1e-300 rad, which draws but cannot move
  // an angle (|theta|, |phi| >= 0.05 mrad here, 1e-300 is far below their last bit): the same
  // samples, bit for bit. And a zero range sigma draws nothing and adds exactly nothing.
  LidarConfig skip = ideal(10);
  skip.range_noise_sigma_m = 0.05;
  LidarConfig draw = skip;
  draw.pointing_sigma_theta_rad = 1e-300;
  draw.pointing_sigma_phi_rad = 1e-300;
  LidarConfig quiet = ideal(10);
  const auto tracer = tracer_for([](double, double) { return 0.0; }, 0.0, 0.0);
  const Scan a = ScanningLidar(tracer, skip).scan(hover({0.0, 0.0, 200.0}), 0.0, 5);
  const Scan b = ScanningLidar(tracer, draw).scan(hover({0.0, 0.0, 200.0}), 0.0, 5);
  const Scan q = ScanningLidar(tracer, quiet).scan(hover({0.0, 0.0, 200.0}), 0.0, 5);
  ASSERT_EQ(a.samples.size(), b.samples.size());
  int noisy = 0;
  for (std::size_t k = 0; k < a.samples.size(); ++k) {
    EXPECT_EQ(a.truth[k].theta_actual_rad, b.truth[k].theta_actual_rad) << k;
    EXPECT_EQ(a.samples[k].range_m, b.samples[k].range_m) << k;
    EXPECT_EQ(q.samples[k].range_m, q.truth[k].detected_range_m) << k;
    noisy += a.samples[k].range_m != a.truth[k].detected_range_m ? 1 : 0;
  }
  EXPECT_GT(noisy, 90);  // the noise is there
}

TEST(ScanningLidar, RangeQuantisationStepIsTheConfiguredOne) {
  LidarConfig c = ideal(30);
  c.range_resolution_m = 0.1;
  const ScanningLidar lidar(tracer_for([](double, double) { return 0.0; }, 0.0, 0.0), c);
  const Scan s = lidar.scan(hover({0.0, 0.0, 123.456}), 0.0, 0);
  for (std::size_t k = 0; k < s.samples.size(); ++k) {
    const double q = s.samples[k].range_m / 0.1;
    EXPECT_NEAR(q, std::round(q), 1e-9);
    EXPECT_LE(std::abs(s.samples[k].range_m - s.truth[k].detected_range_m), 0.05 + 1e-12);
  }
}

TEST(ScanningLidar, PointingNoiseAndEncoderQuantisation) {
  LidarConfig c = ideal(100);
  c.pointing_sigma_theta_rad = 2e-4;
  c.pointing_sigma_phi_rad = 5e-4;
  c.encoder_step_theta_rad = 1e-4;
  c.encoder_step_phi_rad = 3e-4;
  for (const auto reports : {EncoderReports::kCommanded, EncoderReports::kActual}) {
    c.encoder_reports = reports;
    const ScanningLidar lidar(tracer_for([](double, double) { return 0.0; }, 0.0, 0.0), c);
    const Scan s = lidar.scan(hover({0.0, 0.0, 100.0}), 0.0, 0);
    double s2t = 0.0;
    double s2p = 0.0;
    for (std::size_t k = 0; k < s.samples.size(); ++k) {
      const PatternPoint& pp = lidar.pattern()[k];
      const double et = s.truth[k].theta_actual_rad - pp.theta_rad;
      const double ep = s.truth[k].phi_actual_rad - pp.phi_rad;
      s2t += et * et;
      s2p += ep * ep;
      const double qt = s.samples[k].theta_rad / 1e-4;
      const double qp = s.samples[k].phi_rad / 3e-4;
      EXPECT_NEAR(qt, std::round(qt), 1e-6);
      EXPECT_NEAR(qp, std::round(qp), 1e-6);
      const double seen_t =
          reports == EncoderReports::kCommanded ? pp.theta_rad : s.truth[k].theta_actual_rad;
      const double seen_p =
          reports == EncoderReports::kCommanded ? pp.phi_rad : s.truth[k].phi_actual_rad;
      EXPECT_LE(std::abs(s.samples[k].theta_rad - seen_t), 0.5e-4 + 1e-12);
      EXPECT_LE(std::abs(s.samples[k].phi_rad - seen_p), 1.5e-4 + 1e-12);
    }
    const double n = static_cast<double>(s.samples.size());
    EXPECT_NEAR(std::sqrt(s2t / n) / 2e-4, 1.0, 4.0 / std::sqrt(2.0 * n));
    EXPECT_NEAR(std::sqrt(s2p / n) / 5e-4, 1.0, 4.0 / std::sqrt(2.0 * n));
  }
}

// The pulse's return model restated the plain way (header, steps 4 and 5) on the hits of the very
// tracer calls range_pulse makes (same directions, same bound, same calls): energies, a stable
// sort by range, the split into returns, the discriminator and the selection.
PulseRange reference_pulse(const ScanningLidar& lidar, const HeightfieldTracer& tracer,
                           const Vector3d& origin, const Eigen::Matrix3d& axes) {
  const LidarConfig& c = lidar.config();
  const std::vector<BundleRay>& rays = lidar.bundle().rays;
  const std::size_t n = rays.size();
  std::vector<Vector3d> dirs(n + 1);
  dirs[0] = axes.col(2);
  for (std::size_t k = 0; k < n; ++k) {
    const Vector3d offset =
        Vector3d(std::tan(rays[k].offset_x_rad), std::tan(rays[k].offset_y_rad), 1.0).normalized();
    dirs[k + 1] = axes * offset;
  }
  const BundleBound bound = n > 1 ? tracer.bound_bundle(origin, dirs) : BundleBound{};
  std::vector<RayHit> hits(n + 1);
  const bool ray0_is_axis = rays[0].offset_x_rad == 0.0 && rays[0].offset_y_rad == 0.0;
  if (ray0_is_axis) {
    tracer.trace_bundle(origin, std::span(dirs).subspan(1), c.max_range_m, bound,
                        std::span(hits).subspan(1));
    hits[0] = hits[1];
  } else {
    tracer.trace_bundle(origin, std::span(dirs).first(1), c.max_range_m, bound,
                        std::span(hits).first(1));
    tracer.trace_bundle(origin, std::span(dirs).subspan(1), c.max_range_m, bound,
                        std::span(hits).subspan(1));
  }
  PulseRange out;
  out.centre = hits[0];
  out.rays_traced = static_cast<int>(n) + (ray0_is_axis ? 0 : 1);
  const LinkBudget& lb = c.link;
  const double link_k = lb.pulse_energy_J * lb.optics_efficiency * lb.atmosphere_transmission *
                        lb.atmosphere_transmission * lb.reflectance * lb.receiver_area_m2 /
                        std::numbers::pi;
  struct Ret {
    double range_m;
    double energy_J;
    bool edge;
  };
  std::vector<Ret> v;
  for (std::size_t k = 0; k < n; ++k) {
    const RayHit& h = hits[k + 1];
    if (h.hit() && h.kind != HitKind::kOriginBelowSurface) {
      const double cos_i = std::max(0.0, -dirs[k + 1].dot(h.normal));
      const double r = std::max(h.range_m, 1e-3);
      v.push_back(
          {h.range_m, rays[k].weight * link_k * cos_i / (r * r), h.kind == HitKind::kMapEdge});
    }
  }
  std::stable_sort(v.begin(), v.end(),
                   [](const Ret& a, const Ret& b) { return a.range_m < b.range_m; });
  Ret chosen{0.0, 0.0, false};
  for (std::size_t begin = 0; begin < v.size();) {
    std::size_t end = begin + 1;
    while (end < v.size() && v[end].range_m - v[end - 1].range_m <= c.return_separation_m) {
      ++end;
    }
    double total = 0.0;
    for (std::size_t k = begin; k < end; ++k) {
      total += v[k].energy_J;
    }
    if (total >= lb.detection_threshold_J && total > 0.0) {
      const double level = c.discriminator == Discriminator::kThreshold
                               ? lb.detection_threshold_J
                               : std::max(lb.detection_threshold_J, c.constant_fraction * total);
      std::size_t k = begin;
      double cumulative = 0.0;
      while (k + 1 < end && (cumulative += v[k].energy_J) < level) {
        ++k;
      }
      ++out.returns;
      if (out.returns == 1 || c.return_selection == ReturnSelection::kLast ||
          (c.return_selection == ReturnSelection::kStrongest && total > chosen.energy_J)) {
        chosen = {v[k].range_m, total, v[k].edge};
      }
    }
    begin = end;
  }
  out.detected = out.returns > 0;
  out.range_m = out.detected ? chosen.range_m : 0.0;
  out.energy_J = out.detected ? chosen.energy_J : 0.0;
  out.map_edge = out.detected && chosen.edge;
  return out;
}

TEST(ScanningLidar, PulseReturnsMatchAPlainRestatementBitForBit) {
  struct Ground {
    const char* name;
    FunctionHeightSource::HeightFn fn;
    double zmin;
    double zmax;
  };
  const std::vector<Ground> grounds = {
      {"flat", [](double, double) { return 0.0; }, 0.0, 0.0},  // symmetric rays: equal ranges
      {"rough",
       [](double x, double y) {
         return 0.05 * std::sin(37.0 * x) * std::cos(23.0 * y) + 0.02 * std::sin(71.0 * x * y);
       },
       -0.07, 0.07},
      {"cliff", [](double x, double) { return x < 0.3 ? 0.0 : 2.5; }, 0.0, 2.5},  // 2 returns
  };
  struct Bundle {
    int rays;
    BundleLayout layout;
  };
  // 19 and 61 hexagonal (ranked sort), 91 (past it: insertion), 30 sunflower (ray 0 off axis).
  const Bundle bundles[] = {{19, BundleLayout::kHexagonal},
                            {61, BundleLayout::kHexagonal},
                            {91, BundleLayout::kHexagonal},
                            {30, BundleLayout::kSunflower}};
  const auto bits = [](double x) { return std::bit_cast<std::uint64_t>(x); };
  int pulses_with_ties = 0;
  int pulses_with_two_returns = 0;
  int pulses = 0;
  for (const Ground& g : grounds) {
    const auto tracer = tracer_for(g.fn, g.zmin, g.zmax, 0.1, 100, 10);
    for (const Bundle& b : bundles) {
      for (const Discriminator d : {Discriminator::kThreshold, Discriminator::kConstantFraction}) {
        for (const ReturnSelection sel :
             {ReturnSelection::kFirst, ReturnSelection::kLast, ReturnSelection::kStrongest}) {
          LidarConfig c = ideal(1);
          c.bundle_rays = b.rays;
          c.bundle_layout = b.layout;
          c.divergence_rad = 0.02;  // a 2 m footprint at 100 m: it straddles the cliff
          c.discriminator = d;
          c.return_selection = sel;
          const ScanningLidar lidar(tracer, c);
          for (int i = 0; i < 9; ++i) {
            for (int j = 0; j < 5; ++j) {
              const double theta = 0.004 * (i - 4);
              const double phi = 0.003 * (j - 2);
              const Vector3d origin(0.0, 0.0, 100.0);
              const Eigen::Matrix3d axes = kNadir.toRotationMatrix() * beam_axes_sensor(theta, phi);
              const PulseRange got = lidar.range_pulse(origin, axes);
              const PulseRange want = reference_pulse(lidar, *tracer, origin, axes);
              const std::string where = std::string(g.name) + " rays " + std::to_string(b.rays) +
                                        " pulse " + std::to_string(i) + "," + std::to_string(j);
              ASSERT_EQ(got.detected, want.detected) << where;
              ASSERT_EQ(bits(got.range_m), bits(want.range_m)) << where;
              ASSERT_EQ(bits(got.energy_J), bits(want.energy_J)) << where;
              ASSERT_EQ(got.returns, want.returns) << where;
              ASSERT_EQ(got.rays_traced, want.rays_traced) << where;
              ASSERT_EQ(got.map_edge, want.map_edge) << where;
              ASSERT_EQ(got.single_ray, false) << where;
              ASSERT_EQ(got.centre.kind, want.centre.kind) << where;
              ASSERT_EQ(bits(got.centre.range_m), bits(want.centre.range_m)) << where;
              ++pulses;
              pulses_with_two_returns += got.returns > 1 ? 1 : 0;
              if (d == Discriminator::kThreshold && sel == ReturnSelection::kFirst) {
                // Equal hit ranges present (the ranked sort's fallback)?
                std::vector<double> ranges;
                for (const BundleRay& r : lidar.bundle().rays) {
                  const Vector3d dir =
                      axes * Vector3d(std::tan(r.offset_x_rad), std::tan(r.offset_y_rad), 1.0)
                                 .normalized();
                  ranges.push_back(tracer->trace(Ray{origin, dir, c.max_range_m}).range_m);
                }
                std::sort(ranges.begin(), ranges.end());
                pulses_with_ties +=
                    std::adjacent_find(ranges.begin(), ranges.end()) != ranges.end() ? 1 : 0;
              }
            }
          }
        }
      }
    }
  }
  EXPECT_EQ(pulses, 3 * 4 * 2 * 3 * 45);
  EXPECT_GT(pulses_with_ties, 20);
  EXPECT_GT(pulses_with_two_returns, 100);
}

// Detected range for a nadir beam over the plane z = x tan(alpha), from h above the origin.
double pulse_on_slope(double alpha, double divergence, double fraction) {
  LidarConfig c = ideal(1);
  c.divergence_rad = divergence;
  c.bundle_rays = 2000;
  c.bundle_layout = BundleLayout::kSunflower;
  c.discriminator = Discriminator::kConstantFraction;
  c.constant_fraction = fraction;
  c.return_separation_m = 100.0;
  const double ta = std::tan(alpha);
  const ScanningLidar lidar(
      tracer_for([=](double x, double) { return ta * x; }, -200.0, 200.0, 0.05, 200, 20), c);
  const Eigen::Matrix3d axes = kNadir.toRotationMatrix();
  const PulseRange r = lidar.range_pulse(Vector3d(0.0, 0.0, 500.0), axes);
  EXPECT_TRUE(r.detected);
  return r.range_m;
}

TEST(ScanningLidar, RangeRanksOfEveryInstructionSetAreThePlainCount) {
  // The returns' sort counts each range's rank with the vector kernels' instruction sets where
  // the CPU has them: the same integers and taken-ranks mask as a plain count, on 1 to 64 ranges
  // with ties, NaN, infinities and zeros, padded with +inf as the caller pads them.
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int checked = 0;
  for (int count = 1; count <= 64; ++count) {
    for (int trial = 0; trial < 20; ++trial) {
      const int padded = (count + 7) & ~7;
      const auto n = static_cast<std::size_t>(count);
      const auto np = static_cast<std::size_t>(padded);
      std::vector<double> r(np, std::numeric_limits<double>::infinity());
      for (std::size_t i = 0; i < n; ++i) {
        const double x = u(rng);
        r[i] = trial % 4 == 0 ? std::floor(8.0 * x)  // many ties
               : x < 0.03     ? std::numeric_limits<double>::quiet_NaN()
               : x < 0.06     ? std::numeric_limits<double>::infinity()
               : x < 0.09     ? 0.0
                              : 500.0 + x;
      }
      std::vector<std::uint8_t> want(n);
      std::uint64_t want_placed = 0;
      for (std::size_t i = 0; i < n; ++i) {
        int below = 0;
        for (std::size_t j = 0; j < np; ++j) {
          below += r[j] < r[i] ? 1 : 0;
        }
        want[i] = static_cast<std::uint8_t>(below);
        want_placed |= std::uint64_t{1} << below;
      }
      const auto check = [&](auto ranks, const char* name) {
        std::vector<std::uint8_t> got(np, 0xff);
        EXPECT_EQ(ranks(r.data(), count, padded, got.data()), want_placed) << name << count;
        got.resize(n);  // the entries past count are unspecified
        EXPECT_EQ(got, want) << name << " " << count << " " << trial;
        ++checked;
      };
#if defined(__x86_64__)  // where the kernels are built (CMakeLists.txt)
      if (detail::cpu_has_avx2_fma()) {
        check(detail::range_ranks_avx2, "avx2");
      }
      if (detail::cpu_has_avx512()) {
        check(detail::range_ranks_avx512, "avx512");
      }
#else
      (void)check;
#endif
    }
  }
  if (checked == 0) {
    GTEST_SKIP() << "no AVX2 on this CPU: only the baseline count runs";
  }
}

// The adaptive plane model's rays (plane_model_rays.hpp). By hand first: over the plane z = 0, a
// nadir ray from 500 m meets it at 500 m; the terrain within +-0.2 m of it puts the true range in
// [499.8, 500.2] (the bound's own [t(top), t(low)] = [499.5, 500.5] is wider); cos(incidence) is 1
// on the plane and over a gradient box of +-0.1 lies in [1 / sqrt(1.02), 1] (the numerator is 1
// at every corner for a vertical ray); energies W cos / R^2. Then the AVX-512 build, eight rays a
// vector, against this unit's baseline build of the same loop, bit for bit, on random bundles of
// 1 to 61 rays (every remainder of eight) with rays that do and do not fit.
TEST(ScanningLidar, PlaneModelRaysByHandAndTheVectorBuildGivesTheSameBits) {
  const double w = 2.0;
  const std::vector<double> nadir = {0.0, 0.0, -1.0};
  detail::PlaneModelInput in;
  in.dirs = nadir.data();
  in.link_J_m2 = &w;
  in.count = 1;
  in.plane_offset_m = -500.0;
  in.deviation_m = 0.2;
  in.top_gap_m = -499.5;
  in.low_gap_m = -500.5;
  in.inv_plane_norm = 1.0;
  in.inv_norm_hi = 1.0 / std::sqrt(1.02);
  in.inv_norm_lo = 1.0;
  in.grad_x_lo = -0.1;
  in.grad_x_hi = 0.1;
  in.grad_y_lo = -0.1;
  in.grad_y_hi = 0.1;
  in.max_range_m = 1000.0;
  in.min_range_m = 1e-3;
  std::array<double, 6> v{};
  std::int64_t fits = -1;
  detail::plane_model_rays_body(in, {&v[0], &v[1], &v[2], &v[3], &v[4], &v[5], &fits});
  EXPECT_EQ(fits, 1);
  EXPECT_NEAR(v[0], 500.0, 1e-12);  // t_model
  EXPECT_NEAR(v[2], 499.8, 1e-12);  // lo
  EXPECT_NEAR(v[3], 500.2, 1e-12);  // hi
  EXPECT_NEAR(v[1], w / (500.0 * 500.0), 1e-18);
  EXPECT_NEAR(v[4], w / (499.8 * 499.8), 1e-18);                    // cos 1 at lo
  EXPECT_NEAR(v[5], w / std::sqrt(1.02) / (500.2 * 500.2), 1e-18);  // smallest cos at hi
  in.max_range_m = 500.1;  // hi past the maximum range: the ray does not fit
  detail::plane_model_rays_body(in, {&v[0], &v[1], &v[2], &v[3], &v[4], &v[5], &fits});
  EXPECT_EQ(fits, 0);

#if defined(__x86_64__)  // where the vector builds are (CMakeLists.txt)
  if (!detail::cpu_has_avx512()) {
    GTEST_SKIP() << "no AVX-512 on this CPU: only the baseline loop runs";
  }
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  int fitting = 0;
  int refused = 0;
  for (int trial = 0; trial < 400; ++trial) {
    const std::size_t n = 1 + static_cast<std::size_t>(trial) % 61;
    std::vector<double> dirs(3 * n);
    std::vector<double> weights(n);
    for (std::size_t k = 0; k < n; ++k) {
      // Around a beam 0-60 deg off nadir, some rays grazing or upward (those do not fit).
      Eigen::Vector3d d(0.6 * u(rng), 0.6 * u(rng), -1.0 + (trial % 7 == 0 ? 1.2 : 0.2) * u(rng));
      d.normalize();
      dirs[3 * k] = d.x();
      dirs[3 * k + 1] = d.y();
      dirs[3 * k + 2] = d.z();
      weights[k] = 1.0 + u(rng);
    }
    in.dirs = dirs.data();
    in.link_J_m2 = weights.data();
    in.count = n;
    in.slope_x = 0.5 * u(rng);
    in.slope_y = 0.5 * u(rng);
    in.plane_offset_m = -500.0 + 100.0 * u(rng);
    in.deviation_m = 0.05 * (1.0 + u(rng));
    // The bound's heights: tight around the plane in some trials (rays clamped to or outside
    // them), loose in the others.
    const double spread = trial % 3 == 0 ? 2.0 : 300.0;
    in.top_gap_m = std::min(-1.0, in.plane_offset_m + spread * (1.0 + 0.5 * u(rng)));
    in.low_gap_m = in.plane_offset_m - spread * (1.0 + 0.5 * u(rng));
    in.inv_plane_norm = 1.0 / std::sqrt(1.0 + in.slope_x * in.slope_x + in.slope_y * in.slope_y);
    in.grad_x_lo = in.slope_x - 0.1;
    in.grad_x_hi = in.slope_x + 0.1 * (1.0 + u(rng));
    in.grad_y_lo = in.slope_y - 0.1;
    in.grad_y_hi = in.slope_y + 0.1;
    in.inv_norm_hi = in.inv_plane_norm * 0.9;
    in.inv_norm_lo = in.inv_plane_norm * 1.1;
    in.max_range_m = trial % 5 == 0 ? 450.0 : 1000.0;
    std::vector<double> base(6 * n, -7.0);
    std::vector<double> vec(6 * n, -9.0);
    std::vector<std::int64_t> base_fits(n, -1);
    std::vector<std::int64_t> vec_fits(n, -2);
    const auto out = [n](std::vector<double>& a, std::vector<std::int64_t>& f) {
      double* p = a.data();
      return detail::PlaneModelOutput{p,         p + n,     p + 2 * n, p + 3 * n,
                                      p + 4 * n, p + 5 * n, f.data()};
    };
    detail::plane_model_rays_body(in, out(base, base_fits));
    detail::plane_model_rays_avx512(in, out(vec, vec_fits));
    for (std::size_t i = 0; i < 6 * n; ++i) {
      ASSERT_EQ(std::bit_cast<std::uint64_t>(vec[i]), std::bit_cast<std::uint64_t>(base[i]))
          << "trial " << trial << " array " << i / n << " ray " << i % n << ": " << vec[i]
          << " against " << base[i];
    }
    ASSERT_EQ(vec_fits, base_fits) << "trial " << trial;
    for (const std::int64_t f : base_fits) {
      (f == 1 ? fitting : refused) += 1;
    }
  }
  // Both outcomes were exercised.
  EXPECT_GT(fitting, 1000);
  EXPECT_GT(refused, 1000);
#endif
}

TEST(ScanningLidar, PulseStretchingOnASlopeGrowsWithDivergenceAsGeometryPredicts) {
  // To first order in the ray offset psi_x (along the slope's gradient) a ray's range is
  // h (1 - tan(alpha) psi_x). psi_x is Gaussian with sigma = d / 4 (the 1/e^2 half-angle is d/2),
  // so the range at which a fraction q of the energy has arrived is
  // h (1 + tan(alpha) (d / 4) Phi^-1(q)). Phi^-1(0.2) = -0.841621.
  const double alpha = 30.0 * std::numbers::pi / 180.0;
  const double h = 500.0;
  for (const double d : {1e-3, 2e-3, 4e-3}) {
    const double expected_bias = h * std::tan(alpha) * (d / 4.0) * -0.841621;
    const double bias = pulse_on_slope(alpha, d, 0.2) - h;
    EXPECT_NEAR(bias / expected_bias, 1.0, 0.03) << d;
    // A 50 % constant-fraction discriminator is unbiased to first order.
    EXPECT_NEAR(pulse_on_slope(alpha, d, 0.5) - h, 0.0, 0.02 * std::abs(expected_bias)) << d;
  }
}

TEST(ScanningLidar, IntensityFollowsTheLinkBudgetAndWeakReturnsAreLost) {
  LidarConfig c = ideal(1);
  const double h = 800.0;
  const LinkBudget& l = c.link;
  const double expected = l.pulse_energy_J * l.optics_efficiency * l.atmosphere_transmission *
                          l.atmosphere_transmission * l.reflectance * l.receiver_area_m2 /
                          (std::numbers::pi * h * h);
  const auto src = tracer_for([](double, double) { return 0.0; }, 0.0, 0.0);
  {
    const ScanningLidar lidar(src, c);
    const Scan s = lidar.scan(hover({0.0, 0.0, h}), 0.0, 0);
    ASSERT_TRUE(s.samples[0].flags & kSampleValid);
    EXPECT_NEAR(s.samples[0].intensity_J / expected, 1.0, 1e-9);
  }
  c.link.detection_threshold_J = 1.01 * expected;
  {
    const ScanningLidar lidar(src, c);
    const Scan s = lidar.scan(hover({0.0, 0.0, h}), 0.0, 0);
    EXPECT_TRUE(s.samples[0].flags & kSampleNoReturn);
    EXPECT_EQ(s.samples[0].range_m, 0.0);
  }
  // Beyond the maximum range: no return even though the link would close.
  c = ideal(1);
  c.link.detection_threshold_J = 0.0;
  const ScanningLidar lidar(src, c);
  EXPECT_TRUE(lidar.scan(hover({0.0, 0.0, 2500.0}), 0.0, 0).samples[0].flags & kSampleNoReturn);
}

TEST(ScanningLidar, TableOneLinkReachesTwoKilometresAtNormalIncidence) {
  const auto src = tracer_for([](double, double) { return 0.0; }, 0.0, 0.0);
  LidarConfig c = ideal(1);
  c.max_range_m = 1e5;
  const ScanningLidar lidar(src, c);
  EXPECT_TRUE(lidar.scan(hover({0.0, 0.0, 1900.0}), 0.0, 0).samples[0].flags & kSampleValid);
  EXPECT_TRUE(lidar.scan(hover({0.0, 0.0, 2400.0}), 0.0, 0).samples[0].flags & kSampleNoReturn);
}

TEST(ScanningLidar, BeamOverACliffEdgeGivesFirstAndLastReturns) {
  // A 10 m cliff: x < 0 at 10 m, x >= 0 at 0 m. A wide beam straddling the edge from 100 m.
  LidarConfig c = ideal(1);
  c.divergence_rad = 0.02;
  c.bundle_rays = 61;
  c.link.detection_threshold_J = 0.0;
  const auto src = tracer_for([](double x, double) { return x < -1e-9 ? 10.0 : 0.0; }, 0.0, 10.0);
  const Eigen::Matrix3d axes = kNadir.toRotationMatrix();
  for (const auto sel : {ReturnSelection::kFirst, ReturnSelection::kLast}) {
    c.return_selection = sel;
    const ScanningLidar lidar(src, c);
    const PulseRange r = lidar.range_pulse(Vector3d(0.05, 0.0, 100.0), axes);
    ASSERT_TRUE(r.detected);
    EXPECT_EQ(r.returns, 2);
    EXPECT_NEAR(r.range_m, sel == ReturnSelection::kFirst ? 90.0 : 100.0, 0.01);
  }
}

TEST(ScanningLidar, AdaptiveBundleUsesOneRayOnFlatGroundWithinItsBound) {
  // Near nadir (0.5 deg field): the bundle's ranges to a level plane spread by ~2 mm only. (At
  // 5 deg off nadir they spread by h tan(5 deg) * 1.3 mrad = 4.6 cm: real pulse stretching, so
  // the adaptive mode rightly keeps the bundle there.)
  LidarConfig c = ideal(10);
  c.pattern.fov_rad = 0.5 * std::numbers::pi / 180.0;
  c.bundle_rays = 37;
  c.adaptive_tolerance_m = 0.01;
  const auto flat = tracer_for([](double, double) { return 5.0; }, 5.0, 5.0);
  const auto [s, full] = adaptive_and_full(flat, c, {0.0, 0.0, 400.0});
  for (std::size_t k = 0; k < s.samples.size(); ++k) {
    EXPECT_TRUE(s.samples[k].flags & kSampleAdaptiveSingleRay);
    EXPECT_EQ(s.truth[k].rays_traced, 1);
    EXPECT_LE(std::abs(s.samples[k].range_m - full.samples[k].range_m),
              s.truth[k].adaptive_bound_m + 1e-9);
  }
}

// Gentle undulation with a few sharp steps: some footprints within a few cm of a plane, others not.
double undulation_with_steps(double x, double y) {
  return 0.02 * std::sin(0.5 * x) + 0.01 * std::cos(0.7 * y) +
         (std::fmod(std::abs(x), 7.0) < 0.5 ? 0.4 : 0.0);
}

TEST(ScanningLidar, AdaptiveErrorStaysWithinTheStatedBoundOnRoughGround) {
  LidarConfig c = ideal(30);
  c.bundle_rays = 19;
  c.adaptive_tolerance_m = 0.05;
  const auto rough = tracer_for(undulation_with_steps, -0.1, 0.5);
  const auto [a, f] = adaptive_and_full(rough, c, {0.0, 0.0, 150.0});
  int single = 0;
  for (std::size_t k = 0; k < a.samples.size(); ++k) {
    if (a.samples[k].flags & kSampleAdaptiveSingleRay) {
      ++single;
      EXPECT_LE(std::abs(a.samples[k].range_m - f.samples[k].range_m),
                a.truth[k].adaptive_bound_m + 1e-9);
    } else {
      EXPECT_DOUBLE_EQ(a.samples[k].range_m, f.samples[k].range_m);
    }
  }
  EXPECT_GT(single, 100);
  EXPECT_LT(single, 900);  // the steps need the full bundle
}

TEST(ScanningLidar, AdaptivePulsesTracedTogetherKeepEveryPulseWithinItsBound) {
  // The adaptive mode's groups (range_adaptive_group: every pulse's bound, the axes together,
  // each pulse's plane test, the failed pulses' bundles together) against every pulse on its own
  // and against the full bundle, with Table 1's noise, over ground where some footprints take
  // the plane and others need the bundle. Pulses 0.33 deg apart (10 deg over 30 samples) are
  // too far apart to share a bound: each keeps its own, and the group is bit-identical to the
  // pulses one by one. Pulses 0.1 deg apart (3 deg over 30) take the group's heights with their
  // own boxes (narrow_bound) and the group's bound for every ray: the bundles they trace are
  // the full mode's bit for bit, and the plane model stays within its stated bound of them.
  LidarConfig c;
  c.pattern.samples_per_line = 30;
  c.pattern.lines = 30;
  c.bundle_rays = 19;
  c.adaptive_bundle = true;
  c.adaptive_tolerance_m = 0.05;
  const auto ground = tracer_for(undulation_with_steps, -0.1, 0.5);
  for (const double fov_deg : {10.0, 3.0}) {
    c.pattern.fov_rad = fov_deg * std::numbers::pi / 180.0;
    LidarConfig alone_c = c;
    alone_c.group_pulses = false;
    LidarConfig full_c = c;
    full_c.adaptive_bundle = false;
    const ScanningLidar grouped(ground, c);
    const ScanningLidar alone(ground, alone_c);
    const ScanningLidar full(ground, full_c);
    for (const double off_deg : {0.0, 30.0}) {
      const Eigen::Quaterniond q = Eigen::Quaterniond(Eigen::AngleAxisd(
                                       off_deg * std::numbers::pi / 180.0, Vector3d::UnitY())) *
                                   kNadir;
      const PoseFunction pose = [q](double t) {
        return SensorPose{Vector3d(-60.0 + 2.0 * t, 0.0, 150.0 - 20.0 * t), q};
      };
      SCOPED_TRACE(testing::Message() << "fov " << fov_deg << " deg, off nadir " << off_deg);
      const Scan a = grouped.scan(pose, 0.0, 0);
      const Scan b = alone.scan(pose, 0.0, 0);
      const Scan f = full.scan(pose, 0.0, 0);
      // Cut at multiples of kPulsesPerGroup, the scan is the same scan.
      Scan pieces = grouped.begin_scan(0.0, 0);
      for (std::size_t first = 0; first < 900; first += 128) {
        grouped.scan_pulses(pose, first, std::min<std::size_t>(128, 900 - first), pieces);
      }
      expect_bit_identical(pieces, a);
      if (fov_deg == 10.0) {
        expect_bit_identical(a, b);
      }
      int single_grouped = 0;
      int single_alone = 0;
      ASSERT_EQ(a.samples.size(), f.samples.size());
      for (std::size_t k = 0; k < a.samples.size(); ++k) {
        // The noise is the same draw in every scan (one generator per pulse).
        const double want = f.samples[k].range_m;
        if ((a.samples[k].flags & kSampleAdaptiveSingleRay) != 0) {
          ++single_grouped;
          EXPECT_LE(a.truth[k].adaptive_bound_m, c.adaptive_tolerance_m) << k;
          EXPECT_LE(std::abs(a.truth[k].detected_range_m - f.truth[k].detected_range_m),
                    a.truth[k].adaptive_bound_m + 1e-9)
              << k;
        } else if (fov_deg == 3.0) {
          EXPECT_EQ(a.samples[k].range_m, want) << k;
          EXPECT_EQ(a.samples[k].flags, f.samples[k].flags) << k;
        }
        single_alone += (b.samples[k].flags & kSampleAdaptiveSingleRay) != 0 ? 1 : 0;
      }
      EXPECT_GT(single_grouped, 50);
      EXPECT_LT(single_grouped, 850);
      // The group's heights are looser than a pulse's own: a few plane tests fail that pass
      // alone, never many.
      EXPECT_GE(single_grouped, single_alone * 8 / 10);
      std::printf("fov %.0f deg, off nadir %.0f deg: %d single-ray pulses grouped, %d alone\n",
                  fov_deg, off_deg, single_grouped, single_alone);
    }
  }
}

// A slope of `slope_deg` with 2 mm node jitter, 19-ray bundle from 300 m, 5 deg field: the
// terrain is within a few mm of a plane, so the plane model's ranges carry a bound of about a
// centimetre. Returns the pulses that took the plane (of 144).
int expect_plane_pulses_within_their_bound(double slope_deg) {
  LidarConfig c = ideal(12);
  c.pattern.fov_rad = 5.0 * std::numbers::pi / 180.0;
  c.bundle_rays = 19;
  c.adaptive_tolerance_m = 0.02;
  const double slope = std::tan(slope_deg * std::numbers::pi / 180.0);
  const auto sloped = tracer_for(
      [slope](double x, double y) {
        const auto i = static_cast<long>(std::lround(x / 0.1));
        const auto j = static_cast<long>(std::lround(y / 0.1));
        const double jitter =
            0.002 * std::sin(12.9898 * static_cast<double>(i) + 78.233 * static_cast<double>(j));
        return 50.0 + slope * x + jitter;
      },
      50.0 - 60.0 * slope - 0.01, 50.0 + 60.0 * slope + 0.01);
  const auto [a, f] = adaptive_and_full(sloped, c, {0.0, 0.0, 350.0});
  int single = 0;
  double worst_ratio = 0.0;
  for (std::size_t k = 0; k < a.samples.size(); ++k) {
    EXPECT_TRUE(f.samples[k].flags & kSampleValid) << k;
    EXPECT_TRUE(a.samples[k].flags & kSampleValid) << k;
    EXPECT_FALSE(f.samples[k].flags & kSampleMultipleReturns) << k;
    if (a.samples[k].flags & kSampleAdaptiveSingleRay) {
      ++single;
      EXPECT_EQ(a.truth[k].rays_traced, 1);
      const double err = std::abs(a.samples[k].range_m - f.samples[k].range_m);
      EXPECT_LE(err, a.truth[k].adaptive_bound_m + 1e-9) << k;
      EXPECT_LE(a.truth[k].adaptive_bound_m, c.adaptive_tolerance_m);
      worst_ratio = std::max(worst_ratio, err / (a.truth[k].adaptive_bound_m + 1e-12));
    } else {
      EXPECT_DOUBLE_EQ(a.samples[k].range_m, f.samples[k].range_m);
    }
  }
  EXPECT_LE(worst_ratio, 1.0);
  return single;
}

TEST(ScanningLidar, AdaptiveBundleUsesOneRayOnASlopedPlaneWithinItsBound) {
  // 20 deg: the footprint's height range is ~0.2 m (the old height-range bound kept every ray).
  EXPECT_GT(expect_plane_pulses_within_their_bound(20.0), 130);  // of 144 pulses
  // 60 deg: the footprint's ranges spread over ~1 m, more than one return's 0.75 m, yet no gap
  // between neighbours can reach it (one_return_certain); before that test, none took the plane.
  EXPECT_GT(expect_plane_pulses_within_their_bound(60.0), 130);
}

TEST(ScanningLidar, AdaptiveBundleKeepsTheBundleWhereTheFootprintCanSplitInTwoReturns) {
  // A 2 m step (a ramp one cell wide) under footprints 0.35 m wide, with a 2.5 m tolerance (the
  // terrain is within it of the plane of either side): the ranges of the two sides can be 2 m
  // apart, more than return_separation_m, so the pulses across the step keep their bundle and
  // its two returns.
  LidarConfig c = ideal(20);
  c.pattern.fov_rad = 0.5 * std::numbers::pi / 180.0;
  c.bundle_rays = 19;
  c.adaptive_tolerance_m = 2.5;
  c.return_selection = ReturnSelection::kLast;
  const auto step = tracer_for([](double x, double) { return x < 0.0 ? 0.0 : 2.0; }, 0.0, 2.0);
  const auto [a, f] = adaptive_and_full(step, c, {0.0, 0.0, 200.0});
  int two_returns = 0;
  int single = 0;
  for (std::size_t k = 0; k < a.samples.size(); ++k) {
    single += (a.samples[k].flags & kSampleAdaptiveSingleRay) != 0 ? 1 : 0;
    if ((f.samples[k].flags & kSampleMultipleReturns) == 0) {
      continue;
    }
    ++two_returns;
    EXPECT_EQ(a.samples[k].flags, f.samples[k].flags) << k;
    EXPECT_EQ(a.samples[k].range_m, f.samples[k].range_m) << k;
  }
  EXPECT_GT(two_returns, 20);  // of 400: the footprints across the step
  EXPECT_GT(single, 200);      // the others, on either side, take the plane
}

TEST(ScanningLidar, OneReturnIsCertainOnlyWhereNoChoiceOfRangesSplitsIt) {
  // detail::one_return_certain against every choice of the ranges at their intervals' ends (the
  // widest gap any choice can open is between ends: the ranges below a gap at their lows, those
  // above at their highs): 1 to 8 intervals up to 0.4 m wide over 1.6 m, a 0.75 m separation.
  // Where it says certain, no choice opens a gap of more than the separation; it says so for
  // most spans wider than the separation that no choice can split.
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const double sep = 0.75;
  std::vector<std::pair<double, double>> windows;
  int certain_wide = 0;
  int unsplittable_wide = 0;
  for (int trial = 0; trial < 4000; ++trial) {
    const int n = 1 + trial % 8;
    std::vector<double> lo(static_cast<std::size_t>(n));
    std::vector<double> hi(lo.size());
    for (std::size_t k = 0; k < lo.size(); ++k) {
      const double c = 1.6 * u(rng);
      const double w = 0.4 * u(rng);
      lo[k] = c - 0.5 * w;
      hi[k] = c + 0.5 * w;
    }
    double widest = 0.0;  // over all 2^n choices of ends
    std::vector<double> x(lo.size());
    for (unsigned m = 0; m < (1U << static_cast<unsigned>(n)); ++m) {
      for (std::size_t k = 0; k < lo.size(); ++k) {
        x[k] = (m >> k & 1U) != 0 ? hi[k] : lo[k];
      }
      std::sort(x.begin(), x.end());
      for (std::size_t k = 1; k < x.size(); ++k) {
        widest = std::max(widest, x[k] - x[k - 1]);
      }
    }
    const bool certain = detail::one_return_certain(lo, hi, sep, windows);
    if (certain) {
      EXPECT_LE(widest, sep) << trial;
    }
    const double span =
        *std::max_element(hi.begin(), hi.end()) - *std::min_element(lo.begin(), lo.end());
    if (span > sep && widest <= sep - 1e-6) {
      ++unsplittable_wide;
      certain_wide += certain ? 1 : 0;
    }
  }
  EXPECT_GT(unsplittable_wide, 500);
  EXPECT_GT(certain_wide, unsplittable_wide * 7 / 10);
  std::printf("spans wider than one return that no choice splits: %d, said certain: %d\n",
              unsplittable_wide, certain_wide);
  EXPECT_TRUE(detail::one_return_certain({}, {}, sep, windows));
}

TEST(ScanningLidar, AdaptiveBundleKeepsTheFullBundleOnRocks) {
  // Rocks of 0.3 m in the footprint: no plane is within 2 cm, every pulse near one traces all rays.
  LidarConfig c = ideal(10);
  c.pattern.fov_rad = 2.0 * std::numbers::pi / 180.0;
  c.bundle_rays = 19;
  c.adaptive_bundle = true;
  c.adaptive_tolerance_m = 0.02;
  const auto rocky = tracer_for(
      [](double x, double y) {
        const double cx = std::round(x / 0.8) * 0.8;
        const double cy = std::round(y / 0.8) * 0.8;
        const double r2 = (x - cx) * (x - cx) + (y - cy) * (y - cy);
        return r2 < 0.09 ? std::sqrt(0.09 - r2) : 0.0;
      },
      0.0, 0.31);
  const Scan a = ScanningLidar(rocky, c).scan(hover({0.0, 0.0, 200.0}), 0.0, 0);
  for (std::size_t k = 0; k < a.samples.size(); ++k) {
    EXPECT_FALSE(a.samples[k].flags & kSampleAdaptiveSingleRay) << k;
    EXPECT_EQ(a.truth[k].rays_traced, 19);
  }
}

TEST(ScanningLidar, SameSeedSameScanAndScansDiffer) {
  LidarConfig c;
  c.pattern.samples_per_line = 20;
  c.pattern.lines = 20;
  const auto src =
      tracer_for([](double x, double y) { return 0.1 * std::sin(x) * std::cos(y); }, -0.1, 0.1);
  const ScanningLidar lidar(src, c);
  const Scan a = lidar.scan(hover({0.0, 0.0, 100.0}), 0.0, 7);
  const Scan b = lidar.scan(hover({0.0, 0.0, 100.0}), 0.0, 7);
  const Scan d = lidar.scan(hover({0.0, 0.0, 100.0}), 0.0, 8);
  int differ = 0;
  for (std::size_t k = 0; k < a.samples.size(); ++k) {
    EXPECT_EQ(a.samples[k].range_m, b.samples[k].range_m);
    EXPECT_EQ(a.samples[k].theta_rad, b.samples[k].theta_rad);
    differ += a.samples[k].range_m != d.samples[k].range_m ? 1 : 0;
    EXPECT_NE(a.truth[k].theta_actual_rad, d.truth[k].theta_actual_rad);
  }
  // Two independent N(0, 2 cm) draws quantised to 2 cm share a bin with probability ~0.28, so
  // ~290 of 400 ranges differ (binomial sd ~9).
  EXPECT_GT(differ, 250);
}

TEST(ScanningLidar, SensorUnderTheSurfaceReportsNoReturn) {
  const ScanningLidar lidar(tracer_for([](double, double) { return 10.0; }, 10.0, 10.0), ideal(2));
  const Scan s = lidar.scan(hover({0.0, 0.0, 9.0}), 0.0, 0);
  for (const auto& m : s.samples) {
    EXPECT_TRUE(m.flags & kSampleNoReturn);
    EXPECT_TRUE(m.flags & kSampleSensorBelowSurface);
  }
}

TEST(ScanningLidar, BadConfigAndPoseNameTheField) {
  const auto src = tracer_for([](double, double) { return 0.0; }, 0.0, 0.0);
  LidarConfig c;
  c.bundle_rays = 20;
  try {
    ScanningLidar bad(src, c);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("bundle_rays"), std::string::npos);
  }
  c = LidarConfig{};
  c.range_noise_sigma_m = -1.0;
  EXPECT_THROW(ScanningLidar(src, c), std::invalid_argument);
  c = LidarConfig{};
  c.link.reflectance = 0.0;
  EXPECT_THROW(ScanningLidar(src, c), std::invalid_argument);
  const ScanningLidar ok(src, ideal(2));
  const PoseFunction broken = [](double) {
    return SensorPose{Vector3d(0, 0, 10), Eigen::Quaterniond(2.0, 0.0, 0.0, 0.0)};
  };
  EXPECT_THROW((void)ok.scan(broken, 0.0, 0), std::invalid_argument);
}

}  // namespace
}  // namespace lidar_hil::lidar
