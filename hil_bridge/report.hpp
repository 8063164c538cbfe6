#pragma once
// The landing's report folder:
//   summary.json          every number of the run (configuration, touchdown, truth, link counters)
//   summary.txt           the one-screen text summary (also printed at the end of the run)
//   trajectory.csv        time, position, velocity, mass, thrust per integrator step
//   trajectory.png        altitude and ground track (python3-matplotlib, labelled axes, units)
//   scan_NNN_*.png        per scan, the paper's Fig. 10 row: terrain with the scan, parameter maps,
//                         safe map with the previous site (X) and the new one (+)

#include <string>

#include <nlohmann/json_fwd.hpp>

#include "hil_bridge/landing.hpp"

namespace lidar_hil::bridge {

[[nodiscard]] nlohmann::json summary_json(const LandingConfig& config,
                                          const LandingOutcome& outcome, double wall_time_s);
[[nodiscard]] std::string text_summary(const LandingConfig& config, const LandingOutcome& outcome,
                                       double wall_time_s);
// Writes the folder; throws std::runtime_error naming a file it cannot write.
void write_report(const LandingConfig& config, const LandingOutcome& outcome, double wall_time_s);
// Creates config.report_dir (and its parents) and checks that files can be written in it, so that
// a run can refuse a report folder it could not fill before it flies. Throws std::runtime_error
// naming the folder and the reason.
void prepare_report_dir(const LandingConfig& config);

}  // namespace lidar_hil::bridge
