#include "hil_bridge/campaign/campaign_definition.hpp"

#include <set>
#include <stdexcept>
#include <string>

#include <gtest/gtest.h>

namespace lidar_hil::campaign {
namespace {

using nlohmann::json;

json table2_like() {
  return json::parse(R"({
    "name": "t", "kind": "landing", "runs_per_point": 4, "base_seed": 99,
    "base": {"vehicle": {"altitude_m": 500}},
    "grid": {"scene.rock_density": [0.1, 0.2, 0.3],
             "fsw.hazard_variant": ["paper_coarse_grid", "least_squares"]}
  })");
}

std::string error_of(const json& j) {
  try {
    (void)parse_definition(j);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(CampaignDefinition, GridIsTheCartesianProductFirstFieldOutermost) {
  const CampaignDefinition d = parse_definition(table2_like());
  ASSERT_EQ(d.points().size(), 6u);
  EXPECT_EQ(d.total_runs(), 24u);
  // Fields alphabetical: fsw.hazard_variant outermost, scene.rock_density fastest.
  EXPECT_EQ(d.points()[0].label(), "fsw.hazard_variant=paper_coarse_grid scene.rock_density=0.1");
  EXPECT_EQ(d.points()[2].label(), "fsw.hazard_variant=paper_coarse_grid scene.rock_density=0.3");
  EXPECT_EQ(d.points()[3].label(), "fsw.hazard_variant=least_squares scene.rock_density=0.1");
  EXPECT_EQ(d.points()[5].params()["scene.rock_density"].get<double>(), 0.3);
  for (std::size_t i = 0; i < d.points().size(); ++i) EXPECT_EQ(d.points()[i].index, i);
}

TEST(CampaignDefinition, SeveralGridsFollowOneAnother) {
  json j = table2_like();
  j.erase("grid");
  j["grids"] = json::parse(R"([{"vehicle.altitude_m": [100, 200]},
                               {"lidar.resolution": [50, 100, 200]}])");
  const CampaignDefinition d = parse_definition(j);
  ASSERT_EQ(d.points().size(), 5u);
  EXPECT_EQ(d.points()[1].label(), "vehicle.altitude_m=200");
  EXPECT_EQ(d.points()[1].grid, 0u);
  EXPECT_EQ(d.points()[2].label(), "lidar.resolution=50");
  EXPECT_EQ(d.points()[4].grid, 1u);
}

TEST(CampaignDefinition, PointConfigurationIsBasePlusPointPlusSeed) {
  const CampaignDefinition d = parse_definition(table2_like());
  const bridge::LandingConfig c = landing_config_for(d, d.points()[4], 12345);
  EXPECT_EQ(c.fsw.hazard_variant, bridge::HazardVariant::least_squares);
  EXPECT_DOUBLE_EQ(c.scene.rock_density, 0.2);
  EXPECT_DOUBLE_EQ(c.vehicle.altitude_m, 500.0);
  EXPECT_EQ(c.scene.seed, 12345u);
  EXPECT_FALSE(c.images);
  EXPECT_FALSE(c.progress);
  // Fields the base leaves alone keep Table 1 defaults.
  EXPECT_EQ(c.lidar.resolution, 100);
  EXPECT_DOUBLE_EQ(c.lidar.range_noise_m, 0.02);
}

TEST(CampaignDefinition, SeedsDependOnBaseSeedPointAndRunOnly) {
  const CampaignDefinition d = parse_definition(table2_like());
  std::set<std::uint64_t> seeds;
  for (std::size_t p = 0; p < d.points().size(); ++p) {
    for (std::uint64_t r = 0; r < d.runs_per_point; ++r) seeds.insert(run_seed(d, p, r));
  }
  EXPECT_EQ(seeds.size(), d.total_runs());  // all distinct
  // The same definition read again (another process, another rank) gives the same seeds.
  const CampaignDefinition again = parse_definition(table2_like());
  EXPECT_EQ(run_seed(again, 3, 2), run_seed(d, 3, 2));
  // More runs per point do not change the seeds of the first ones.
  json more = table2_like();
  more["runs_per_point"] = 1000;
  EXPECT_EQ(run_seed(parse_definition(more), 3, 2), run_seed(d, 3, 2));
  // Another base seed changes them.
  json other = table2_like();
  other["base_seed"] = 100;
  EXPECT_NE(run_seed(parse_definition(other), 3, 2), run_seed(d, 3, 2));
  // Common random numbers: run r has one seed at every point.
  json crn = table2_like();
  crn["common_random_numbers"] = true;
  const CampaignDefinition c = parse_definition(crn);
  EXPECT_EQ(run_seed(c, 0, 7), run_seed(c, 5, 7));
  EXPECT_NE(run_seed(c, 0, 7), run_seed(c, 0, 8));
}

TEST(CampaignDefinition, Mix64IsSplitMix64) {
  // SplitMix64 from state 0: the first output is 0xe220a8397b1dcdaf (reference implementation,
  // Vigna's splitmix64.c: state += golden gamma, then the two xor-multiply rounds).
  EXPECT_EQ(mix64(0), 0xe220a8397b1dcdafULL);
}

TEST(CampaignDefinition, HashCoversWhatDecidesResultsButNotRunsOrNames) {
  const CampaignDefinition d = parse_definition(table2_like());
  json renamed = table2_like();
  renamed["name"] = "other";
  renamed["runs_per_point"] = 1000;
  renamed["description"] = "text";
  EXPECT_EQ(definition_hash(parse_definition(renamed)), definition_hash(d));
  json changed = table2_like();
  changed["base"]["vehicle"]["altitude_m"] = 400;
  EXPECT_NE(definition_hash(parse_definition(changed)), definition_hash(d));
  json grid = table2_like();
  grid["grid"]["scene.rock_density"].push_back(0.25);
  EXPECT_NE(definition_hash(parse_definition(grid)), definition_hash(d));
  EXPECT_EQ(definition_hash(d).size(), 16u);
  // to_json is itself a definition with the same hash.
  EXPECT_EQ(definition_hash(parse_definition(to_json(d))), definition_hash(d));
}

TEST(CampaignDefinition, ErrorsNameTheField) {
  json j = table2_like();
  j["grid"]["scene.rock_density"][1] = 0.7;
  EXPECT_NE(error_of(j).find("grid.scene.rock_density[1] = 0.7"), std::string::npos) << error_of(j);
  EXPECT_NE(error_of(j).find("outside [0, 0.5]"), std::string::npos) << error_of(j);

  j = table2_like();
  j["grid"]["lidar.no_such_field"] = {1};
  EXPECT_NE(error_of(j).find("lidar.no_such_field"), std::string::npos) << error_of(j);

  j = table2_like();
  j["runs_per_point"] = 0;
  EXPECT_NE(error_of(j).find("runs_per_point = 0 is outside"), std::string::npos) << error_of(j);

  j = table2_like();
  j["kind"] = "flight";
  EXPECT_NE(error_of(j).find("kind = \"flight\" is not one of landing, scan"), std::string::npos);

  j = table2_like();
  j["base"]["vehicle"]["altitude_m"] = 10;
  EXPECT_NE(error_of(j).find("base"), std::string::npos);
  EXPECT_NE(error_of(j).find("vehicle.altitude_m"), std::string::npos) << error_of(j);

  j = table2_like();
  j["grid"]["scene.rock_density"] = json::array();
  EXPECT_NE(error_of(j).find("non-empty list"), std::string::npos);

  j = table2_like();
  j["runs"] = 3;
  EXPECT_NE(error_of(j).find("runs is not a campaign field"), std::string::npos) << error_of(j);

  j = table2_like();
  j.erase("grid");
  EXPECT_NE(error_of(j).find("grid is missing"), std::string::npos);

  j = table2_like();
  j["grid"]["fsw.hazard_variant"][0] = "fancy";
  EXPECT_NE(error_of(j).find("fsw.hazard_variant"), std::string::npos);
}

TEST(CampaignDefinition, PointSelectors) {
  const CampaignDefinition d = parse_definition(table2_like());
  EXPECT_TRUE(point_matches(d.points()[1], json{{"scene.rock_density", 0.2}}));
  EXPECT_TRUE(point_matches(d.points()[1], json{{"scene.rock_density", 0.2 + 1e-15}}));
  EXPECT_FALSE(point_matches(d.points()[1], json{{"scene.rock_density", 0.3}}));
  EXPECT_FALSE(point_matches(
      d.points()[1], json{{"scene.rock_density", 0.2}, {"fsw.hazard_variant", "least_squares"}}));
  EXPECT_TRUE(point_matches(
      d.points()[4], json{{"scene.rock_density", 0.2}, {"fsw.hazard_variant", "least_squares"}}));
  EXPECT_FALSE(
      point_matches(d.points()[1], json{{"vehicle.altitude_m", 500}}));  // not a grid field
}

}  // namespace
}  // namespace lidar_hil::campaign
