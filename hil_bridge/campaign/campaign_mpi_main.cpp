// lidar-hil-campaign-mpi: the same campaign as lidar-hil-campaign, sharded over MPI ranks.
//
//   mpirun -np N lidar-hil-campaign-mpi DEFINITION.json --out RESULTS.jsonl [--resume]
//          [--only field=value[,..]]... [--runs N] [--point-major] [--retry-errors]
//          [--summary-json FILE] [--quiet]
//
//  1. rank 0 opens RESULTS.jsonl (new, or --resume with the same definition hash) and merges
//     any shards a killed earlier run left behind;
//  2. every rank lists the runs still missing (the same list everywhere: it depends only on the
//     definition and the file) and takes run i of it when i mod N = rank;
//  3. each rank runs its share one after another and appends each result to its own shard,
//     RESULTS.jsonl.shard-<rank> (a results file with the same header), flushed per run;
//  4. rank 0 merges the shards into RESULTS.jsonl (sorted by point and run, with a session line
//     "mpi" x N and the wall time) and prints the summary.
// A run's seed and result do not depend on N, so the results equal lidar-hil-campaign's.
// Exit status: 0 done, 1 error, 130 interrupted (the shards stay; --resume merges them).

#include <fstream>
#include <iostream>
#include <mpi.h>
#include <sstream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "hil_bridge/campaign/campaign_cli.hpp"
#include "hil_bridge/campaign/campaign_definition.hpp"
#include "hil_bridge/campaign/executor.hpp"
#include "hil_bridge/campaign/results_file.hpp"
#include "hil_bridge/campaign/runner.hpp"
#include "hil_bridge/campaign/summary.hpp"

namespace campaign = lidar_hil::campaign;

namespace {

// Rank 0's verdict broadcast to all: 0 go on, 1 stop with an error (printed by rank 0).
int broadcast_status(int status) {
  MPI_Bcast(&status, 1, MPI_INT, 0, MPI_COMM_WORLD);
  return status;
}

}  // namespace

int main(int argc, char** argv) {
  MPI_Init(&argc, &argv);
  int rank = 0;
  int size = 1;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);

  CLI::App app{"lidar-hil-campaign-mpi: a campaign sharded over MPI ranks (mpirun -np N ...)"};
  std::string definition_file;
  std::string out_file;
  bool resume = false;
  std::vector<std::string> only;
  std::optional<std::uint64_t> runs_per_point;
  bool point_major = false;
  bool retry_errors = false;
  std::string summary_json;
  bool quiet = false;
  app.add_option("definition", definition_file, "campaign definition (JSON)")
      ->required()
      ->check(CLI::ExistingFile);
  app.add_option("--out", out_file, "results file (JSON lines)")->required();
  app.add_flag("--resume", resume, "continue the results file (and any shards left behind)");
  app.add_option("--only", only, "only the points with field=value[,field=value] (repeatable)");
  app.add_option("--runs", runs_per_point, "runs per point, instead of the definition's")
      ->check(CLI::Range(std::uint64_t{1}, std::uint64_t{10'000'000}));
  app.add_flag("--point-major", point_major, "finish each point before the next");
  app.add_flag("--retry-errors", retry_errors, "run again the runs that ended in an error");
  app.add_option("--summary-json", summary_json, "write the summary as JSON here (rank 0)");
  app.add_flag("--quiet", quiet, "no progress bar");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // Bad arguments exit 1, as lidar-hil-campaign's do; rank 0 prints CLI11's message.
    const int code = (rank == 0 ? app.exit(e) : e.get_exit_code()) == 0 ? 0 : 1;
    MPI_Finalize();
    return code;
  }

  const double start_s = MPI_Wtime();
  int code = 0;
  try {
    campaign::CampaignDefinition d = campaign::load_definition(definition_file);
    if (runs_per_point) {
      d.runs_per_point = *runs_per_point;
      d.expand();
    }
    campaign::SelectOptions select;
    select.only = campaign::parse_selectors(only);
    select.point_major = point_major;
    select.retry_errors = retry_errors;
    if (!select.only.empty() && campaign::selected_runs(d, select) == 0) {
      throw std::invalid_argument("--only: no point of '" + d.name + "' matches");
    }

    // 1. Rank 0 prepares the file.
    int status = 0;
    if (rank == 0) {
      try {
        (void)campaign::open_results(out_file, d, resume);
        const auto leftover = campaign::shard_files(out_file);
        if (!leftover.empty()) {
          if (!resume) {
            throw std::runtime_error("shards of an earlier run are beside '" + out_file +
                                     "'; resume with --resume");
          }
          (void)campaign::merge_shards(out_file, leftover);
        }
      } catch (const std::exception& e) {
        std::cerr << std::string("lidar-hil-campaign-mpi: ") + e.what() + "\n";
        status = 1;
      }
    }
    if (broadcast_status(status) != 0) {
      MPI_Finalize();
      return 1;
    }

    // 2. Every rank: the missing runs, and its share of them.
    const campaign::ResultsContent content = campaign::read_results(out_file);
    const std::vector<campaign::RunSpec> pending = campaign::pending_runs(d, content, select);
    std::vector<campaign::RunSpec> mine;
    for (std::size_t i = static_cast<std::size_t>(rank); i < pending.size();
         i += static_cast<std::size_t>(size)) {
      mine.push_back(pending[i]);
    }
    const std::uint64_t selected = campaign::selected_runs(d, select);

    // 3. Run the share into this rank's shard.
    const std::filesystem::path shard = campaign::shard_file(out_file, rank);
    std::filesystem::remove(shard);
    (void)campaign::open_results(shard, d, false);
    const campaign::RunExecutor executor = campaign::make_executor(d);
    campaign::RunnerReport report;
    {
      campaign::ResultsWriter writer(shard);
      report = campaign::run_in_process(
          d, mine, writer, executor, rank == 0 && !quiet, selected - pending.size(), selected,
          d.kind == campaign::RunKind::landing ? "truly_safe" : "selected_truly_safe");
    }

    // 4. Totals to rank 0, which merges.
    unsigned long long counts[3] = {report.ran, report.errors, report.interrupted ? 1ULL : 0ULL};
    unsigned long long totals[3] = {0, 0, 0};
    MPI_Reduce(counts, totals, 3, MPI_UNSIGNED_LONG_LONG, MPI_SUM, 0, MPI_COMM_WORLD);
    if (rank == 0) {
      campaign::RunnerReport all;
      all.ran = totals[0];
      all.errors = totals[1];
      all.interrupted = totals[2] > 0;
      all.selected = selected;
      all.already_done = selected - pending.size();
      all.wall_s = MPI_Wtime() - start_s;
      std::vector<nlohmann::json> sessions;
      if (all.ran > 0 || all.interrupted)
        sessions.push_back(campaign::session_json("mpi", size, all));
      (void)campaign::merge_shards(out_file, campaign::shard_files(out_file), sessions);
      // One write a line (here and in the catches): std::cerr is unbuffered, writing at every <<,
      // and mpirun forwards stderr and stdout on separate channels, so a line written piece by
      // piece can come out split by the table below.
      std::ostringstream line;
      line << "lidar-hil-campaign-mpi: " << all.ran << " runs in " << all.wall_s << " s on " << size
           << " ranks (" << all.already_done << " done before, " << all.errors << " errors)"
           << (all.interrupted ? "; interrupted, resume with --resume" : "") << "\n";
      std::cerr << line.str();
      const campaign::CampaignSummary s = campaign::summarize(campaign::read_results(out_file));
      std::cout << campaign::summary_table(s);
      if (!summary_json.empty()) {
        std::ofstream out(summary_json);
        out << campaign::to_json(s).dump(2) << "\n";
      }
      code = all.interrupted ? 130 : 0;
    }
  } catch (const std::exception& e) {
    std::cerr << "lidar-hil-campaign-mpi (rank " + std::to_string(rank) + "): " + e.what() + "\n";
    MPI_Abort(MPI_COMM_WORLD, 1);
  }
  MPI_Finalize();
  return code;
}
