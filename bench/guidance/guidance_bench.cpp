// Guidance benchmarks (issue 7), one JSON object per line with --json:
//   closed_loop     touchdown error, speeds, tilt and propellant for 0/20/50/100 m retargets at
//                   400/250/100/20 m, for both time-to-go modes;
//   cycle_time      LandingGuidance::step wall time on one core (median, p99, max) over the
//                   cycles of real landings, by kind of cycle;
//   speed_vs_error  integrator (RK4/Euler) step and guidance rate against touchdown error and
//                   wall time per landing.
//   --trajectory-csv F  also writes the 50 m divert at 250 m, both modes, as CSV (for
//                       plot_trajectories.py).
// Usage: guidance_bench [--json] [--section closed_loop|cycle_time|speed_vs_error]
//                       [--trajectory-csv FILE]

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <numbers>
#include <sched.h>
#include <string>
#include <vector>

#include "bench/guidance/bench_output.hpp"
#include "emulator/terrain/function_height_source.hpp"
#include "tests/integration/guidance/landing_run.hpp"

namespace lidar_hil::guidance_bench {
namespace {

using guidance_run::LandingResult;
using guidance_run::LandingScenario;
using Vec3 = Eigen::Vector3d;

constexpr double kRadToDeg = 180.0 / std::numbers::pi;

const terrain::HeightSource& flat_ground() {
  static const auto ground = terrain::FunctionHeightSource::flat(0.0, 800.0, 0.1);
  return *ground;
}

const char* mode_name(guidance::TimeToGoMode m) {
  return m == guidance::TimeToGoMode::minimum_fuel ? "min_fuel" : "const_vjerk";
}

std::string case_name(guidance::TimeToGoMode m, double divert_m, double at_m) {
  return std::string(mode_name(m)) + "/divert_" + std::to_string(static_cast<int>(divert_m)) +
         "m_at_" + std::to_string(static_cast<int>(at_m)) + "m";
}

LandingScenario divert_scenario(guidance::TimeToGoMode mode, double divert_m, double at_m) {
  LandingScenario sc = guidance_run::paper_scenario();
  sc.guidance.mode = mode;
  if (divert_m > 0.0 || at_m < 500.0) {
    sc.retargets.push_back({at_m, Vec3(divert_m * 0.6, -divert_m * 0.8, 0.0)});
  }
  return sc;
}

void closed_loop(const Output& out) {
  for (const auto mode :
       {guidance::TimeToGoMode::constant_vertical_jerk, guidance::TimeToGoMode::minimum_fuel}) {
    for (const double at_m : {400.0, 250.0, 100.0, 20.0}) {
      for (const double divert_m : {0.0, 20.0, 50.0, 100.0}) {
        const LandingResult r =
            guidance_run::fly(divert_scenario(mode, divert_m, at_m), flat_ground());
        const std::string c = case_name(mode, divert_m, at_m);
        if (!r.landed) {
          out.row("guidance_closed_loop", c, "landed", 0.0, "bool");
          continue;
        }
        out.row("guidance_closed_loop", c, "touchdown_position_error", r.position_error_m, "m");
        out.row("guidance_closed_loop", c, "touchdown_horizontal_speed",
                r.touchdown.horizontal_speed_mps, "m/s");
        out.row("guidance_closed_loop", c, "touchdown_vertical_speed",
                r.touchdown.vertical_speed_mps, "m/s");
        out.row("guidance_closed_loop", c, "touchdown_tilt", r.touchdown.tilt_rad * kRadToDeg,
                "deg");
        out.row("guidance_closed_loop", c, "propellant", r.propellant_kg, "kg");
        out.row("guidance_closed_loop", c, "flight_time", r.touchdown.time_s, "s");
        out.row("guidance_closed_loop", c, "reachable", r.ever_unreachable ? 0.0 : 1.0, "bool");
      }
    }
  }
}

// Replays the navigated states of a landing through a fresh guidance and times each step.
void cycle_time(const Output& out) {
  struct Case {
    const char* name;
    LandingScenario scenario;
  };
  std::vector<Case> cases;
  cases.push_back({"const_vjerk/divert_50m_at_250m",
                   divert_scenario(guidance::TimeToGoMode::constant_vertical_jerk, 50.0, 250.0)});
  cases.push_back({"min_fuel/divert_50m_at_250m",
                   divert_scenario(guidance::TimeToGoMode::minimum_fuel, 50.0, 250.0)});
  {
    LandingScenario sc = guidance_run::paper_scenario();
    sc.guidance.limits.dry_mass_kg = 850.0;
    sc.vehicle.dry_mass_kg = 850.0;
    sc.retargets.push_back({60.0, Vec3(5000.0, 0.0, 0.0)});
    cases.push_back({"const_vjerk/unreachable_5km_at_60m", sc});
  }
  constexpr int kRepeats = 20;
  for (Case& c : cases) {
    c.scenario.record_trajectory = true;
    const LandingResult r = guidance_run::fly(c.scenario, flat_ground());
    std::vector<double> ns;
    for (int rep = 0; rep < kRepeats; ++rep) {
      guidance::LandingGuidance g;
      if (g.configure(c.scenario.guidance) != guidance::ConfigStatus::ok ||
          g.retarget(c.scenario.site_m) != guidance::RetargetStatus::accepted) {
        return;
      }
      bool retargeted = c.scenario.retargets.empty();
      guidance::GuidanceCommand cmd;
      for (const guidance_run::TrajectorySample& s : r.trajectory) {
        if (!retargeted && s.position_m.z() - c.scenario.guidance.reference_height_m <=
                               c.scenario.retargets[0].at_height_m) {
          (void)g.retarget(c.scenario.retargets[0].site_m);
          retargeted = true;
        }
        guidance::NavigationState nav{s.time_s, s.position_m, s.velocity_mps, s.mass_kg};
        const auto t0 = std::chrono::steady_clock::now();
        const guidance::StepStatus st = g.step(nav, cmd);
        const auto t1 = std::chrono::steady_clock::now();
        if (st != guidance::StepStatus::ok) {
          break;
        }
        ns.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count());
      }
    }
    std::sort(ns.begin(), ns.end());
    const auto pct = [&ns](double q) {
      return ns[std::min(ns.size() - 1,
                         static_cast<std::size_t>(q * static_cast<double>(ns.size())))];
    };
    out.row("guidance_cycle_time", c.name, "median", pct(0.5) / 1e3, "us");
    out.row("guidance_cycle_time", c.name, "p99", pct(0.99) / 1e3, "us");
    out.row("guidance_cycle_time", c.name, "max", ns.back() / 1e3, "us");
    out.row("guidance_cycle_time", c.name, "cycles", static_cast<double>(ns.size()), "count");
  }
}

void write_trajectories(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "w");
  if (f == nullptr) {
    throw std::runtime_error("cannot write --trajectory-csv " + path);
  }
  std::fprintf(f,
               "mode,time_s,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps,mass_kg,thrust_n,phase,"
               "time_to_go_s\n");
  for (const auto mode :
       {guidance::TimeToGoMode::constant_vertical_jerk, guidance::TimeToGoMode::minimum_fuel}) {
    LandingScenario sc = divert_scenario(mode, 50.0, 250.0);
    sc.record_trajectory = true;
    const LandingResult r = guidance_run::fly(sc, flat_ground());
    for (const guidance_run::TrajectorySample& s : r.trajectory) {
      std::fprintf(f, "%s,%.3f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.3f,%.2f,%d,%.3f\n", mode_name(mode),
                   s.time_s, s.position_m.x(), s.position_m.y(), s.position_m.z(),
                   s.velocity_mps.x(), s.velocity_mps.y(), s.velocity_mps.z(), s.mass_kg,
                   s.thrust_n.norm(), static_cast<int>(s.phase), s.time_to_go_s);
    }
  }
  std::fclose(f);
}

void speed_vs_error(const Output& out) {
  // The reference: RK4 at 0.5 ms and guidance at 100 Hz.
  const auto scenario = [](double step_s, dynamics::Integrator integrator, double period_s) {
    LandingScenario sc =
        divert_scenario(guidance::TimeToGoMode::constant_vertical_jerk, 50.0, 250.0);
    sc.vehicle.integrator_step_s = step_s;
    sc.vehicle.integrator = integrator;
    sc.vehicle.touchdown_time_tolerance_s = std::min(1e-6, step_s / 10.0);
    sc.guidance_period_s = period_s;
    return sc;
  };
  // Wall time: the median of three runs (the machine is shared).
  const auto timed = [](LandingScenario sc, double& wall_s) {
    sc.record_trajectory = true;
    std::vector<double> walls;
    LandingResult r;
    for (int rep = 0; rep < 3; ++rep) {
      const auto t0 = std::chrono::steady_clock::now();
      r = guidance_run::fly(sc, flat_ground());
      walls.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    }
    std::sort(walls.begin(), walls.end());
    wall_s = walls[1];
    return r;
  };
  // The truth's own error, before guidance feedback hides it: the state 30 s into the flight.
  constexpr double kProbeTimeS = 30.0;
  const auto at_probe = [](const LandingResult& r) {
    for (const guidance_run::TrajectorySample& s : r.trajectory) {
      if (std::abs(s.time_s - kProbeTimeS) < 1e-6) {
        return s;
      }
    }
    return r.trajectory.back();
  };
  double wall_s = 0.0;
  const LandingResult ref = timed(scenario(0.0005, dynamics::Integrator::rk4, 0.01), wall_s);
  // Integrator step at the nominal 10 Hz guidance, against a reference with the same guidance.
  const LandingResult ref10 = timed(scenario(0.0005, dynamics::Integrator::rk4, 0.1), wall_s);
  for (const auto integrator : {dynamics::Integrator::rk4, dynamics::Integrator::euler}) {
    for (const double step_s : {0.001, 0.005, 0.01, 0.02, 0.05, 0.1}) {
      const LandingResult r = timed(scenario(step_s, integrator, 0.1), wall_s);
      const std::string c = std::string(integrator == dynamics::Integrator::rk4 ? "rk4" : "euler") +
                            "/step_" + std::to_string(step_s * 1e3).substr(0, 5) + "ms/10Hz";
      out.row("guidance_integrator_step", c, "touchdown_position_vs_reference",
              (r.touchdown.footpad_centroid_m - ref10.touchdown.footpad_centroid_m).norm(), "m");
      out.row("guidance_integrator_step", c, "touchdown_vertical_speed_vs_reference",
              std::abs(r.touchdown.vertical_speed_mps - ref10.touchdown.vertical_speed_mps), "m/s");
      out.row("guidance_integrator_step", c, "touchdown_error_vs_site", r.position_error_m, "m");
      out.row("guidance_integrator_step", c, "position_at_30s_vs_reference",
              (at_probe(r).position_m - at_probe(ref10).position_m).norm(), "m");
      out.row("guidance_integrator_step", c, "velocity_at_30s_vs_reference",
              (at_probe(r).velocity_mps - at_probe(ref10).velocity_mps).norm(), "m/s");
      out.row("guidance_integrator_step", c, "wall_per_landing", wall_s * 1e3, "ms");
    }
  }
  for (const double rate_hz : {1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0}) {
    const LandingResult r =
        timed(scenario(0.001, dynamics::Integrator::rk4, 1.0 / rate_hz), wall_s);
    const std::string c = "rk4_1ms/" + std::to_string(static_cast<int>(rate_hz)) + "Hz";
    if (!r.landed) {
      out.row("guidance_rate", c, "landed", 0.0, "bool");
      continue;
    }
    out.row("guidance_rate", c, "touchdown_error_vs_site", r.position_error_m, "m");
    out.row("guidance_rate", c, "touchdown_horizontal_speed", r.touchdown.horizontal_speed_mps,
            "m/s");
    out.row("guidance_rate", c, "touchdown_vertical_speed", r.touchdown.vertical_speed_mps, "m/s");
    out.row("guidance_rate", c, "touchdown_tilt", r.touchdown.tilt_rad * kRadToDeg, "deg");
    out.row("guidance_rate", c, "propellant_vs_100Hz", r.propellant_kg - ref.propellant_kg, "kg");
    out.row("guidance_rate", c, "guidance_cpu_per_landing", r.guidance_cpu_s * 1e3, "ms");
    out.row("guidance_rate", c, "wall_per_landing", wall_s * 1e3, "ms");
  }
}

}  // namespace
}  // namespace lidar_hil::guidance_bench

int main(int argc, char** argv) {
  bool json = false;
  std::string section;
  std::string trajectory_csv;
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--json") == 0) {
      json = true;
    } else if (std::strcmp(argv[i], "--section") == 0 && i + 1 < argc) {
      section = argv[++i];
    } else if (std::strcmp(argv[i], "--trajectory-csv") == 0 && i + 1 < argc) {
      trajectory_csv = argv[++i];
    } else {
      std::fprintf(stderr,
                   "usage: %s [--json] [--section closed_loop|cycle_time|speed_vs_error] "
                   "[--trajectory-csv FILE]\n"
                   "unknown argument: %s\n",
                   argv[0], argv[i]);
      return 2;
    }
  }
  if (!section.empty() && section != "closed_loop" && section != "cycle_time" &&
      section != "speed_vs_error") {
    std::fprintf(stderr, "--section must be closed_loop, cycle_time or speed_vs_error, not '%s'\n",
                 section.c_str());
    return 2;
  }
  // One core: pin to the CPU we start on, so the cycle times are one core's.
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(static_cast<unsigned>(sched_getcpu()), &set);
  (void)sched_setaffinity(0, sizeof(set), &set);
  const lidar_hil::guidance_bench::Output out(json);
  try {
    if (!trajectory_csv.empty()) {
      lidar_hil::guidance_bench::write_trajectories(trajectory_csv);
    }
    if (section.empty() || section == "closed_loop") {
      lidar_hil::guidance_bench::closed_loop(out);
    }
    if (section.empty() || section == "cycle_time") {
      lidar_hil::guidance_bench::cycle_time(out);
    }
    if (section.empty() || section == "speed_vs_error") {
      lidar_hil::guidance_bench::speed_vs_error(out);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "guidance_bench: %s\n", e.what());
    return 1;
  }
  return 0;
}
