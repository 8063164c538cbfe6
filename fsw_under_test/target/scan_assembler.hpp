#pragma once
// Reassembles one lidar scan from ScanHeader, SampleBlock and ScanEnd messages
// (docs/protocol.md, "Scan streams"), tolerating loss: a lost block is a hole, never a crash and
// never a made-up sample.
//
//   header ──▶ blocks (any order, duplicates ignored) ──▶ end or timeout ──▶ CompletedScan
//
// A scan completes when its ScanEnd arrives, when the next ScanHeader arrives first (the end was
// lost), or when poll() finds its last pulse older than the grace period. Samples arrive as wire
// codes and leave as hazard::LidarSample with their pulse times (start + k * pulse period).
// The samples CRC of ScanEnd is checked when every sample arrived; with holes it cannot be, and
// the scan is reported partial instead.
//
// Flight-software discipline: initialise() is the only call that allocates; no exceptions;
// every loop is bounded by the scan capacity.

#include <cstdint>
#include <span>
#include <vector>

#include "fsw_under_test/hazard/georeference.hpp"
#include "protocols/messages.hpp"

namespace lidar_hil::target {

enum class AssemblyEvent : std::uint8_t {
  started,            // a header began a scan
  accepted,           // a block's samples were stored
  completed,          // the scan is complete (see completed())
  ignored_no_scan,    // a block or end with no scan in progress
  ignored_other_id,   // a block or end of another scan id
  rejected_header,    // a header whose geometry the capacity or the quantization cannot take
  rejected_block,     // a block reaching past the scan's sample count
  ignored_duplicate,  // the header of the scan already in progress, again
};

struct AssemblyCounters {
  std::uint64_t scans_started = 0;
  std::uint64_t scans_complete = 0;      // every sample arrived and the CRC matched
  std::uint64_t scans_partial = 0;       // completed with holes (lost blocks)
  std::uint64_t scans_crc_mismatch = 0;  // every sample arrived but the CRC disagreed
  std::uint64_t scans_end_lost = 0;      // completed by the next header or a timeout
  std::uint64_t scans_stalled = 0;       // of those, given up because their data stopped
  std::uint64_t samples_received = 0;
  std::uint64_t samples_missing = 0;  // holes in completed scans
  std::uint64_t samples_duplicated = 0;
  std::uint64_t blocks_rejected = 0;
  std::uint64_t headers_rejected = 0;
  std::uint64_t headers_duplicated = 0;
  std::uint64_t stray_messages = 0;  // blocks/ends with no scan or another id
};

// The last completed scan.
struct CompletedScan {
  std::uint32_t scan_id = 0;
  double start_time_s = 0.0;  // [s] first pulse
  double end_time_s = 0.0;    // [s] last pulse of the header's geometry
  int expected_samples = 0;   // samples_per_line * lines
  int received_samples = 0;
  bool end_received = false;
  bool crc_checked = false;  // all samples arrived, so the CRC could be checked
  bool crc_ok = false;
  hazard::SensorPose first_pulse_pose;           // from the header
  std::span<const hazard::LidarSample> samples;  // received samples, in index order
};

class ScanAssembler {
 public:
  // Sizes the buffers for scans of up to max_samples samples. The only call that allocates.
  void initialise(int max_samples);

  [[nodiscard]] AssemblyEvent on_header(const protocols::ScanHeader& header);
  [[nodiscard]] AssemblyEvent on_block(const protocols::SampleBlock& block);
  [[nodiscard]] AssemblyEvent on_end(const protocols::ScanEnd& end);
  // Completes a scan whose last pulse is more than grace_s before now_s (its end was lost).
  [[nodiscard]] AssemblyEvent poll(double now_s, double grace_s);
  // Completes the scan under way now, with what arrived, as one whose end was lost (and
  // stalled): for a caller that has seen none of its data for too long, whatever its header's
  // times say. ignored_no_scan when none is under way.
  [[nodiscard]] AssemblyEvent give_up();

  // Valid after an event `completed` (and until the next header).
  [[nodiscard]] const CompletedScan& completed() const { return completed_; }
  // A completion that happened inside on_header (the previous scan's end was lost) is reported
  // by this flag, since on_header's own event is `started`.
  [[nodiscard]] bool take_completion_from_header() {
    const bool c = completed_by_header_;
    completed_by_header_ = false;
    return c;
  }
  [[nodiscard]] bool in_progress() const { return active_; }
  [[nodiscard]] const AssemblyCounters& counters() const { return counters_; }

 private:
  void complete(bool end_received, std::uint32_t end_crc);

  int capacity_ = 0;
  bool active_ = false;
  bool completed_by_header_ = false;
  protocols::ScanHeader header_{};
  int expected_ = 0;
  int received_ = 0;
  std::vector<protocols::SampleCode> codes_;
  std::vector<std::uint8_t> present_;
  std::vector<hazard::LidarSample> out_;
  CompletedScan completed_{};
  AssemblyCounters counters_{};
};

}  // namespace lidar_hil::target
