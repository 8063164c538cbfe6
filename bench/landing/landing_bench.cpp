// The closed loop's figures (issue 8): wall time of one lockstep landing from 500 m on the
// default scene over each in-process link, and the link traffic of a landing.
//
//   landing_bench [--json] [--seeds N]
//
// One JSON object per line with --json (DESIGN.md): {"bench": "landing", "case": ..., "metric":
// ..., "value": ..., "unit": ...}. Images are off: this measures the loop, not the report.

#include <chrono>
#include <cstdio>
#include <cstring>
#include <string>

#include "hil_bridge/landing.hpp"

namespace {

void row(bool json, const std::string& c, const char* metric, double value, const char* unit,
         const std::string& extra = "") {
  if (json) {
    std::printf(
        "{\"bench\": \"landing\", \"case\": \"%s\", \"metric\": \"%s\", \"value\": %.6g, "
        "\"unit\": \"%s\"%s}\n",
        c.c_str(), metric, value, unit, extra.c_str());
  } else {
    std::printf("%-28s %-22s %12.4g %s\n", c.c_str(), metric, value, unit);
  }
}

}  // namespace

int main(int argc, char** argv) {
  bool json = false;
  int seeds = 3;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--json") == 0) {
      json = true;
    } else if (std::strcmp(argv[i], "--seeds") == 0 && i + 1 < argc) {
      seeds = std::atoi(argv[++i]);
    } else {
      std::fprintf(stderr, "usage: landing_bench [--json] [--seeds N]\n");
      return 2;
    }
  }
  using lidar_hil::bridge::LinkKind;
  for (const LinkKind link : {LinkKind::loopback, LinkKind::udp}) {
    for (int seed = 1; seed <= seeds; ++seed) {
      lidar_hil::bridge::LandingConfig c;
      c.link = link;
      c.scene.seed = static_cast<std::uint64_t>(seed);
      c.images = false;
      c.progress = false;
      const auto start = std::chrono::steady_clock::now();
      const lidar_hil::bridge::LandingOutcome o = lidar_hil::bridge::run_landing(c);
      const double wall_s =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      const std::string name = lidar_hil::bridge::to_string(link) + "_seed" + std::to_string(seed);
      const std::string extra =
          ", \"sim_time_s\": " + std::to_string(o.session.sim_time_s) +
          ", \"target_s\": 5, \"landed\": " + (o.landed ? "true" : "false") +
          ", \"truly_safe\": " + (o.landed && o.judgement.truly_safe ? "true" : "false");
      row(json, name, "wall_time", wall_s, "s", extra);
      row(json, name, "frames_to_target", static_cast<double>(o.session.frames_sent), "frames");
      row(json, name, "frames_from_target", static_cast<double>(o.session.frames_received),
          "frames");
      row(json, name, "scans", static_cast<double>(o.session.scans.size()), "scans");
      row(json, name, "redesignations", o.session.redesignations, "count");
    }
  }
  return 0;
}
