// The smoke campaign (campaigns/smoke.json: 2 points x 3 cheap landings) through the programs:
// forked workers, a kill and a resume, an interrupt, a refused resume, and MPI with two ranks;
// every way gives the same run lines (wall time aside).

#include <chrono>
#include <cstdlib>
#include <fcntl.h>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <signal.h>
#include <spawn.h>
#include <sstream>
#include <string>
#include <thread>
#include <unistd.h>
#include <vector>

#include <gtest/gtest.h>
#include <sys/wait.h>

#include "hil_bridge/campaign/results_file.hpp"

namespace lidar_hil::campaign {
namespace {

using nlohmann::json;

const std::filesystem::path kSmoke =
    std::filesystem::path(LIDAR_HIL_SOURCE_DIR) / "campaigns/smoke.json";

std::filesystem::path work_dir() {
  static const std::filesystem::path dir = [] {
    auto d = std::filesystem::temp_directory_path() /
             ("campaign_integration_" + std::to_string(::getpid()));
    // Process ids come round again: an earlier run's results under this id must not look
    // like a campaign to resume (seen in CI: "reference.jsonl exists").
    std::filesystem::remove_all(d);
    std::filesystem::create_directories(d);
    return d;
  }();
  return dir;
}

struct Finished {
  int code = -1;
  std::string output;  // stdout and stderr
};

pid_t spawn(const std::vector<std::string>& args, const std::filesystem::path& log) {
  std::vector<std::string> copy = args;
  std::vector<char*> argv;
  for (std::string& a : copy) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  pid_t pid = -1;
  const int rc = ::posix_spawn(&pid, argv[0], &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  EXPECT_EQ(rc, 0) << "cannot start " << args[0];
  return pid;
}

std::string slurp(const std::filesystem::path& p) {
  std::ifstream in(p);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

Finished wait_for(pid_t pid, const std::filesystem::path& log) {
  int status = 0;
  ::waitpid(pid, &status, 0);
  Finished f;
  f.code = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  f.output = slurp(log);
  return f;
}

Finished run(const std::vector<std::string>& args) {
  static int n = 0;
  const auto log = work_dir() / ("log" + std::to_string(n++) + ".txt");
  return wait_for(spawn(args, log), log);
}

std::vector<std::string> campaign_run(const std::filesystem::path& out,
                                      std::vector<std::string> extra = {}) {
  std::vector<std::string> args = {
      LIDAR_HIL_CAMPAIGN_PROGRAM, "run", kSmoke.string(), "--out", out.string(), "--jobs", "2"};
  args.insert(args.end(), extra.begin(), extra.end());
  return args;
}

// Run lines without what a clock measured (wall time; a scan's detection time).
std::map<RunKey, json> runs_without_wall(const std::filesystem::path& path) {
  std::map<RunKey, json> out;
  for (auto [key, line] : read_results(path).runs) {
    line.erase("wall_s");
    line["outcome"].erase("detection_time_ms");
    line["outcome"].erase("detection_cpu_ms");
    out[key] = line;
  }
  return out;
}

// The reference: the smoke campaign on two forked workers, uninterrupted.
const std::filesystem::path& reference() {
  static const std::filesystem::path path = [] {
    const auto p = work_dir() / "reference.jsonl";
    const Finished f = run(campaign_run(p));
    EXPECT_EQ(f.code, 0) << f.output;
    return p;
  }();
  return path;
}

TEST(CampaignProgram, RunsEveryLandingOnceAndSummarises) {
  const auto results = runs_without_wall(reference());
  ASSERT_EQ(results.size(), 6u);
  for (const auto& [key, line] : results) {
    EXPECT_LT(key.first, 2u);
    EXPECT_LT(key.second, 3u);
    const std::string exit = line["outcome"]["exit"];
    EXPECT_EQ(exit, "touchdown") << line.dump();
    EXPECT_TRUE(line["outcome"]["landed"].get<bool>());
    EXPECT_TRUE(line["outcome"].contains("slope_deg"));
  }
  // Another seed per run: not all six landings are alike.
  std::set<double> x;
  for (const auto& [key, line] : results) x.insert(line["outcome"]["touchdown_x_m"].get<double>());
  EXPECT_GT(x.size(), 1u);
  const ResultsContent c = read_results(reference());
  ASSERT_EQ(c.sessions.size(), 1u);
  EXPECT_EQ(c.sessions[0]["runs"], 6);
  const Finished summary = run({LIDAR_HIL_CAMPAIGN_PROGRAM, "summary", reference().string(),
                                "--json", (work_dir() / "summary.json").string()});
  EXPECT_EQ(summary.code, 0) << summary.output;
  EXPECT_NE(summary.output.find("Clopper-Pearson"), std::string::npos) << summary.output;
  const json j = json::parse(slurp(work_dir() / "summary.json"));
  EXPECT_EQ(j["points"].size(), 2u);
  EXPECT_EQ(j["points"][0]["runs"], 3);
}

TEST(CampaignProgram, AKilledCampaignResumesToTheSameResults) {
  const auto path = work_dir() / "killed.jsonl";
  const auto log = work_dir() / "killed.txt";
  const pid_t pid = spawn(campaign_run(path), log);
  // Kill it (no clean-up) once two runs are in the file.
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(120);
  while (std::chrono::steady_clock::now() < give_up) {
    std::error_code ec;
    if (std::filesystem::exists(path, ec)) {
      try {
        if (read_results(path).runs.size() >= 2) break;
      } catch (const std::exception&) {
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ::kill(pid, SIGKILL);
  const Finished killed = wait_for(pid, log);
  EXPECT_EQ(killed.code, 128 + SIGKILL);
  const std::size_t before = read_results(path).runs.size();
  EXPECT_GE(before, 2u);
  EXPECT_LT(before, 6u) << "the campaign finished before it was killed";
  // Without --resume the file is refused; with it, the missing runs are run.
  const Finished refused = run(campaign_run(path));
  EXPECT_EQ(refused.code, 1);
  EXPECT_NE(refused.output.find("--resume"), std::string::npos) << refused.output;
  const Finished resumed = run(campaign_run(path, {"--resume"}));
  EXPECT_EQ(resumed.code, 0) << resumed.output;
  EXPECT_NE(resumed.output.find(std::to_string(before) + " done before"), std::string::npos)
      << resumed.output;
  EXPECT_EQ(runs_without_wall(path), runs_without_wall(reference()));
}

TEST(CampaignProgram, ResumingWithAnotherDefinitionIsRefused) {
  json other = json::parse(slurp(kSmoke));
  other["base"]["vehicle"]["altitude_m"] = 120.0;
  const auto other_file = work_dir() / "other.json";
  std::ofstream(other_file) << other.dump();
  const auto copy = work_dir() / "copy.jsonl";
  std::filesystem::copy_file(reference(), copy, std::filesystem::copy_options::overwrite_existing);
  const Finished f = run(
      {LIDAR_HIL_CAMPAIGN_PROGRAM, "run", other_file.string(), "--out", copy.string(), "--resume"});
  EXPECT_EQ(f.code, 1);
  EXPECT_NE(f.output.find("refusing to resume"), std::string::npos) << f.output;
  EXPECT_EQ(slurp(copy), slurp(reference()));  // untouched
}

TEST(CampaignProgram, BadDefinitionsAndArgumentsNameTheProblem) {
  json bad = json::parse(slurp(kSmoke));
  bad["grid"]["lidar.range_noise_m"] = {0.02, -1.0};
  const auto bad_file = work_dir() / "bad.json";
  std::ofstream(bad_file) << bad.dump();
  Finished f = run({LIDAR_HIL_CAMPAIGN_PROGRAM, "run", bad_file.string(), "--out",
                    (work_dir() / "bad.jsonl").string()});
  EXPECT_EQ(f.code, 1);
  EXPECT_NE(f.output.find("grid.lidar.range_noise_m[1] = -1.0"), std::string::npos) << f.output;
  EXPECT_FALSE(std::filesystem::exists(work_dir() / "bad.jsonl"));
  f = run({LIDAR_HIL_CAMPAIGN_PROGRAM, "run", kSmoke.string(), "--out",
           (work_dir() / "none.jsonl").string(), "--only", "scene.rock_density=0.9"});
  EXPECT_EQ(f.code, 1);
  EXPECT_NE(f.output.find("no point"), std::string::npos) << f.output;
  f = run({LIDAR_HIL_CAMPAIGN_PROGRAM, "run", kSmoke.string(), "--out",
           (work_dir() / "jobs.jsonl").string(), "--jobs", "0"});
  EXPECT_NE(f.code, 0);
  EXPECT_NE(f.output.find("--jobs"), std::string::npos) << f.output;
}

#ifdef LIDAR_HIL_CAMPAIGN_MPI_PROGRAM
std::vector<std::string> mpirun(const std::filesystem::path& out,
                                std::vector<std::string> extra = {},
                                const std::filesystem::path& definition = kSmoke) {
  // Two ranks on this host, traffic on the loopback only; root needs the two OMPI variables.
  ::setenv("OMPI_ALLOW_RUN_AS_ROOT", "1", 1);
  ::setenv("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1", 1);
#ifdef LIDAR_HIL_SANITIZE_ADDRESS
  // Under the asan preset the ranks are ASan builds too, and LeakSanitizer reports what Open MPI
  // itself leaves allocated at MPI_Finalize (ompi_op_base_op_select and its dlopen'ed components,
  // which no suppression can name once unloaded). The leak check is off for the ranks only
  // (every other ASan check stays); the program's code is the forked runner's, which
  // CampaignProgram runs with it on. Read by the ranks at start, not by this process.
  ::setenv("ASAN_OPTIONS", "detect_leaks=0", 1);
#endif
  std::vector<std::string> args = {LIDAR_HIL_MPIEXEC,
                                   "-np",
                                   "2",
                                   "--oversubscribe",
                                   "--mca",
                                   "btl",
                                   "self,tcp",
                                   "--mca",
                                   "btl_tcp_if_include",
                                   "lo",
                                   "--mca",
                                   "oob_tcp_if_include",
                                   "lo",
                                   LIDAR_HIL_CAMPAIGN_MPI_PROGRAM,
                                   definition.string(),
                                   "--out",
                                   out.string()};
  args.insert(args.end(), extra.begin(), extra.end());
  return args;
}

TEST(CampaignMpi, TwoRanksGiveTheForkedRunnersResults) {
  const auto path = work_dir() / "mpi.jsonl";
  const Finished f = run(mpirun(path));
  ASSERT_EQ(f.code, 0) << f.output;
  EXPECT_NE(f.output.find("on 2 ranks"), std::string::npos) << f.output;
  EXPECT_EQ(runs_without_wall(path), runs_without_wall(reference()));
  EXPECT_TRUE(shard_files(path).empty());
  const ResultsContent c = read_results(path);
  ASSERT_EQ(c.sessions.size(), 1u);
  EXPECT_EQ(c.sessions[0]["runner"], "mpi");
  EXPECT_EQ(c.sessions[0]["jobs"], 2);
}

TEST(CampaignMpi, ResumesAPartialCampaignAndShardsLeftBehind) {
  const auto path = work_dir() / "mpi_resume.jsonl";
  // First one run per point, then the rest: --runs raises runs_per_point on the same definition.
  Finished f = run(mpirun(path, {"--runs", "1"}));
  ASSERT_EQ(f.code, 0) << f.output;
  ASSERT_EQ(read_results(path).runs.size(), 2u);
  // A shard a killed rank left behind: one more finished run, then a torn line.
  {
    const auto shard = shard_file(path, 1);
    (void)open_results(shard, load_definition(kSmoke), false);
    json line = read_results(reference()).runs.at({1, 1});
    ResultsWriter(shard).write(line);
    std::ofstream(shard, std::ios::app) << R"({"type":"run","poi)";
  }
  f = run(mpirun(path));
  EXPECT_EQ(f.code, 1) << "shards without --resume must be refused";
  f = run(mpirun(path, {"--resume"}));
  ASSERT_EQ(f.code, 0) << f.output;
  EXPECT_NE(f.output.find("3 runs in"), std::string::npos) << f.output;  // 6 - 2 - 1 from the shard
  EXPECT_EQ(runs_without_wall(path), runs_without_wall(reference()));
}
TEST(CampaignMpi, ScanTrialsToo) {
  const auto definition = std::filesystem::path(LIDAR_HIL_SOURCE_DIR) / "campaigns/smoke_scan.json";
  const auto forked = work_dir() / "scan_fork.jsonl";
  const auto sharded = work_dir() / "scan_mpi.jsonl";
  Finished f = run({LIDAR_HIL_CAMPAIGN_PROGRAM, "run", definition.string(), "--out",
                    forked.string(), "--jobs", "2"});
  ASSERT_EQ(f.code, 0) << f.output;
  f = run(mpirun(sharded, {}, definition));
  ASSERT_EQ(f.code, 0) << f.output;
  const auto runs = runs_without_wall(forked);
  ASSERT_EQ(runs.size(), 4u);
  EXPECT_EQ(runs, runs_without_wall(sharded));
  for (const auto& [key, line] : runs) {
    EXPECT_EQ(line["outcome"]["exit"], "ok") << line.dump();
    EXPECT_GT(line["outcome"]["samples_valid"].get<int>(), 0);
  }
  // Common random numbers: both variants saw the same scan (same truth sites and samples).
  EXPECT_EQ(runs.at({0, 0})["outcome"]["truth_sites"], runs.at({1, 0})["outcome"]["truth_sites"]);
  EXPECT_EQ(runs.at({0, 1})["outcome"]["samples_valid"],
            runs.at({1, 1})["outcome"]["samples_valid"]);
}
#else
TEST(CampaignMpi, NeedsMpi) {
  GTEST_SKIP()
      << "lidar-hil-campaign-mpi is not built: CMake found no MPI (install libopenmpi-dev)";
}
#endif

}  // namespace
}  // namespace lidar_hil::campaign
