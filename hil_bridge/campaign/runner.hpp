#pragma once
// The campaign runner on one machine: the runs not yet in the results file, spread over `jobs`
// worker processes forked from this one (each run in a process of its own address space: a run
// that crashes or hangs costs that run, not the campaign, and no cache or thread-local state is
// shared between runs in flight). The parent hands out runs one at a time over a pipe, takes
// each result line back, appends it to the results file and flushes it before the next, and
// draws the progress bar. SIGINT/SIGTERM stop the campaign cleanly (runs in flight are dropped
// and run again on --resume); SIGKILL loses nothing but the runs in flight either.
//
// Which runs, in what order: by default run-major (run 0 of every point, then run 1, ...), so
// that a partial campaign has every point; `point_major` finishes one point before the next.
// `only` keeps the points matching any of its selectors (point_matches).

#include <cstdint>
#include <filesystem>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "hil_bridge/campaign/campaign_definition.hpp"
#include "hil_bridge/campaign/executor.hpp"
#include "hil_bridge/campaign/results_file.hpp"

namespace lidar_hil::campaign {

struct SelectOptions {
  std::vector<nlohmann::json> only;  // selectors; empty: every point
  bool point_major = false;
  bool retry_errors = false;  // runs whose result is an error are run again
};

// The runs of the definition (filtered) that `done` does not hold, in run order.
[[nodiscard]] std::vector<RunSpec> pending_runs(const CampaignDefinition& definition,
                                                const ResultsContent& done,
                                                const SelectOptions& select);
// How many runs the selection holds in all.
[[nodiscard]] std::uint64_t selected_runs(const CampaignDefinition& definition,
                                          const SelectOptions& select);

struct RunnerOptions {
  std::filesystem::path out;  // the results file
  int jobs = 1;               // worker processes, >= 1
  bool resume = false;
  SelectOptions select;
  bool progress = true;        // the progress bar on stderr
  double run_timeout_s = 0.0;  // [s] a run taking longer is killed and recorded; 0: none
  // Pin worker i to the i-th CPU this process may use (mod their count), as mpirun binds ranks
  // to cores: a lockstep landing hands every message between its emulator and target threads,
  // and on one core that hand-off is about 20% cheaper than across cores (measured here).
  bool pin_cpus = true;
  std::string success_field = "truly_safe";  // counted in the progress line
};

struct RunnerReport {
  std::uint64_t selected = 0;      // runs in the selection
  std::uint64_t already_done = 0;  // of those, in the file before this session
  std::uint64_t ran = 0;           // finished in this session
  std::uint64_t errors = 0;        // of those, with an error outcome
  double wall_s = 0.0;             // [s] this session
  bool interrupted = false;
};

// Runs the campaign; throws std::runtime_error for a results file it may not use. Must be
// called from a single-threaded process (it forks).
RunnerReport run_campaign(const CampaignDefinition& definition, const RunnerOptions& options,
                          const RunExecutor& executor);

// Runs `runs` one after another in this process (the MPI ranks), each line appended to
// `writer` as it finishes. Stops early (interrupted) on SIGINT/SIGTERM.
RunnerReport run_in_process(const CampaignDefinition& definition, const std::vector<RunSpec>& runs,
                            ResultsWriter& writer, const RunExecutor& executor, bool progress,
                            std::uint64_t already_done, std::uint64_t selected,
                            const std::string& success_field = "truly_safe");

// The session line appended at the end of an invocation.
[[nodiscard]] nlohmann::json session_json(const std::string& runner, int jobs,
                                          const RunnerReport& report, bool pinned = false);

}  // namespace lidar_hil::campaign
