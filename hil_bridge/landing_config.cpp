#include "hil_bridge/landing_config.hpp"

#include <cmath>
#include <fstream>
#include <limits>
#include <set>
#include <sstream>
#include <stdexcept>

#include <nlohmann/json.hpp>

namespace lidar_hil::bridge {
namespace {

using nlohmann::json;

// Open/closed interval bounds of a numeric field.
struct Range {
  double lo;
  double hi;
  bool lo_open = false;
  bool hi_open = false;
  [[nodiscard]] bool contains(double v) const {
    if (!std::isfinite(v)) return false;
    const bool above = lo_open ? v > lo : v >= lo;
    const bool below = hi_open ? v < hi : v <= hi;
    return above && below;
  }
  [[nodiscard]] std::string text() const {
    std::ostringstream s;
    s << (lo_open ? "(" : "[") << lo << ", " << hi << (hi_open ? ")" : "]");
    return s.str();
  }
};

Range closed(double lo, double hi) { return {lo, hi}; }
Range left_open(double lo, double hi) { return {lo, hi, true, false}; }

[[noreturn]] void fail(const std::string& field, const std::string& why) {
  throw std::invalid_argument("landing config: " + field + " " + why);
}

template <class T>
std::string value_text(T v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

// The one list of numeric and boolean fields: validate, apply_json and to_json all walk it.
template <class Config, class Visitor>
void for_each_field(Config& c, Visitor&& v) {
  v("scene.seed", c.scene.seed, closed(0, 0x1p64));  // every std::uint64_t
  v("scene.rock_density", c.scene.rock_density, closed(0.0, 0.5));
  v("scene.craters", c.scene.craters, closed(0, 1));
  v("scene.map_size_m", c.scene.map_size_m, closed(100.0, 5000.0));
  v("lidar.field_of_view_deg", c.lidar.field_of_view_deg, left_open(0.0, 40.0));
  v("lidar.resolution", c.lidar.resolution, closed(10, 400));
  v("lidar.range_noise_m", c.lidar.range_noise_m, closed(0.0, 10.0));
  v("lidar.range_resolution_m", c.lidar.range_resolution_m, closed(0.001, 1.0));
  v("lidar.pointing_error_deg", c.lidar.pointing_error_deg, closed(0.0, 1.0));
  v("lidar.pointing_resolution_deg", c.lidar.pointing_resolution_deg, closed(1e-5, 0.1));
  v("lidar.divergence_deg", c.lidar.divergence_deg, closed(0.0, 2.0));
  v("lidar.bundle_rays", c.lidar.bundle_rays, closed(1, 1000));
  v("lidar.sample_rate_hz", c.lidar.sample_rate_hz, closed(100.0, 1e6));
  v("lidar.max_range_m", c.lidar.max_range_m, closed(10.0, 10000.0));
  v("vehicle.altitude_m", c.vehicle.altitude_m, closed(30.0, 5000.0));
  v("vehicle.descent_rate_mps", c.vehicle.descent_rate_mps, closed(0.0, 200.0));
  v("vehicle.mass_kg", c.vehicle.mass_kg, left_open(0.0, 1e5));
  v("vehicle.dry_mass_kg", c.vehicle.dry_mass_kg, left_open(0.0, 1e5));
  v("vehicle.max_thrust_n", c.vehicle.max_thrust_n, left_open(0.0, 1e7));
  v("vehicle.isp_s", c.vehicle.isp_s, left_open(0.0, 1000.0));
  v("vehicle.integrator_step_s", c.vehicle.integrator_step_s, closed(1e-4, 0.1));
  v("vehicle.max_touchdown_vertical_mps", c.vehicle.max_touchdown_vertical_mps,
    left_open(0.0, 100.0));
  v("vehicle.max_touchdown_horizontal_mps", c.vehicle.max_touchdown_horizontal_mps,
    left_open(0.0, 100.0));
  v("vehicle.max_touchdown_tilt_deg", c.vehicle.max_touchdown_tilt_deg, left_open(0.0, 90.0));
  v("fsw.guidance_rate_hz", c.fsw.guidance_rate_hz, closed(1.0, 100.0));
  v("fsw.scan_period_s", c.fsw.scan_period_s, closed(0.1, 60.0));
  v("fsw.min_redesignation_height_m", c.fsw.min_redesignation_height_m, closed(0.0, 1000.0));
  v("fsw.max_roughness_m", c.fsw.max_roughness_m, left_open(0.0, 2.0));
  v("fsw.free_running_lidar", c.fsw.free_running_lidar, closed(0, 1));
  v("faults.drop_probability", c.faults.drop_probability, closed(0.0, 1.0));
  v("faults.burst_at_frame", c.faults.burst_at_frame, closed(0, 1e9));
  v("faults.burst_length", c.faults.burst_length, closed(0, 1e6));
  v("faults.duplicate_probability", c.faults.duplicate_probability, closed(0.0, 1.0));
  v("faults.reorder_probability", c.faults.reorder_probability, closed(0.0, 1.0));
  v("faults.corrupt_probability", c.faults.corrupt_probability, closed(0.0, 1.0));
  v("faults.seed", c.faults.seed, closed(0, 0x1p64));
  v("udp_port", c.udp_port, closed(0, 65535));
  v("reply_timeout_s", c.reply_timeout_s, left_open(0.0, 600.0));
  v("heartbeat_period_s", c.heartbeat_period_s, closed(0.0, 60.0));
  v("clock_offset_limit_s", c.clock_offset_limit_s, left_open(0.0, 10.0));
  v("peer_timeout_s", c.peer_timeout_s, closed(0.0, 600.0));
  v("max_flight_time_s", c.max_flight_time_s, left_open(0.0, 3600.0));
  v("images", c.images, closed(0, 1));
  v("progress", c.progress, closed(0, 1));
}

// Finds `dotted` ("scene.seed") in a JSON object, or nullptr.
const json* find(const json& root, const std::string& dotted) {
  const json* node = &root;
  std::size_t start = 0;
  while (true) {
    const std::size_t dot = dotted.find('.', start);
    const std::string key = dotted.substr(start, dot == std::string::npos ? dot : dot - start);
    if (!node->is_object()) return nullptr;
    const auto it = node->find(key);
    if (it == node->end()) return nullptr;
    node = &*it;
    if (dot == std::string::npos) return node;
    start = dot + 1;
  }
}

template <class T>
void read_number(const json& j, const std::string& field, T& out) {
  if constexpr (std::is_same_v<T, bool>) {
    if (!j.is_boolean()) fail(field, "must be true or false, got " + j.dump());
    out = j.get<bool>();
  } else if constexpr (std::is_integral_v<T>) {
    if (!j.is_number_integer() && !j.is_number_unsigned()) {
      fail(field, "must be an integer, got " + j.dump());
    }
    if (j.is_number_unsigned()) {
      const auto u = j.get<std::uint64_t>();
      if (u > static_cast<std::uint64_t>(std::numeric_limits<T>::max())) {
        fail(field, "= " + j.dump() + " does not fit");
      }
      out = static_cast<T>(u);
    } else {
      const auto s = j.get<std::int64_t>();
      if (s < static_cast<std::int64_t>(std::numeric_limits<T>::min()) ||
          (s > 0 && static_cast<std::uint64_t>(s) >
                        static_cast<std::uint64_t>(std::numeric_limits<T>::max()))) {
        fail(field, "= " + j.dump() + " does not fit");
      }
      out = static_cast<T>(s);
    }
  } else {
    if (!j.is_number()) fail(field, "must be a number, got " + j.dump());
    out = j.get<T>();
  }
}

// Every key path in `j` ("a.b.c"), to report unknown fields.
void collect_paths(const json& j, const std::string& prefix, std::set<std::string>& out) {
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string path = prefix.empty() ? it.key() : prefix + "." + it.key();
    if (it->is_object()) {
      collect_paths(*it, path, out);
    } else {
      out.insert(path);
    }
  }
}

}  // namespace

void validate(const LandingConfig& config) {
  for_each_field(config, [](const std::string& field, const auto& value, const Range& range) {
    const double v = static_cast<double>(value);
    if (!range.contains(v)) {
      fail(field, "= " + value_text(value) + " is outside " + range.text());
    }
  });
  if (!(config.vehicle.dry_mass_kg < config.vehicle.mass_kg)) {
    fail("vehicle.dry_mass_kg",
         "= " + value_text(config.vehicle.dry_mass_kg) +
             " must be below vehicle.mass_kg = " + value_text(config.vehicle.mass_kg));
  }
  const double hover_n = config.vehicle.mass_kg * 3.711;
  if (!(config.vehicle.max_thrust_n > hover_n)) {
    fail("vehicle.max_thrust_n", "= " + value_text(config.vehicle.max_thrust_n) +
                                     " N cannot hover the initial mass (needs > " +
                                     value_text(hover_n) + " N on Mars)");
  }
  if (config.udp_host.empty()) fail("udp_host", "must not be empty");
  if (config.can_interface.empty() || config.can_interface.size() > 15) {
    fail("can_interface", "= '" + config.can_interface + "' must be 1..15 characters");
  }
  if (config.report_dir.empty()) fail("report_dir", "must not be empty");
  if (!config.record_path.empty()) {
    const std::string ext = config.record_path.extension().string();
    const bool can = config.link == LinkKind::can || config.link == LinkKind::canfd;
    if (ext != ".pcap" && ext != ".log") {
      fail("record_path", "= '" + config.record_path.string() +
                              "' must end in .pcap (pcap) or .log (candump log, CAN only)");
    }
    if (config.target != TargetMode::external) {  // an external link's kind is known at open
      if (ext == ".log" && !can) {
        fail("record_path", "= '" + config.record_path.string() +
                                "': a candump log records CAN; link = " + to_string(config.link) +
                                " needs .pcap");
      }
    }
  }
  if (config.target == TargetMode::external && config.faults.to_emulator()) {
    fail("faults.direction", "= '" + to_string(config.faults.direction) +
                                 "' needs a target this run starts (thread or process): an "
                                 "external target's frames are sent by its own link");
  }
  if (config.target == TargetMode::external && config.target_link.empty()) {
    fail("target_link",
         "must name the link to the external target: udp:BIND:PEER[:PEER_ADDR[:BIND_ADDR]], "
         "can[:IFACE], canfd[:IFACE], usb-gadget[:UDC] or usb-device[:FFS_MOUNT]");
  }
  if (config.target != TargetMode::external && !config.target_link.empty()) {
    fail("target_link", "= '" + config.target_link + "' goes with target = external");
  }
  if (config.target == TargetMode::process && config.link != LinkKind::udp) {
    fail("target",
         "= 'process' needs link = udp (in this process's host; CAN and USB run in the "
         "VM rig)");
  }
}

void apply_json(const json& root, LandingConfig& config) {
  if (!root.is_object()) fail("(top level)", "must be a JSON object");
  std::set<std::string> present;
  collect_paths(root, "", present);
  for_each_field(config, [&](const std::string& field, auto& value, const Range&) {
    if (const json* j = find(root, field)) {
      read_number(*j, field, value);
      present.erase(field);
    }
  });
  auto read_string = [&](const std::string& field, auto&& assign) {
    if (const json* j = find(root, field)) {
      if (!j->is_string()) fail(field, "must be a string, got " + j->dump());
      assign(j->get<std::string>());
      present.erase(field);
    }
  };
  read_string("link", [&](const std::string& s) { config.link = parse_link(s); });
  read_string("clock", [&](const std::string& s) { config.clock = parse_clock(s); });
  read_string("fsw.hazard_variant",
              [&](const std::string& s) { config.fsw.hazard_variant = parse_variant(s); });
  read_string("target", [&](const std::string& s) { config.target = parse_target(s); });
  read_string("faults.direction",
              [&](const std::string& s) { config.faults.direction = parse_fault_direction(s); });
  read_string("target_program", [&](const std::string& s) { config.target_program = s; });
  read_string("target_link", [&](const std::string& s) { config.target_link = s; });
  read_string("udp_host", [&](const std::string& s) { config.udp_host = s; });
  read_string("can_interface", [&](const std::string& s) { config.can_interface = s; });
  read_string("report_dir", [&](const std::string& s) { config.report_dir = s; });
  read_string("record_path", [&](const std::string& s) { config.record_path = s; });
  if (!present.empty()) {
    fail(*present.begin(), "is not a field of the landing configuration");
  }
}

void load_json_file(const std::filesystem::path& path, LandingConfig& config) {
  std::ifstream in(path);
  if (!in) {
    throw std::invalid_argument("landing config: cannot open '" + path.string() + "'");
  }
  json j;
  try {
    in >> j;
  } catch (const json::parse_error& e) {
    throw std::invalid_argument("landing config: '" + path.string() + "' is not JSON: " + e.what());
  }
  apply_json(j, config);
}

json to_json(const LandingConfig& config) {
  json j = json::object();
  LandingConfig copy = config;
  for_each_field(copy, [&](const std::string& field, auto& value, const Range&) {
    json* node = &j;
    std::size_t start = 0;
    for (std::size_t dot = field.find('.'); dot != std::string::npos;
         start = dot + 1, dot = field.find('.', start)) {
      node = &(*node)[field.substr(start, dot - start)];
    }
    (*node)[field.substr(start)] = value;
  });
  j["link"] = to_string(config.link);
  j["clock"] = to_string(config.clock);
  j["fsw"]["hazard_variant"] = to_string(config.fsw.hazard_variant);
  j["target"] = to_string(config.target);
  j["faults"]["direction"] = to_string(config.faults.direction);
  j["target_program"] = config.target_program.string();
  j["target_link"] = config.target_link;
  j["udp_host"] = config.udp_host;
  j["can_interface"] = config.can_interface;
  j["report_dir"] = config.report_dir.string();
  j["record_path"] = config.record_path.string();
  return j;
}

std::string to_string(LinkKind link) {
  switch (link) {
    case LinkKind::loopback:
      return "loopback";
    case LinkKind::udp:
      return "udp";
    case LinkKind::can:
      return "can";
    case LinkKind::canfd:
      return "canfd";
    case LinkKind::usb:
      return "usb";
  }
  return "?";
}

std::string to_string(ClockMode clock) {
  return clock == ClockMode::lockstep ? "lockstep" : "real_time";
}

std::string to_string(HazardVariant variant) {
  switch (variant) {
    case HazardVariant::paper_coarse_grid:
      return "paper_coarse_grid";
    case HazardVariant::per_cell_robust:
      return "per_cell_robust";
    case HazardVariant::least_squares:
      return "least_squares";
  }
  return "?";
}

std::string to_string(TargetMode mode) {
  switch (mode) {
    case TargetMode::thread:
      return "thread";
    case TargetMode::process:
      return "process";
    case TargetMode::external:
      return "external";
  }
  return "?";
}

std::string to_string(FaultDirection direction) {
  switch (direction) {
    case FaultDirection::to_target:
      return "to_target";
    case FaultDirection::to_emulator:
      return "to_emulator";
    case FaultDirection::both:
      return "both";
  }
  return "?";
}

FaultDirection parse_fault_direction(const std::string& text, const std::string& field) {
  for (FaultDirection d :
       {FaultDirection::to_target, FaultDirection::to_emulator, FaultDirection::both}) {
    if (text == to_string(d)) return d;
  }
  fail(field, "= '" + text + "' is not one of to_target, to_emulator, both");
}

TargetMode parse_target(const std::string& text, const std::string& field) {
  if (text == "thread") return TargetMode::thread;
  if (text == "process") return TargetMode::process;
  if (text == "external") return TargetMode::external;
  fail(field, "= '" + text + "' is not one of thread, process, external");
}

LinkKind parse_link(const std::string& text, const std::string& field) {
  for (LinkKind k :
       {LinkKind::loopback, LinkKind::udp, LinkKind::can, LinkKind::canfd, LinkKind::usb}) {
    if (text == to_string(k)) return k;
  }
  fail(field, "= '" + text + "' is not one of loopback, udp, can, canfd, usb");
}

ClockMode parse_clock(const std::string& text, const std::string& field) {
  if (text == "lockstep") return ClockMode::lockstep;
  if (text == "real_time" || text == "realtime") return ClockMode::real_time;
  fail(field, "= '" + text + "' is not one of lockstep, real_time");
}

HazardVariant parse_variant(const std::string& text, const std::string& field) {
  for (HazardVariant v : {HazardVariant::paper_coarse_grid, HazardVariant::per_cell_robust,
                          HazardVariant::least_squares}) {
    if (text == to_string(v)) return v;
  }
  fail(field, "= '" + text + "' is not one of paper_coarse_grid, per_cell_robust, least_squares");
}

}  // namespace lidar_hil::bridge
