// lidar-hil-land: one closed-loop landing on the default embedded scene (the main job).
//
//   lidar-hil-land [--config FILE.json] [--link loopback|udp|can|canfd|usb]
//                  [--clock lockstep|real_time] [--seed N] [--rock-density K] [--altitude M]
//                  [--report DIR] [--set field=value ...]
//   lidar-hil-land --target-link SPEC ...   against an external target (a flight computer) at
//                  the other end of SPEC: udp:BIND:PEER[:PEER_ADDR[:BIND_ADDR]], can[:IF],
//                  canfd[:IF], usb-gadget[:UDC], usb-device[:FFS]; start the target first
//   lidar-hil-land --print-target-args ...  the lidar-hil-target arguments (all but --link) that
//                  configure it for this landing, then exit
//
// Writes a report folder (report.hpp) and ends with a one-screen summary.

#include <chrono>
#include <cstdio>
#include <iostream>
#include <string>
#include <unistd.h>
#include <vector>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "drivers/channel/cli_checks.hpp"
#include "hil_bridge/landing.hpp"
#include "hil_bridge/landing_config.hpp"
#include "hil_bridge/report.hpp"

namespace {

using lidar_hil::bridge::LandingConfig;

// "--set lidar.range_noise_m=0.05": a JSON value at a dotted path.
nlohmann::json override_of(const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0) {
    throw std::invalid_argument("--set " + assignment + ": expected field=value");
  }
  const std::string path = assignment.substr(0, eq);
  const std::string text = assignment.substr(eq + 1);
  nlohmann::json value;
  try {
    value = nlohmann::json::parse(text);
  } catch (const nlohmann::json::parse_error&) {
    value = text;  // a bare word is a string
  }
  nlohmann::json root = nlohmann::json::object();
  nlohmann::json* node = &root;
  std::size_t start = 0;
  for (std::size_t dot = path.find('.'); dot != std::string::npos;
       start = dot + 1, dot = path.find('.', start)) {
    node = &(*node)[path.substr(start, dot - start)];
  }
  (*node)[path.substr(start)] = value;
  return root;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"lidar-hil-land: a closed-loop lidar hazard-avoidance landing on Mars terrain"};
  std::string config_file;
  std::string link;
  std::string clock;
  std::string target;
  std::vector<std::string> sets;
  std::string report_dir;
  std::optional<std::uint64_t> seed;
  std::optional<double> rock_density;
  std::optional<double> altitude;
  std::string target_link;
  std::string record;
  bool print_target_args = false;
  bool quiet = false;
  bool no_images = false;
  app.add_option("--config", config_file, "JSON configuration file")->check(CLI::ExistingFile);
  app.add_option("--link", link, "loopback | udp | can | canfd | usb");
  app.add_option("--clock", clock, "lockstep | real_time");
  app.add_option("--target", target,
                 "thread | process (lidar-hil-target over UDP) | external (--target-link)");
  app.add_option("--target-link", target_link,
                 "the link to an external target: udp:BIND:PEER[:PEER_ADDR[:BIND_ADDR]], can[:IF], "
                 "canfd[:IF], "
                 "usb-gadget[:UDC] or usb-device[:FFS_MOUNT] (implies --target external)");
  app.add_option(
      "--record", record,
      "record the link's traffic: FILE.pcap (UDP, CAN or USB; Wireshark, tshark) or FILE.log "
      "(candump log, CAN only)");
  app.add_flag("--print-target-args", print_target_args,
               "print the lidar-hil-target arguments for this landing (all but --link), then exit");
  app.add_option("--seed", seed, "scene seed (terrain, lidar noise, LMedSq)")
      ->check(lidar_hil::drivers::DecimalDigits());
  app.add_option("--rock-density", rock_density, "Golombek-Rapp k, [0, 0.5]");
  app.add_option("--altitude", altitude, "start altitude above the site [m]");
  app.add_option("--report", report_dir, "report folder (default reports/landing)");
  app.add_option("--set", sets, "field=value, any configuration field (e.g. lidar.resolution=200)");
  app.add_flag("--quiet", quiet, "no progress line");
  app.add_flag("--no-images", no_images, "skip the per-scan images");
  if (const auto code = lidar_hil::drivers::parse_command_line(app, argc, argv, 1)) return *code;

  try {
    LandingConfig config;
    if (!config_file.empty()) lidar_hil::bridge::load_json_file(config_file, config);
    for (const std::string& s : sets) lidar_hil::bridge::apply_json(override_of(s), config);
    if (!link.empty()) config.link = lidar_hil::bridge::parse_link(link, "--link");
    if (!clock.empty()) config.clock = lidar_hil::bridge::parse_clock(clock, "--clock");
    if (!target_link.empty()) {
      config.target_link = target_link;
      config.target = lidar_hil::bridge::TargetMode::external;
    }
    if (!target.empty()) config.target = lidar_hil::bridge::parse_target(target, "--target");
    if (!record.empty()) config.record_path = record;
    if (seed) config.scene.seed = *seed;
    if (rock_density) config.scene.rock_density = *rock_density;
    if (altitude) config.vehicle.altitude_m = *altitude;
    if (!report_dir.empty()) config.report_dir = report_dir;
    if (quiet) config.progress = false;
    if (no_images) config.images = false;
    lidar_hil::bridge::validate(config);
    if (print_target_args) {
      const lidar_hil::bridge::Simulator sim(config);
      const char* sep = "";
      for (const std::string& a :
           lidar_hil::bridge::target_arguments(config, sim.planned_site_m())) {
        std::cout << sep << a;
        sep = " ";
      }
      std::cout << "\n";
      return 0;
    }

    lidar_hil::bridge::prepare_report_dir(config);  // before the flight, not after
    const auto start = std::chrono::steady_clock::now();
    // On a terminal one line rewritten every simulated second; in a log a line every 10 s.
    const bool terminal = ::isatty(::fileno(stderr)) != 0;
    double next_line_s = 0.0;
    auto progress = [&](double t, double altitude_m) {
      if (!config.progress) return;
      if (terminal) {
        std::fprintf(stderr, "\r  t = %6.1f s   altitude %7.1f m ", t, altitude_m);
      } else if (t >= next_line_s) {
        std::fprintf(stderr, "  t = %6.1f s   altitude %7.1f m\n", t, altitude_m);
        next_line_s = t + 10.0;
      }
      std::fflush(stderr);
    };
    const lidar_hil::bridge::LandingOutcome outcome =
        lidar_hil::bridge::run_landing(config, progress);
    if (config.progress && terminal) std::fprintf(stderr, "\n");
    const double wall_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    lidar_hil::bridge::write_report(config, outcome, wall_s);
    std::cout << lidar_hil::bridge::text_summary(config, outcome, wall_s);
    return outcome.landed ? (outcome.judgement.truly_safe ? 0 : 3) : 2;
  } catch (const std::exception& e) {
    std::cerr << "lidar-hil-land: " << e.what() << "\n";
    return 1;
  }
}
