// lidar-hil-replay: plays a recorded session's emulator side to a target and compares its answers
// with the recorded target's (hil_bridge/replay.hpp): a regression check for flight software.
//
//   lidar-hil-replay landing.pcap --link udp:9000:9001   a target listening on 127.0.0.1:9001
//   lidar-hil-replay landing.log --link can:can0         a candump log, on a classic CAN bus
//   lidar-hil-replay landing.pcap --link usb-gadget      the lidar's USB gadget, the target its
//   host lidar-hil-replay landing.pcap --list                 the recording's messages, no target
//   --keep-timing        the emulator's messages with their recorded spacing (real-time sessions)
//   --reply-timeout S    the longest wait for the target's next message (default 5)
//   --settle S           once it has answered, the longest wait for the rest (default 1)
//   --show N             the differences printed (default 10)
//   --json FILE          the result as JSON too (hil_bridge/replay.hpp, to_json)
//
// Each target message is paired with a recorded one (equal, else changed), or is extra; a recorded
// one it did not send is missing.
// Exit status: 0 the target answered as recorded, 1 it did not (or stopped answering), 2 bad
// arguments, an unreadable recording or no link.

#include <cstdio>
#include <exception>
#include <fstream>
#include <iostream>

#include <CLI/CLI.hpp>

#include "drivers/channel/cli_checks.hpp"
#include "drivers/channel/link_factory.hpp"
#include "hil_bridge/replay.hpp"

namespace {

using lidar_hil::bridge::Recording;
using lidar_hil::protocols::Node;

void print_recording(const std::string& path, const Recording& r) {
  std::cout << "recording: " << path << ": " << lidar_hil::drivers::to_string(r.framing) << ", "
            << r.frames << " frames, " << r.messages.size() << " messages ("
            << r.count(Node::kEmulator) << " from the emulator, " << r.count(Node::kTarget)
            << " from the target)";
  if (r.flow_control_frames > 0) std::cout << ", " << r.flow_control_frames << " flow control";
  if (r.undecodable_frames > 0) std::cout << ", " << r.undecodable_frames << " undecodable frames";
  if (r.other_records > 0) std::cout << ", " << r.other_records << " other packets";
  if (r.cut_short) std::cout << "; the file ends inside its last record, left out";
  std::cout << "\n";
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"lidar-hil-replay: replays a recorded session to a target and compares its answers"};
  std::string path;
  std::string link_spec;
  bool list = false;
  lidar_hil::bridge::ReplayOptions options;
  app.add_option("recording", path,
                 "FILE.pcap or FILE.pcapng (UDP, CAN or USB) or FILE.log (candump)")
      ->required();
  app.add_option("--link", link_spec,
                 "the emulator's end of the link to the target: "
                 "udp:BIND_PORT:PEER_PORT[:PEER_ADDR[:BIND_ADDR]], "
                 "can[:IFACE], canfd[:IFACE], usb-gadget[:UDC] or usb-device[:FFS_MOUNT] (start "
                 "the target first)");
  app.add_flag("--list", list, "print the recording's messages, one a line, and exit");
  app.add_flag("--keep-timing", options.keep_timing,
               "send the emulator's messages with their recorded spacing");
  std::string json_path;
  app.add_option("--json", json_path, "also write the result to this file as JSON");
  app.add_option("--show", options.differences_kept, "differences printed (default 10)")
      ->check(CLI::Range(0, 1000000));
  app.add_option("--reply-timeout", options.reply_timeout_s,
                 "seconds the target may take for its next message")
      ->check(lidar_hil::drivers::FiniteRange(0.001, 600.0));
  app.add_option("--settle", options.settle_s,
                 "seconds the target may take for the rest of its answers once it has sent one")
      ->check(lidar_hil::drivers::FiniteRange(0.001, 600.0));
  if (const auto code = lidar_hil::drivers::parse_command_line(app, argc, argv, 2)) return *code;
  if (list == !link_spec.empty()) {
    std::cerr << "lidar-hil-replay: give exactly one of --link and --list\n";
    return 2;
  }
  std::ofstream json_out;  // opened now: a path it cannot write is refused before the replay
  if (!json_path.empty()) {
    json_out.open(json_path);
    if (!json_out) {
      std::cerr << "lidar-hil-replay: --json " << json_path << ": cannot write it\n";
      return 2;
    }
  }
  Recording recording;
  try {
    recording = lidar_hil::bridge::read_recording(path);
  } catch (const std::exception& e) {
    std::cerr << "lidar-hil-replay: " << e.what() << "\n";
    return 2;
  }
  print_recording(path, recording);
  if (list) {
    for (const auto& m : recording.messages) {
      std::printf("%.6f %s %s\n", static_cast<double>(m.time_ns) * 1e-9,
                  m.message.source == Node::kEmulator ? "E" : "T",
                  lidar_hil::bridge::describe(m.message.body).c_str());
    }
    return 0;
  }
  lidar_hil::drivers::OpenedLink opened;
  try {
    opened = lidar_hil::drivers::open_link(link_spec);
  } catch (const std::exception& e) {
    std::cerr << "lidar-hil-replay: --link " << link_spec << ": " << e.what() << "\n";
    return 2;
  }
  if (opened.framing != recording.framing) {
    std::cerr << "lidar-hil-replay: the recording is "
              << lidar_hil::drivers::to_string(recording.framing) << " traffic, --link "
              << link_spec << " carries " << lidar_hil::drivers::to_string(opened.framing) << "\n";
    return 2;
  }
  lidar_hil::drivers::MessageChannel channel(*opened.link, opened.framing, Node::kEmulator);
  const lidar_hil::bridge::ReplayReport r =
      lidar_hil::bridge::replay_session(recording, channel, options);
  std::cout << "replayed: " << r.sent << " emulator messages sent; the target's: " << r.compared
            << " compared with the recorded " << r.expected << ": " << r.matched << " as recorded"
            << (r.reordered > 0 ? " (" + std::to_string(r.reordered) + " in another order)" : "")
            << ", " << r.changed << " changed, " << r.missing << " missing, " << r.extra
            << " extra; heartbeats " << r.heartbeats_replayed << " (recorded "
            << r.heartbeats_recorded << "), clock and silence Status " << r.timing_status_replayed
            << " (recorded " << r.timing_status_recorded << "), not compared\n";
  for (const auto& d : r.differences) {
    std::cout << "  " << lidar_hil::bridge::to_string(d.kind);
    if (d.recorded_index >= 0) std::cout << ", recorded target message " << d.recorded_index + 1;
    if (d.replayed_index >= 0) std::cout << ", replayed target message " << d.replayed_index + 1;
    std::cout << ":\n    recorded: " << d.recorded << "\n    replayed: " << d.replayed << "\n";
  }
  if (r.differing() > r.differences.size()) {
    std::cout << "  (" << r.differing() - r.differences.size() << " more)\n";
  }
  if (!r.error.empty()) std::cout << "stopped: " << r.error << "\n";
  if (json_out.is_open()) {
    json_out << lidar_hil::bridge::to_json(path, recording, r).dump(2) << "\n";
    json_out.flush();
    if (!json_out) {
      std::cerr << "lidar-hil-replay: cannot write " << json_path << "\n";
      return 2;
    }
  }
  std::cout << (r.identical() ? "identical: the target answered as recorded\n"
                              : "different: the target did not answer as recorded\n");
  return r.identical() ? 0 : 1;
}
