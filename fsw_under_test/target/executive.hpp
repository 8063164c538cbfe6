#pragma once
// The flight software's executive: the target side of the paper's loop ("Simulation").
//
//   NavState ──▶ pose history, guidance cycle ──▶ ThrustCommand (every NavState; the last one
//            │   again, under a new count, gets the same command again; one refused gets Status
//            │   guidance fault with the reason)
//            └─▶ once per scan period, above the redesignation floor and while the scan
//                can be mapped (its cell, Eq. 1, not below the detector's smallest) ──▶ ScanRequest
//   ScanHeader / SampleBlock / ScanEnd ──▶ ScanAssembler ──▶ HazardDetector
//            ──▶ keep the site unless the map shows a hazard at it or within the keep-out
//                distance of it (a site outside the map, or in its edge band, is kept), else
//                the best safe site guidance can reach from the last NavState (the best few
//                sites, then those nearest the site flown; none reachable: the site is kept;
//                the site flown out of reach itself: the best site, as guidance then keeps to
//                the site flown until a plan fits)
//                ──▶ retarget
//            ──▶ SiteReport (after Status scan incomplete / CRC mismatch / hazard fault)
//   Heartbeat ──▶ Heartbeat (time transfer echo; the loop stamps it with its wall clock)
//
// It knows nothing of the emulator but the protocol: messages in, messages out. The process
// around it (target_loop.hpp, target_main.cpp) owns the link and the clock.
//
// Flight-software discipline: initialise() is the only call that allocates; handle() never
// allocates and never throws; every loop is bounded by a configured capacity; one thread.

#include <array>
#include <cstdint>
#include <optional>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "fsw_under_test/guidance/landing_guidance.hpp"
#include "fsw_under_test/hazard/hazard_detector.hpp"
#include "fsw_under_test/target/scan_assembler.hpp"
#include "protocols/messages.hpp"

namespace lidar_hil::target {

// The roughness the flight software's site selection accepts: Table 1's 0.5 m less a 0.1 m
// margin for the rock heights the elevation map underestimates (hazard/README.md, "Roughness
// margin"). The one default for the in-process target and lidar-hil-target alike.
inline constexpr double kFlightMaxRoughness_m = 0.4;  // [m]

struct ExecutiveConfig {
  hazard::HazardConfig hazard;
  guidance::GuidanceConfig guidance;
  hazard::SensorMount mount;
  double scan_period_s = 1.0;                         // [s] between scan requests (paper: 1 Hz)
  std::uint16_t samples_per_line = 100;               // n of the requested raster
  std::uint16_t lines = 100;                          // m of the requested raster
  double field_of_view_rad = 10.0 * hazard::kDegree;  // [rad] f, both axes
  // No scan is requested, and no site changed, once the footpads are this close above the site:
  // below it a redesignation cannot be flown and the footprint is too small to be worth it.
  double min_redesignation_height_m = 20.0;  // [m]
  // A scan whose ScanEnd never came is processed this long after its last pulse.
  double scan_grace_s = 0.3;  // [s]
  // A requested scan whose ScanHeader has not come after this long is requested again (the
  // request or the header was lost); a scan under way none of whose data (header, blocks) has
  // come for this long is processed with what arrived, whatever its header's times say (a
  // header with a far start or a long pulse period whose ScanEnd was lost would otherwise hold
  // off every request until its last pulse, hours away).
  double scan_request_timeout_s = 3.0;                       // [s]
  Eigen::Vector3d initial_site_m = Eigen::Vector3d::Zero();  // [m] the pre-planned site in L
  bool free_running_lidar = false;  // true: never request, process every scan
  int pose_capacity = 512;          // NavStates kept for georeferencing
};

// The first field out of range, with its allowed range (empty field: valid).
struct ExecutiveConfigError {
  std::string_view field;
  std::string_view allowed;
  [[nodiscard]] bool ok() const { return field.empty(); }
};
[[nodiscard]] ExecutiveConfigError check_config(const ExecutiveConfig& config);

// Messages the executive wants sent, in order. Fixed capacity: one input never produces more
// than kCapacity outputs.
class Outbox {
 public:
  static constexpr int kCapacity = 6;
  void clear() { size_ = 0; }
  [[nodiscard]] int size() const { return size_; }
  [[nodiscard]] const protocols::Message& operator[](int i) const {
    return messages_[static_cast<std::size_t>(i)];
  }
  [[nodiscard]] protocols::Message& operator[](int i) {
    return messages_[static_cast<std::size_t>(i)];
  }
  // Returns a slot to fill, or nullptr when full (counted by the executive, never expected).
  [[nodiscard]] protocols::Message* push();

 private:
  std::array<protocols::Message, kCapacity> messages_{};
  int size_ = 0;
};

struct ExecutiveCounters {
  std::uint64_t nav_states = 0;
  std::uint64_t nav_rejected = 0;        // refused (Status kStatusGuidanceFault, a reason)
  std::uint64_t nav_duplicates = 0;      // the last answered again under its count: ignored
  std::uint64_t nav_answered_again = 0;  // ... under a new count: its ThrustCommand sent again
  std::uint64_t guidance_cycles = 0;
  std::uint64_t guidance_faults = 0;  // step() returned anything but ok
  std::uint64_t scan_requests = 0;
  std::uint64_t scan_request_timeouts = 0;  // requests repeated because no scan came
  std::uint64_t scans_processed = 0;
  std::uint64_t scans_without_safe_site = 0;
  std::uint64_t scans_flawed = 0;   // reported as incomplete or with a CRC mismatch
  std::uint64_t hazard_faults = 0;  // scans hazard detection could not map (fully)
  std::uint64_t redesignations = 0;
  std::uint64_t sites_not_in_map = 0;   // scans whose map did not cover the site (it was kept)
  std::uint64_t unreachable_sites = 0;  // guidance reported the site beyond the limits
  // Safe sites passed over because guidance could not reach them from the last NavState; scans
  // whose hazardous site had no reachable safe site to go to (the site was kept); and
  // redesignations made while the site flown was itself out of reach (the best site taken).
  std::uint64_t candidates_unreachable = 0;
  std::uint64_t redesignations_unreachable = 0;
  std::uint64_t redesignations_at_limits = 0;
  std::uint64_t heartbeats = 0;
  std::uint64_t status_received = 0;
  std::uint64_t unexpected_messages = 0;  // kinds the target never receives
  std::uint64_t outbox_overflows = 0;
};

// A ground-test hook: told about every processed scan, synchronously, on the executive's thread
// (the in-process bridge renders the paper's Fig. 10 maps from it). Flight builds set none.
class ScanObserver {
 public:
  virtual ~ScanObserver() = default;
  virtual void on_scan(std::uint32_t scan_id, const hazard::HazardDetector& detector,
                       const hazard::HazardResult& result, const Eigen::Vector3d& site_before_m,
                       const Eigen::Vector3d& site_after_m, bool retargeted) = 0;
};

class Executive {
 public:
  // Checks the configuration and sizes every buffer; the only call that allocates.
  [[nodiscard]] ExecutiveConfigError initialise(const ExecutiveConfig& config);

  // One received message; what to send in reply goes into `out` (cleared first).
  void handle(const protocols::Message& message, Outbox& out);

  [[nodiscard]] const ExecutiveCounters& counters() const { return counters_; }
  [[nodiscard]] const AssemblyCounters& assembly() const { return assembler_.counters(); }
  [[nodiscard]] bool assembly_in_progress() const { return assembler_.in_progress(); }
  [[nodiscard]] const hazard::HazardResult& last_hazard() const { return last_hazard_; }
  [[nodiscard]] const guidance::GuidanceStatus& guidance_status() const {
    return guidance_.status();
  }
  [[nodiscard]] const guidance::GuidanceCommand& last_command() const { return command_; }
  [[nodiscard]] const Eigen::Vector3d& site_m() const { return site_m_; }
  [[nodiscard]] bool engine_cut() const { return engine_cut_; }
  // Not owned; null for none.
  void set_observer(ScanObserver* observer) { observer_ = observer; }
  // The emulator sent Status kStatusSessionEnd: the run is over.
  [[nodiscard]] bool session_ended() const { return session_ended_; }
  // [s] the time of the last NavState taken (0 before the first): what its reports are stamped.
  [[nodiscard]] double time_s() const { return now_s_ < 0.0 ? 0.0 : now_s_; }

 private:
  void on_nav_state(const protocols::NavState& nav, std::uint16_t sequence, Outbox& out);
  void on_scan_completed(Outbox& out);
  // The safe cell to go to instead of a hazardous site, or nullopt: the first of the selector's
  // ranked sites that guidance can reach from the last NavState (the best before any NavState,
  // or when the site flown is out of reach itself).
  [[nodiscard]] std::optional<hazard::GridCell> reachable_site();
  void send_heartbeat_echo(const protocols::Heartbeat& hb, Outbox& out);
  [[nodiscard]] protocols::Message* slot(Outbox& out);

  ExecutiveConfig config_{};
  bool initialised_ = false;
  // [m] the range below which hazard detection refuses a scan (its smallest cell, Eq. 1).
  double lowest_mappable_range_m_ = 0.0;
  hazard::HazardDetector detector_;
  guidance::LandingGuidance guidance_;
  ScanAssembler assembler_;
  hazard::PoseHistory scan_poses_{0};
  // Ring of recent sensor poses (the NavState stream), copied into scan_poses_ per scan.
  std::vector<hazard::SensorPose> pose_ring_;
  int pose_head_ = 0;
  int pose_count_ = 0;
  hazard::HazardResult last_hazard_{};
  // The sites tried in turn for a redesignation (SiteSelector::ranked_sites).
  static constexpr int kSitesByCost = 6;
  static constexpr int kSitesNearest = 2;
  std::array<hazard::GridCell, kSitesByCost + kSitesNearest> candidates_{};
  std::optional<guidance::NavigationState> nav_state_;  // the last NavState taken
  guidance::GuidanceCommand command_{};
  Eigen::Vector3d site_m_ = Eigen::Vector3d::Zero();
  double now_s_ = -1.0;
  // [s] executive time of the scan under way's last data (< 0: it came before any NavState)
  double scan_data_at_s_ = -1.0;
  double last_nav_time_s_ = -1.0;
  std::uint16_t last_nav_sequence_ = 0;                  // the count of the NavState answered last
  std::optional<protocols::ThrustCommand> last_answer_;  // and its ThrustCommand
  double next_scan_time_s_ = 0.0;
  double footpad_height_m_ = 0.0;  // [m] above the current site
  std::uint32_t next_scan_id_ = 1;
  bool scan_requested_ = false;
  double scan_requested_at_s_ = 0.0;
  bool engine_cut_ = false;
  bool session_ended_ = false;
  ScanObserver* observer_ = nullptr;
  ExecutiveCounters counters_{};
};

}  // namespace lidar_hil::target
