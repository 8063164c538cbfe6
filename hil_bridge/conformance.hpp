#pragma once
// Conformance mode (issue 8): checks a target over a link against docs/protocol.md. The checker
// plays the emulator: it sends well-formed traffic (handshake, navigation, a whole scan) and bad
// input (wrong CRC, truncated, oversized, wrong versions, unknown APID, wrong direction,
// out-of-order and duplicated sequence counts), and reports check by check whether the target
// did what the ICD requires: it keeps working (the next NavState is answered within the
// deadline), it counts each bad input exactly once (its Status kStatusRxRejected / kStatusRxLoss
// reports), and it answers within its deadline.
//
// Works on every framing (drivers/channel/message_channel.hpp): CCSDS datagrams (UDP), USB bulk
// frames, CAN FD and classic CAN with ISO-TP. The well-formed traffic is the same on each; the bad
// input is the framing's own (ICD "Bad input"): damaged datagrams; damaged USB frames (CRC,
// length, partial frames, bytes without a sync word, which are skipped and not counted); damaged
// envelopes over ISO-TP, ISO-TP frames out of place or out of sequence, bad sample frames and
// identifiers outside the plan on CAN. Everywhere: the Heartbeat echo's clock stamps, the
// target's report of our clock off by more than the limit (and not of an offset its round trip
// leaves uncertain) and the report of a silent peer (ICD "Heartbeat rules", "Peer silence"); on
// classic CAN, where the
// target's messages are multi-frame, its ISO-TP sender against block size, FC(WAIT), STmin and
// N_Bs (ICD §9).

#include <chrono>
#include <cstdint>
#include <string>
#include <vector>

#include "drivers/channel/message_channel.hpp"
#include "drivers/link/link.hpp"

namespace lidar_hil::bridge {

struct ConformanceCheck {
  std::string name;
  bool passed = false;
  std::string detail;  // what was seen, or what was missing
};

struct ConformanceReport {
  std::vector<ConformanceCheck> checks;
  [[nodiscard]] int failed() const;
  [[nodiscard]] std::string text() const;
};

struct ConformanceOptions {
  double deadline_s = 1.0;    // [s] a reply the ICD requires must come within this
  double altitude_m = 100.0;  // [m] the synthetic scan's flat ground is this far below
  // [s] the target reports a silent emulator after this (ICD "Status codes", 0x0302: 3 s);
  // 0: not checked.
  double peer_timeout_s = 3.0;
  // [s] the target reports our clock off by more than this on every split of the round trip
  // (ICD "Heartbeat rules", 0x0301: 1 ms); 0: not checked.
  double clock_offset_limit_s = 1e-3;
};

// Runs every check against the target at the other end of `link`, framed as `framing`.
[[nodiscard]] ConformanceReport run_conformance(drivers::Link& link, drivers::Framing framing,
                                                const ConformanceOptions& options = {});

}  // namespace lidar_hil::bridge
