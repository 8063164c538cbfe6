// lidar-hil-conformance: checks a flight-software target against docs/protocol.md over a link,
// check by check (hil_bridge/conformance.hpp).
//
//   lidar-hil-conformance --link udp:9000:9001      a target listening on 127.0.0.1:9001
//   lidar-hil-conformance --link canfd:can0         a target on a CAN FD bus (can:IFACE classic)
//   lidar-hil-conformance --link usb-gadget         the checker as the lidar's USB gadget
//   lidar-hil-conformance --self [--framing F]      our own target, in-process, over loopback,
//                                                   F one of ccsds (default), usb, canfd, can
//   --peer-timeout S   the silence the target reports (ICD: 3 s; 0 skips that check); with
//                      --self our target is given the same
//   --clock-offset-limit S
//                      the offset of our clock the target reports (ICD: 1 ms; 0 skips those
//                      checks); with --self our target is given the same
//
// Exit status: 0 every check passed, 1 some failed, 2 bad arguments or no link.
// LIDAR_HIL_CONFORMANCE_TRACE=1 prints the kind and count of every message received.

#include <atomic>
#include <chrono>
#include <cmath>
#include <iostream>
#include <thread>

#include <CLI/CLI.hpp>

#include "drivers/channel/cli_checks.hpp"
#include "drivers/channel/link_factory.hpp"
#include "drivers/link/loopback_link.hpp"
#include "fsw_under_test/target/executive.hpp"
#include "fsw_under_test/target/target_loop.hpp"
#include "hil_bridge/conformance.hpp"

int main(int argc, char** argv) {
  CLI::App app{"lidar-hil-conformance: checks a target against the ICD (docs/protocol.md)"};
  std::string link_spec;
  bool self = false;
  lidar_hil::bridge::ConformanceOptions options;
  std::string framing_name = "ccsds";
  app.add_option("--link", link_spec,
                 "udp:BIND_PORT:PEER_PORT[:PEER_ADDR[:BIND_ADDR]], can[:IFACE], canfd[:IFACE], "
                 "usb-gadget[:UDC], usb-device[:FFS_MOUNT] or usb-host[:VID:PID]");
  app.add_flag("--self", self, "check our own target, in-process over the loopback");
  app.add_option("--framing", framing_name, "with --self: the loopback's framing")
      ->check(CLI::IsMember({"ccsds", "usb", "canfd", "can"}));
  app.add_option("--deadline", options.deadline_s, "seconds a required reply may take")
      ->check(lidar_hil::drivers::FiniteRange(0.001, 3600.0));
  app.add_option("--peer-timeout", options.peer_timeout_s,
                 "seconds of silence after which the target must report it (ICD: 3; 0: not "
                 "checked)")
      ->check(lidar_hil::drivers::FiniteRange(0.0, 600.0));
  app.add_option("--clock-offset-limit", options.clock_offset_limit_s,
                 "seconds our clock may be off before the target must report it (ICD: 0.001; "
                 "0: not checked)")
      ->check(lidar_hil::drivers::FiniteRange(0.0, 1.0));
  if (const auto code = lidar_hil::drivers::parse_command_line(app, argc, argv, 2)) return *code;
  if (self == !link_spec.empty()) {
    std::cerr << "lidar-hil-conformance: give exactly one of --link and --self\n";
    return 2;
  }
  if (!self && app.count("--framing") > 0) {
    std::cerr << "lidar-hil-conformance: --framing goes with --self (a --link has its own)\n";
    return 2;
  }
  using lidar_hil::drivers::Framing;
  const Framing framing = framing_name == "usb"     ? Framing::usb_bulk
                          : framing_name == "canfd" ? Framing::can_fd
                          : framing_name == "can"   ? Framing::can_classic
                                                    : Framing::ccsds_datagram;
  lidar_hil::bridge::ConformanceReport report;
  if (self) {
    lidar_hil::drivers::LoopbackPair pair =
        lidar_hil::drivers::make_loopback_pair(lidar_hil::drivers::LoopbackConfig{});
    lidar_hil::drivers::MessageChannel channel(*pair.b, framing,
                                               lidar_hil::protocols::Node::kTarget);
    lidar_hil::target::Executive executive;
    if (!executive.initialise(lidar_hil::target::ExecutiveConfig{}).ok()) return 2;
    lidar_hil::target::TargetLoopOptions loop_options;
    lidar_hil::target::set_time_limits(loop_options, options.peer_timeout_s,
                                       options.clock_offset_limit_s);
    lidar_hil::target::TargetLoop loop(channel, executive, loop_options);
    std::atomic<bool> stop{false};
    std::thread t([&] { (void)loop.run(stop); });
    report = lidar_hil::bridge::run_conformance(*pair.a, framing, options);
    stop = true;
    t.join();
    const auto& a = executive.assembly();
    const auto& c = executive.counters();
    std::cerr << "target: scans started " << a.scans_started << ", complete " << a.scans_complete
              << ", partial " << a.scans_partial << ", end lost " << a.scans_end_lost
              << ", headers rejected " << a.headers_rejected << ", stray " << a.stray_messages
              << ", processed " << c.scans_processed << ", nav rejected " << c.nav_rejected << "\n";
  } else {
    lidar_hil::drivers::OpenedLink opened;
    try {
      opened = lidar_hil::drivers::open_link(link_spec);
    } catch (const std::exception& e) {
      std::cerr << "lidar-hil-conformance: --link " << link_spec << ": " << e.what() << "\n";
      return 2;
    }
    report = lidar_hil::bridge::run_conformance(*opened.link, opened.framing, options);
  }
  std::cout << report.text();
  return report.failed() == 0 ? 0 : 1;
}
