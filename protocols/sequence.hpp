// Per-stream sequence accounting (docs/protocol.md, "Sequence counters"): from the modular
// sequence counts a receiver sees, exact counts of messages received, lost, duplicated and
// reordered.
//
// A count is unwrapped to the 64-bit value nearest the highest seen so far (so a jump of up to
// half the modulus forward is a gap, anything else is behind). A history window of the last
// kWindow unwrapped counts tells, for a count behind the highest, whether it already arrived
// (duplicate) or was missing (reordered: it is no longer lost). Counts further behind than the
// window are "stale": they cannot be classified and are not accepted.
//
// A sender that starts its count over (a new session against a receiver that kept listening)
// would be stale until its counts caught up with the old ones. So, as RFC 3550's sequence check
// (its appendix A.1) does, a stale count further behind than the window puts the next count on
// probation: if the stream's next message carries it, the sender restarted, and the accounting
// goes on from that message (its totals kept; kRestarted, accepted). The one stale message before
// it is not accepted. That recognises a restart whose new counts are more than the window behind
// the old highest and less than half the modulus: a sender restarting from an old highest count
// below the window reads as duplicates until it passes it (delivered), one more than half the
// modulus ahead of its new counts as a gap (counted lost, delivered).
//
// Exact as long as a gap is shorter than half the modulus (8-bit counters: 127 messages) and
// reordering stays within the window. Fixed size, no heap.
#pragma once

#include <array>
#include <cstdint>

namespace lidar_hil::protocols {

enum class [[nodiscard]] SequenceEvent : std::uint8_t{
    kFirst,      // first message of the stream
    kInOrder,    // the next count
    kGap,        // ahead of the next count: the counts between are now lost
    kReordered,  // a count that was missing arrived late (it was counted lost; no longer)
    kDuplicate,  // a count that already arrived
    kStale,      // further behind than the window: not classifiable, not accepted
    kRestarted,  // the count after a stale one far behind: the sender started its count over
};

struct SequenceCounts {
  std::uint64_t received = 0;  // distinct messages accepted
  std::uint64_t lost = 0;      // counts skipped and not (yet) arrived
  std::uint64_t duplicated = 0;
  std::uint64_t reordered = 0;  // arrived after a later count
  std::uint64_t stale = 0;
};

class SequenceTracker {
 public:
  static constexpr unsigned kWindow = 128;

  // bits: width of the counter on the link (8 .. 32). restarts: whether a stale count followed
  // by the next one restarts the accounting (off for counts that restart() is told of, the
  // compact frames' per-scan frame numbers).
  explicit SequenceTracker(unsigned bits = 16, bool restarts = true);

  SequenceEvent observe(std::uint32_t count);
  [[nodiscard]] const SequenceCounts& counts() const { return counts_; }
  // The unwrapped count of the highest message seen (valid after the first).
  [[nodiscard]] std::uint64_t highest() const { return highest_; }
  // The number of counts skipped by the last kGap event.
  [[nodiscard]] std::uint64_t last_gap() const { return last_gap_; }
  void reset();
  // The stream starts over at count `next` (a count kept per scan: classic CAN's compact sample
  // frames number each scan's frames from 0), its counts kept: as if `next` - 1 had just
  // arrived with nothing before it. So a first arrival k counts past `next` is a gap of k
  // (frames lost at the start of a scan are lost); `next` - 1 itself reads as a duplicate and
  // counts before it as stale.
  void restart(std::uint32_t next);
  // Counts n more lost that no later count can reveal (a per-scan run's last ones, known from
  // the run's length when the next run starts).
  void count_lost(std::uint64_t n) { counts_.lost += n; }

 private:
  [[nodiscard]] bool seen(std::uint64_t age) const;
  void mark(std::uint64_t age);
  void shift(std::uint64_t by);

  std::uint64_t modulus_;
  bool restarts_ = true;
  std::uint64_t highest_ = 0;
  std::uint64_t first_ = 0;  // unwrapped count of the first message
  bool started_ = false;
  std::uint64_t last_gap_ = 0;
  // After a stale count far behind: the count that would show the sender restarted.
  bool on_probation_ = false;
  std::uint64_t probation_count_ = 0;
  // bit i of window_ set: count (highest_ - i) arrived.
  std::array<std::uint64_t, kWindow / 64> window_{};
  SequenceCounts counts_;
};

}  // namespace lidar_hil::protocols
