// Hazard detection on real emulated scans (emulator terrain + the emulator's ray tracer + the
// Table 1 sensor errors), compared with the terrain's ground truth (terrain::TruthEvaluator).

#include <cmath>
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "emulator/terrain/function_height_source.hpp"
#include "fsw_under_test/hazard/hazard_detector.hpp"
#include "hil_bridge/hazard_eval/emulated_scan.hpp"
#include "hil_bridge/hazard_eval/hazard_render.hpp"
#include "hil_bridge/hazard_eval/scan_trial.hpp"
#include "hil_bridge/hazard_eval/scene_setup.hpp"
#include "imaging/image.hpp"

namespace lidar_hil {
namespace {

using hazard::PlaneFitVariant;

const PlaneFitVariant kVariants[] = {PlaneFitVariant::paper_coarse_grid,
                                     PlaneFitVariant::per_cell_robust,
                                     PlaneFitVariant::least_squares};

struct ScanRun {
  hazard::HazardDetector detector;
  hazard::HazardResult result;
  hazard::ScanStatus status = hazard::ScanStatus::not_initialised;
};

// A Table 1 scan (100 x 100, 500 m unless given) of the scene from above (x0, y0).
void scan(const hazard_eval::Scene& scene, double x0, double y0, PlaneFitVariant variant,
          ScanRun& out, double altitude_m = 500.0, int samples = 100) {
  const double ground = scene.tracer->height_at(x0, y0);
  const hazard::SensorPose start = hazard_eval::nadir_pose(0.0, {x0, y0, ground + altitude_m});
  hazard::SensorPose end = start;
  end.time_s = 1.0;
  end.position_m.z() -= 20.0;
  hazard_eval::ScanSpec spec;
  spec.samples_across = samples;
  const auto samples_ = hazard_eval::emulate_scan(*scene.tracer, start, end, spec);
  hazard::PoseHistory poses(2);
  ASSERT_EQ(poses.append(start), hazard::PoseStatus::ok);
  ASSERT_EQ(poses.append(end), hazard::PoseStatus::ok);
  hazard::HazardConfig config;
  config.samples_across = samples;
  config.grid_cells = samples + samples / 10;
  config.max_samples = samples * samples;
  config.variant = variant;
  ASSERT_TRUE(out.detector.initialise(config).ok());
  const hazard::SiteXY previous{x0, y0};
  out.status = out.detector.process_scan(samples_, poses, &previous, out.result);
}

TEST(HazardVsTruth, NominalScansOfMarsTerrainSelectTrulySafeSites) {
  for (const std::uint64_t seed : {11U, 12U, 13U}) {
    const hazard_eval::Scene scene = hazard_eval::make_scene("emulator", seed, 0.1);
    for (const PlaneFitVariant v : kVariants) {
      ScanRun run;
      scan(scene, scene.centre_x_m, scene.centre_y_m, v, run);
      ASSERT_EQ(run.status, hazard::ScanStatus::ok);
      EXPECT_EQ(run.result.samples_used, 10000);
      ASSERT_TRUE(run.result.any_safe) << seed << " " << hazard::to_string(v);
      const terrain::SiteTruth truth =
          scene.truth->at(run.result.site_m.x(), run.result.site_m.y());
      EXPECT_TRUE(truth.safe) << "seed " << seed << " " << hazard::to_string(v) << ": slope "
                              << truth.slope_rad * 180 / M_PI << " deg, roughness "
                              << truth.roughness_m << " m";
      // The site lies on the ground the truth sees (the map's height there, to 0.3 m).
      EXPECT_NEAR(run.result.site_m.z(), truth.plane_height_m, 0.3);
    }
  }
}

TEST(HazardVsTruth, CellsMarkedSafeAreTrulySafe) {
  // Cell by cell against the truth safe map: with a keep-out of L around every hazard the
  // detector is conservative, so cells it marks safe must almost all be truly safe (footprint
  // L x L), while it still finds a useful share of the truly safe ground.
  const hazard_eval::Scene scene = hazard_eval::make_scene("emulator", 21, 0.1);
  for (const PlaneFitVariant v : kVariants) {
    ScanRun run;
    scan(scene, scene.centre_x_m + 40.0, scene.centre_y_m - 30.0, v, run);
    ASSERT_EQ(run.status, hazard::ScanStatus::ok);
    const hazard::ElevationMap& map = run.detector.elevation();
    long truly_safe = 0;
    long found = 0;
    long marked = 0;
    long wrong = 0;
    for (int r = 0; r < map.size(); r += 2) {
      for (int c = 0; c < map.size(); c += 2) {
        if (!map.known(r, c)) {
          continue;
        }
        const terrain::SiteTruth t = scene.truth->at(map.centre_x_m() + map.local_x_m(c),
                                                     map.centre_y_m() + map.local_y_m(r));
        const bool safe = run.detector.selector().safe_map().at(r, c) == hazard::SafeClass::safe;
        truly_safe += t.safe ? 1 : 0;
        found += (t.safe && safe) ? 1 : 0;
        marked += safe ? 1 : 0;
        wrong += (safe && !t.safe) ? 1 : 0;
      }
    }
    ASSERT_GT(truly_safe, 500);
    ASSERT_GT(marked, 200);
    EXPECT_LT(static_cast<double>(wrong) / static_cast<double>(marked), 0.08)
        << hazard::to_string(v);
    EXPECT_GT(static_cast<double>(found) / static_cast<double>(truly_safe), 0.3)
        << hazard::to_string(v);
  }
}

TEST(HazardVsTruth, RealLidarModelScansAtTheNominalPointSelectTrulySafeSites) {
  // The Fig. 11 trial (hazard_eval::run_scan_trial): the emulator's ScanningLidar with the
  // Table 1 beam divergence as a 19-ray bundle, pointing and range noise and quantisation, its
  // samples decoded as the target receives them. Over six terrains every variant selects a
  // truly safe site, marks few truly unsafe cells safe (the keep-out of L makes it
  // conservative), and still finds a useful share of the truly safe ground.
  const PlaneFitVariant variants[] = {PlaneFitVariant::paper_coarse_grid,
                                      PlaneFitVariant::per_cell_robust,
                                      PlaneFitVariant::least_squares};
  for (std::uint64_t seed = 31; seed <= 36; ++seed) {
    hazard_eval::ScanTrialConfig config;
    config.seed = seed;
    const auto results = hazard_eval::run_scan_trial_variants(config, variants);
    for (std::size_t i = 0; i < results.size(); ++i) {
      const hazard_eval::ScanTrialResult& r = results[i];
      const char* name = hazard::to_string(variants[i]).data();
      ASSERT_EQ(r.status, hazard::ScanStatus::ok) << seed << " " << name;
      EXPECT_EQ(r.samples_valid, 10000) << seed << " " << name;
      ASSERT_TRUE(r.any_truly_safe) << seed;
      ASSERT_TRUE(r.site_found) << seed << " " << name;
      EXPECT_TRUE(r.selected_truly_safe)
          << "seed " << seed << " " << name << ": slope " << r.site_truth_slope_rad * 180 / M_PI
          << " deg, roughness " << r.site_truth_roughness_m << " m";
      ASSERT_GT(r.marked_safe, 100) << seed << " " << name;
      EXPECT_LT(static_cast<double>(r.false_safe) / r.marked_safe, 0.1) << seed << " " << name;
      EXPECT_GT(r.safe_site_detection, 0.3) << seed << " " << name;
    }
  }
}

TEST(HazardVsTruth, AnalyticRockIsSeenThroughTheRealTracer) {
  // Flat ground at 2 m with one 1.2 m-high spherical cap (radius 1.5 m) at (100, 100), scanned
  // from 150 m: the truth is unsafe within about L / 2 + 1.5 m of the rock; the detector must
  // mark every cell within L / 2 of the rock's rim not safe, and select a truly safe site.
  const auto source = std::make_shared<terrain::FunctionHeightSource>(
      [](double x, double y) {
        const double d2 = (x - 100.0) * (x - 100.0) + (y - 100.0) * (y - 100.0);
        const double big_r = (1.5 * 1.5 + 1.2 * 1.2) / (2.0 * 1.2);  // sphere through rim and top
        return 2.0 + (d2 < 1.5 * 1.5 ? std::sqrt(big_r * big_r - d2) - (big_r - 1.2) : 0.0);
      },
      0.05, 256, terrain::TileIndex{0, 0}, terrain::TileIndex{15, 15}, 0.0, 5.0);
  hazard_eval::Scene scene;
  scene.source = source;
  scene.tracer = std::make_unique<lidar::HeightfieldTracer>(source);
  scene.truth = std::make_unique<terrain::TruthEvaluator>(*source, terrain::TruthLimits{});
  for (const PlaneFitVariant v : kVariants) {
    ScanRun run;
    scan(scene, 101.0, 99.0, v, run, 150.0, 100);
    ASSERT_EQ(run.status, hazard::ScanStatus::ok);
    const hazard::ElevationMap& map = run.detector.elevation();
    int near = 0;
    for (int r = 0; r < map.size(); ++r) {
      for (int c = 0; c < map.size(); ++c) {
        const double x = map.centre_x_m() + map.local_x_m(c);
        const double y = map.centre_y_m() + map.local_y_m(r);
        if (std::hypot(x - 100.0, y - 100.0) < 1.5 + 1.25) {
          ++near;
          EXPECT_NE(run.detector.selector().safe_map().at(r, c), hazard::SafeClass::safe)
              << hazard::to_string(v) << " at " << x << ", " << y;
        }
      }
    }
    EXPECT_GT(near, 30);
    ASSERT_TRUE(run.result.any_safe);
    EXPECT_TRUE(scene.truth->at(run.result.site_m.x(), run.result.site_m.y()).safe);
    EXPECT_GT(std::hypot(run.result.site_m.x() - 100.0, run.result.site_m.y() - 100.0), 1.5 + 1.25);
  }
}

TEST(HazardVsTruth, PicturesOfARealScanAreWritten) {
  const hazard_eval::Scene scene = hazard_eval::make_scene("emulator", 5, 0.15);
  ScanRun run;
  scan(scene, scene.centre_x_m, scene.centre_y_m, PlaneFitVariant::per_cell_robust, run);
  ASSERT_EQ(run.status, hazard::ScanStatus::ok);
  const std::string dir =
      (std::filesystem::temp_directory_path() / "lidar_hil_hazard_truth_test").string();
  std::filesystem::create_directories(dir);
  const auto maps = hazard_eval::render_maps(run.detector, run.result,
                                             hazard::SiteXY{scene.centre_x_m, scene.centre_y_m}, 4);
  const auto paths = hazard_eval::write_maps(maps, dir, "seed5");
  ASSERT_EQ(paths.size(), 7U);
  const imaging::Image safe = imaging::read_png(paths[5]);
  EXPECT_EQ(safe.width(), 4 * 110);
  EXPECT_EQ(safe.height(), 4 * 110);
  // All four safe-map classes appear: hazards, buffers, safe ground, and the unknown ring.
  bool grey[3] = {false, false, false};
  bool white = false;
  for (const imaging::Rgb& p : safe.pixels()) {
    grey[0] = grey[0] || p == hazard_eval::kHazardGrey;
    grey[1] = grey[1] || p == hazard_eval::kBufferGrey;
    grey[2] = grey[2] || p == hazard_eval::kSafeGrey;
    white = white || p == imaging::kWhite;
  }
  EXPECT_TRUE(grey[0] && grey[1] && grey[2] && white);
  EXPECT_THROW(hazard_eval::write_maps(maps, "/nonexistent/dir", "x"), std::runtime_error);
}

}  // namespace
}  // namespace lidar_hil
