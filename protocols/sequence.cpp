#include "protocols/sequence.hpp"

namespace lidar_hil::protocols {

SequenceTracker::SequenceTracker(unsigned bits, bool restarts)
    : modulus_(1ULL << (bits < 8 ? 8U : (bits > 32 ? 32U : bits))), restarts_(restarts) {}

void SequenceTracker::reset() {
  highest_ = 0;
  first_ = 0;
  started_ = false;
  last_gap_ = 0;
  on_probation_ = false;
  window_.fill(0);
  counts_ = SequenceCounts{};
}

void SequenceTracker::restart(std::uint32_t next) {
  // next - 1, unwrapped one modulus up so that it is not negative for next = 0.
  highest_ = next % modulus_ + modulus_ - 1;
  first_ = highest_;
  started_ = true;
  last_gap_ = 0;
  on_probation_ = false;
  window_.fill(0);
  mark(0);
}

bool SequenceTracker::seen(std::uint64_t age) const {
  return ((window_[age / 64] >> (age % 64)) & 1U) != 0;
}

void SequenceTracker::mark(std::uint64_t age) { window_[age / 64] |= 1ULL << (age % 64); }

void SequenceTracker::shift(std::uint64_t by) {
  if (by >= kWindow) {
    window_.fill(0);
    return;
  }
  const auto words = static_cast<std::size_t>(by / 64);
  const auto bits = static_cast<unsigned>(by % 64);
  for (std::size_t i = window_.size(); i-- > 0;) {
    std::uint64_t v = 0;
    if (i >= words) {
      v = window_[i - words] << bits;
      if (bits != 0 && i >= words + 1) v |= window_[i - words - 1] >> (64 - bits);
    }
    window_[i] = v;
  }
}

SequenceEvent SequenceTracker::observe(std::uint32_t count) {
  const std::uint64_t c = count % modulus_;
  if (!started_) {
    started_ = true;
    highest_ = c;
    first_ = c;
    window_.fill(0);
    mark(0);
    ++counts_.received;
    return SequenceEvent::kFirst;
  }
  const bool confirms_restart = on_probation_ && c == probation_count_;
  on_probation_ = false;
  // Signed distance from the highest count, in (-modulus/2, modulus/2].
  const std::uint64_t forward = (c - highest_ % modulus_ + modulus_) % modulus_;
  if (forward != 0 && forward <= modulus_ / 2 - 1) {
    const std::uint64_t gap = forward - 1;
    highest_ += forward;
    shift(forward);
    mark(0);
    ++counts_.received;
    last_gap_ = gap;
    counts_.lost += gap;
    return gap == 0 ? SequenceEvent::kInOrder : SequenceEvent::kGap;
  }
  const std::uint64_t age = forward == 0 ? 0 : modulus_ - forward;
  if (age >= kWindow && confirms_restart) {
    // The count after a stale one: the sender started over. The unwrapped count moves on to it
    // (by the modulus less its age), with nothing before it in the window.
    highest_ += modulus_ - age;
    first_ = highest_;
    last_gap_ = 0;
    window_.fill(0);
    mark(0);
    ++counts_.received;
    return SequenceEvent::kRestarted;
  }
  if (age >= kWindow || age > highest_ - first_) {
    ++counts_.stale;
    // Far behind: should the next message carry the next count, the sender started over
    // (counts just before the first message, within the window, are late ones instead).
    on_probation_ = restarts_ && age >= kWindow;
    probation_count_ = (c + 1) % modulus_;
    return SequenceEvent::kStale;
  }
  if (seen(age)) {
    ++counts_.duplicated;
    return SequenceEvent::kDuplicate;
  }
  mark(age);
  ++counts_.received;
  ++counts_.reordered;
  if (counts_.lost > 0) --counts_.lost;
  return SequenceEvent::kReordered;
}

}  // namespace lidar_hil::protocols
