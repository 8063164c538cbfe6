// lidar-hil-campaign: Monte Carlo campaigns of closed-loop landings or single scans (issue 9).
//
//   lidar-hil-campaign run DEFINITION.json --out RESULTS.jsonl [--jobs N] [--resume]
//                      [--only field=value[,field=value]]... [--runs N] [--point-major]
//                      [--retry-errors] [--run-timeout S] [--summary-json FILE] [--quiet]
//                      [--no-pin]
//   lidar-hil-campaign summary RESULTS.jsonl [--json FILE]
//   lidar-hil-campaign points DEFINITION.json
//
// `run` appends one JSON line per run and prints the summary of the whole file at the end; kill
// it at any time and start it again with --resume. Exit status: 0 done, 1 error, 130 interrupted.

#include <fstream>
#include <iostream>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "drivers/channel/cli_checks.hpp"
#include "hil_bridge/campaign/campaign_cli.hpp"
#include "hil_bridge/campaign/campaign_definition.hpp"
#include "hil_bridge/campaign/executor.hpp"
#include "hil_bridge/campaign/results_file.hpp"
#include "hil_bridge/campaign/runner.hpp"
#include "hil_bridge/campaign/summary.hpp"

namespace campaign = lidar_hil::campaign;

namespace {

// The summary of a results file. A file without the header line that `run` writes first (an
// empty file, or another JSON-lines file) is refused; a campaign that has no run finished yet is
// summarised and said to be so.
void write_summary(const std::filesystem::path& results, const std::string& json_path) {
  const campaign::ResultsContent content = campaign::read_results(results);
  if (content.header.is_null()) {
    throw std::runtime_error("'" + results.string() +
                             "' holds no campaign results (no header line: write it with "
                             "lidar-hil-campaign run)");
  }
  const campaign::CampaignSummary s = campaign::summarize(content);
  std::cout << campaign::summary_table(s);
  if (content.runs.empty()) {
    std::cout << "no run has finished yet in '" << results.string() << "'\n";
  }
  if (!json_path.empty()) {
    std::ofstream out(json_path);
    if (!out) throw std::runtime_error("cannot write '" + json_path + "'");
    out << campaign::to_json(s).dump(2) << "\n";
  }
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"lidar-hil-campaign: Monte Carlo campaigns of landings or single scans"};
  app.require_subcommand(1);

  CLI::App* run = app.add_subcommand("run", "run (or resume) a campaign");
  std::string definition_file;
  std::string out_file;
  int jobs = 2;
  bool resume = false;
  std::vector<std::string> only;
  std::optional<std::uint64_t> runs;
  bool point_major = false;
  bool retry_errors = false;
  double run_timeout_s = 0.0;
  std::string summary_json;
  bool quiet = false;
  bool no_pin = false;
  run->add_option("definition", definition_file, "campaign definition (JSON)")
      ->required()
      ->check(CLI::ExistingFile);
  run->add_option("--out", out_file, "results file (JSON lines)")->required();
  run->add_option("--jobs", jobs, "worker processes (default 2)")->check(CLI::Range(1, 1024));
  run->add_flag("--resume", resume, "continue the results file: runs already in it are skipped");
  run->add_option("--only", only, "only the points with field=value[,field=value] (repeatable)");
  run->add_option("--runs", runs, "runs per point, instead of the definition's")
      ->check(CLI::Range(std::uint64_t{1}, std::uint64_t{10'000'000}));
  run->add_flag("--point-major", point_major, "finish each point before the next");
  run->add_flag("--retry-errors", retry_errors, "run again the runs that ended in an error");
  run->add_option("--run-timeout", run_timeout_s, "kill and record a run after this many s")
      ->check(lidar_hil::drivers::FiniteRange(0.0, 1e9));
  run->add_option("--summary-json", summary_json, "write the summary as JSON here");
  run->add_flag("--quiet", quiet, "no progress bar");
  run->add_flag("--no-pin", no_pin, "do not pin worker i to CPU i (pinning is the default)");

  CLI::App* summary = app.add_subcommand("summary", "summarise a results file");
  std::string results_file;
  std::string json_out;
  summary->add_option("results", results_file, "results file (JSON lines)")
      ->required()
      ->check(CLI::ExistingFile);
  summary->add_option("--json", json_out, "write the summary as JSON here");

  CLI::App* points = app.add_subcommand("points", "list a definition's points and seeds");
  std::string points_file;
  points->add_option("definition", points_file, "campaign definition (JSON)")
      ->required()
      ->check(CLI::ExistingFile);

  if (const std::string first = argc >= 2 ? argv[1] : "-"; first[0] != '-') {
    std::string names;
    bool known = false;
    for (const CLI::App* sub : app.get_subcommands([](const CLI::App*) { return true; })) {
      known = known || sub->get_name() == first;
      names += (names.empty() ? "" : ", ") + sub->get_name();
    }
    if (!known) {
      std::cerr << "lidar-hil-campaign: unknown command '" << first << "' (" << names << ")\n";
      return 1;
    }
  }
  if (const auto code = lidar_hil::drivers::parse_command_line(app, argc, argv, 1)) return *code;

  try {
    if (*points) {
      const campaign::CampaignDefinition d = campaign::load_definition(points_file);
      std::cout << d.name << ": " << campaign::to_string(d.kind) << ", " << d.points().size()
                << " points x " << d.runs_per_point << " runs = " << d.total_runs()
                << " runs, definition hash " << campaign::definition_hash(d) << "\n";
      for (const campaign::CampaignPoint& p : d.points()) {
        std::cout << "  " << p.index << ": " << p.label() << "  (run 0 seed "
                  << campaign::run_seed(d, p.index, 0) << ")\n";
      }
      return 0;
    }
    if (*summary) {
      write_summary(results_file, json_out);
      return 0;
    }
    campaign::CampaignDefinition d = campaign::load_definition(definition_file);
    if (runs) {
      d.runs_per_point = *runs;
      d.expand();
    }
    campaign::RunnerOptions options;
    options.out = out_file;
    options.jobs = jobs;
    options.resume = resume;
    options.select.only = campaign::parse_selectors(only);
    options.select.point_major = point_major;
    options.select.retry_errors = retry_errors;
    options.progress = !quiet;
    options.run_timeout_s = run_timeout_s;
    options.pin_cpus = !no_pin;
    options.success_field =
        d.kind == campaign::RunKind::landing ? "truly_safe" : "selected_truly_safe";
    if (!options.select.only.empty() && campaign::selected_runs(d, options.select) == 0) {
      throw std::invalid_argument("--only: no point of '" + d.name + "' matches");
    }
    const campaign::RunExecutor executor = campaign::make_executor(d);
    const campaign::RunnerReport report = campaign::run_campaign(d, options, executor);
    std::cerr << "lidar-hil-campaign: " << report.ran << " runs in " << report.wall_s << " s on "
              << jobs << " jobs (" << report.already_done << " done before, " << report.errors
              << " errors)" << (report.interrupted ? "; interrupted, resume with --resume" : "")
              << "\n";
    write_summary(out_file, summary_json);
    return report.interrupted ? 130 : 0;
  } catch (const std::exception& e) {
    std::cerr << "lidar-hil-campaign: " << e.what() << "\n";
    return 1;
  }
}
