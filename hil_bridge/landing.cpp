#include "hil_bridge/landing.hpp"

#include <arpa/inet.h>
#include <atomic>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <limits>
#include <numbers>
#include <optional>
#include <spawn.h>
#include <sstream>
#include <stdexcept>
#include <thread>
#include <unistd.h>
#include <utility>

#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/wait.h>

#include "drivers/channel/link_factory.hpp"
#include "drivers/link/loopback_link.hpp"
#include "drivers/recording/capture.hpp"
#include "drivers/socketcan/socketcan_link.hpp"
#include "drivers/udp/udp_link.hpp"
#include "drivers/usb/usb_device_link.hpp"
#include "drivers/usb/usb_gadget.hpp"
#include "drivers/usb/usb_host_link.hpp"
#include "hil_bridge/scan_pictures.hpp"

namespace lidar_hil::bridge {
namespace {

constexpr double kDegree = std::numbers::pi / 180.0;

hazard::PlaneFitVariant variant_of(HazardVariant v) {
  switch (v) {
    case HazardVariant::paper_coarse_grid:
      return hazard::PlaneFitVariant::paper_coarse_grid;
    case HazardVariant::per_cell_robust:
      return hazard::PlaneFitVariant::per_cell_robust;
    case HazardVariant::least_squares:
      return hazard::PlaneFitVariant::least_squares;
  }
  return hazard::PlaneFitVariant::per_cell_robust;
}

// A free UDP port on `host`, from the kernel (bound and released: the target binds it next).
std::uint16_t free_udp_port(const std::string& host) {
  const int fd = ::socket(AF_INET, SOCK_DGRAM, 0);
  if (fd < 0) throw std::runtime_error("udp: socket: " + std::string(std::strerror(errno)));
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = 0;
  if (::inet_pton(AF_INET, host == "localhost" ? "127.0.0.1" : host.c_str(), &a.sin_addr) != 1 ||
      ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    ::close(fd);
    throw std::invalid_argument("udp_host = '" + host + "' cannot be bound here");
  }
  socklen_t len = sizeof a;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  ::close(fd);
  return ntohs(a.sin_port);
}

std::filesystem::path target_program(const LandingConfig& c) {
  if (!c.target_program.empty()) return c.target_program;
  std::error_code ec;
  const std::filesystem::path self = std::filesystem::read_symlink("/proc/self/exe", ec);
  for (const std::filesystem::path& p :
       {self.parent_path() / "lidar-hil-target",
        self.parent_path().parent_path() / "fsw_under_test/target/lidar-hil-target"}) {
    if (std::filesystem::exists(p, ec)) return p;
  }
  throw std::invalid_argument(
      "target = 'process': lidar-hil-target not found beside " + self.string() +
      "; build it (cmake --build --preset release --target lidar-hil-target) or set "
      "target_program");
}

// The target program, started with the landing's parameters on a UDP port pair.
class TargetProcess {
 public:
  TargetProcess(const LandingConfig& c, const Vec3& site, std::uint16_t bind_port,
                std::uint16_t peer_port) {
    const std::string program = target_program(c).string();
    std::vector<std::string> args = {
        program, "--link",
        "udp:" + std::to_string(bind_port) + ":" + std::to_string(peer_port) + ":" + c.udp_host};
    for (std::string& a : target_arguments(c, site)) args.push_back(std::move(a));
    std::vector<char*> argv;
    for (std::string& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    if (const int rc =
            ::posix_spawn(&pid_, program.c_str(), nullptr, nullptr, argv.data(), environ);
        rc != 0) {
      throw std::runtime_error("cannot start " + program + ": " + std::strerror(rc));
    }
  }
  // Waits for the target to end (it does on Status kStatusSessionEnd); kills it after 5 s.
  int finish() {
    int status = 0;
    for (int i = 0; i < 500; ++i) {
      if (::waitpid(pid_, &status, WNOHANG) == pid_) {
        pid_ = -1;
        return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    ::kill(pid_, SIGTERM);
    ::waitpid(pid_, &status, 0);
    pid_ = -1;
    return -1;
  }
  ~TargetProcess() {
    if (pid_ > 0) {
      ::kill(pid_, SIGTERM);
      int status = 0;
      ::waitpid(pid_, &status, 0);
    }
  }
  TargetProcess(const TargetProcess&) = delete;
  TargetProcess& operator=(const TargetProcess&) = delete;

 private:
  pid_t pid_ = -1;
};

}  // namespace

drivers::Framing framing_of(LinkKind link) {
  switch (link) {
    case LinkKind::loopback:
    case LinkKind::udp:
      return drivers::Framing::ccsds_datagram;
    case LinkKind::can:
      return drivers::Framing::can_classic;
    case LinkKind::canfd:
      return drivers::Framing::can_fd;
    case LinkKind::usb:
      return drivers::Framing::usb_bulk;
  }
  return drivers::Framing::ccsds_datagram;
}

LinkPair open_link_pair(const LandingConfig& c) {
  LinkPair p;
  if (c.link == LinkKind::loopback) {
    drivers::LoopbackConfig lc;
    lc.capacity = 4096;
    drivers::LoopbackPair lp = drivers::make_loopback_pair(lc);
    p.emulator = std::move(lp.a);
    p.target = std::move(lp.b);
    return p;
  }
  if (c.link == LinkKind::udp) {
    drivers::UdpLinkConfig e;
    e.bind_address = c.udp_host;
    e.peer_address = c.udp_host;
    e.bind_port = c.udp_port;
    e.receive_buffer_bytes = 4 << 20;
    auto emulator = std::make_unique<drivers::UdpLink>(e);
    drivers::UdpLinkConfig t;
    t.bind_address = c.udp_host;
    t.peer_address = c.udp_host;
    t.peer_port = emulator->local_port();
    t.receive_buffer_bytes = 4 << 20;
    auto target = std::make_unique<drivers::UdpLink>(t);
    emulator->set_peer_port(target->local_port());
    p.emulator = std::move(emulator);
    p.target = std::move(target);
    return p;
  }
  if (c.link == LinkKind::can || c.link == LinkKind::canfd) {
    // Two raw sockets on one interface: each receives what the other sends (vcan0 in the VM
    // rig; a real bus with a USB-CAN adapter works the same).
    drivers::SocketCanConfig sc;
    sc.interface = c.can_interface;
    sc.fd = c.link == LinkKind::canfd;
    sc.receive_buffer_bytes = 4 << 20;
    p.emulator = std::make_unique<drivers::SocketCanLink>(sc);
    p.target = std::make_unique<drivers::SocketCanLink>(sc);
    return p;
  }
  // USB: needs configfs, usb_f_fs and a UDC (dummy_hcd in the VM rig).
  p.gadget = std::make_shared<drivers::UsbGadget>(drivers::UsbGadgetConfig{});
  drivers::UsbDeviceConfig dc;
  dc.ffs_mount = p.gadget->ffs_mount();
  auto device = std::make_unique<drivers::UsbDeviceLink>(dc);
  p.gadget->bind();
  p.target = std::make_unique<drivers::UsbHostLink>(drivers::UsbHostConfig{});
  if (!device->wait_enabled(std::chrono::seconds(5))) {
    throw std::runtime_error("link = usb: the gadget was not enabled by the host within 5 s");
  }
  p.emulator = std::move(device);
  return p;
}

namespace {

// The recording of a landing's link (config.record_path) on the emulator's end, under the
// injected faults: what reached the wire, both ways.
class LinkRecorder {
 public:
  // Placeholder UDP ports for datagram links without ports of their own (the loopback).
  static constexpr std::uint16_t kEmulatorPort = 50000;
  static constexpr std::uint16_t kTargetPort = 50001;

  LinkRecorder(const LandingConfig& c, drivers::Framing framing, std::uint16_t local_port,
               std::uint16_t peer_port)
      : path_(c.record_path) {
    const bool can =
        framing == drivers::Framing::can_fd || framing == drivers::Framing::can_classic;
    const bool usb = framing == drivers::Framing::usb_bulk;
    sinks_.usb = usb;  // the emulator is the device
    sinks_.local_port = local_port;
    sinks_.peer_port = peer_port;
    sinks_.interface = c.can_interface;
    if (path_.extension() == ".log") {
      if (!can) throw std::invalid_argument("record_path: a candump log (.log) records CAN only");
      candump_.open(path_);
      if (!candump_) throw std::runtime_error("record_path: cannot write '" + path_.string() + "'");
      sinks_.candump = &candump_;
    } else {
      pcap_.emplace(path_.string(), can   ? drivers::kLinktypeCanSocketcan
                                    : usb ? drivers::kLinktypeUsbLinuxMmapped
                                          : drivers::kLinktypeRaw);
      sinks_.pcap = &*pcap_;
    }
  }
  // Puts the recording between `link` and its user.
  void wrap(std::unique_ptr<drivers::Link>& link) {
    inner_ = std::move(link);
    auto recording = std::make_unique<drivers::RecordingLink>(*inner_, sinks_);
    recording_ = recording.get();
    link = std::move(recording);
  }
  // Writes out what is buffered; the frames recorded.
  std::uint64_t finish() {
    if (pcap_) pcap_->flush();
    candump_.flush();
    if (!candump_ && sinks_.candump != nullptr) {
      throw std::runtime_error("record_path: writing '" + path_.string() + "' failed");
    }
    return recording_ != nullptr ? recording_->records() : 0;
  }

 private:
  std::filesystem::path path_;
  std::optional<drivers::PcapWriter> pcap_;
  std::ofstream candump_;
  drivers::RecordingLink::Sinks sinks_;
  std::unique_ptr<drivers::Link> inner_;  // the link itself, under the recording
  drivers::RecordingLink* recording_ = nullptr;
};

// The port a UDP link is bound to, or `otherwise` for a link of another kind.
std::uint16_t udp_port_of(const drivers::Link& link, std::uint16_t otherwise) {
  const auto* udp = dynamic_cast<const drivers::UdpLink*>(&link);
  return udp != nullptr ? udp->local_port() : otherwise;
}

// The ports of a "udp:BIND:PEER[:PEER_ADDR[:BIND_ADDR]]" link specification (the placeholders
// otherwise).
std::pair<std::uint16_t, std::uint16_t> udp_ports_of(const std::string& spec) {
  std::pair<std::uint16_t, std::uint16_t> ports{LinkRecorder::kEmulatorPort,
                                                LinkRecorder::kTargetPort};
  std::istringstream in(spec);
  std::string kind, bind, peer;
  if (std::getline(in, kind, ':') && kind == "udp" && std::getline(in, bind, ':') &&
      std::getline(in, peer, ':')) {
    try {
      ports = {static_cast<std::uint16_t>(std::stoul(bind)),
               static_cast<std::uint16_t>(std::stoul(peer))};
    } catch (const std::exception&) {
      // open_link has refused it already
    }
  }
  return ports;
}

// The configured faults for one direction: the target's side draws from a seed of its own.
drivers::FaultConfig fault_config(const FaultSettings& faults, bool target_side) {
  drivers::FaultConfig f;
  f.seed = target_side ? faults.seed ^ 0x9e37'79b9'7f4a'7c15ULL : faults.seed;
  f.drop_probability = faults.drop_probability;
  f.drop_window_at_frame = faults.burst_at_frame;
  f.drop_window_frames = faults.burst_length;
  f.duplicate_probability = faults.duplicate_probability;
  f.reorder_probability = faults.reorder_probability;
  f.corrupt_probability = faults.corrupt_probability;
  return f;
}

// Wraps `link` in the configured fault injection for one side (`target_side`: the frames the
// target sends), if that way has any; the wrapper, or null.
drivers::FaultLink* with_faults(const LandingConfig& config, std::unique_ptr<drivers::Link>& link,
                                bool target_side = false) {
  if (!(target_side ? config.faults.to_emulator() : config.faults.to_target())) return nullptr;
  auto wrapped = std::make_unique<drivers::FaultLink>(std::move(link),
                                                      fault_config(config.faults, target_side));
  drivers::FaultLink* raw = wrapped.get();
  link = std::move(wrapped);
  return raw;
}

// Switches the faults of either side off (the session's closing messages get through).
std::function<void()> faults_off(drivers::FaultLink* a, drivers::FaultLink* b) {
  if (a == nullptr && b == nullptr) return {};
  return [a, b] {
    if (a != nullptr) a->set_enabled(false);
    if (b != nullptr) b->set_enabled(false);
  };
}

}  // namespace

std::vector<std::string> target_arguments(const LandingConfig& c, const Vec3& site) {
  // Doubles in the fewest digits that read back as the same double (0.4, not
  // 0.40000000000000002), so that the target's configuration is this one's.
  const auto exact = [](double v) {
    char text[32];
    const std::to_chars_result r = std::to_chars(text, text + sizeof text, v);
    return std::string(text, r.ptr);
  };
  // One option and its value a line:
  // clang-format off
  std::vector<std::string> args = {
      "--site", exact(site.x()) + "," + exact(site.y()) + "," + exact(site.z()),
      "--resolution", std::to_string(c.lidar.resolution),
      "--fov-deg", exact(c.lidar.field_of_view_deg),
      "--variant", to_string(c.fsw.hazard_variant),
      "--scan-period", exact(c.fsw.scan_period_s),
      "--min-redesignation-height", exact(c.fsw.min_redesignation_height_m),
      "--max-roughness", exact(c.fsw.max_roughness_m),
      "--max-thrust", exact(c.vehicle.max_thrust_n),
      "--isp", exact(c.vehicle.isp_s),
      "--dry-mass", exact(c.vehicle.dry_mass_kg),
      "--max-range", exact(c.lidar.max_range_m),
      "--seed", std::to_string(c.scene.seed),
      "--peer-timeout", exact(c.peer_timeout_s),
      "--clock-offset-limit", exact(c.clock_offset_limit_s)};
  // clang-format on
  if (c.fsw.free_running_lidar) args.emplace_back("--free-running");
  if (c.faults.to_emulator()) {
    args.emplace_back("--faults");
    args.push_back(drivers::fault_spec(fault_config(c.faults, true)));
  }
  return args;
}

target::ExecutiveConfig executive_config(const LandingConfig& c, const Vec3& planned_site_m) {
  target::ExecutiveConfig e;
  e.hazard.field_of_view_rad = c.lidar.field_of_view_deg * kDegree;
  e.hazard.samples_across = c.lidar.resolution;
  e.hazard.grid_cells = c.lidar.resolution;
  e.hazard.max_samples = c.lidar.resolution * c.lidar.resolution;
  e.hazard.max_range_m = c.lidar.max_range_m;
  e.hazard.variant = variant_of(c.fsw.hazard_variant);
  e.hazard.seed = c.scene.seed ^ 0x5eed'1a4d'2006ULL;
  e.guidance.limits.max_thrust_n = c.vehicle.max_thrust_n;
  e.guidance.limits.isp_s = c.vehicle.isp_s;
  e.guidance.limits.dry_mass_kg = c.vehicle.dry_mass_kg;
  e.scan_period_s = c.fsw.scan_period_s;
  e.samples_per_line = static_cast<std::uint16_t>(c.lidar.resolution);
  e.lines = static_cast<std::uint16_t>(c.lidar.resolution);
  e.field_of_view_rad = c.lidar.field_of_view_deg * kDegree;
  e.min_redesignation_height_m = c.fsw.min_redesignation_height_m;
  e.hazard.max_roughness_m = c.fsw.max_roughness_m;
  e.free_running_lidar = c.fsw.free_running_lidar;
  e.initial_site_m = planned_site_m;
  return e;
}

LandingJudgement judge(const Simulator& sim, const VehicleSettings& vehicle,
                       const dynamics::TouchdownReport& td, const Vec3& final_site_m,
                       double search_radius_m) {
  LandingJudgement j;
  const Vec3 at = td.footpad_centroid_m;
  j.site_truth = sim.truth().at(at.x(), at.y());
  const auto beyond = [&](const char* what, double value, double limit, const char* unit) {
    if (value <= limit) return;
    std::ostringstream s;
    s << (j.beyond_limits.empty() ? "" : ", ") << what << " " << std::setprecision(3) << value
      << " " << unit << " > " << limit << " " << unit;
    j.beyond_limits += s.str();
  };
  beyond("vertical", td.vertical_speed_mps, vehicle.max_touchdown_vertical_mps, "m/s");
  beyond("horizontal", td.horizontal_speed_mps, vehicle.max_touchdown_horizontal_mps, "m/s");
  beyond("tilt", td.tilt_rad / kDegree, vehicle.max_touchdown_tilt_deg, "deg");
  j.within_touchdown_limits = j.beyond_limits.empty();
  j.truly_safe = j.site_truth.safe && j.within_touchdown_limits;
  j.miss_distance_m = std::hypot(at.x() - final_site_m.x(), at.y() - final_site_m.y());
  if (!j.site_truth.safe) {
    return j;
  }
  // The nearest truly unsafe site on a grid around the touchdown point.
  const double spacing_m = std::max(0.25, sim.terrain().cell_m());
  terrain::Box window{at.x() - search_radius_m, at.y() - search_radius_m, at.x() + search_radius_m,
                      at.y() + search_radius_m};
  const terrain::SafeMap map = sim.truth().safe_map(window, spacing_m);
  double nearest = std::numeric_limits<double>::infinity();
  for (int r = 0; r < map.rows; ++r) {
    for (int c = 0; c < map.columns; ++c) {
      if (map.safety[map.index(c, r)] != terrain::Safety::unsafe) continue;
      const double d =
          std::hypot(map.x0_m + c * map.spacing_m - at.x(), map.y0_m + r * map.spacing_m - at.y());
      nearest = std::min(nearest, d);
    }
  }
  j.distance_to_nearest_hazard_m = std::isfinite(nearest) ? nearest : search_radius_m;
  return j;
}

LandingOutcome run_landing(const LandingConfig& config,
                           const std::function<void(double, double)>& progress) {
  validate(config);
  Simulator sim(config);
  SessionOptions options;
  options.step_s = 1.0 / config.fsw.guidance_rate_hz;
  options.clock = config.clock;
  options.reply_timeout_s = config.reply_timeout_s;
  options.heartbeat_period_s = config.heartbeat_period_s;
  options.clock_offset_limit_s = config.clock_offset_limit_s;
  options.peer_timeout_s = config.peer_timeout_s;
  options.max_flight_time_s = config.max_flight_time_s;
  options.keep_scans = config.images;
  options.progress = progress;
  if (config.fsw.free_running_lidar) {
    options.free_running_period_s = config.fsw.scan_period_s;
    options.free_running_samples = config.lidar.resolution;
    options.free_running_fov_rad = config.lidar.field_of_view_deg * kDegree;
  }

  LandingOutcome out;
  out.planned_site_m = sim.planned_site_m();
  ScanPictures pictures;
  const drivers::Framing framing = framing_of(config.link);

  if (config.target == TargetMode::external) {
    // The link's framing is the spec's; the target is whatever answers at its other end.
    drivers::OpenedLink opened = drivers::open_link(config.target_link);  // outlives `link`
    std::optional<LinkRecorder> recorder;                                 // and so does this
    std::unique_ptr<drivers::Link> link = std::move(opened.link);
    if (!config.record_path.empty()) {
      const auto [local, peer] = udp_ports_of(config.target_link);
      recorder.emplace(config, opened.framing, local, peer);
      recorder->wrap(link);
    }
    drivers::FaultLink* fault_link = with_faults(config, link);
    options.before_close = faults_off(fault_link, nullptr);
    drivers::MessageChannel channel(*link, opened.framing, protocols::Node::kEmulator);
    Session session(sim, channel, options);
    out.session = session.run();
    out.target_exit = "external, on " + config.target_link;
    if (fault_link != nullptr) out.faults = fault_link->fault_stats();
    if (recorder) out.recorded_frames = recorder->finish();
  } else if (config.target == TargetMode::process) {
    drivers::UdpLinkConfig e;
    e.bind_address = config.udp_host;
    e.peer_address = config.udp_host;
    e.bind_port = config.udp_port;
    e.peer_port = free_udp_port(config.udp_host);
    e.receive_buffer_bytes = 4 << 20;
    std::optional<LinkRecorder> recorder;  // outlives `link`
    auto udp = std::make_unique<drivers::UdpLink>(e);
    const std::uint16_t local_port = udp->local_port();
    std::unique_ptr<drivers::Link> link = std::move(udp);
    if (!config.record_path.empty()) {
      recorder.emplace(config, framing, local_port, e.peer_port);
      recorder->wrap(link);
    }
    // The target process injects its side's faults itself (--faults, from target_arguments).
    drivers::FaultLink* fault_link = with_faults(config, link);
    options.before_close = faults_off(fault_link, nullptr);
    TargetProcess process(config, sim.planned_site_m(), e.peer_port, local_port);
    drivers::MessageChannel channel(*link, framing, protocols::Node::kEmulator);
    Session session(sim, channel, options);
    out.session = session.run();
    if (fault_link != nullptr) out.faults = fault_link->fault_stats();
    const int code = process.finish();
    out.target_exit = "lidar-hil-target exit code " + std::to_string(code);
    if (recorder) out.recorded_frames = recorder->finish();
  } else {
    std::optional<LinkRecorder> recorder;  // outlives `links`
    LinkPair links = open_link_pair(config);
    if (!config.record_path.empty()) {
      recorder.emplace(config, framing, udp_port_of(*links.emulator, LinkRecorder::kEmulatorPort),
                       udp_port_of(*links.target, LinkRecorder::kTargetPort));
      recorder->wrap(links.emulator);
    }
    drivers::FaultLink* fault_link = with_faults(config, links.emulator);
    drivers::FaultLink* target_fault_link = with_faults(config, links.target, true);
    drivers::MessageChannel emulator_channel(*links.emulator, framing, protocols::Node::kEmulator);
    drivers::MessageChannel target_channel(*links.target, framing, protocols::Node::kTarget);
    target::Executive executive;
    if (const target::ExecutiveConfigError err =
            executive.initialise(executive_config(config, sim.planned_site_m()));
        !err.ok()) {
      throw std::invalid_argument("target configuration: " + std::string(err.field) +
                                  " outside its allowed values: " + std::string(err.allowed));
    }
    if (config.images) executive.set_observer(&pictures);
    target::TargetLoopOptions loop_options;
    target::set_time_limits(loop_options, config.peer_timeout_s, config.clock_offset_limit_s);
    target::TargetLoop loop(target_channel, executive, loop_options);
    std::atomic<bool> stop{false};
    std::atomic<bool> exited{false};
    target::LoopExit exit = target::LoopExit::stopped;
    std::thread target_thread([&] {
      exit = loop.run(stop);
      exited = true;
    });
    options.before_close = faults_off(fault_link, target_fault_link);
    Session session(sim, emulator_channel, options);
    out.session = session.run();
    // The target ends on the session's closing Status, after reading everything before it;
    // stop it only if it does not within the reply timeout.
    const auto give_up = std::chrono::steady_clock::now() +
                         std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                             std::chrono::duration<double>(config.reply_timeout_s));
    while (!exited && std::chrono::steady_clock::now() < give_up) {
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    stop = true;
    target_thread.join();
    out.target_exit = target::to_string(exit);
    out.target_counters = executive.counters();
    out.target_assembly = executive.assembly();
    if (fault_link != nullptr) out.faults = fault_link->fault_stats();
    if (target_fault_link != nullptr) out.target_faults = target_fault_link->fault_stats();
    if (recorder) out.recorded_frames = recorder->finish();
    out.target_received = target_channel.total_counts();
    for (std::size_t k = protocols::kMinKind; k <= protocols::kMaxKind; ++k) {
      const protocols::StreamId id{protocols::Node::kEmulator,
                                   static_cast<protocols::MessageKind>(k)};
      const std::uint64_t sent = out.session.channel.sent[k];
      if (sent == 0) continue;
      // Classic CAN counts sample frames, per scan, not the blocks sent; their losses are
      // counted at the next scan's header, the last scan's tail in its ScanEnd's count.
      if (target_channel.framing() == drivers::Framing::can_classic &&
          k == static_cast<std::size_t>(protocols::MessageKind::kSampleBlock)) {
        continue;
      }
      const bool seen = target_channel.stream_counts(id).received > 0;
      out.unrevealed_tail += seen ? sent - 1 - target_channel.stream_highest(id) : sent;
    }
  }
  out.propellant_used_kg = sim.propellant_used_kg();
  out.trajectory = sim.trajectory();
  if (config.images) out.scan_pictures = pictures.compose(sim, out.session.scans);
  out.landed = sim.landed();
  if (out.landed) {
    out.touchdown = sim.touchdown();
    out.judgement = judge(sim, config.vehicle, out.touchdown, out.session.final_site_m);
  }
  return out;
}

}  // namespace lidar_hil::bridge
