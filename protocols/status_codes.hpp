// Status message codes (docs/protocol.md, "Status codes"): what a Status message reports. Codes
// below 0x100 are session events; 0x100 and up are faults and warnings, the high byte the area
// (0x01 receive, 0x02 scan, 0x03 time, 0x04 target software), the low byte the item. `detail`
// is code-specific.
#pragma once

#include <cstdint>

namespace lidar_hil::protocols {

inline constexpr std::uint16_t kStatusNominal = 0x0000;       // either: all is well (detail 0)
inline constexpr std::uint16_t kStatusSessionStart = 0x0001;  // emulator: a session begins
inline constexpr std::uint16_t kStatusSessionEnd = 0x0002;    // emulator: the session is over
                                                              // (detail: 1 landed, 0 aborted)
inline constexpr std::uint16_t kStatusCounters = 0x0010;      // either: receive counters report
inline constexpr std::uint16_t kStatusDecodeFault = 0x0100;   // either: a rejected message
                                                              // (detail: the DecodeStatus)
inline constexpr std::uint16_t kStatusRxLoss = 0x0101;        // either: messages lost on a stream
                                                              // (detail: stream byte << 24 | count)
inline constexpr std::uint16_t kStatusRxRejected = 0x0102;    // either: inputs refused since the
                                                              // last report (detail: count)
inline constexpr std::uint16_t kStatusScanIncomplete = 0x0201;   // target: samples missing at
                                                                 // ScanEnd (detail: count)
inline constexpr std::uint16_t kStatusScanCrcMismatch = 0x0202;  // target: ScanEnd CRC disagrees
                                                                 // (detail: scan id)
inline constexpr std::uint16_t kStatusScanStretched = 0x0203;    // emulator: the link cannot
                                                                 // carry the scan rate (detail:
                                                                 // stretch factor x 1000)
inline constexpr std::uint16_t kStatusClockUnsynced = 0x0301;    // either: heartbeat offset above
                                                                 // the limit (detail: |offset| us)
inline constexpr std::uint16_t kStatusPeerSilent = 0x0302;       // either: no heartbeat within the
                                                                 // timeout (detail: silence in ms)
inline constexpr std::uint16_t kStatusGuidanceFault = 0x0401;    // target: no command produced
                                                                 // for a NavState (detail: one
                                                                 // of the reasons below; time:
                                                                 // the NavState's)
inline constexpr std::uint16_t kStatusHazardFault = 0x0402;      // target: hazard detection failed
                                                                 // (detail: scan id)

// Status kStatusGuidanceFault's detail: why a NavState was refused (docs/protocol.md, "NavState
// rules").
inline constexpr std::uint32_t kNavRefusedStale = 1;     // its time is before the last answered
inline constexpr std::uint32_t kNavRefusedAttitude = 2;  // its quaternion's norm is below 0.5
inline constexpr std::uint32_t kNavRefusedMass = 3;      // its mass is 0

[[nodiscard]] constexpr const char* nav_refusal_name(std::uint32_t reason) {
  switch (reason) {
    case kNavRefusedStale:
      return "its time is before the last one answered";
    case kNavRefusedAttitude:
      return "its attitude quaternion's norm is below 0.5";
    case kNavRefusedMass:
      return "its mass is 0";
    default:
      return "reason unknown";
  }
}

}  // namespace lidar_hil::protocols
