#pragma once
// The session between the simulator and the target (paper, "Simulation"; DESIGN.md, "One scan
// cycle"), over a MessageChannel on any link.
//
// The session opens with a handshake: Heartbeats every 100 ms until the target echoes one (it
// may still be starting, or its port may not be open yet), and closes with Status
// kStatusSessionEnd so that a target process knows the run is over.
//
// Lockstep (default): simulation time advances in steps of one guidance period. In each step
//   1. the bridge sends NavState(t) (the truth: the paper has no navigation errors);
//   2. it waits for the target's ThrustCommand stamped t, taking in ScanRequests, SiteReports,
//      Heartbeats and Status on the way; the NavState is sent again every
//      nav_retransmit_s (a lost frame must not stall the loop; the target answers a NavState
//      it has answered again with the same command, in case that command was lost); a target
//      that refuses it (Status kStatusGuidanceFault stamped t) or does not answer within
//      reply_timeout_s ends the run with an error that says what was awaited;
//   3. it integrates the truth dynamics to t + dt under that command;
//   4. a scan whose last pulse time has been flown is traced along the flown trajectory and
//      streamed (ScanHeader, SampleBlocks, ScanEnd); a requested scan starts at t + dt.
// Every step waits for both sides, so a run is deterministic for a seed on any link and any
// machine speed.
//
// Scans stream as they are flown: each step traces the pulses whose times it covered (the pose
// of every pulse comes from the flown truth trajectory) and sends the full blocks among them.
//
// Heartbeats (docs/protocol.md, "Heartbeat"): after the handshake's, one every
// heartbeat_period_s of simulated time (so that in lockstep a run's messages are the same on any
// machine; in real time that is the wall clock's period), each stamped with the wall clock and
// echoing the target's last one. The target's echoes give the link's round trip and the target
// clock's offset (SessionResult::heartbeats); an offset beyond clock_offset_limit_s, allowing for
// half the round trip, is reported to the target once (Status kStatusClockUnsynced), and a target
// silent for peer_timeout_s while a command is awaited is told so once per silence (Status
// kStatusPeerSilent).
//
// Real time: the same steps, each released at its wall-clock time (the emulator never runs
// ahead of the wall clock), and each sample block released at the wall-clock time of its last
// pulse (a block of 180 samples every 18 ms at 10 000 samples/s): the pacing error of every
// release is measured, and any overrun.

#include <chrono>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "drivers/channel/message_channel.hpp"
#include "hil_bridge/simulator.hpp"
#include "protocols/body_codec.hpp"

namespace lidar_hil::bridge {

// One scan as the bridge streamed it, with the target's decision on it.
struct ScanRecord {
  std::uint32_t scan_id = 0;
  double start_time_s = 0.0;
  double altitude_m = 0.0;  // [m] footpads above the planned site at the start
  Vec3 sensor_position_m = Vec3::Zero();
  int samples = 0;
  int samples_valid = 0;
  bool decided = false;               // a SiteReport for it came back
  Vec3 site_before_m = Vec3::Zero();  // [m] the site in force when the scan was requested
  Vec3 site_after_m = Vec3::Zero();   // [m] the SiteReport's site
  bool retarget = false;
  bool site_safe = false;  // the target's own verdict
  double cost = 0.0;
  lidar::Scan scan;  // samples and per-pulse truth (kept for the report)
};

struct PacingStats {
  std::vector<double> step_lateness_s;   // [s] wall time of each step's release minus its schedule
  std::vector<double> block_lateness_s;  // [s] the same for each sample block (its last pulse)
  int overruns = 0;                      // steps released more than one period late
};

// The heartbeats of a session and what their echoes measured.
struct HeartbeatStats {
  int sent = 0;
  std::vector<double> round_trip_s;  // [s] each echo's (t4 - t1) - (t3 - t2)
  std::vector<double> offset_s;      // [s] the target's clock ahead of ours, by that echo
  bool clock_unsynced_sent = false;  // Status kStatusClockUnsynced went to the target
  int peer_silent_sent = 0;          // Status kStatusPeerSilent sent to the target
  int target_peer_silent = 0;        // the target's own kStatusPeerSilent reports
  int target_clock_unsynced = 0;     // the target's own kStatusClockUnsynced reports (our clock)
  // The echo with the shortest round trip: its offset is the best estimate, within half of it
  // (on any split of the round trip between the two directions). Empty: no echo measured.
  [[nodiscard]] std::optional<std::size_t> best() const;
};

struct SessionResult {
  bool completed = false;  // touched down (or ran out of time with the engine cut)
  std::string error;       // why the run stopped early, naming what was awaited
  double sim_time_s = 0.0;
  double wall_time_s = 0.0;
  int steps = 0;
  Vec3 final_site_m = Vec3::Zero();  // the target's last reported site (the planned one if none)
  int redesignations = 0;
  std::vector<ScanRecord> scans;
  PacingStats pacing;
  drivers::ChannelCounters channel;
  protocols::SequenceCounts received_from_target;
  std::uint64_t frames_sent = 0;
  std::uint64_t frames_received = 0;
  std::uint64_t nav_retransmissions = 0;
  // What the target reported in its Status messages: scan faults (ICD 0x0201, 0x0202) and the
  // latest of its receive counters.
  std::uint64_t target_scans_incomplete = 0;
  std::uint64_t target_scans_crc_mismatch = 0;
  std::uint64_t target_hazard_faults = 0;  // ICD 0x0402: scans it could not map
  std::uint64_t target_nav_refused = 0;    // ICD 0x0401: NavStates it refused (any time)
  std::uint32_t target_rx_bad = 0;
  std::uint32_t target_rx_lost = 0;
  HeartbeatStats heartbeats;
};

struct SessionOptions {
  double step_s = 0.1;  // [s] one guidance period
  ClockMode clock = ClockMode::lockstep;
  double reply_timeout_s = 5.0;      // [s]
  double nav_retransmit_s = 0.02;    // [s] NavState sent again when unanswered this long
  double max_flight_time_s = 400.0;  // [s]
  bool keep_scans = true;            // keep samples and truth of each scan for the report
  // Free-running lidar: scans start every period on their own (no ScanRequest); 0 = off.
  double free_running_period_s = 0.0;                 // [s]
  int free_running_samples = 100;                     // samples per line and lines
  double free_running_fov_rad = 0.17453292519943295;  // [rad] 10 deg
  double heartbeat_period_s = 1.0;     // [s] of simulated time; 0: only the handshake's
  double clock_offset_limit_s = 1e-3;  // [s]
  double peer_timeout_s = 3.0;         // [s] ICD "Status codes", 0x0302; 0: never reported
  std::function<std::uint64_t()> wall_clock_ns = drivers::realtime_ns;  // stamps Heartbeats
  // Called once before the closing Status (fault injection is switched off there, so that the
  // end of the session and the accounting of what was lost are not themselves lost).
  std::function<void()> before_close;
  // Called about once per simulated second with the time and the altitude [m].
  std::function<void(double time_s, double altitude_m)> progress;
};

class Session {
 public:
  Session(Simulator& simulator, drivers::MessageChannel& channel, SessionOptions options);
  [[nodiscard]] SessionResult run();

 private:
  struct ActiveScan {
    std::uint32_t scan_id = 0;
    double start_time_s = 0.0;
    double end_time_s = 0.0;
    Vec3 site_before_m = Vec3::Zero();
    lidar::Scan scan;      // the pulses traced so far
    std::size_t sent = 0;  // samples sent so far
    int valid = 0;         // samples with a return
    protocols::SampleQuantization quantization;
    protocols::ScanHeader header;  // as sent
    protocols::ScanCrc crc;        // of the samples as the link carries them
  };
  [[nodiscard]] bool send(const protocols::MessageBody& body, SessionResult& result,
                          const char* what);
  [[nodiscard]] bool await_command(const protocols::NavState& nav,
                                   protocols::ThrustCommand& command, SessionResult& result);
  void on_site_report(const protocols::SiteReport& report, SessionResult& result);
  // Anything from the target but the awaited ThrustCommand; may_send: false once closing.
  [[nodiscard]] bool on_message(const protocols::Message& m, SessionResult& result, bool may_send);
  // Our next Heartbeat, stamped now and echoing the target's last; its transmit time is kept
  // to recognise the echo.
  [[nodiscard]] protocols::Heartbeat next_heartbeat(SessionResult& result);
  [[nodiscard]] protocols::Status status(protocols::Severity severity, std::uint16_t code,
                                         std::uint32_t detail) const;
  // Starts the requested scan at start_time_s: ScanHeader with the pose of the first pulse.
  [[nodiscard]] bool start_scan(const protocols::ScanRequest& request, double start_time_s,
                                SessionResult& result);
  // Traces the pulses flown so far and sends every full block (paced at the pulse times in real
  // time); the last block and ScanEnd once the scan is complete.
  [[nodiscard]] bool advance_scan(SessionResult& result);
  [[nodiscard]] bool handshake(SessionResult& result);

  Simulator& sim_;
  drivers::MessageChannel& channel_;
  SessionOptions options_;
  std::optional<protocols::ScanRequest> pending_request_;
  std::optional<ActiveScan> active_;
  std::uint32_t next_free_scan_id_ = 1;
  double next_free_scan_s_ = 0.0;
  std::chrono::steady_clock::time_point wall_start_{};
  Vec3 current_site_m_ = Vec3::Zero();
  protocols::SentHeartbeats heartbeats_sent_;      // an echo of none of them is not measured
  protocols::Heartbeat target_heartbeat_{};        // the target's last, and when it arrived:
  std::uint64_t target_heartbeat_arrival_ns_ = 0;  // echoed in our next
  std::chrono::steady_clock::time_point last_heard_{};
  bool silence_reported_ = false;
};

}  // namespace lidar_hil::bridge
