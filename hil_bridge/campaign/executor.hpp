#pragma once
// One campaign run, whatever its kind: the run's configuration from the definition, the run
// itself, and the result line (results_file.hpp). A run that throws is a result too (exit
// "error: <what>"), so that one bad run does not end a campaign of a thousand.

#include <cstdint>
#include <functional>

#include <nlohmann/json.hpp>

#include "hil_bridge/campaign/campaign_definition.hpp"
#include "hil_bridge/landing.hpp"

namespace lidar_hil::campaign {

struct RunSpec {
  std::size_t point = 0;
  std::uint64_t run = 0;
  std::uint64_t seed = 0;
};

// Returns the outcome object of one run (it must hold "exit").
using RunExecutor = std::function<nlohmann::json(const RunSpec&)>;

// The outcome object of a landing: exit ("touchdown", "no touchdown", "session: <error>"),
// landed, truly_safe, touchdown position, miss distance, truth slope and roughness, nearest
// hazard, touchdown speeds and tilt, redesignations, scans, propellant, simulated time.
[[nodiscard]] nlohmann::json landing_outcome_json(const bridge::LandingOutcome& outcome);

// The executor of the definition's run kind (landing: run_landing over the loopback).
[[nodiscard]] RunExecutor make_executor(const CampaignDefinition& definition);

// The run line: {"type":"run", point, run, seed, params, wall_s, outcome}; the executor's
// exceptions become {"exit": "error: ..."}, with truly_safe false for a landing.
[[nodiscard]] nlohmann::json execute_run(const CampaignDefinition& definition,
                                         const RunExecutor& executor, const RunSpec& spec);

}  // namespace lidar_hil::campaign
