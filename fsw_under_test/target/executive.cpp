#include "fsw_under_test/target/executive.hpp"

#include <algorithm>
#include <cmath>
#include <span>
#include <variant>

#include "protocols/quantization.hpp"
#include "protocols/status_codes.hpp"

namespace lidar_hil::target {
namespace {

using protocols::kPositionLsb_m;
using protocols::kQuaternionLsb;
using protocols::kVelocityLsb_m_s;

Eigen::Vector3d vec_of(const protocols::Vec3Code& c, double lsb) {
  return {c.x * lsb, c.y * lsb, c.z * lsb};
}

}  // namespace

protocols::Message* Outbox::push() {
  if (size_ >= kCapacity) {
    return nullptr;
  }
  return &messages_[static_cast<std::size_t>(size_++)];
}

ExecutiveConfigError check_config(const ExecutiveConfig& c) {
  if (!(c.scan_period_s > 0.0 && c.scan_period_s <= 60.0)) {
    return {"scan_period_s", "(0, 60] s"};
  }
  if (c.samples_per_line < 2 || c.lines < 2) {
    return {"samples_per_line/lines", "[2, 65535]"};
  }
  if (static_cast<long long>(c.samples_per_line) * c.lines > c.hazard.max_samples) {
    return {"samples_per_line*lines", "<= hazard.max_samples"};
  }
  if (!(c.field_of_view_rad > 0.0 && c.field_of_view_rad < 1.0)) {
    return {"field_of_view_rad", "(0, 1) rad"};
  }
  if (!(c.min_redesignation_height_m >= 0.0 && c.min_redesignation_height_m < 1e4)) {
    return {"min_redesignation_height_m", "[0, 10000) m"};
  }
  if (!(c.scan_grace_s > 0.0 && c.scan_grace_s <= 10.0)) {
    return {"scan_grace_s", "(0, 10] s"};
  }
  if (!(c.scan_request_timeout_s > 0.0 && c.scan_request_timeout_s <= 600.0)) {
    return {"scan_request_timeout_s", "(0, 600] s"};
  }
  if (!c.initial_site_m.allFinite()) {
    return {"initial_site_m", "finite"};
  }
  if (c.pose_capacity < 8 || c.pose_capacity > 100000) {
    return {"pose_capacity", "[8, 100000]"};
  }
  return {};
}

ExecutiveConfigError Executive::initialise(const ExecutiveConfig& config) {
  initialised_ = false;
  if (const ExecutiveConfigError e = check_config(config); !e.ok()) {
    return e;
  }
  if (const hazard::ConfigError e = detector_.initialise(config.hazard); !e.ok()) {
    return {e.field, e.allowed};
  }
  switch (guidance_.configure(config.guidance)) {
    case guidance::ConfigStatus::ok:
      break;
    case guidance::ConfigStatus::bad_limits:
      return {
          "guidance.limits",
          "max_thrust_n > 0 N, min_throttle [0, 1), cone_half_angle_rad (0, pi/2), isp_s > 0 s, "
          "dry_mass_kg >= 0 kg, all finite"};
    case guidance::ConfigStatus::bad_gravity:
      return {"guidance.gravity_mps2", "(0, inf) m/s^2"};
    case guidance::ConfigStatus::bad_phase_target:
      return {"guidance (heights, descent rate, approach acceleration)",
              "approach_height_m > cutoff_height_m >= 0 m, reference_height_m >= 0 m, "
              "descent_rate_mps > 0 m/s, |approach_vertical_acceleration_mps2| < gravity"};
    case guidance::ConfigStatus::bad_timing:
      return {"guidance (times to go)",
              "0 < freeze_time_s <= min_time_to_go_s < max_time_to_go_s < inf s"};
    case guidance::ConfigStatus::bad_margin:
      return {"guidance (margins)",
              "thrust_margin [0, 0.5), floor_clearance_m >= 0 m, "
              "descent_retarget_tolerance_m >= 0 m"};
  }
  if (guidance_.retarget(config.initial_site_m) != guidance::RetargetStatus::accepted) {
    return {"initial_site_m", "a finite surface point"};
  }
  config_ = config;
  // Eq. (1), s = 2 R tan(f / 2) / n, at the smallest cell the detector maps (none with a fixed
  // cell, which check_config keeps at or above the smallest).
  const hazard::HazardConfig& h = config.hazard;
  lowest_mappable_range_m_ =
      h.fixed_cell_size_m > 0.0
          ? 0.0
          : h.min_cell_size_m * h.samples_across / (2.0 * std::tan(0.5 * h.field_of_view_rad));
  assembler_.initialise(config.hazard.max_samples);
  scan_poses_ = hazard::PoseHistory(config.pose_capacity);
  pose_ring_.assign(static_cast<std::size_t>(config.pose_capacity), hazard::SensorPose{});
  pose_head_ = 0;
  pose_count_ = 0;
  site_m_ = config.initial_site_m;
  now_s_ = -1.0;
  last_nav_time_s_ = -1.0;
  last_nav_sequence_ = 0;
  last_answer_.reset();
  nav_state_.reset();
  next_scan_time_s_ = 0.0;
  next_scan_id_ = 1;
  scan_requested_ = false;
  engine_cut_ = false;
  session_ended_ = false;
  counters_ = {};
  initialised_ = true;
  return {};
}

protocols::Message* Executive::slot(Outbox& out) {
  protocols::Message* m = out.push();
  if (m == nullptr) {
    ++counters_.outbox_overflows;
  } else {
    m->source = protocols::Node::kTarget;
    m->sequence = 0;  // the channel numbers each stream
  }
  return m;
}

void Executive::handle(const protocols::Message& message, Outbox& out) {
  out.clear();
  if (!initialised_) {
    return;
  }
  const protocols::MessageBody& body = message.body;
  if (const auto* nav = std::get_if<protocols::NavState>(&body)) {
    on_nav_state(*nav, message.sequence, out);
  } else if (const auto* header = std::get_if<protocols::ScanHeader>(&body)) {
    if (assembler_.on_header(*header) == AssemblyEvent::started) scan_data_at_s_ = now_s_;
    if (assembler_.take_completion_from_header()) {
      on_scan_completed(out);
    }
  } else if (const auto* block = std::get_if<protocols::SampleBlock>(&body)) {
    if (assembler_.on_block(*block) == AssemblyEvent::accepted) scan_data_at_s_ = now_s_;
  } else if (const auto* end = std::get_if<protocols::ScanEnd>(&body)) {
    if (assembler_.on_end(*end) == AssemblyEvent::completed) {
      on_scan_completed(out);
    }
  } else if (const auto* hb = std::get_if<protocols::Heartbeat>(&body)) {
    ++counters_.heartbeats;
    send_heartbeat_echo(*hb, out);
  } else if (const auto* status = std::get_if<protocols::Status>(&body)) {
    ++counters_.status_received;
    if (status->code == protocols::kStatusSessionEnd) {
      session_ended_ = true;
    }
  } else {
    ++counters_.unexpected_messages;
  }
}

void Executive::on_nav_state(const protocols::NavState& nav, std::uint16_t sequence, Outbox& out) {
  const double t_s = protocols::ns_to_time(nav.time_ns);
  // The NavState answered last, again: under the same count a duplicate on the link (answered
  // once); under a new count the emulator's retransmission, whose ThrustCommand may have been
  // lost, so it is answered again with the same command (guidance does not step twice).
  if (last_answer_ && nav.time_ns == last_answer_->time_ns) {
    if (sequence == last_nav_sequence_) {
      ++counters_.nav_duplicates;
      return;
    }
    last_nav_sequence_ = sequence;
    if (protocols::Message* m = slot(out)) {
      m->body = *last_answer_;
      ++counters_.nav_answered_again;
    }
    return;
  }
  const Eigen::Vector3d r_m = vec_of(nav.position_mm, kPositionLsb_m);
  const Eigen::Vector3d v_mps = vec_of(nav.velocity_um_s, kVelocityLsb_m_s);
  Eigen::Quaterniond q_lb(nav.attitude.w * kQuaternionLsb, nav.attitude.x * kQuaternionLsb,
                          nav.attitude.y * kQuaternionLsb, nav.attitude.z * kQuaternionLsb);
  const double q_norm = q_lb.norm();
  const double mass_kg = nav.mass_g * protocols::kMassLsb_kg;
  const std::uint32_t refused = !(t_s > last_nav_time_s_) ? protocols::kNavRefusedStale
                                : !(q_norm > 0.5)         ? protocols::kNavRefusedAttitude
                                : !(mass_kg > 0.0)        ? protocols::kNavRefusedMass
                                                          : 0U;
  if (refused != 0) {
    // No command: said so, stamped with the NavState's time, so that the emulator waiting for
    // that command knows why none comes.
    ++counters_.nav_rejected;
    if (protocols::Message* m = slot(out)) {
      protocols::Status s;
      s.time_ns = nav.time_ns;
      s.severity = protocols::Severity::kWarning;
      s.code = protocols::kStatusGuidanceFault;
      s.detail = refused;
      m->body = s;
    }
    return;
  }
  q_lb.coeffs() /= q_norm;
  last_nav_time_s_ = t_s;
  last_nav_sequence_ = sequence;
  now_s_ = t_s;
  ++counters_.nav_states;

  // Remember the sensor pose for georeferencing.
  const hazard::SensorPose sensor = hazard::sensor_pose_from_body(t_s, r_m, q_lb, config_.mount);
  pose_ring_[static_cast<std::size_t>(pose_head_)] = sensor;
  pose_head_ = (pose_head_ + 1) % static_cast<int>(pose_ring_.size());
  if (pose_count_ < static_cast<int>(pose_ring_.size())) {
    ++pose_count_;
  }

  // Guidance cycle: one ThrustCommand per NavState, also after cut-off (engine off).
  guidance::NavigationState state;
  state.time_s = t_s;
  state.position_m = r_m;
  state.velocity_mps = v_mps;
  state.mass_kg = mass_kg;
  nav_state_ = state;
  const guidance::StepStatus step = guidance_.step(state, command_);
  ++counters_.guidance_cycles;
  if (step != guidance::StepStatus::ok) {
    ++counters_.guidance_faults;
  }
  engine_cut_ = guidance_.status().phase == guidance::Phase::engine_off;
  if (protocols::Message* m = slot(out)) {
    protocols::ThrustCommand cmd;
    cmd.time_ns = nav.time_ns;
    // The wire carries the thrust acceleration (thrust / mass), not the kinematic one.
    const Eigen::Vector3d thrust_acceleration_mps2 = command_.thrust_n / mass_kg;
    cmd.acceleration_um_s2 =
        protocols::vec3_to_code(thrust_acceleration_mps2.x(), thrust_acceleration_mps2.y(),
                                thrust_acceleration_mps2.z(), protocols::kAccelerationLsb_m_s2);
    cmd.engine_on = command_.engine_on;
    m->body = cmd;
    last_answer_ = cmd;
  }

  // A scan whose end was lost is processed after the grace period; one whose data stopped,
  // after the request timeout, whatever its header's times say (data that came before the
  // first NavState, with no time yet, counts from it).
  if (scan_data_at_s_ < 0.0) scan_data_at_s_ = t_s;
  if (assembler_.poll(t_s, config_.scan_grace_s) == AssemblyEvent::completed ||
      (assembler_.in_progress() && t_s - scan_data_at_s_ > config_.scan_request_timeout_s &&
       assembler_.give_up() == AssemblyEvent::completed)) {
    on_scan_completed(out);
  }

  // A request that never produced a scan is given up and made again.
  if (scan_requested_ && !assembler_.in_progress() &&
      t_s - scan_requested_at_s_ > config_.scan_request_timeout_s) {
    scan_requested_ = false;
    ++counters_.scan_request_timeouts;
  }

  // Scan requests, once per period, while a redesignation can still be flown.
  footpad_height_m_ = r_m.z() - config_.guidance.reference_height_m - site_m_.z();
  // ... and while the scan can be mapped: hazard detection refuses a scan whose cell (Eq. 1)
  // would be below its smallest, so none is asked for that would end below that range (the
  // sensor's height above the site at the end of a scan period, descending as now).
  const double height_at_end_m =
      sensor.position_m.z() - site_m_.z() - std::max(0.0, -v_mps.z()) * config_.scan_period_s;
  const bool high_enough = footpad_height_m_ > config_.min_redesignation_height_m &&
                           height_at_end_m >= lowest_mappable_range_m_;
  if (!config_.free_running_lidar && high_enough && !engine_cut_ && !scan_requested_ &&
      !assembler_.in_progress() && t_s >= next_scan_time_s_) {
    if (protocols::Message* m = slot(out)) {
      protocols::ScanRequest req;
      req.scan_id = next_scan_id_++;
      req.request_time_ns = nav.time_ns;
      req.vehicle_position_mm = nav.position_mm;
      req.vehicle_attitude = nav.attitude;
      req.landing_site_mm =
          protocols::vec3_to_code(site_m_.x(), site_m_.y(), site_m_.z(), kPositionLsb_m);
      req.pattern = protocols::ScanPattern::kRaster;
      req.samples_per_line = config_.samples_per_line;
      req.lines = config_.lines;
      req.fov_theta_nrad =
          protocols::to_code_u32(config_.field_of_view_rad, protocols::kFovLsb_rad);
      req.fov_phi_nrad = req.fov_theta_nrad;
      m->body = req;
      ++counters_.scan_requests;
      scan_requested_ = true;
      scan_requested_at_s_ = t_s;
      next_scan_time_s_ = t_s + config_.scan_period_s;
    }
  }
}

void Executive::on_scan_completed(Outbox& out) {
  scan_requested_ = false;
  const CompletedScan& scan = assembler_.completed();

  // The poses around the scan, oldest first, plus the header's first-pulse pose.
  scan_poses_.clear();
  const double from_s = scan.start_time_s - config_.hazard.pose_time_tolerance_s - 0.2;
  const double to_s = scan.end_time_s + config_.hazard.pose_time_tolerance_s + 0.2;
  const int ring = static_cast<int>(pose_ring_.size());
  bool header_pose_added = false;
  for (int i = 0; i < pose_count_; ++i) {
    const int idx = (pose_head_ - pose_count_ + i + ring) % ring;
    const hazard::SensorPose& p = pose_ring_[static_cast<std::size_t>(idx)];
    if (p.time_s < from_s || p.time_s > to_s) {
      continue;
    }
    if (!header_pose_added && p.time_s >= scan.first_pulse_pose.time_s) {
      if (p.time_s > scan.first_pulse_pose.time_s) {
        (void)scan_poses_.append(scan.first_pulse_pose);
      }
      header_pose_added = true;
    }
    (void)scan_poses_.append(p);
  }
  if (!header_pose_added) {
    (void)scan_poses_.append(scan.first_pulse_pose);
  }

  // Was the site flown until now still safe? Hazard detection looks at it in the new map.
  const Eigen::Vector3d site_before_m = site_m_;
  const hazard::SiteXY previous{site_m_.x(), site_m_.y()};
  const hazard::ScanStatus mapped =
      detector_.process_scan(scan.samples, scan_poses_, &previous, last_hazard_);
  ++counters_.scans_processed;
  if (!last_hazard_.any_safe) {
    ++counters_.scans_without_safe_site;
  }

  // The paper's hazard avoidance: "if the current landing site is hazardous" a new one is sent,
  // if it is safe the same one. A site is hazardous when this map observed a hazard (Eq. 8) at
  // it or within the buffer of it; one the map does not cover, or covers only without data or in
  // the keep-out band along its edge, was not observed to be: it is kept, and checked again by
  // the next scans (replacing every site a scan did not see sent the vehicle back and forth
  // across the map while a divert swung the footprint away from the new site).
  const bool keep = !(last_hazard_.previous_in_map && last_hazard_.previous_near_hazard);
  if (!last_hazard_.previous_in_map) {
    ++counters_.sites_not_in_map;
  }
  const bool can_redesignate = footpad_height_m_ > config_.min_redesignation_height_m;
  bool retargeted = false;
  double site_cost = last_hazard_.site_smoothed_cost;
  if (!keep && last_hazard_.any_safe && can_redesignate) {
    // The best site guidance can reach: a site beyond its limits would be flown only part of the
    // way, to a point no scan checked (LandingGuidance flies the reachable point nearest it).
    const std::optional<hazard::GridCell> cell = reachable_site();
    if (!cell) {
      ++counters_.redesignations_unreachable;
    } else if (const Eigen::Vector3d site = detector_.site_at(*cell);
               guidance_.retarget(site) == guidance::RetargetStatus::accepted) {
      site_m_ = site;
      site_cost =
          static_cast<double>(detector_.selector().smoothed_cost().at(cell->row, cell->col));
      retargeted = true;
      ++counters_.redesignations;
    }
  }
  if (!guidance_.status().reachable) {
    ++counters_.unreachable_sites;
  }
  if (observer_ != nullptr) {
    observer_->on_scan(scan.scan_id, detector_, last_hazard_, site_before_m, site_m_, retargeted);
  }

  // Scan integrity (ICD "Status codes"): samples missing when the scan closed, or all of them
  // there and the ScanEnd's CRC disagreeing. The target loop fills in the receive counters.
  const int missing = scan.expected_samples - scan.received_samples;
  if (missing > 0 || (scan.crc_checked && !scan.crc_ok)) {
    ++counters_.scans_flawed;
    if (protocols::Message* m = slot(out)) {
      protocols::Status s;
      s.time_ns = protocols::time_to_ns(now_s_ < 0.0 ? scan.end_time_s : now_s_);
      s.severity = protocols::Severity::kWarning;
      s.code = missing > 0 ? protocols::kStatusScanIncomplete : protocols::kStatusScanCrcMismatch;
      s.detail = missing > 0 ? static_cast<std::uint32_t>(missing) : scan.scan_id;
      m->body = s;
    }
  }

  // Hazard detection could not map the scan (ICD "Status codes", 0x0402, detail the scan id): a
  // fault when nothing was mapped (no valid sample, a cell size out of range), a warning when
  // only the first max_samples were.
  if (mapped != hazard::ScanStatus::ok) {
    ++counters_.hazard_faults;
    if (protocols::Message* m = slot(out)) {
      protocols::Status s;
      s.time_ns = protocols::time_to_ns(now_s_ < 0.0 ? scan.end_time_s : now_s_);
      s.severity = mapped == hazard::ScanStatus::truncated ? protocols::Severity::kWarning
                                                           : protocols::Severity::kFault;
      s.code = protocols::kStatusHazardFault;
      s.detail = scan.scan_id;
      m->body = s;
    }
  }

  if (protocols::Message* m = slot(out)) {
    protocols::SiteReport report;
    report.time_ns = protocols::time_to_ns(now_s_ < 0.0 ? scan.end_time_s : now_s_);
    report.scan_id = scan.scan_id;
    report.site_mm = protocols::vec3_to_code(site_m_.x(), site_m_.y(), site_m_.z(), kPositionLsb_m);
    const double cost = keep ? 0.0 : site_cost;
    report.cost_micro = protocols::to_code_u32(cost, protocols::kCostLsb);
    // Safe: the site passed every check of this scan (a kept site only where it was seen safe).
    report.safe = (keep && last_hazard_.previous_safe) || (retargeted && last_hazard_.any_safe);
    report.retarget = retargeted;
    m->body = report;
  }
}

std::optional<hazard::GridCell> Executive::reachable_site() {
  // The best sites first, then the safe ground nearest the site flown (a short divert is the
  // likeliest to be within reach when the best ones are not); a lander's footprint apart.
  const hazard::SiteSelector& selector = detector_.selector();
  const int spacing = std::max(last_hazard_.footprint_cells, 1);
  const std::span<hazard::GridCell> all(candidates_);
  int count = selector.ranked_sites(hazard::SiteOrder::cost, spacing, all.first(kSitesByCost), 0);
  count = selector.ranked_sites(hazard::SiteOrder::nearness, spacing, all, count);
  if (!nav_state_ && count > 0) {
    return candidates_[0];  // no state yet, so guidance has not started: the best site
  }
  // The partial divert happens where the site flown is within reach and the new one is not:
  // guidance then flies to the reachable point nearest the new one. Where the site flown is out
  // of reach as well (a vehicle at its limits, whose every plan breaks them by a little and
  // still gets near its site), guidance keeps to the site flown until a plan fits again, so
  // the best site is taken as before.
  if (!guidance_.assess(*nav_state_, site_m_).reachable) {
    ++counters_.redesignations_at_limits;
    return candidates_[0];
  }
  for (int i = 0; i < count; ++i) {
    const hazard::GridCell cell = candidates_[static_cast<std::size_t>(i)];
    if (guidance_.assess(*nav_state_, detector_.site_at(cell)).reachable) {
      return cell;
    }
    ++counters_.candidates_unreachable;
  }
  return std::nullopt;
}

void Executive::send_heartbeat_echo(const protocols::Heartbeat& hb, Outbox& out) {
  if (protocols::Message* m = slot(out)) {
    protocols::Heartbeat echo;
    const std::uint64_t now_ns = protocols::time_to_ns(now_s_ < 0.0 ? 0.0 : now_s_);
    echo.transmit_time_ns = now_ns;
    echo.echo_origin_time_ns = hb.transmit_time_ns;
    echo.echo_receive_time_ns = now_ns;
    echo.mode = hb.mode;
    m->body = echo;
  }
}

}  // namespace lidar_hil::target
