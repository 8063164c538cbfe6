#include "hil_bridge/campaign/summary.hpp"

#include <cmath>
#include <string>

#include <gtest/gtest.h>

namespace lidar_hil::campaign {
namespace {

using nlohmann::json;

// 10 runs at k = 0.2 (7 safe, one error), 4 at k = 0.1 (all safe); two fork sessions.
ResultsContent results() {
  const CampaignDefinition d = parse_definition(json::parse(R"({
    "name": "t2", "kind": "landing", "runs_per_point": 10,
    "grid": {"scene.rock_density": [0.1, 0.2]},
    "reference": [{"point": {"scene.rock_density": 0.2}, "outcome": "truly_safe",
                   "value": 0.93, "source": "paper Table 2"}]})"));
  ResultsContent c;
  c.header = make_header(d);
  for (std::uint64_t r = 0; r < 10; ++r) {
    json o = {{"exit", r == 9 ? "error: worker killed by signal 9 (Killed)" : "touchdown"},
              {"truly_safe", r < 7},
              {"landed", r < 9}};
    if (r < 9) o["miss_distance_m"] = static_cast<double>(r);  // 0..8
    c.runs[{1, r}] = {{"type", "run"}, {"point", 1},
                      {"run", r},      {"params", {{"scene.rock_density", 0.2}}},
                      {"wall_s", 2.0}, {"outcome", o}};
  }
  for (std::uint64_t r = 0; r < 4; ++r) {
    c.runs[{0, r}] = {{"type", "run"},
                      {"point", 0},
                      {"run", r},
                      {"params", {{"scene.rock_density", 0.1}}},
                      {"wall_s", 1.0},
                      {"outcome", {{"exit", "touchdown"}, {"truly_safe", true}, {"landed", true}}}};
  }
  c.sessions.push_back(
      {{"type", "session"}, {"runner", "fork"}, {"jobs", 2}, {"runs", 10}, {"wall_s", 12.0}});
  c.sessions.push_back(
      {{"type", "session"}, {"runner", "fork"}, {"jobs", 2}, {"runs", 4}, {"wall_s", 2.0}});
  c.sessions.push_back(
      {{"type", "session"}, {"runner", "mpi"}, {"jobs", 2}, {"runs", 0}, {"wall_s", 1.0}});
  return c;
}

TEST(Summary, ProportionsWithBothIntervalsOverEveryRunOfAPoint) {
  const CampaignSummary s = summarize(results());
  EXPECT_EQ(s.name, "t2");
  ASSERT_EQ(s.points.size(), 2u);
  const PointSummary& p = s.points[1];
  EXPECT_EQ(p.label, "scene.rock_density=0.2");
  EXPECT_EQ(p.runs, 10u);
  EXPECT_EQ(p.errors, 1u);
  const ProportionStats& safe = p.proportions.at("truly_safe");
  EXPECT_EQ(safe.successes, 7u);
  EXPECT_EQ(safe.n, 10u);
  EXPECT_DOUBLE_EQ(safe.p, 0.7);
  EXPECT_DOUBLE_EQ(safe.wilson.lo, wilson_interval(7, 10).lo);
  EXPECT_DOUBLE_EQ(safe.clopper_pearson.hi, clopper_pearson_interval(7, 10).hi);
  EXPECT_EQ(p.proportions.at("landed").successes, 9u);
  EXPECT_EQ(p.exits.at("touchdown"), 9u);
  EXPECT_EQ(p.exits.at("error: worker killed by signal 9 (Killed)"), 1u);
  ASSERT_EQ(p.references.size(), 1u);
  EXPECT_DOUBLE_EQ(p.references[0].value, 0.93);
  EXPECT_TRUE(s.points[0].references.empty());
}

TEST(Summary, ValuesOverTheRunsThatHaveThem) {
  const CampaignSummary s = summarize(results());
  const ValueStats& miss = s.points[1].values.at("miss_distance_m");
  EXPECT_EQ(miss.n, 9u);
  EXPECT_DOUBLE_EQ(miss.mean, 4.0);
  EXPECT_DOUBLE_EQ(miss.p50, 4.0);
  EXPECT_DOUBLE_EQ(miss.p95, 7.6);  // h = 8 * 0.95 = 7.6
  EXPECT_DOUBLE_EQ(miss.min, 0.0);
  EXPECT_DOUBLE_EQ(miss.max, 8.0);
}

// A fraction's mean keeps its t interval inside [0, 1] (two runs, 0 and 1: t 12.7 x 0.5 wide).
TEST(Summary, AFractionsIntervalStaysInZeroToOne) {
  ResultsContent c = results();
  c.runs[{0, 0}]["outcome"]["safe_site_detection"] = 0.0;
  c.runs[{0, 1}]["outcome"]["safe_site_detection"] = 1.0;
  const CampaignSummary s = summarize(c);
  const ValueStats& det = s.points[0].values.at("safe_site_detection");
  EXPECT_DOUBLE_EQ(det.mean, 0.5);
  EXPECT_EQ(det.mean_ci.lo, 0.0);
  EXPECT_EQ(det.mean_ci.hi, 1.0);
  EXPECT_LT(mean_t_interval({0.0, 1.0}).lo, -1.0);  // what it was
}

TEST(Summary, WallTimePer1000RunsFromSessionsAndFromRuns) {
  const CampaignSummary s = summarize(results());
  ASSERT_EQ(s.throughput.size(), 1u);  // the empty mpi session is left out
  EXPECT_EQ(s.throughput[0].runner, "fork");
  EXPECT_EQ(s.throughput[0].jobs, 2);
  EXPECT_EQ(s.throughput[0].runs, 14u);
  EXPECT_DOUBLE_EQ(s.throughput[0].wall_per_1000_s, 1000.0 * 14.0 / 14.0);
  EXPECT_DOUBLE_EQ(s.serial_wall_per_1000_s, 1000.0 * (10 * 2.0 + 4 * 1.0) / 14.0);
}

TEST(Summary, TableAndJson) {
  const CampaignSummary s = summarize(results());
  const std::string table = summary_table(s);
  EXPECT_NE(table.find("scene.rock_density=0.2"), std::string::npos) << table;
  EXPECT_NE(table.find("0.700"), std::string::npos) << table;
  EXPECT_NE(table.find("7/10"), std::string::npos) << table;
  EXPECT_NE(table.find("0.93"), std::string::npos) << table;
  EXPECT_NE(table.find("fork x2 1000 s"), std::string::npos) << table;
  const json j = to_json(s);
  EXPECT_EQ(j["points"][1]["proportions"]["truly_safe"]["successes"], 7);
  EXPECT_DOUBLE_EQ(
      j["points"][1]["proportions"]["truly_safe"]["clopper_pearson95"][0].get<double>(),
      clopper_pearson_interval(7, 10).lo);
  EXPECT_EQ(j["throughput"][0]["runs"], 14);
}

}  // namespace
}  // namespace lidar_hil::campaign
