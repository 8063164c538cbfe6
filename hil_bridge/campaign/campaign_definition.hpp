#pragma once
// A Monte Carlo campaign: a base configuration, parameter grids whose cartesian products are the
// points, N runs per point and a seed scheme (issue 9). Read from JSON:
//
//   {
//     "name": "table2",
//     "kind": "landing",                 // landing: run_landing; scan: one hazard-detection scan
//     "runs_per_point": 1000,
//     "base_seed": 2006,
//     "common_random_numbers": true,     // optional (default false), see run_seed()
//     "base": { "vehicle": { "altitude_m": 500 } },   // any field of the run kind's config
//     "grid": { "scene.rock_density": [0.1, 0.15, 0.2] },
//     // or "grids": [ {..}, {..} ]: the points are the products of each grid, one after another
//     "reference": [ { "point": { "scene.rock_density": 0.2 }, "outcome": "truly_safe",
//                      "value": 0.93, "source": "paper Table 2 (~100 runs)" } ]
//   }
//
// A grid's fields are taken in alphabetical order, the first one outermost. A point's
// configuration is the base with the point's values applied; every point is validated when the
// definition is read, and a bad field is named:
//
//   campaign: grid.scene.rock_density[2] = 0.7: landing config: scene.rock_density = 0.7 is
//   outside [0, 0.5]
//
// Seeds: a run's seed depends only on (base_seed, point index, run index), never on how many
// workers or ranks ran the campaign or in what order. With common_random_numbers the point index
// is left out, so that run r flies the same terrain (and noise draws) at every point: a paired
// comparison of variants or densities.

#include <cstdint>
#include <filesystem>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "hil_bridge/landing_config.hpp"

namespace lidar_hil::campaign {

enum class RunKind : std::uint8_t { landing, scan };

[[nodiscard]] std::string to_string(RunKind kind);

// One field = value of a point ("scene.rock_density" = 0.2).
struct Assignment {
  std::string field;
  nlohmann::json value;
};

struct CampaignPoint {
  std::size_t index = 0;                        // position in points(), 0-based
  std::size_t grid = 0;                         // which grid it came from
  std::vector<Assignment> values;               // the grid's fields, alphabetical
  [[nodiscard]] std::string label() const;      // "scene.rock_density=0.2 fsw.hazard_variant=..."
  [[nodiscard]] nlohmann::json params() const;  // {"scene.rock_density": 0.2, ...}
};

// A published figure to print beside a point's result (not part of the definition hash).
struct Reference {
  nlohmann::json point;  // field -> value; matches a point holding all of them
  std::string outcome;   // outcome name, e.g. "truly_safe"
  double value = 0.0;
  std::string source;
};

struct CampaignDefinition {
  std::string name;
  std::string description;
  RunKind kind = RunKind::landing;
  std::uint64_t runs_per_point = 1;
  std::uint64_t base_seed = 1;
  bool common_random_numbers = false;
  nlohmann::json base = nlohmann::json::object();
  // Each grid: field -> values (alphabetical by field).
  std::vector<std::vector<std::pair<std::string, std::vector<nlohmann::json>>>> grids;
  std::vector<Reference> references;

  [[nodiscard]] const std::vector<CampaignPoint>& points() const { return points_; }
  [[nodiscard]] std::uint64_t total_runs() const { return points_.size() * runs_per_point; }

  // Fills points_ from grids (called by parse_definition).
  void expand();

 private:
  std::vector<CampaignPoint> points_;
};

// Throws std::invalid_argument("campaign: <field> ...") naming the bad field.
[[nodiscard]] CampaignDefinition parse_definition(const nlohmann::json& json);
[[nodiscard]] CampaignDefinition load_definition(const std::filesystem::path& path);
// The normalised definition (what decides every run's result: kind, base, grids, seeds), as
// JSON. runs_per_point is left out: raising it and resuming extends a campaign.
[[nodiscard]] nlohmann::json canonical_json(const CampaignDefinition& definition);
// FNV-1a 64 of canonical_json(definition).dump(), as 16 hex digits.
[[nodiscard]] std::string definition_hash(const CampaignDefinition& definition);
// The whole definition, references and runs_per_point included (for the results header).
[[nodiscard]] nlohmann::json to_json(const CampaignDefinition& definition);

// SplitMix64 finaliser (Steele, Lea & Flood 2014): a bijection on 64-bit words.
[[nodiscard]] std::uint64_t mix64(std::uint64_t x);
// The seed of run `run` at point `point`.
[[nodiscard]] std::uint64_t run_seed(const CampaignDefinition& definition, std::size_t point,
                                     std::uint64_t run);

// A nested JSON object {"a": {"b": value}} for the dotted path "a.b".
[[nodiscard]] nlohmann::json nested(const std::string& dotted, const nlohmann::json& value);

// The landing configuration of one run: the base, the point's values, the run's seed in
// scene.seed (and faults.seed), and no images, no progress line (a campaign writes no report).
[[nodiscard]] bridge::LandingConfig landing_config_for(const CampaignDefinition& definition,
                                                       const CampaignPoint& point,
                                                       std::uint64_t seed);

// The run kind's configuration JSON of a point: the base with the point's values merged in.
[[nodiscard]] nlohmann::json point_config_json(const CampaignDefinition& definition,
                                               const CampaignPoint& point);

// True if `point` holds every field = value of `selector` (numbers compared to 1e-12).
[[nodiscard]] bool point_matches(const CampaignPoint& point, const nlohmann::json& selector);

}  // namespace lidar_hil::campaign
