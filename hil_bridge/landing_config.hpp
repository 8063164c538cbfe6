#pragma once
// Configuration of one closed-loop landing (the main job): the scene, the lidar (Table 1), the
// vehicle and its start, the flight software's parameters, the link, the clock and the faults.
// Read from a JSON file and/or the command line; every value has a unit in its name and an
// allowed range, and a bad value gets an error that names the field:
//
//   landing config: lidar.range_noise_m = -0.1 is outside [0, 10]
//
// Degrees appear only here, at the edge (the paper's Table 1 is in degrees); the modules get
// radians.

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>

#include <nlohmann/json_fwd.hpp>

#include "fsw_under_test/target/executive.hpp"

namespace lidar_hil::bridge {

enum class LinkKind : std::uint8_t { loopback, udp, can, canfd, usb };
enum class ClockMode : std::uint8_t { lockstep, real_time };
enum class HazardVariant : std::uint8_t { paper_coarse_grid, per_cell_robust, least_squares };
// Where the target runs: a thread of this process, the lidar-hil-target program (UDP), or
// anywhere at the other end of `target_link` (a flight computer, or lidar-hil-target started by
// hand with the arguments `lidar-hil-land --print-target-args` gives).
enum class TargetMode : std::uint8_t { thread, process, external };

struct SceneConfig {
  std::uint64_t seed = 1;     // terrain, lidar noise and LMedSq sampling all derive from it
  double rock_density = 0.1;  // [-] Golombek-Rapp k (Table 1), in [0, 0.5]
  bool craters = true;
  double map_size_m = 500.0;  // [m] square map (Table 1), in [100, 5000]
};

struct LidarSettings {                     // Table 1
  double field_of_view_deg = 10.0;         // [deg] in (0, 40]
  int resolution = 100;                    // samples per line and lines, in [10, 400]
  double range_noise_m = 0.02;             // [m] sigma_rho, in [0, 10]
  double range_resolution_m = 0.02;        // [m] delta_rho, in [0.001, 1]
  double pointing_error_deg = 0.001;       // [deg] sigma_theta = sigma_phi, in [0, 1]
  double pointing_resolution_deg = 0.001;  // [deg] encoder delta, in [1e-5, 0.1]
  double divergence_deg = 0.1;             // [deg] full beam divergence, in [0, 2]
  int bundle_rays = 19;                    // rays per pulse (1, 7, 19, 37, 61, ...), in [1, 1000]
  double sample_rate_hz = 10000.0;         // [1/s] in [100, 1e6]
  double max_range_m = 2000.0;             // [m] in [10, 10000]
};

struct VehicleSettings {
  double altitude_m = 500.0;        // [m] start of the footpads above the site, in [30, 5000]
  double descent_rate_mps = 25.0;   // [m/s] initial downward speed (purely vertical), in [0, 200]
  double mass_kg = 1000.0;          // [kg] initial mass, in (dry_mass_kg, 1e5]
  double dry_mass_kg = 700.0;       // [kg] in (0, 1e5]
  double max_thrust_n = 8000.0;     // [N] in (0, 1e7]
  double isp_s = 225.0;             // [s] in (0, 1000]
  double integrator_step_s = 0.01;  // [s] truth dynamics RK4 step, in [1e-4, 0.1]
  // What the legs take (a touchdown beyond any of them is not a safe landing, whatever the
  // ground): a legged lander's design touchdown speed (Phoenix: 2.4 m/s vertical) with margin;
  // the guidance's vertical descent is about 1 m/s, with no drift and the vehicle erect.
  double max_touchdown_vertical_mps = 3.0;    // [m/s] in (0, 100]
  double max_touchdown_horizontal_mps = 1.0;  // [m/s] in (0, 100]
  double max_touchdown_tilt_deg = 5.0;        // [deg] body from the vertical, in (0, 90]
};

struct FlightSoftwareSettings {
  HazardVariant hazard_variant = HazardVariant::per_cell_robust;
  double guidance_rate_hz = 10.0;  // [1/s] one NavState/ThrustCommand exchange each, [1, 100]
  double scan_period_s = 1.0;      // [s] paper: once a second, in [0.1, 60]
  double min_redesignation_height_m = 20.0;  // [m] in [0, 1000]
  // The roughness the flight software's site selection accepts (its R_max), in (0, 2]. The
  // truth judges every touchdown against Table 1's 0.5 m; the flight software keeps a 0.1 m
  // margin below it for the rock heights its elevation map underestimates (measured over 1 000
  // landings at k = 0.20: fsw_under_test/hazard/README.md, "Roughness margin").
  double max_roughness_m = target::kFlightMaxRoughness_m;  // [m]
  bool free_running_lidar = false;
};

// Which way the faults go: the frames the emulator sends (to_target), those the target sends
// (to_emulator: its ThrustCommands, reports and echoes; the target's own end of the link, so only
// a target this run starts, thread or process), or both, each way drawn on its own.
enum class FaultDirection : std::uint8_t { to_target, to_emulator, both };

struct FaultSettings {                 // injected per frame, in `direction`
  double drop_probability = 0.0;       // [-] independent losses, in [0, 1]
  std::uint64_t burst_at_frame = 0;    // first frame of a burst of burst_length lost frames
  std::uint64_t burst_length = 0;      // frames, in [0, 1e6] (0: no burst)
  double duplicate_probability = 0.0;  // [-] in [0, 1]
  double reorder_probability = 0.0;    // [-] held and sent after the next frame, in [0, 1]
  double corrupt_probability = 0.0;    // [-] one bit flipped, in [0, 1]
  std::uint64_t seed = 7;
  FaultDirection direction = FaultDirection::to_target;
  [[nodiscard]] bool to_target() const { return any() && direction != FaultDirection::to_emulator; }
  [[nodiscard]] bool to_emulator() const { return any() && direction != FaultDirection::to_target; }
  [[nodiscard]] bool any() const {
    return drop_probability > 0.0 || burst_length > 0 || duplicate_probability > 0.0 ||
           reorder_probability > 0.0 || corrupt_probability > 0.0;
  }
};

struct LandingConfig {
  SceneConfig scene;
  LidarSettings lidar;
  VehicleSettings vehicle;
  FlightSoftwareSettings fsw;
  FaultSettings faults;
  LinkKind link = LinkKind::loopback;
  ClockMode clock = ClockMode::lockstep;
  TargetMode target = TargetMode::thread;
  std::filesystem::path target_program;  // empty: lidar-hil-target beside this build's programs
  // target = external: the emulator's end of the link to it, as lidar-hil-conformance --link
  // takes it (udp:BIND:PEER[:PEER_ADDR[:BIND_ADDR]], can[:IFACE], canfd[:IFACE], usb-gadget[:UDC],
  // usb-device[:FFS_MOUNT]); its framing replaces `link`'s.
  std::string target_link;
  std::string udp_host = "127.0.0.1";  // loopback only by default
  std::uint16_t udp_port = 0;          // 0: an ephemeral port
  std::string can_interface = "vcan0";
  double reply_timeout_s = 5.0;  // [s] a side that stops answering, in (0, 600]
  // Heartbeats (ICD "Heartbeat rules", "Peer silence"): one every heartbeat_period_s of simulated
  // time, in [0, 60] (0: the handshake's only); Status clock unsynced (0x0301) when the target's
  // clock is provably further than clock_offset_limit_s off, in (0, 10]; Status peer silent
  // (0x0302) from either side after peer_timeout_s of silence, in [0, 600] (0: never). Raise the
  // last two for a flight computer without a synchronised clock or with long computations.
  double heartbeat_period_s = 1.0;
  double clock_offset_limit_s = 1e-3;
  double peer_timeout_s = 3.0;
  double max_flight_time_s = 400.0;  // [s] in (0, 3600]
  std::filesystem::path report_dir = "reports/landing";
  // The link's traffic as the emulator sent and received it (what reached the wire: after the
  // injected faults), empty for none: FILE.pcap (datagrams as IPv4/UDP, LINKTYPE_RAW, which
  // `tshark -d udp.port==N,ccsds` decodes; CAN frames as LINKTYPE_CAN_SOCKETCAN; USB bulk
  // transfers as usbmon records, LINKTYPE_USB_LINUX_MMAPPED) or FILE.log (a candump log, CAN only).
  std::filesystem::path record_path;
  bool images = true;  // per-scan Fig. 10 images
  bool progress = true;
};

// Throws std::invalid_argument("landing config: <field> = <value> is outside <range>").
void validate(const LandingConfig& config);

// Reads a JSON object onto `config` (fields not present keep their values). Unknown fields and
// wrong types are errors naming the field. Throws std::invalid_argument.
void apply_json(const nlohmann::json& json, LandingConfig& config);
void load_json_file(const std::filesystem::path& path, LandingConfig& config);
[[nodiscard]] nlohmann::json to_json(const LandingConfig& config);

[[nodiscard]] std::string to_string(LinkKind link);
[[nodiscard]] std::string to_string(ClockMode clock);
[[nodiscard]] std::string to_string(HazardVariant variant);
[[nodiscard]] std::string to_string(TargetMode mode);
[[nodiscard]] std::string to_string(FaultDirection direction);
[[nodiscard]] FaultDirection parse_fault_direction(const std::string& text,
                                                   const std::string& field = "faults.direction");
[[nodiscard]] TargetMode parse_target(const std::string& text, const std::string& field = "target");
// Throw std::invalid_argument naming `field` and the allowed names.
[[nodiscard]] LinkKind parse_link(const std::string& text, const std::string& field = "link");
[[nodiscard]] ClockMode parse_clock(const std::string& text, const std::string& field = "clock");
[[nodiscard]] HazardVariant parse_variant(const std::string& text,
                                          const std::string& field = "fsw.hazard_variant");

}  // namespace lidar_hil::bridge
