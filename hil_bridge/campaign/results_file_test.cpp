#include "hil_bridge/campaign/results_file.hpp"

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include <gtest/gtest.h>

namespace lidar_hil::campaign {
namespace {

using nlohmann::json;

CampaignDefinition definition(double altitude_m = 500.0) {
  return parse_definition(json{{"kind", "landing"},
                               {"runs_per_point", 3},
                               {"base", {{"vehicle", {{"altitude_m", altitude_m}}}}},
                               {"grid", {{"scene.rock_density", {0.1, 0.2}}}}});
}

std::filesystem::path temp_file(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("campaign_results_test_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const auto path = dir / name;
  std::filesystem::remove(path);
  return path;
}

json run_line(std::size_t point, std::uint64_t run, const std::string& exit = "touchdown") {
  return {{"type", "run"},
          {"point", point},
          {"run", run},
          {"seed", 1},
          {"outcome", {{"exit", exit}, {"truly_safe", exit == "touchdown"}}}};
}

TEST(ResultsFile, NewFileGetsAHeaderWithHashCommitAndMachine) {
  const auto path = temp_file("new.jsonl");
  const ResultsContent c = open_results(path, definition(), false);
  const ResultsContent read = read_results(path);
  ASSERT_TRUE(read.header.is_object());
  EXPECT_EQ(read.header["format"], kResultsFormat);
  EXPECT_EQ(read.header["definition_hash"], definition_hash(definition()));
  EXPECT_TRUE(read.header.contains("git_commit"));
  EXPECT_TRUE(read.header["machine"].contains("cpus"));
  EXPECT_EQ(read.header["definition"]["runs_per_point"], 3);
  EXPECT_TRUE(read.runs.empty());
  EXPECT_EQ(c.header["definition_hash"], read.header["definition_hash"]);
}

TEST(ResultsFile, CommitIsTheBuildsWithTheTreeBesideItWhenTheTreeHasMovedOn) {
  const std::string a = "1111111111111111111111111111111111111111";
  const std::string b = "2222222222222222222222222222222222222222";
  EXPECT_EQ(describe_commit(a, a), a);
  EXPECT_EQ(describe_commit(a, ""), a);  // run outside any git tree
  EXPECT_EQ(describe_commit(a, "unknown"), a);
  EXPECT_EQ(describe_commit(a, b), a + " (source tree now " + b + ")");
  // Edited after a clean build: the binary is still the clean commit.
  EXPECT_EQ(describe_commit(a, a + "-dirty"), a + " (source tree now " + a + "-dirty)");
  EXPECT_EQ(describe_commit(a + "-dirty", a + "-dirty"), a + "-dirty");
  EXPECT_EQ(describe_commit("unknown", b), b);  // built from an exported tree
  EXPECT_EQ(describe_commit("", ""), "unknown");
}

TEST(ResultsFile, ADeploymentsCommitOverridesTheBuilds) {
  ::setenv("LIDAR_HIL_GIT_COMMIT", "abc", 1);
  EXPECT_EQ(git_commit(), "abc (LIDAR_HIL_GIT_COMMIT)");
  ::unsetenv("LIDAR_HIL_GIT_COMMIT");
  EXPECT_FALSE(git_commit().empty());
}

TEST(ResultsFile, ExistingFileIsRefusedWithoutResumeAndOnAnotherDefinition) {
  const auto path = temp_file("refuse.jsonl");
  (void)open_results(path, definition(), false);
  EXPECT_THROW((void)open_results(path, definition(), false), std::runtime_error);
  try {
    (void)open_results(path, definition(400.0), true);
    FAIL() << "a different definition resumed";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("refusing to resume"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(definition_hash(definition())), std::string::npos);
    EXPECT_NE(std::string(e.what()).find(definition_hash(definition(400.0))), std::string::npos);
  }
  EXPECT_NO_THROW((void)open_results(path, definition(), true));
}

TEST(ResultsFile, RunsAreKeyedAndTheLastLineOfAKeyWins) {
  const auto path = temp_file("keys.jsonl");
  (void)open_results(path, definition(), false);
  {
    ResultsWriter w(path);
    w.write(run_line(0, 0));
    w.write(run_line(1, 2, "error: boom"));
    w.write(run_line(1, 2));  // retried
    w.write({{"type", "session"}, {"runs", 3}});
  }
  const ResultsContent c = read_results(path);
  ASSERT_EQ(c.runs.size(), 2u);
  EXPECT_FALSE(is_error_run(c.runs.at({1, 2})));
  EXPECT_TRUE(is_error_run(run_line(0, 0, "error: x")));
  EXPECT_EQ(c.sessions.size(), 1u);
  EXPECT_FALSE(c.torn_tail);
}

TEST(ResultsFile, ATornLastLineIsCutOffOnResume) {
  const auto path = temp_file("torn.jsonl");
  (void)open_results(path, definition(), false);
  {
    ResultsWriter w(path);
    w.write(run_line(0, 0));
    w.write(run_line(0, 1));
  }
  const auto whole = std::filesystem::file_size(path);
  {
    std::ofstream out(path, std::ios::app);
    out << R"({"type":"run","point":1,"run":0,"se)";  // killed mid-write
  }
  const ResultsContent torn = read_results(path);
  EXPECT_TRUE(torn.torn_tail);
  EXPECT_EQ(torn.good_bytes, whole);
  EXPECT_EQ(torn.runs.size(), 2u);
  const ResultsContent resumed = open_results(path, definition(), true);
  EXPECT_EQ(std::filesystem::file_size(path), whole);
  EXPECT_EQ(resumed.runs.size(), 2u);
  ResultsWriter(path).write(run_line(1, 0));
  EXPECT_EQ(read_results(path).runs.size(), 3u);
}

TEST(ResultsFile, ABadLineInTheMiddleIsAnErrorNamingTheLine) {
  const auto path = temp_file("bad.jsonl");
  (void)open_results(path, definition(), false);
  {
    std::ofstream out(path, std::ios::app);
    out << "not json\n" << run_line(0, 0).dump() << "\n";
  }
  try {
    (void)read_results(path);
    FAIL() << "read a bad line";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(path.string() + ":2"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace lidar_hil::campaign

namespace lidar_hil::campaign {
namespace {

TEST(ResultsFile, ShardsMergeSortedOnceEachAndAreRemoved) {
  const auto path = temp_file("merge.jsonl");
  (void)open_results(path, definition(), false);
  ResultsWriter(path).write(run_line(1, 0, "error: old"));
  for (int rank : {0, 1}) {
    const auto shard = shard_file(path, rank);
    std::filesystem::remove(shard);
    (void)open_results(shard, definition(), false);
    ResultsWriter w(shard);
    // Rank r took runs r, r + 2, ... of (point 1, runs 0..2) then (point 0, runs 0..2).
    for (int i = rank; i < 6; i += 2)
      w.write(run_line(i < 3 ? 1 : 0, static_cast<std::uint64_t>(i % 3)));
  }
  {
    std::ofstream torn(shard_file(path, 1), std::ios::app);
    torn << R"({"type":"run","po)";
  }
  const auto shards = shard_files(path);
  ASSERT_EQ(shards.size(), 2u);
  EXPECT_EQ(shards[1], shard_file(path, 1));
  const ResultsContent merged =
      merge_shards(path, shards, {json{{"type", "session"}, {"runner", "mpi"}, {"runs", 6}}});
  EXPECT_TRUE(shard_files(path).empty());
  const ResultsContent read = read_results(path);
  ASSERT_EQ(read.runs.size(), 6u);
  EXPECT_FALSE(is_error_run(read.runs.at({1, 0})));  // the shard's line replaced the error
  ASSERT_EQ(read.sessions.size(), 1u);
  // Lines are in (point, run) order.
  std::ifstream in(path);
  std::string line;
  std::getline(in, line);  // header
  std::vector<RunKey> order;
  while (std::getline(in, line)) {
    const json j = json::parse(line);
    if (j["type"] == "run")
      order.emplace_back(j["point"].get<std::size_t>(), j["run"].get<std::uint64_t>());
  }
  EXPECT_TRUE(std::is_sorted(order.begin(), order.end()));
  EXPECT_EQ(merged.runs.size(), 6u);
}

TEST(ResultsFile, AShardOfAnotherDefinitionIsRefused) {
  const auto path = temp_file("merge_other.jsonl");
  (void)open_results(path, definition(), false);
  const auto shard = shard_file(path, 0);
  std::filesystem::remove(shard);
  (void)open_results(shard, definition(400.0), false);
  EXPECT_THROW((void)merge_shards(path, {shard}), std::runtime_error);
  EXPECT_TRUE(std::filesystem::exists(shard));
}

}  // namespace
}  // namespace lidar_hil::campaign
