// run_scan_trial: one Fig. 11 trial on the real lidar model, against the terrain's truth.

#include "hil_bridge/hazard_eval/scan_trial.hpp"

#include <cmath>
#include <stdexcept>
#include <string>
#include <thread>

#include <gtest/gtest.h>

namespace lidar_hil::hazard_eval {
namespace {

using hazard::PlaneFitVariant;

// A small, fast trial: 40 x 40 samples from 200 m (cells of 0.44 m, l = 6).
ScanTrialConfig small_trial() {
  ScanTrialConfig c;
  c.resolution = 40;
  c.altitude_m = 200.0;
  c.seed = 3;
  c.variant = PlaneFitVariant::per_cell_robust;
  return c;
}

void expect_same(const ScanTrialResult& a, const ScanTrialResult& b) {
  EXPECT_EQ(a.safe_site_detection, b.safe_site_detection);
  EXPECT_EQ(a.any_truly_safe, b.any_truly_safe);
  EXPECT_EQ(a.site_found, b.site_found);
  EXPECT_EQ(a.selected_truly_safe, b.selected_truly_safe);
  EXPECT_EQ(a.truth_sites, b.truth_sites);
  EXPECT_EQ(a.truly_safe, b.truly_safe);
  EXPECT_EQ(a.marked_safe, b.marked_safe);
  EXPECT_EQ(a.detected_safe, b.detected_safe);
  EXPECT_EQ(a.false_safe, b.false_safe);
  EXPECT_EQ(a.samples_valid, b.samples_valid);
  EXPECT_EQ(a.cell_size_m, b.cell_size_m);
  EXPECT_EQ(a.site_m, b.site_m);
}

TEST(ScanTrial, BadFieldsAreNamed) {
  const auto expect_names = [](ScanTrialConfig c, const std::string& field) {
    try {
      (void)run_scan_trial(c);
      ADD_FAILURE() << field << " was accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  ScanTrialConfig c = small_trial();
  c.altitude_m = 5.0;
  expect_names(c, "altitude_m");
  c = small_trial();
  c.resolution = 2;
  expect_names(c, "resolution");
  c = small_trial();
  c.range_noise_m = -0.1;
  expect_names(c, "range_noise_m");
  c = small_trial();
  c.rock_density = 0.8;
  expect_names(c, "rock_density");
  c = small_trial();
  c.range_resolution_m = 0.0;  // the wire needs a range LSB
  expect_names(c, "range_resolution_m");
  c = small_trial();
  c.variant = static_cast<PlaneFitVariant>(7);
  expect_names(c, "variant");
  c = small_trial();
  c.bundle_rays = 0;
  expect_names(c, "bundle_rays");
}

TEST(ScanTrial, CountsAreConsistentAndTheMapFollowsEquationOne) {
  const ScanTrialConfig c = small_trial();
  const ScanTrialResult r = run_scan_trial(c);
  ASSERT_EQ(r.status, hazard::ScanStatus::ok);
  EXPECT_EQ(r.samples, 40 * 40);
  EXPECT_EQ(r.samples_valid, 40 * 40);  // every pulse of a nadir scan returns
  // Eq. (1): s = 2 R tan(f / 2) / n with R the mean range, here the altitude to within the
  // terrain's relief under the footprint and the 10 m descent (a few percent).
  const double s_expected = 2.0 * c.altitude_m * std::tan(0.5 * c.field_of_view_rad) / 40.0;
  EXPECT_NEAR(r.cell_size_m, s_expected, 0.05 * s_expected);
  EXPECT_EQ(r.footprint_cells, static_cast<int>(std::ceil(2.5 / r.cell_size_m)));
  EXPECT_GT(r.truth_sites, 100);
  EXPECT_LE(r.truly_safe, r.truth_sites);
  EXPECT_EQ(r.detected_safe + r.false_safe, r.marked_safe);
  EXPECT_LE(r.detected_safe, r.truly_safe);
  ASSERT_GT(r.truly_safe, 0);
  EXPECT_TRUE(r.any_truly_safe);
  EXPECT_DOUBLE_EQ(r.safe_site_detection, static_cast<double>(r.detected_safe) / r.truly_safe);
  EXPECT_GT(r.detection_time_ms, 0.0);
  if (r.site_found) {
    // The site is inside the scanned footprint (half-width a tan 5 deg = 17.5 m).
    EXPECT_LT(std::abs(r.site_m.x() - 250.0), 100.0 + 18.0);
    EXPECT_LT(std::abs(r.site_m.y() - 250.0), 100.0 + 18.0);
  }
}

TEST(ScanTrial, SameConfigSameResultOnAnyThread) {
  const ScanTrialConfig c = small_trial();
  const ScanTrialResult first = run_scan_trial(c);
  ScanTrialResult a;
  ScanTrialResult b;
  std::thread ta([&] { a = run_scan_trial(c); });
  std::thread tb([&] { b = run_scan_trial(c); });
  ta.join();
  tb.join();
  expect_same(first, a);
  expect_same(first, b);
  // A different seed is a different terrain.
  ScanTrialConfig other = c;
  other.seed = 4;
  const ScanTrialResult r4 = run_scan_trial(other);
  EXPECT_NE(r4.site_m, first.site_m);
}

TEST(ScanTrial, VariantsSeeTheSameScanAndTruth) {
  const ScanTrialConfig c = small_trial();
  const PlaneFitVariant variants[] = {PlaneFitVariant::paper_coarse_grid,
                                      PlaneFitVariant::per_cell_robust,
                                      PlaneFitVariant::least_squares};
  const auto all = run_scan_trial_variants(c, variants);
  ASSERT_EQ(all.size(), 3U);
  for (std::size_t i = 0; i < 3; ++i) {
    EXPECT_EQ(all[i].truth_sites, all[0].truth_sites);
    EXPECT_EQ(all[i].truly_safe, all[0].truly_safe);
    ScanTrialConfig one = c;
    one.variant = variants[i];
    expect_same(all[i], run_scan_trial(one));
  }
}

TEST(ScanTrial, HeavyRangeNoiseLosesSafeSites) {
  // The paper's trend: as detector noise grows, false hazards appear. At sigma_rho = 0.4 m
  // (0.8 R_max) the roughness of most cells exceeds what 2 cm noise gives, so fewer truly safe
  // sites are marked safe on the same terrain.
  ScanTrialConfig c = small_trial();
  const ScanTrialResult quiet = run_scan_trial(c);
  c.range_noise_m = 0.4;
  const ScanTrialResult noisy = run_scan_trial(c);
  ASSERT_GT(quiet.truly_safe, 0);
  // Same terrain; the map's centre (median of the points) moves by noise, so the sites shift.
  EXPECT_NEAR(noisy.truly_safe, quiet.truly_safe, 0.05 * quiet.truly_safe);
  EXPECT_LT(noisy.safe_site_detection, quiet.safe_site_detection - 0.1)
      << quiet.safe_site_detection << " " << noisy.safe_site_detection;
}

}  // namespace
}  // namespace lidar_hil::hazard_eval
