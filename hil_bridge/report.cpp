#include "hil_bridge/report.hpp"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iomanip>
#include <numbers>
#include <sstream>
#include <stdexcept>
#include <unistd.h>

#include <nlohmann/json.hpp>
#include <system_error>

namespace lidar_hil::bridge {
namespace {

using nlohmann::json;
constexpr double kDegree = std::numbers::pi / 180.0;

json vec(const Vec3& v) { return json::array({v.x(), v.y(), v.z()}); }

// The link as the user named it: its kind, or an external target's link specification.
std::string link_text(const LandingConfig& config) {
  return config.target == TargetMode::external ? config.target_link : to_string(config.link);
}

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const double pos = p * static_cast<double>(v.size() - 1);
  const auto i = static_cast<std::size_t>(pos);
  const double f = pos - static_cast<double>(i);
  return i + 1 < v.size() ? v[i] * (1 - f) + v[i + 1] * f : v[i];
}

void write_text(const std::filesystem::path& path, const std::string& text) {
  std::ofstream out(path);
  out << text;
  if (!out) throw std::runtime_error("report: cannot write '" + path.string() + "'");
}

void write_trajectory_csv(const std::filesystem::path& path,
                          const std::vector<TrajectoryPoint>& trajectory) {
  std::ofstream out(path);
  out << "time_s,x_m,y_m,z_m,vx_mps,vy_mps,vz_mps,mass_kg,fx_n,fy_n,fz_n,engine_on\n";
  out << std::setprecision(10);
  for (const TrajectoryPoint& p : trajectory) {
    out << p.time_s << ',' << p.position_m.x() << ',' << p.position_m.y() << ',' << p.position_m.z()
        << ',' << p.velocity_mps.x() << ',' << p.velocity_mps.y() << ',' << p.velocity_mps.z()
        << ',' << p.mass_kg << ',' << p.thrust_n.x() << ',' << p.thrust_n.y() << ','
        << p.thrust_n.z() << ',' << (p.engine_on ? 1 : 0) << '\n';
  }
  if (!out) throw std::runtime_error("report: cannot write '" + path.string() + "'");
}

// trajectory.png through Debian's python3-matplotlib (/usr/bin/python3, not a pyenv shim:
// scripts/plot_trajectory.py); a missing python or
// matplotlib is reported, not fatal: the CSV holds the same data.
void plot_trajectory(const std::filesystem::path& dir) {
  const std::filesystem::path script =
      std::filesystem::path(LIDAR_HIL_SOURCE_DIR) / "scripts" / "plot_trajectory.py";
  const std::string command = "/usr/bin/python3 '" + script.string() + "' '" + dir.string() + "'";
  if (std::system(command.c_str()) != 0) {  // NOLINT(cert-env33-c): a fixed, quoted command
    std::fprintf(stderr, "report: trajectory.png not written (%s failed)\n", command.c_str());
  }
}

}  // namespace

json summary_json(const LandingConfig& config, const LandingOutcome& o, double wall_time_s) {
  json j;
  j["config"] = to_json(config);
  j["landed"] = o.landed;
  j["error"] = o.session.error;
  j["truly_safe"] = o.landed && o.judgement.truly_safe;
  j["wall_time_s"] = wall_time_s;
  j["session_wall_time_s"] = o.session.wall_time_s;
  j["sim_time_s"] = o.session.sim_time_s;
  j["steps"] = o.session.steps;
  j["planned_site_m"] = vec(o.planned_site_m);
  j["final_site_m"] = vec(o.session.final_site_m);
  j["redesignations"] = o.session.redesignations;
  j["propellant_used_kg"] = o.propellant_used_kg;
  if (o.landed) {
    const dynamics::TouchdownReport& t = o.touchdown;
    j["touchdown"] = {{"time_s", t.time_s},
                      {"footpad_centroid_m", vec(t.footpad_centroid_m)},
                      {"horizontal_speed_mps", t.horizontal_speed_mps},
                      {"vertical_speed_mps", t.vertical_speed_mps},
                      {"tilt_deg", t.tilt_rad / kDegree},
                      {"ground_tilt_deg", t.ground_tilt_rad / kDegree},
                      {"mass_kg", t.mass_kg}};
    const LandingJudgement& g = o.judgement;
    j["truth"] = {{"slope_deg", g.site_truth.slope_rad / kDegree},
                  {"roughness_m", g.site_truth.roughness_m},
                  {"on_map", g.site_truth.on_map},
                  {"distance_to_nearest_hazard_m", g.distance_to_nearest_hazard_m},
                  {"miss_distance_m", g.miss_distance_m},
                  {"within_touchdown_limits", g.within_touchdown_limits},
                  {"beyond_touchdown_limits", g.beyond_limits}};
  }
  json scans = json::array();
  for (const ScanRecord& s : o.session.scans) {
    scans.push_back({{"scan_id", s.scan_id},
                     {"start_time_s", s.start_time_s},
                     {"altitude_m", s.altitude_m},
                     {"samples", s.samples},
                     {"samples_valid", s.samples_valid},
                     {"decided", s.decided},
                     {"retarget", s.retarget},
                     {"site_safe", s.site_safe},
                     {"cost", s.cost},
                     {"site_before_m", vec(s.site_before_m)},
                     {"site_after_m", vec(s.site_after_m)}});
  }
  j["scans"] = scans;
  const drivers::ChannelCounters& c = o.session.channel;
  json sent = json::object();
  json received = json::object();
  const char* names[] = {"",         "ScanRequest",   "ScanHeader", "SampleBlock", "ScanEnd",
                         "NavState", "ThrustCommand", "SiteReport", "Heartbeat",   "Status"};
  for (std::size_t k = 1; k < protocols::kKindCount; ++k) {
    if (c.sent[k] != 0) sent[names[k]] = c.sent[k];
    if (c.received[k] != 0) received[names[k]] = c.received[k];
  }
  j["link"] = {{"kind", link_text(config)},
               {"frames_sent", o.session.frames_sent},
               {"frames_received", o.session.frames_received},
               {"messages_sent", sent},
               {"messages_received", received},
               {"decode_rejected", c.decode.rejected()},
               {"lost_from_target", o.session.received_from_target.lost},
               {"nav_retransmissions", o.session.nav_retransmissions}};
  if (config.faults.any()) {
    const auto stats = [](const drivers::FaultStats& f) {
      return json{{"frames", f.frames},
                  {"dropped", f.dropped},
                  {"window_dropped", f.window_dropped},
                  {"duplicated", f.duplicated},
                  {"reordered", f.reordered},
                  {"corrupted", f.corrupted}};
    };
    json faults = {{"direction", to_string(config.faults.direction)}};
    if (config.faults.to_target()) faults["to_target"] = stats(o.faults);
    // A target process draws its side's faults itself and keeps the figures.
    if (config.faults.to_emulator() && config.target == TargetMode::thread) {
      faults["to_emulator"] = stats(o.target_faults);
    }
    j["faults"] = faults;
  }
  // What the target said over the link, for any target; its own counters only when it ran as a
  // thread of this process (a process or an external target keeps its own).
  json target = {{"mode", to_string(config.target)},
                 {"exit", o.target_exit},
                 {"reported_scans_incomplete", o.session.target_scans_incomplete},
                 {"reported_scans_crc_mismatch", o.session.target_scans_crc_mismatch},
                 {"reported_hazard_faults", o.session.target_hazard_faults},
                 {"reported_nav_refused", o.session.target_nav_refused},
                 {"reported_rx_bad", o.session.target_rx_bad},
                 {"reported_rx_lost", o.session.target_rx_lost}};
  if (config.target == TargetMode::thread) {
    const target::AssemblyCounters& a = o.target_assembly;
    target["scans_processed"] = o.target_counters.scans_processed;
    target["scans_complete"] = a.scans_complete;
    target["scans_partial"] = a.scans_partial;
    target["samples_received"] = a.samples_received;
    target["samples_missing"] = a.samples_missing;
    target["samples_duplicated"] = a.samples_duplicated;
    target["scans_crc_mismatch"] = a.scans_crc_mismatch;
    target["redesignations"] = o.target_counters.redesignations;
    target["sites_not_in_map"] = o.target_counters.sites_not_in_map;
    target["candidates_unreachable"] = o.target_counters.candidates_unreachable;
    target["redesignations_unreachable"] = o.target_counters.redesignations_unreachable;
    target["redesignations_at_limits"] = o.target_counters.redesignations_at_limits;
    target["unreachable_sites"] = o.target_counters.unreachable_sites;
    target["guidance_faults"] = o.target_counters.guidance_faults;
    target["nav_refused"] = o.target_counters.nav_rejected;
    target["nav_duplicates"] = o.target_counters.nav_duplicates;
    target["nav_answered_again"] = o.target_counters.nav_answered_again;
  }
  j["target"] = target;
  if (!config.record_path.empty()) {
    j["recording"] = {{"path", config.record_path.string()}, {"frames", o.recorded_frames}};
  }
  {
    const HeartbeatStats& h = o.session.heartbeats;
    json hb = {{"sent", h.sent},
               {"round_trips", h.round_trip_s.size()},
               {"clock_unsynced_sent", h.clock_unsynced_sent},
               {"peer_silent_sent", h.peer_silent_sent},
               {"target_reported_peer_silent", h.target_peer_silent},
               {"target_reported_clock_unsynced", h.target_clock_unsynced}};
    if (const auto b = h.best()) {
      hb["round_trip_min_us"] = 1e6 * percentile(h.round_trip_s, 0.0);
      hb["round_trip_p50_us"] = 1e6 * percentile(h.round_trip_s, 0.5);
      hb["round_trip_max_us"] = 1e6 * percentile(h.round_trip_s, 1.0);
      hb["clock_offset_us"] = 1e6 * h.offset_s[*b];              // the target's clock ahead of ours
      hb["clock_offset_bound_us"] = 0.5e6 * h.round_trip_s[*b];  // within this of the truth
    }
    j["heartbeats"] = hb;
  }
  if (config.clock == ClockMode::real_time) {
    const std::vector<double>& late = o.session.pacing.step_lateness_s;
    const std::vector<double>& blocks = o.session.pacing.block_lateness_s;
    j["pacing"] = {{"steps", late.size()},
                   {"lateness_p50_ms", 1e3 * percentile(late, 0.5)},
                   {"lateness_p99_ms", 1e3 * percentile(late, 0.99)},
                   {"lateness_max_ms", 1e3 * percentile(late, 1.0)},
                   {"blocks", blocks.size()},
                   {"block_lateness_p50_ms", 1e3 * percentile(blocks, 0.5)},
                   {"block_lateness_p99_ms", 1e3 * percentile(blocks, 0.99)},
                   {"block_lateness_max_ms", 1e3 * percentile(blocks, 1.0)},
                   {"overruns", o.session.pacing.overruns}};
  }
  return j;
}

std::string text_summary(const LandingConfig& config, const LandingOutcome& o, double wall_time_s) {
  std::ostringstream s;
  s << std::fixed << std::setprecision(2);
  s << "\n== lidar-hil landing: seed " << config.scene.seed << ", rock density "
    << config.scene.rock_density << ", link " << link_text(config) << ", "
    << to_string(config.clock) << "\n";
  if (!o.session.error.empty()) s << "   ERROR: " << o.session.error << "\n";
  if (!o.landed) {
    s << "   no touchdown after " << o.session.sim_time_s << " s\n";
  } else {
    const dynamics::TouchdownReport& t = o.touchdown;
    const LandingJudgement& g = o.judgement;
    s << "   landed "
      << (g.truly_safe                                       ? "SAFELY"
          : !g.site_truth.safe && !g.within_touchdown_limits ? "HARD, ON A HAZARD"
          : !g.site_truth.safe                               ? "ON A HAZARD"
                                                             : "HARD")
      << " at (" << t.footpad_centroid_m.x() << ", " << t.footpad_centroid_m.y() << ") m after "
      << t.time_s << " s\n";
    if (!g.within_touchdown_limits) {
      s << "   beyond the vehicle's touchdown limits: " << g.beyond_limits << "\n";
    }
    s << "   truth there: slope " << o.judgement.site_truth.slope_rad / kDegree
      << " deg, roughness " << o.judgement.site_truth.roughness_m << " m; nearest hazard "
      << o.judgement.distance_to_nearest_hazard_m << " m away\n";
    s << "   touchdown: horizontal " << t.horizontal_speed_mps << " m/s, vertical "
      << t.vertical_speed_mps << " m/s, tilt " << t.tilt_rad / kDegree << " deg; "
      << o.judgement.miss_distance_m << " m from the chosen site\n";
  }
  s << "   redesignations " << o.session.redesignations << " over " << o.session.scans.size()
    << " scans; propellant " << o.propellant_used_kg << " kg\n";
  s << "   link: " << o.session.frames_sent << " frames out, " << o.session.frames_received
    << " in; target reported " << o.session.target_scans_incomplete << " scans incomplete, "
    << o.session.target_scans_crc_mismatch << " with a CRC mismatch, "
    << o.session.target_hazard_faults << " it could not map";
  if (config.target == TargetMode::thread) {  // the in-process target's own counters
    s << " (" << o.target_assembly.samples_missing << " samples missing)";
  }
  if (o.session.nav_retransmissions != 0 || o.session.target_nav_refused != 0) {
    s << "; NavState sent again " << o.session.nav_retransmissions << " times, refused "
      << o.session.target_nav_refused;
    if (config.target == TargetMode::thread) {
      s << " (answered again " << o.target_counters.nav_answered_again << ")";
    }
  }
  s << "\n";
  const HeartbeatStats& h = o.session.heartbeats;
  if (const auto b = h.best()) {
    s << std::setprecision(0) << "   heartbeats: " << h.round_trip_s.size() << " round trips, "
      << 1e6 * percentile(h.round_trip_s, 0.0) << " / " << 1e6 * percentile(h.round_trip_s, 0.5)
      << " / " << 1e6 * percentile(h.round_trip_s, 1.0) << " us (min / median / max); target clock "
      << std::setprecision(1) << std::showpos << 1e6 * h.offset_s[*b] << std::noshowpos << " +- "
      << 0.5e6 * h.round_trip_s[*b] << " us from ours"
      << (h.clock_unsynced_sent ? " (reported unsynced)" : "")
      << (h.target_clock_unsynced > 0 ? " (the target reported ours unsynced)" : "")
      << std::setprecision(2);
    if (h.peer_silent_sent + h.target_peer_silent > 0) {
      s << "; the target fell silent " << h.peer_silent_sent << " times, and reported us silent "
        << h.target_peer_silent << " times";
    }
    s << "\n";
  }
  if (!config.record_path.empty()) {
    s << "   recorded " << o.recorded_frames << " frames to " << config.record_path.string()
      << "\n";
  }
  s << "   wall time " << wall_time_s << " s (session " << o.session.wall_time_s
    << " s); report in " << config.report_dir.string() << "\n";
  return s.str();
}

void prepare_report_dir(const LandingConfig& config) {
  const std::filesystem::path& dir = config.report_dir;
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec) throw std::runtime_error("report: cannot create '" + dir.string() + "': " + ec.message());
  if (::access(dir.c_str(), W_OK | X_OK) != 0) {
    throw std::runtime_error("report: cannot write in '" + dir.string() +
                             "': " + std::generic_category().message(errno));
  }
}

void write_report(const LandingConfig& config, const LandingOutcome& o, double wall_time_s) {
  prepare_report_dir(config);
  const std::filesystem::path dir = config.report_dir;
  write_text(dir / "summary.json", summary_json(config, o, wall_time_s).dump(2) + "\n");
  write_text(dir / "summary.txt", text_summary(config, o, wall_time_s));
  write_trajectory_csv(dir / "trajectory.csv", o.trajectory);
  for (const auto& [scan_id, image] : o.scan_pictures) {
    char name[32];
    std::snprintf(name, sizeof name, "scan_%03u.png", scan_id);
    imaging::write_png((dir / name).string(), image);
  }
  plot_trajectory(dir);
}

}  // namespace lidar_hil::bridge
