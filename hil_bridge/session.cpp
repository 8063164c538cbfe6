#include "hil_bridge/session.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <thread>
#include <variant>

#include "hil_bridge/text.hpp"
#include "protocols/body_codec.hpp"
#include "protocols/ccsds.hpp"
#include "protocols/quantization.hpp"
#include "protocols/status_codes.hpp"
#include "protocols/usb_framing.hpp"

namespace lidar_hil::bridge {
namespace {

using Clock = std::chrono::steady_clock;
using protocols::kPositionLsb_m;

// Full scale of the 7-bit intensity code: the echo of a 0.25-reflectance surface at 100 m
// normal incidence with the default link budget (scanning_lidar.hpp) is about 9e-12 J.
constexpr double kIntensityFullScaleJ = 1e-11;

protocols::Vec3Code position_code(const Vec3& p) {
  return protocols::vec3_to_code(p.x(), p.y(), p.z(), kPositionLsb_m);
}

Vec3 position_of(const protocols::Vec3Code& c) {
  return {c.x * kPositionLsb_m, c.y * kPositionLsb_m, c.z * kPositionLsb_m};
}

std::uint16_t samples_per_block(drivers::Framing f) {
  switch (f) {
    case drivers::Framing::usb_bulk:
      return protocols::kUsbSamplesPerBlock;
    case drivers::Framing::ccsds_datagram:
      return protocols::kUdpSamplesPerBlock;
    case drivers::Framing::can_fd:
    case drivers::Framing::can_classic:
      return protocols::kUdpSamplesPerBlock;  // even
  }
  return protocols::kUdpSamplesPerBlock;
}

// A duration or an offset as a Status detail (whole units, saturating).
std::uint32_t detail_of(double v) {
  return static_cast<std::uint32_t>(std::clamp(v, 0.0, 4294967295.0));
}

}  // namespace

std::optional<std::size_t> HeartbeatStats::best() const {
  if (round_trip_s.empty()) return std::nullopt;
  return static_cast<std::size_t>(std::min_element(round_trip_s.begin(), round_trip_s.end()) -
                                  round_trip_s.begin());
}

Session::Session(Simulator& simulator, drivers::MessageChannel& channel, SessionOptions options)
    : sim_(simulator),
      channel_(channel),
      options_(std::move(options)),
      current_site_m_(simulator.planned_site_m()) {}

bool Session::send(const protocols::MessageBody& body, SessionResult& result, const char* what) {
  const auto timeout = std::chrono::duration_cast<std::chrono::nanoseconds>(
      std::chrono::duration<double>(options_.reply_timeout_s));
  const drivers::ChannelStatus s = channel_.send_blocking(body, timeout);
  if (s == drivers::ChannelStatus::ok) {
    return true;
  }
  result.error =
      std::string("could not send ") + what + ": " + std::string(drivers::to_string(s)) +
      (s == drivers::ChannelStatus::timed_out
           ? " (the link stayed full for " + seconds(options_.reply_timeout_s) +
                 ": the target is not reading)"
           : " (link " + std::string(drivers::to_string(channel_.last_link_status())) + ")");
  return false;
}

void Session::on_site_report(const protocols::SiteReport& report, SessionResult& result) {
  current_site_m_ = position_of(report.site_mm);
  result.final_site_m = current_site_m_;
  if (report.retarget) {
    ++result.redesignations;
  }
  for (ScanRecord& r : result.scans) {
    if (r.scan_id == report.scan_id) {
      r.decided = true;
      r.site_after_m = current_site_m_;
      r.retarget = report.retarget;
      r.site_safe = report.safe;
      r.cost = report.cost_micro * protocols::kCostLsb;
    }
  }
}

protocols::Status Session::status(protocols::Severity severity, std::uint16_t code,
                                  std::uint32_t detail) const {
  protocols::Status st;
  st.time_ns = protocols::time_to_ns(sim_.state().time_s);
  st.severity = severity;
  st.code = code;
  st.detail = detail;
  channel_.stamp_receive_counters(st);
  return st;
}

protocols::Heartbeat Session::next_heartbeat(SessionResult& result) {
  protocols::Heartbeat hb;
  hb.transmit_time_ns = options_.wall_clock_ns();
  hb.echo_origin_time_ns = target_heartbeat_.transmit_time_ns;
  hb.echo_receive_time_ns = target_heartbeat_arrival_ns_;
  hb.mode = options_.clock == ClockMode::lockstep ? 1 : 2;
  heartbeats_sent_.add(hb.transmit_time_ns);
  ++result.heartbeats.sent;
  return hb;
}

bool Session::on_message(const protocols::Message& m, SessionResult& result, bool may_send) {
  if (const auto* r = std::get_if<protocols::ScanRequest>(&m.body)) {
    pending_request_ = *r;
  } else if (const auto* sr = std::get_if<protocols::SiteReport>(&m.body)) {
    on_site_report(*sr, result);
  } else if (const auto* st = std::get_if<protocols::Status>(&m.body)) {
    result.target_scans_incomplete += st->code == protocols::kStatusScanIncomplete ? 1 : 0;
    result.target_scans_crc_mismatch += st->code == protocols::kStatusScanCrcMismatch ? 1 : 0;
    result.target_hazard_faults += st->code == protocols::kStatusHazardFault ? 1 : 0;
    result.target_nav_refused += st->code == protocols::kStatusGuidanceFault ? 1 : 0;
    result.heartbeats.target_peer_silent += st->code == protocols::kStatusPeerSilent ? 1 : 0;
    result.heartbeats.target_clock_unsynced += st->code == protocols::kStatusClockUnsynced ? 1 : 0;
    result.target_rx_bad = st->rx_bad;
    result.target_rx_lost = st->rx_lost;
  } else if (const auto* hb = std::get_if<protocols::Heartbeat>(&m.body)) {
    const std::uint64_t t4 = options_.wall_clock_ns();
    target_heartbeat_ = *hb;
    target_heartbeat_arrival_ns_ = t4;
    const protocols::TimeTransfer tt = protocols::heartbeat_time_transfer(*hb, t4);
    if (!heartbeats_sent_.echoed_by(*hb) || !tt.valid || tt.round_trip_ns < 0) {
      return true;  // not an echo we can use
    }
    HeartbeatStats& h = result.heartbeats;
    h.round_trip_s.push_back(static_cast<double>(tt.round_trip_ns) * 1e-9);
    h.offset_s.push_back(static_cast<double>(tt.offset_ns) * 1e-9);
    const std::size_t b = *h.best();
    const protocols::TimeTransfer best{std::llround(h.offset_s[b] * 1e9),
                                       std::llround(h.round_trip_s[b] * 1e9), true};
    if (may_send && !h.clock_unsynced_sent &&
        protocols::clock_offset_beyond(best, std::llround(options_.clock_offset_limit_s * 1e9))) {
      h.clock_unsynced_sent = true;
      if (!send(status(protocols::Severity::kWarning, protocols::kStatusClockUnsynced,
                       detail_of(std::abs(h.offset_s[b]) * 1e6)),
                result, "Status clock unsynced")) {
        return false;
      }
    }
  }
  return true;
}

bool Session::await_command(const protocols::NavState& nav, protocols::ThrustCommand& command,
                            SessionResult& result) {
  const std::uint64_t time_ns = nav.time_ns;
  const auto deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                           std::chrono::duration<double>(options_.reply_timeout_s));
  const auto retransmit_every = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(options_.nav_retransmit_s));
  auto retransmit_at = Clock::now() + retransmit_every;
  const auto peer_timeout = std::chrono::duration_cast<Clock::duration>(
      std::chrono::duration<double>(options_.peer_timeout_s));
  protocols::Message m;
  for (;;) {
    const auto now = Clock::now();
    if (now >= retransmit_at && now < deadline) {
      if (!send(nav, result, "NavState")) return false;
      ++result.nav_retransmissions;
      retransmit_at = now + retransmit_every;
    }
    if (options_.peer_timeout_s > 0.0 && !silence_reported_ && now - last_heard_ >= peer_timeout) {
      silence_reported_ = true;
      ++result.heartbeats.peer_silent_sent;
      const double silent_ms = std::chrono::duration<double, std::milli>(now - last_heard_).count();
      if (!send(status(protocols::Severity::kWarning, protocols::kStatusPeerSilent,
                       detail_of(silent_ms)),
                result, "Status peer silent")) {
        return false;
      }
    }
    if (now >= deadline) {
      result.error =
          "the target did not answer NavState t = " + seconds(protocols::ns_to_time(time_ns)) +
          " with a ThrustCommand within " + seconds(options_.reply_timeout_s);
      return false;
    }
    auto wake = std::min(deadline, retransmit_at);
    if (options_.peer_timeout_s > 0.0 && !silence_reported_) {
      wake = std::min(wake, last_heard_ + peer_timeout);
    }
    const drivers::ChannelStatus s =
        channel_.receive_blocking(m, std::max(wake - now, Clock::duration{0}));
    if (s == drivers::ChannelStatus::timed_out) {
      continue;
    }
    if (s == drivers::ChannelStatus::link_error) {
      result.error = "the link failed while waiting for the ThrustCommand of t = " +
                     seconds(protocols::ns_to_time(time_ns)) + " (" +
                     std::string(drivers::to_string(channel_.last_link_status())) + ")";
      return false;
    }
    last_heard_ = Clock::now();  // a frame the channel refused is still the target speaking
    silence_reported_ = false;
    if (s != drivers::ChannelStatus::ok) {
      continue;  // counted by the channel
    }
    if (const auto* c = std::get_if<protocols::ThrustCommand>(&m.body)) {
      if (c->time_ns == time_ns) {
        command = *c;
        return true;
      }
      continue;
    }
    if (!on_message(m, result, true)) {
      return false;
    }
    if (const auto* st = std::get_if<protocols::Status>(&m.body);
        st != nullptr && st->code == protocols::kStatusGuidanceFault && st->time_ns == time_ns) {
      result.error = "the target refused NavState t = " + seconds(protocols::ns_to_time(time_ns)) +
                     " (Status guidance fault, " + protocols::nav_refusal_name(st->detail) + ")";
      return false;
    }
  }
}

bool Session::start_scan(const protocols::ScanRequest& r, double start_time_s,
                         SessionResult& result) {
  const LandingConfig& cfg = sim_.config();
  const int n = std::clamp<int>(r.samples_per_line, 2, 1000);
  const int m = std::clamp<int>(r.lines, 2, 1000);
  const double fov_rad = r.fov_theta_nrad * protocols::kFovLsb_rad;
  ActiveScan a;
  a.scan_id = r.scan_id;
  a.start_time_s = start_time_s;
  a.end_time_s = start_time_s + sim_.scan_duration_s(n, m);
  a.site_before_m = current_site_m_;
  a.scan = sim_.begin_scan(r.scan_id, start_time_s, n, m, fov_rad);
  a.quantization.range_lsb_m = cfg.lidar.range_resolution_m;
  a.quantization.angle_lsb_rad = cfg.lidar.pointing_resolution_deg * std::numbers::pi / 180.0;

  const lidar::SensorPose first_pose = sim_.sensor_pose(start_time_s);
  protocols::ScanHeader h;
  h.scan_id = r.scan_id;
  h.start_time_ns = protocols::time_to_ns(start_time_s);
  h.pulse_period_ns = static_cast<std::uint32_t>(std::lround(1e9 / cfg.lidar.sample_rate_hz));
  h.sensor_position_mm = position_code(first_pose.position_m);
  h.sensor_attitude = protocols::quat_to_code(first_pose.q_LS.w(), first_pose.q_LS.x(),
                                              first_pose.q_LS.y(), first_pose.q_LS.z());
  const dynamics::VehicleState& now = sim_.state();
  h.sensor_velocity_um_s =
      protocols::vec3_to_code(now.velocity_mps.x(), now.velocity_mps.y(), now.velocity_mps.z(),
                              protocols::kVelocityLsb_m_s);
  h.samples_per_line = static_cast<std::uint16_t>(n);
  h.lines = static_cast<std::uint16_t>(m);
  h.fov_theta_nrad = protocols::to_code_u32(fov_rad, protocols::kFovLsb_rad);
  h.fov_phi_nrad = h.fov_theta_nrad;
  h.quantization = a.quantization;
  a.header = h;
  if (!send(h, result, "ScanHeader")) return false;

  ScanRecord rec;
  rec.scan_id = r.scan_id;
  rec.start_time_s = start_time_s;
  rec.altitude_m = first_pose.position_m.z() - 1.0 - sim_.planned_site_m().z();
  rec.sensor_position_m = first_pose.position_m;
  rec.site_before_m = current_site_m_;
  result.scans.push_back(std::move(rec));
  active_ = std::move(a);
  return true;
}

bool Session::advance_scan(SessionResult& result) {
  ActiveScan& a = *active_;
  (void)sim_.trace_flown(a.scan);
  const std::size_t total =
      static_cast<std::size_t>(a.scan.columns) * static_cast<std::size_t>(a.scan.rows);
  const bool complete = a.scan.samples.size() == total;
  const std::uint16_t per_block = samples_per_block(channel_.framing());
  protocols::SampleBlock block;
  while (a.sent < a.scan.samples.size()) {
    const std::size_t n = std::min<std::size_t>(per_block, a.scan.samples.size() - a.sent);
    if (n < per_block && !complete) break;  // the rest goes out with the next step's pulses
    const std::size_t first = a.sent;
    if (options_.clock == ClockMode::real_time) {
      // Released at the wall-clock time of the block's last pulse, as the sensor would.
      const auto release =
          wall_start_ + std::chrono::duration_cast<Clock::duration>(
                            std::chrono::duration<double>(a.scan.samples[first + n - 1].time_s));
      std::this_thread::sleep_until(release);
      result.pacing.block_lateness_s.push_back(
          std::chrono::duration<double>(Clock::now() - release).count());
    }
    block.scan_id = a.scan_id;
    block.first_sample_index = static_cast<std::uint32_t>(first);
    block.count = static_cast<std::uint16_t>(n);
    for (std::size_t i = 0; i < n; ++i) {
      const lidar::LidarSample& s = a.scan.samples[first + i];
      std::uint8_t flags = 0;
      if ((s.flags & lidar::kSampleValid) == 0) flags |= protocols::kFlagNoReturn;
      if ((s.flags & lidar::kSampleMultipleReturns) != 0) flags |= protocols::kFlagMultipleReturn;
      a.valid += (s.flags & lidar::kSampleValid) != 0 ? 1 : 0;
      block.samples[i] = protocols::sample_to_code(
          s.range_m, s.theta_rad, s.phi_rad, std::min(1.0, s.intensity_J / kIntensityFullScaleJ),
          flags, a.quantization);
    }
    drivers::add_carried_samples(a.crc, channel_.framing(), a.header, block.first_sample_index,
                                 std::span<const protocols::SampleCode>(block.samples.data(), n));
    if (!send(block, result, "SampleBlock")) return false;
    a.sent += n;
  }
  if (!complete) return true;

  protocols::ScanEnd end;
  end.scan_id = a.scan_id;
  end.sample_count = static_cast<std::uint32_t>(a.scan.samples.size());
  end.samples_crc32c = a.crc.value();
  end.end_time_ns = protocols::time_to_ns(a.end_time_s);
  if (!send(end, result, "ScanEnd")) return false;
  for (ScanRecord& rec : result.scans) {
    if (rec.scan_id != a.scan_id) continue;
    rec.samples = static_cast<int>(a.scan.samples.size());
    rec.samples_valid = a.valid;
    if (options_.keep_scans) rec.scan = std::move(a.scan);
  }
  active_.reset();
  return true;
}

bool Session::handshake(SessionResult& result) {
  const auto deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                           std::chrono::duration<double>(options_.reply_timeout_s));
  protocols::Message m;
  while (Clock::now() < deadline) {
    // The target may not be listening yet: errors are retried.
    (void)channel_.send(next_heartbeat(result));
    const auto until = std::min(deadline, Clock::now() + std::chrono::milliseconds(100));
    while (Clock::now() < until) {
      const drivers::ChannelStatus s = channel_.receive_blocking(m, until - Clock::now());
      if (s == drivers::ChannelStatus::ok && std::holds_alternative<protocols::Heartbeat>(m.body)) {
        last_heard_ = Clock::now();
        return on_message(m, result, true);
      }
      if (s == drivers::ChannelStatus::link_error) {
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
      }
    }
  }
  result.error = "the target did not answer a Heartbeat within " +
                 seconds(options_.reply_timeout_s) + " (is it running, on this link?)";
  return false;
}

SessionResult Session::run() {
  SessionResult result;
  result.final_site_m = current_site_m_;  // the planned site, until the target reports one
  const auto wall_start = Clock::now();
  wall_start_ = wall_start;
  if (!handshake(result)) {
    result.wall_time_s = std::chrono::duration<double>(Clock::now() - wall_start).count();
    return result;
  }
  const double dt = options_.step_s;
  double next_progress_s = 0.0;
  int heartbeats_due = 1;  // the handshake's was the first

  for (int step = 0;; ++step) {
    const double t = step * dt;
    if (options_.clock == ClockMode::real_time) {
      const auto release = wall_start + std::chrono::duration_cast<Clock::duration>(
                                            std::chrono::duration<double>(t));
      std::this_thread::sleep_until(release);
      const double late_s = std::chrono::duration<double>(Clock::now() - release).count();
      result.pacing.step_lateness_s.push_back(late_s);
      if (late_s > dt) ++result.pacing.overruns;
    }
    const dynamics::VehicleState& s = sim_.state();
    if (options_.progress && t >= next_progress_s) {
      options_.progress(t, s.position_m.z() - 1.0 - sim_.planned_site_m().z());
      next_progress_s += 1.0;
    }

    // Before the NavState, so that the echo comes back while the command is awaited (the round
    // trip is then the link's and the target's, not our own work's).
    if (options_.heartbeat_period_s > 0.0 && t >= heartbeats_due * options_.heartbeat_period_s) {
      ++heartbeats_due;
      if (!send(next_heartbeat(result), result, "Heartbeat")) break;
    }
    protocols::NavState nav;
    nav.time_ns = protocols::time_to_ns(t);
    nav.position_mm = position_code(s.position_m);
    nav.velocity_um_s = protocols::vec3_to_code(s.velocity_mps.x(), s.velocity_mps.y(),
                                                s.velocity_mps.z(), protocols::kVelocityLsb_m_s);
    nav.attitude =
        protocols::quat_to_code(s.attitude.w(), s.attitude.x(), s.attitude.y(), s.attitude.z());
    nav.mass_g = protocols::to_code_u32(s.mass_kg, protocols::kMassLsb_kg);
    if (!send(nav, result, "NavState")) break;

    protocols::ThrustCommand command;
    if (!await_command(nav, command, result)) break;
    const Vec3 accel(command.acceleration_um_s2.x * protocols::kAccelerationLsb_m_s2,
                     command.acceleration_um_s2.y * protocols::kAccelerationLsb_m_s2,
                     command.acceleration_um_s2.z * protocols::kAccelerationLsb_m_s2);
    sim_.command(command.engine_on, accel * s.mass_kg);

    const double t_next = (step + 1) * dt;
    const bool landed = sim_.advance_to(t_next);
    result.steps = step + 1;
    result.sim_time_s = sim_.state().time_s;

    if (active_ && !landed) {
      if (!advance_scan(result)) break;
    }
    if (options_.free_running_period_s > 0.0 && !active_ && !landed &&
        t_next >= next_free_scan_s_) {
      // The lidar scans on its own schedule; the target takes whatever arrives.
      protocols::ScanRequest own;
      own.scan_id = next_free_scan_id_++;
      own.samples_per_line = static_cast<std::uint16_t>(options_.free_running_samples);
      own.lines = own.samples_per_line;
      own.fov_theta_nrad =
          protocols::to_code_u32(options_.free_running_fov_rad, protocols::kFovLsb_rad);
      own.fov_phi_nrad = own.fov_theta_nrad;
      pending_request_ = own;
      next_free_scan_s_ = t_next + options_.free_running_period_s;
    }
    if (pending_request_ && !active_ && !landed) {
      const protocols::ScanRequest request = *pending_request_;
      pending_request_.reset();
      if (!start_scan(request, t_next, result)) break;
      if (!advance_scan(result)) break;  // the pulse at t_next is already flown
    }
    if (landed) {
      result.completed = true;
      break;
    }
    if (t_next > options_.max_flight_time_s) {
      result.error = "no touchdown after " + seconds(options_.max_flight_time_s) +
                     " of flight (max_flight_time_s)";
      break;
    }
  }
  if (options_.before_close) options_.before_close();
  (void)channel_.send(
      status(protocols::Severity::kInfo, protocols::kStatusSessionEnd, result.completed ? 1 : 0));
  // Reports that crossed the touchdown still count. On classic CAN the closing Status is a
  // multi-frame ISO-TP transfer: it is only out once the target's flow control has come in.
  protocols::Message m;
  const auto close_deadline =
      Clock::now() + std::chrono::duration_cast<Clock::duration>(
                         std::chrono::duration<double>(options_.reply_timeout_s));
  for (;;) {
    const drivers::ChannelStatus s = channel_.receive(m);
    if (s == drivers::ChannelStatus::ok) {
      (void)on_message(m, result, false);
      continue;
    }
    if (s == drivers::ChannelStatus::link_error || channel_.flush() ||
        Clock::now() >= close_deadline) {
      break;
    }
    (void)channel_.link().wait_readable(std::chrono::milliseconds(1));
  }
  result.wall_time_s = std::chrono::duration<double>(Clock::now() - wall_start).count();
  result.channel = channel_.counters();
  result.received_from_target = channel_.total_counts();
  result.frames_sent = channel_.link().counters().sent;
  result.frames_received = channel_.link().counters().received;
  return result;
}

}  // namespace lidar_hil::bridge
