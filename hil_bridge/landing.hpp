#pragma once
// One closed-loop landing, end to end: the simulator, a link of the configured kind, the target
// (in-process, in a thread of its own, speaking only the protocol over that link), the session,
// and the judgement of the landing against the terrain's ground truth.

#include <functional>
#include <map>
#include <memory>
#include <string>

#include "drivers/faults/fault_link.hpp"
#include "emulator/dynamics/touchdown.hpp"
#include "emulator/terrain/truth_evaluator.hpp"
#include "fsw_under_test/target/executive.hpp"
#include "fsw_under_test/target/target_loop.hpp"
#include "hil_bridge/landing_config.hpp"
#include "hil_bridge/session.hpp"
#include "hil_bridge/simulator.hpp"
#include "imaging/image.hpp"

namespace lidar_hil::drivers {
class UsbGadget;
}  // namespace lidar_hil::drivers

namespace lidar_hil::bridge {

// The message framing a link kind uses (the loopback and UDP: CCSDS datagrams).
[[nodiscard]] drivers::Framing framing_of(LinkKind link);

// Both ends of an in-process link of config.link, for a landing or a conformance run: the loopback,
// UDP on config.udp_host, two SocketCAN sockets on config.can_interface, or USB with the emulator
// the device (the lidar as a FunctionFS gadget) and the target the libusb host (needs configfs,
// usb_f_fs and a UDC: dummy_hcd in the VM rig). The gadget outlives both links (members die in
// reverse order). Throws std::runtime_error when the link cannot be opened.
struct LinkPair {
  std::shared_ptr<drivers::UsbGadget> gadget;
  std::unique_ptr<drivers::Link> emulator;
  std::unique_ptr<drivers::Link> target;
};
[[nodiscard]] LinkPair open_link_pair(const LandingConfig& config);

// The truth verdict on a touchdown.
struct LandingJudgement {
  // The ground under the pads within the terrain's limits, and the touchdown within the
  // vehicle's (VehicleSettings::max_touchdown_*).
  bool truly_safe = false;
  bool within_touchdown_limits = false;
  std::string beyond_limits;      // what exceeded them ("vertical 19.2 m/s > 3 m/s"), or empty
  terrain::SiteTruth site_truth;  // slope and roughness at the touchdown point
  double distance_to_nearest_hazard_m = 0.0;  // [m] to the nearest truly unsafe site (0 if unsafe)
  double miss_distance_m = 0.0;  // [m] touchdown to the target's final site, horizontal
};

// Everything one landing produced.
struct LandingOutcome {
  SessionResult session;
  bool landed = false;
  dynamics::TouchdownReport touchdown;
  LandingJudgement judgement;
  double propellant_used_kg = 0.0;
  Vec3 planned_site_m = Vec3::Zero();
  target::ExecutiveCounters target_counters;
  target::AssemblyCounters target_assembly;
  std::string target_exit;
  std::uint64_t recorded_frames = 0;        // written to config.record_path
  std::vector<TrajectoryPoint> trajectory;  // the truth, every integrator step
  // Fault injection (emulator -> target) and what the target's channel saw of it; and on the
  // way back (target -> emulator), for a target thread (a target process keeps its own).
  drivers::FaultStats faults;
  drivers::FaultStats target_faults;
  protocols::SequenceCounts target_received;  // summed over the emulator's streams
  // Messages the emulator sent after the last one the target saw, summed over its streams: a
  // loss there has no later message to reveal it.
  std::uint64_t unrevealed_tail = 0;
  // The paper's Fig. 10 row per scan (with config.images), by scan id.
  std::map<std::uint32_t, imaging::Image> scan_pictures;
};

// The target's configuration for a landing: hazard detection and guidance parameters from the
// landing configuration, the planned site as the pre-planned target.
[[nodiscard]] target::ExecutiveConfig executive_config(const LandingConfig& config,
                                                       const Vec3& planned_site_m);

// The lidar-hil-target arguments (all but --link) that configure it as `executive_config` does
// our in-process target: the planned site, the raster, hazard and guidance parameters, the seed.
[[nodiscard]] std::vector<std::string> target_arguments(const LandingConfig& config,
                                                        const Vec3& planned_site_m);

// The touchdown judged against the truth and the vehicle's touchdown limits; `search_radius_m`
// bounds the nearest-hazard search.
[[nodiscard]] LandingJudgement judge(const Simulator& sim, const VehicleSettings& vehicle,
                                     const dynamics::TouchdownReport& td, const Vec3& final_site_m,
                                     double search_radius_m = 10.0);

// Runs a landing over an in-process link (loopback or UDP on 127.0.0.1) with the target in a
// thread. Throws std::invalid_argument for a bad configuration or a link this build cannot open
// here (CAN and USB run in the VM rig: tests/vm).
[[nodiscard]] LandingOutcome run_landing(
    const LandingConfig& config,
    const std::function<void(double time_s, double altitude_m)>& progress = {});

}  // namespace lidar_hil::bridge
