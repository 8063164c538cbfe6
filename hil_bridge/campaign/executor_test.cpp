#include "hil_bridge/campaign/executor.hpp"

#include <cmath>
#include <numbers>
#include <stdexcept>

#include <gtest/gtest.h>

namespace lidar_hil::campaign {
namespace {

using nlohmann::json;

TEST(Executor, LandingOutcomeCarriesTheJudgementAndTouchdown) {
  bridge::LandingOutcome o;
  o.landed = true;
  o.planned_site_m = bridge::Vec3(250.0, 250.0, 0.0);
  o.touchdown.footpad_centroid_m = bridge::Vec3(253.0, 254.0, -1.0);
  o.touchdown.vertical_speed_mps = 1.2;
  o.touchdown.tilt_rad = std::numbers::pi / 180.0;
  o.judgement.truly_safe = true;
  o.judgement.miss_distance_m = 0.25;
  o.judgement.distance_to_nearest_hazard_m = 3.5;
  o.judgement.site_truth.slope_rad = 2.0 * std::numbers::pi / 180.0;
  o.judgement.site_truth.roughness_m = 0.1;
  o.session.redesignations = 2;
  o.session.scans.resize(3);
  o.propellant_used_kg = 110.0;
  const json j = landing_outcome_json(o);
  EXPECT_EQ(j["exit"], "touchdown");
  EXPECT_TRUE(j["truly_safe"].get<bool>());
  EXPECT_DOUBLE_EQ(j["planned_offset_m"].get<double>(), 5.0);  // 3-4-5
  EXPECT_NEAR(j["slope_deg"].get<double>(), 2.0, 1e-12);
  EXPECT_NEAR(j["tilt_deg"].get<double>(), 1.0, 1e-12);
  EXPECT_EQ(j["scans"], 3);
  EXPECT_EQ(j["redesignations"], 2);
  EXPECT_DOUBLE_EQ(j["nearest_hazard_m"].get<double>(), 3.5);

  o.judgement.truly_safe = false;
  EXPECT_FALSE(landing_outcome_json(o).contains("nearest_hazard_m"));  // 0 means unsafe, not near
  o.session.error = "no ThrustCommand for t = 3.1 s within 5 s";
  o.landed = false;
  const json failed = landing_outcome_json(o);
  EXPECT_EQ(failed["exit"], "session: no ThrustCommand for t = 3.1 s within 5 s");
  EXPECT_FALSE(failed["truly_safe"].get<bool>());
  EXPECT_FALSE(failed.contains("miss_distance_m"));
}

TEST(Executor, AThrowingRunIsAnErrorResultNotAnException) {
  const CampaignDefinition d = parse_definition(
      json{{"kind", "landing"}, {"runs_per_point", 1}, {"grid", {{"scene.rock_density", {0.1}}}}});
  const json line = execute_run(
      d, [](const RunSpec&) -> json { throw std::runtime_error("boom"); }, RunSpec{0, 0, 17});
  EXPECT_EQ(line["type"], "run");
  EXPECT_EQ(line["seed"], 17);
  EXPECT_EQ(line["outcome"]["exit"], "error: boom");
  EXPECT_FALSE(line["outcome"]["truly_safe"].get<bool>());
  EXPECT_GE(line["wall_s"].get<double>(), 0.0);
}

}  // namespace
}  // namespace lidar_hil::campaign
