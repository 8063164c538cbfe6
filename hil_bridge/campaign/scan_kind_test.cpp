#include "hil_bridge/campaign/scan_kind.hpp"

#include <numbers>
#include <stdexcept>
#include <string>

#include <gtest/gtest.h>

#include "hil_bridge/campaign/campaign_definition.hpp"

namespace lidar_hil::campaign {
namespace {

using nlohmann::json;

std::string error_of(const json& j) {
  try {
    (void)scan_config_from_json(j);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(ScanKind, ReadsFieldsWithDegreesAtTheEdgeAndKeepsTable1Defaults) {
  const hazard_eval::ScanTrialConfig c = scan_config_from_json(json{{"altitude_m", 300.0},
                                                                    {"resolution", 200},
                                                                    {"variant", "least_squares"},
                                                                    {"field_of_view_deg", 20.0},
                                                                    {"max_incidence_deg", 10.0}});
  EXPECT_DOUBLE_EQ(c.altitude_m, 300.0);
  EXPECT_EQ(c.resolution, 200);
  EXPECT_EQ(c.variant, hazard::PlaneFitVariant::least_squares);
  EXPECT_NEAR(c.field_of_view_rad, 20.0 * std::numbers::pi / 180.0, 1e-15);
  EXPECT_NEAR(c.max_incidence_rad, 10.0 * std::numbers::pi / 180.0, 1e-15);
  const hazard_eval::ScanTrialConfig defaults;
  EXPECT_DOUBLE_EQ(c.range_noise_m, defaults.range_noise_m);
  EXPECT_DOUBLE_EQ(c.rock_density, defaults.rock_density);
  EXPECT_EQ(c.bundle_rays, defaults.bundle_rays);
}

TEST(ScanKind, ErrorsNameTheField) {
  EXPECT_NE(error_of(json{{"altitude", 3}}).find("altitude is not a field"), std::string::npos);
  EXPECT_NE(error_of(json{{"resolution", 1.5}}).find("resolution must be an integer"),
            std::string::npos);
  EXPECT_NE(error_of(json{{"variant", "fancy"}}).find("variant"), std::string::npos);
  const std::string range = error_of(json{{"rock_density", 0.9}});
  EXPECT_NE(range.find("rock_density"), std::string::npos) << range;
  // Through a campaign definition, the grid value is named too.
  try {
    (void)parse_definition(
        json{{"kind", "scan"}, {"runs_per_point", 2}, {"grid", {{"range_noise_m", {0.0, -0.1}}}}});
    FAIL() << "a negative range noise was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("grid.range_noise_m[1] = -0.1"), std::string::npos)
        << e.what();
  }
}

TEST(ScanKind, OutcomeCarriesDetectionOnlyWhereItIsDefined) {
  hazard_eval::ScanTrialResult r;
  r.any_truly_safe = false;
  r.site_found = false;
  json j = scan_outcome_json(r);
  EXPECT_EQ(j["exit"], "ok");
  EXPECT_FALSE(j.contains("safe_site_detection"));  // no truly safe site: undefined
  EXPECT_FALSE(j.contains("selected_truly_safe"));  // no site: not a selection
  EXPECT_FALSE(j["safe_landing_all_scans"].get<bool>());
  r.any_truly_safe = true;
  r.safe_site_detection = 0.75;
  r.site_found = true;
  r.selected_truly_safe = true;
  r.site_truth_slope_rad = std::numbers::pi / 90.0;
  j = scan_outcome_json(r);
  EXPECT_DOUBLE_EQ(j["safe_site_detection"].get<double>(), 0.75);
  EXPECT_TRUE(j["selected_truly_safe"].get<bool>());
  EXPECT_TRUE(j["safe_landing_all_scans"].get<bool>());
  EXPECT_NEAR(j["site_slope_deg"].get<double>(), 2.0, 1e-12);
}

}  // namespace
}  // namespace lidar_hil::campaign
