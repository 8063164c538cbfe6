#include "hil_bridge/campaign/runner.hpp"

#include <chrono>
#include <csignal>
#include <filesystem>
#include <map>
#include <stdexcept>
#include <thread>
#include <unistd.h>

#include <gtest/gtest.h>
#include <sys/wait.h>

namespace lidar_hil::campaign {
namespace {

using nlohmann::json;

CampaignDefinition definition() {
  return parse_definition(json{{"name", "fake"},
                               {"kind", "landing"},
                               {"runs_per_point", 5},
                               {"base_seed", 42},
                               {"grid", {{"scene.rock_density", {0.1, 0.2, 0.3}}}}});
}

// A stand-in for a landing: its outcome is a fixed function of the seed.
json fake_outcome(const RunSpec& spec) {
  return {{"exit", "touchdown"},
          {"truly_safe", spec.seed % 7 != 0},
          {"landed", true},
          {"miss_distance_m", static_cast<double>(spec.seed % 1000) / 10.0}};
}

std::filesystem::path temp_file(const std::string& name) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("campaign_runner_test_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const auto path = dir / name;
  std::filesystem::remove(path);
  return path;
}

// Run lines by key, without the wall time (the only field that may differ between runners).
std::map<RunKey, json> results_without_wall(const std::filesystem::path& path) {
  std::map<RunKey, json> out;
  for (auto [key, line] : read_results(path).runs) {
    line.erase("wall_s");
    out[key] = line;
  }
  return out;
}

RunnerOptions options(const std::filesystem::path& out, int jobs) {
  RunnerOptions o;
  o.out = out;
  o.jobs = jobs;
  o.progress = false;
  return o;
}

TEST(Runner, PendingRunsAreRunMajorAndSkipDoneRuns) {
  const CampaignDefinition d = definition();
  ResultsContent done;
  done.runs[{1, 0}] = json{{"outcome", {{"exit", "touchdown"}}}};
  done.runs[{2, 0}] = json{{"outcome", {{"exit", "error: x"}}}};
  SelectOptions select;
  std::vector<RunSpec> runs = pending_runs(d, done, select);
  ASSERT_EQ(runs.size(), 13u);
  EXPECT_EQ(runs[0].point, 0u);
  EXPECT_EQ(runs[0].run, 0u);
  EXPECT_EQ(runs[1].point, 0u);  // (1,0) and (2,0) are done
  EXPECT_EQ(runs[1].run, 1u);
  EXPECT_EQ(runs[2].point, 1u);
  EXPECT_EQ(runs[0].seed, run_seed(d, 0, 0));
  select.retry_errors = true;
  EXPECT_EQ(pending_runs(d, done, select).size(), 14u);
  select.point_major = true;
  select.only = {json{{"scene.rock_density", 0.2}}};
  runs = pending_runs(d, done, select);
  ASSERT_EQ(runs.size(), 4u);
  for (std::size_t i = 0; i < runs.size(); ++i) {
    EXPECT_EQ(runs[i].point, 1u);
    EXPECT_EQ(runs[i].run, i + 1);
  }
  EXPECT_EQ(selected_runs(d, select), 5u);
}

TEST(Runner, ResultsDoNotDependOnTheNumberOfWorkers) {
  const CampaignDefinition d = definition();
  const auto one = temp_file("one.jsonl");
  const auto three = temp_file("three.jsonl");
  const RunnerReport r1 = run_campaign(d, options(one, 1), fake_outcome);
  const RunnerReport r3 = run_campaign(d, options(three, 3), fake_outcome);
  EXPECT_EQ(r1.ran, 15u);
  EXPECT_EQ(r3.ran, 15u);
  EXPECT_FALSE(r3.interrupted);
  const auto a = results_without_wall(one);
  ASSERT_EQ(a.size(), 15u);
  EXPECT_EQ(a, results_without_wall(three));
  // Each line carries what the fake computed from its seed.
  for (const auto& [key, line] : a) {
    EXPECT_EQ(line["seed"].get<std::uint64_t>(), run_seed(d, key.first, key.second));
    EXPECT_EQ(line["outcome"]["truly_safe"].get<bool>(),
              run_seed(d, key.first, key.second) % 7 != 0);
    EXPECT_EQ(line["params"]["scene.rock_density"].get<double>(),
              d.points()[key.first].values[0].value.get<double>());
  }
  const ResultsContent c = read_results(three);
  ASSERT_EQ(c.sessions.size(), 1u);
  EXPECT_EQ(c.sessions[0]["jobs"], 3);
  EXPECT_EQ(c.sessions[0]["runs"], 15);
  // Fewer runs per point than the file holds: nothing to run, and only those runs count.
  CampaignDefinition fewer = definition();
  fewer.runs_per_point = 2;
  fewer.expand();
  RunnerOptions two = options(three, 1);
  two.resume = true;
  const RunnerReport r2 = run_campaign(fewer, two, fake_outcome);
  EXPECT_EQ(r2.ran, 0u);
  EXPECT_EQ(r2.selected, 6u);
  EXPECT_EQ(r2.already_done, 6u);
  // Nothing left: a resume runs nothing.
  RunnerOptions again = options(three, 2);
  again.resume = true;
  EXPECT_EQ(run_campaign(d, again, fake_outcome).ran, 0u);
  EXPECT_THROW((void)run_campaign(d, options(three, 2), fake_outcome), std::runtime_error);
}

TEST(Runner, AKilledCampaignResumesWhereItStopped) {
  const CampaignDefinition d = definition();
  const auto reference = temp_file("reference.jsonl");
  (void)run_campaign(d, options(reference, 2), fake_outcome);
  const auto path = temp_file("killed.jsonl");
  const pid_t campaign = ::fork();
  ASSERT_GE(campaign, 0);
  if (campaign == 0) {
    // The campaign process: its worker kills it (SIGKILL, no clean-up) in the 8th run.
    const RunExecutor killer = [](const RunSpec& spec) {
      if (spec.point == 1 && spec.run == 2) {
        ::kill(::getppid(), SIGKILL);
        std::this_thread::sleep_for(std::chrono::seconds(10));
      }
      return fake_outcome(spec);
    };
    (void)run_campaign(definition(), options(path, 1), killer);
    ::_exit(0);
  }
  int status = 0;
  ASSERT_EQ(::waitpid(campaign, &status, 0), campaign);
  ASSERT_TRUE(WIFSIGNALED(status));
  EXPECT_EQ(WTERMSIG(status), SIGKILL);
  const ResultsContent partial = read_results(path);
  EXPECT_EQ(partial.runs.size(), 7u);  // run-major: (0..2, 0), (0..2, 1), (0, 2)
  EXPECT_TRUE(partial.sessions.empty());
  RunnerOptions resume = options(path, 2);
  resume.resume = true;
  const RunnerReport r = run_campaign(d, resume, fake_outcome);
  EXPECT_EQ(r.already_done, 7u);
  EXPECT_EQ(r.ran, 8u);
  EXPECT_EQ(results_without_wall(path), results_without_wall(reference));
}

TEST(Runner, ACrashingRunIsRecordedAndTheCampaignGoesOn) {
  const CampaignDefinition d = definition();
  const auto path = temp_file("crash.jsonl");
  const RunExecutor crashes = [](const RunSpec& spec) {
    if (spec.point == 2 && spec.run == 1) std::raise(SIGKILL);
    if (spec.point == 0 && spec.run == 3) throw std::runtime_error("no terrain here");
    return fake_outcome(spec);
  };
  const RunnerReport r = run_campaign(d, options(path, 2), crashes);
  EXPECT_EQ(r.ran, 15u);
  EXPECT_EQ(r.errors, 2u);
  const ResultsContent c = read_results(path);
  const std::string crash = c.runs.at({2, 1})["outcome"]["exit"];
  EXPECT_NE(crash.find("worker killed by signal 9"), std::string::npos) << crash;
  EXPECT_FALSE(c.runs.at({2, 1})["outcome"]["truly_safe"].get<bool>());
  EXPECT_EQ(c.runs.at({0, 3})["outcome"]["exit"], "error: no terrain here");
  // --retry-errors runs the two again.
  RunnerOptions retry = options(path, 2);
  retry.resume = true;
  retry.select.retry_errors = true;
  EXPECT_EQ(run_campaign(d, retry, fake_outcome).ran, 2u);
  EXPECT_EQ(read_results(path).runs.at({2, 1})["outcome"]["exit"], "touchdown");
}

TEST(Runner, AHangingRunTimesOut) {
  CampaignDefinition d = definition();
  d.runs_per_point = 1;
  d.expand();
  const auto path = temp_file("hang.jsonl");
  const RunExecutor hangs = [](const RunSpec& spec) {
    if (spec.point == 1) std::this_thread::sleep_for(std::chrono::seconds(30));
    return fake_outcome(spec);
  };
  RunnerOptions o = options(path, 2);
  o.run_timeout_s = 0.3;
  const RunnerReport r = run_campaign(d, o, hangs);
  EXPECT_EQ(r.ran, 3u);
  EXPECT_EQ(r.errors, 1u);
  const std::string exit = read_results(path).runs.at({1, 0})["outcome"]["exit"];
  EXPECT_NE(exit.find("timeout"), std::string::npos) << exit;
}

}  // namespace
}  // namespace lidar_hil::campaign
