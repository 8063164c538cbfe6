// What a receiver counts on one link (docs/protocol.md, "Counting"): every decoder outcome, and
// per stream (sender, kind) the sequence accounting of sequence.hpp. A receiver calls record()
// with each decode's status (and the message when it is kOk). Fixed size, no heap.
#pragma once

#include <array>
#include <cstdint>

#include "protocols/messages.hpp"
#include "protocols/sequence.hpp"
#include "protocols/status.hpp"

namespace lidar_hil::protocols {

class LinkAccounting {
 public:
  // sequence_bits: width of the sequence count the link carries for messages (14 on UDP, 16 on
  // USB and ISO-TP); sample_sequence_bits for the sample stream where it differs (8 on CAN FD
  // sample frames, 12 on classic CAN compact frames).
  explicit LinkAccounting(unsigned sequence_bits = 16, unsigned sample_sequence_bits = 0);

  // Returns the sequence event for kOk, or kStale for a rejected input (nothing to sequence).
  SequenceEvent record(DecodeStatus status, const Message* message);

  [[nodiscard]] const DecodeCounters& decode() const { return decode_; }
  [[nodiscard]] const SequenceCounts& stream(StreamId s) const {
    return trackers_[stream_index(s)].counts();
  }
  // Totals over every stream.
  [[nodiscard]] SequenceCounts totals() const;
  // Restart the sequence accounting of one stream at count 0, its totals kept (the compact
  // sample frames' count at a new scan: SequenceTracker::restart).
  void restart(StreamId s) { trackers_[stream_index(s)].restart(0); }

 private:
  DecodeCounters decode_;
  std::array<SequenceTracker, kStreamCount> trackers_;
};

}  // namespace lidar_hil::protocols
