// lidar-hil-target: the flight software under test as a program of its own. It opens a link,
// runs the executive (scan assembly, hazard detection, site selection, guidance) on whatever
// arrives, and answers over the same link. It knows nothing of the emulator but the protocol.
//
//   lidar-hil-target --link udp:9001:9000 --site 250,250,-3.2
//   lidar-hil-target --link canfd:vcan0 --site ...         (in the VM rig)
//
// It runs until the bridge ends the session (Status code kStatusSessionEnd), the link closes,
// or SIGINT/SIGTERM. Exit codes: 0 session ended, 1 bad arguments or configuration, 2 link
// failure, 3 stopped by a signal.

#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <iostream>
#include <numbers>
#include <sstream>
#include <string>
#include <thread>

#include <CLI/CLI.hpp>

#include "drivers/channel/cli_checks.hpp"
#include "drivers/channel/link_factory.hpp"
#include "drivers/faults/fault_link.hpp"
#include "fsw_under_test/target/executive.hpp"
#include "fsw_under_test/target/target_loop.hpp"

namespace {

std::atomic<bool> g_stop{false};
void on_signal(int /*signal*/) { g_stop = true; }

Eigen::Vector3d parse_site(const std::string& text) {
  std::istringstream in(text);
  Eigen::Vector3d v;
  char c1 = 0;
  char c2 = 0;
  if (!(in >> v.x() >> c1 >> v.y() >> c2 >> v.z()) || c1 != ',' || c2 != ',' || !v.allFinite() ||
      !(in >> std::ws).eof()) {
    throw std::invalid_argument("--site: expected X,Y,Z in metres, got '" + text + "'");
  }
  return v;
}

}  // namespace

int main(int argc, char** argv) {
  using lidar_hil::hazard::PlaneFitVariant;
  CLI::App app{"lidar-hil-target: the flight software under test, over a real link"};
  std::string link_spec;
  std::string site_text;
  int resolution = 100;
  double fov_deg = 10.0;
  std::string variant = "per_cell_robust";
  double scan_period_s = 1.0;
  double min_redesignation_height_m = 20.0;
  double max_roughness_m = lidar_hil::target::kFlightMaxRoughness_m;  // [m]
  double max_thrust_n = 8000.0;
  double isp_s = 225.0;
  double dry_mass_kg = 700.0;
  double max_range_m = 2000.0;
  std::uint64_t seed = 1;
  bool free_running = false;
  double peer_timeout_s = 3.0;         // ICD "Status codes", 0x0302
  double clock_offset_limit_s = 1e-3;  // ICD "Heartbeat rules", 0x0301
  std::string faults_text;
  app.add_option("--link", link_spec,
                 "udp:BIND:PEER[:PEER_ADDR[:BIND_ADDR]] | can:IF | canfd:IF | usb-host")
      ->required();
  app.add_option("--site", site_text, "pre-planned landing site X,Y,Z [m, landing frame]")
      ->required();
  app.add_option("--resolution", resolution, "samples per line and lines [10, 400]")
      ->check(lidar_hil::drivers::DecimalDigits());
  app.add_option("--fov-deg", fov_deg, "scan field of view [deg]")
      ->check(lidar_hil::drivers::FiniteRange(0.001, 57.29));  // (0, 1) rad
  app.add_option("--variant", variant, "paper_coarse_grid | per_cell_robust | least_squares");
  app.add_option("--scan-period", scan_period_s, "seconds between scan requests");
  app.add_option("--min-redesignation-height", min_redesignation_height_m, "[m]");
  app.add_option("--max-roughness", max_roughness_m,
                 "[m] site selection's R_max (Table 1: 0.5 m; default 0.4 m keeps a margin)");
  app.add_option("--max-thrust", max_thrust_n, "[N]")
      ->check(lidar_hil::drivers::FiniteRange(1.0, 1e7));
  app.add_option("--isp", isp_s, "[s]")->check(lidar_hil::drivers::FiniteRange(1.0, 1e4));
  app.add_option("--dry-mass", dry_mass_kg, "[kg]")
      ->check(lidar_hil::drivers::FiniteRange(0.0, 1e6));
  app.add_option("--max-range", max_range_m, "[m]");
  app.add_option("--seed", seed, "LMedSq sampling seed (the bridge passes its scene seed)")
      ->check(lidar_hil::drivers::DecimalDigits());
  app.add_flag("--free-running", free_running, "process every scan, never request one");
  app.add_option("--peer-timeout", peer_timeout_s,
                 "seconds of silence from the emulator, during a session, reported as Status "
                 "peer silent (ICD: 3; 0: never)")
      ->check(lidar_hil::drivers::FiniteRange(0.0, 600.0));
  app.add_option("--clock-offset-limit", clock_offset_limit_s,
                 "seconds the emulator's clock may be off ours, beyond half the round trip, before "
                 "Status clock unsynced (ICD: 0.001; 0: never)")
      ->check(lidar_hil::drivers::FiniteRange(0.0, 10.0));
  app.add_option("--faults", faults_text,
                 "faults injected into what this target sends, for tests: "
                 "drop=P,burst=AT:LENGTH,duplicate=P,reorder=P,corrupt=P,seed=S");
  if (const auto code = lidar_hil::drivers::parse_command_line(app, argc, argv, 1)) return *code;

  lidar_hil::target::ExecutiveConfig config;
  try {
    config.initial_site_m = parse_site(site_text);
  } catch (const std::exception& e) {
    std::cerr << "lidar-hil-target: " << e.what() << "\n";
    return 1;
  }
  constexpr double kDegree = std::numbers::pi / 180.0;
  if (variant == "paper_coarse_grid") {
    config.hazard.variant = PlaneFitVariant::paper_coarse_grid;
  } else if (variant == "per_cell_robust") {
    config.hazard.variant = PlaneFitVariant::per_cell_robust;
  } else if (variant == "least_squares") {
    config.hazard.variant = PlaneFitVariant::least_squares;
  } else {
    std::cerr << "lidar-hil-target: --variant '" << variant
              << "' is not one of paper_coarse_grid, per_cell_robust, least_squares\n";
    return 1;
  }
  if (resolution < 10 || resolution > 400) {
    std::cerr << "lidar-hil-target: --resolution " << resolution << " is outside [10, 400]\n";
    return 1;
  }
  config.hazard.field_of_view_rad = fov_deg * kDegree;
  config.hazard.samples_across = resolution;
  config.hazard.grid_cells = resolution;
  config.hazard.max_samples = resolution * resolution;
  config.hazard.max_range_m = max_range_m;
  config.hazard.seed = seed ^ 0x5eed'1a4d'2006ULL;
  config.guidance.limits.max_thrust_n = max_thrust_n;
  config.guidance.limits.isp_s = isp_s;
  config.guidance.limits.dry_mass_kg = dry_mass_kg;
  config.scan_period_s = scan_period_s;
  config.samples_per_line = static_cast<std::uint16_t>(resolution);
  config.lines = static_cast<std::uint16_t>(resolution);
  config.field_of_view_rad = fov_deg * kDegree;
  config.min_redesignation_height_m = min_redesignation_height_m;
  config.hazard.max_roughness_m = max_roughness_m;
  config.free_running_lidar = free_running;

  lidar_hil::target::Executive executive;
  if (const auto e = executive.initialise(config); !e.ok()) {
    std::cerr << "lidar-hil-target: configuration field " << e.field
              << " outside its allowed values: " << e.allowed << "\n";
    return 1;
  }
  lidar_hil::drivers::OpenedLink opened;
  try {
    opened = lidar_hil::drivers::open_link(link_spec);
  } catch (const std::exception& e) {
    std::cerr << "lidar-hil-target: cannot open --link " << link_spec << ": " << e.what() << "\n";
    return 2;
  }
  if (!faults_text.empty()) {
    try {
      opened.link = std::make_unique<lidar_hil::drivers::FaultLink>(
          std::move(opened.link), lidar_hil::drivers::parse_fault_spec(faults_text));
    } catch (const std::exception& e) {
      std::cerr << "lidar-hil-target: --faults: " << e.what() << "\n";
      return 1;
    }
  }
  lidar_hil::drivers::MessageChannel channel(*opened.link, opened.framing,
                                             lidar_hil::protocols::Node::kTarget);
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  lidar_hil::target::TargetLoopOptions loop_options;
  lidar_hil::target::set_time_limits(loop_options, peer_timeout_s, clock_offset_limit_s);
  lidar_hil::target::TargetLoop loop(channel, executive, loop_options);
  const lidar_hil::target::LoopExit exit = loop.run(g_stop);
  const auto& c = executive.counters();
  std::fprintf(stderr,
               "lidar-hil-target: %s after %llu messages in, %llu out; %llu scans, %llu "
               "redesignations, %llu samples missing\n",
               lidar_hil::target::to_string(exit),
               static_cast<unsigned long long>(loop.counters().messages_in),
               static_cast<unsigned long long>(loop.counters().messages_out),
               static_cast<unsigned long long>(c.scans_processed),
               static_cast<unsigned long long>(c.redesignations),
               static_cast<unsigned long long>(executive.assembly().samples_missing));
  if (c.redesignations_unreachable > 0 || c.candidates_unreachable > 0) {
    std::fprintf(stderr,
                 "lidar-hil-target: %llu safe sites passed over as out of guidance's reach; %llu "
                 "hazardous sites kept for want of a reachable one\n",
                 static_cast<unsigned long long>(c.candidates_unreachable),
                 static_cast<unsigned long long>(c.redesignations_unreachable));
  }
  if (const auto& l = loop.counters(); l.clock_measurements > 0) {
    std::fprintf(stderr,
                 "lidar-hil-target: the emulator's clock %+.1f +- %.1f us from ours (%llu "
                 "heartbeats)%s\n",
                 static_cast<double>(l.peer_clock_offset_ns) * 1e-3,
                 static_cast<double>(l.best_round_trip_ns) * 0.5e-3,
                 static_cast<unsigned long long>(l.clock_measurements),
                 l.clock_unsynced > 0 ? ", reported unsynced" : "");
  }
  if (exit == lidar_hil::target::LoopExit::session_ended) return 0;
  if (exit == lidar_hil::target::LoopExit::stopped) return 3;
  return 2;
}
