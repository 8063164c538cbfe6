#pragma once
// The summary of a campaign's results: per point, every boolean outcome as a proportion (over the
// runs that carry it) with 95% Wilson and Clopper-Pearson intervals, every numeric outcome as mean
// (with a 95% Student t interval), percentiles and range; runs that ended in an error; the serial
// wall time per run; and, from the session lines, the campaign's wall time per 1 000 runs for each
// runner and job count. Printed as a table and written as JSON for the report.

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "hil_bridge/campaign/campaign_definition.hpp"
#include "hil_bridge/campaign/results_file.hpp"
#include "hil_bridge/campaign/statistics.hpp"

namespace lidar_hil::campaign {

struct ProportionStats {
  std::uint64_t successes = 0;
  std::uint64_t n = 0;
  double p = 0.0;
  Interval wilson;
  Interval clopper_pearson;
};

struct ValueStats {
  std::uint64_t n = 0;  // runs that have the value
  double mean = 0.0;
  Interval mean_ci;  // 95% Student t
  double p05 = 0.0, p50 = 0.0, p95 = 0.0, min = 0.0, max = 0.0;
};

struct PointSummary {
  std::size_t point = 0;
  std::string label;
  nlohmann::json params;
  std::uint64_t runs = 0;
  std::uint64_t errors = 0;
  std::map<std::string, std::uint64_t> exits;  // exit reason -> count (errors shortened)
  std::map<std::string, ProportionStats> proportions;
  std::map<std::string, ValueStats> values;
  std::vector<Reference> references;  // the definition's figures for this point
};

struct ThroughputStats {
  std::string runner;  // "fork" or "mpi"
  int jobs = 0;        // worker processes or ranks
  std::uint64_t runs = 0;
  double wall_s = 0.0;  // [s] summed over the sessions
  double wall_per_1000_s = 0.0;
};

struct CampaignSummary {
  std::string name;
  std::string kind;
  std::string definition_hash;
  std::string git_commit;
  std::uint64_t runs_per_point = 0;
  nlohmann::json base;               // the definition's base configuration
  std::vector<PointSummary> points;  // points with at least one run, in point order
  std::vector<ThroughputStats> throughput;
  double serial_wall_per_1000_s = 0.0;  // [s] the mean run's wall time x 1000 (one job)
};

[[nodiscard]] CampaignSummary summarize(const ResultsContent& results);
[[nodiscard]] std::string summary_table(const CampaignSummary& summary);
[[nodiscard]] nlohmann::json to_json(const CampaignSummary& summary);

}  // namespace lidar_hil::campaign
