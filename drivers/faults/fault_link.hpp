// Fault injection as a decorator on any link: the frames this end sends go through a seeded
// fault model before they reach the wrapped link. Faults: independent drops, burst drops (a
// two-state Gilbert-Elliott channel), bit corruption, duplication, reordering (a frame held back
// and sent after the next one), delay with uniform jitter, and disconnection (a window of frames,
// or set_disconnected()). Receiving is passed through.
//
// Deterministic: the same seed, config and sequence of calls give the same frames on the wire;
// the generator is our own (splitmix64), not the standard library's, so it is the same on every
// platform. Time for delays comes from `clock_ns` (CLOCK_REALTIME by default; tests pass a
// manual clock). Held frames (delayed, reordered) go out from send(), receive() or
// wait_readable() once due; at most `max_held` are held, beyond that a frame is sent at once.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include "drivers/link/link.hpp"

namespace lidar_hil::drivers {

struct FaultConfig {
  std::uint64_t seed = 1;
  double drop_probability = 0.0;         // per frame, independent
  double burst_start_probability = 0.0;  // per frame, good -> bad (every frame in bad is dropped)
  double burst_end_probability = 1.0;    // per frame, bad -> good: mean burst 1 / this frames
  double corrupt_probability = 0.0;      // per frame
  unsigned corrupt_bits = 1;           // distinct bits flipped in a corrupted frame's payload, >= 1
  double duplicate_probability = 0.0;  // per frame: sent twice
  double reorder_probability = 0.0;    // per frame: held and sent after the next frame
  double delay_s = 0.0;                // [s] added to every frame
  double jitter_s = 0.0;               // [s] plus uniform in [0, jitter_s)
  std::uint64_t disconnect_at_frame = 0;   // frames [at, at + count) are refused as peer_closed
  std::uint64_t disconnect_frames = 0;     // 0: no disconnect window
  std::uint64_t drop_window_at_frame = 0;  // frames [at, at + count) are lost silently: a burst
  std::uint64_t drop_window_frames = 0;    // of known length (0: none)
  std::size_t max_held = 1024;
  std::function<std::int64_t()> clock_ns;  // [ns]; empty: realtime_now_ns
};

struct FaultStats {
  std::uint64_t frames = 0;   // frames offered to send()
  std::uint64_t dropped = 0;  // independent drops
  std::uint64_t burst_dropped = 0;
  std::uint64_t window_dropped = 0;  // lost in the drop window
  std::uint64_t corrupted = 0;
  std::uint64_t duplicated = 0;
  std::uint64_t reordered = 0;
  std::uint64_t delayed = 0;
  std::uint64_t refused_disconnected = 0;
};

// A FaultConfig's frame faults as one argument, "drop=P,burst=AT:LEN,duplicate=P,reorder=P,
// corrupt=P,seed=S" (each item optional, any order; `burst` is the drop window), for a program
// that opens its own link (lidar-hil-target --faults); fault_spec() writes every item, so that
// parse_fault_spec(fault_spec(c)) gives those fields of c back exactly. parse_fault_spec throws
// std::invalid_argument naming the item it cannot take (unknown name, bad number, probability
// outside [0, 1]).
[[nodiscard]] std::string fault_spec(const FaultConfig& config);
[[nodiscard]] FaultConfig parse_fault_spec(std::string_view spec);

class FaultLink final : public Link {
 public:
  // Throws std::invalid_argument naming a probability outside [0, 1] or a negative time.
  FaultLink(std::unique_ptr<Link> inner, FaultConfig config);
  ~FaultLink() override;

  [[nodiscard]] LinkStatus send(const Frame& frame) override;
  [[nodiscard]] LinkStatus receive(std::span<std::uint8_t> buffer, ReceivedFrame& out) override;
  [[nodiscard]] bool wait_readable(std::chrono::nanoseconds timeout) override;
  [[nodiscard]] LinkCounters counters() const override;
  [[nodiscard]] std::size_t max_payload_bytes() const override;
  void close() override;

  void set_disconnected(bool disconnected);
  // Off: frames pass through untouched and draw nothing (e.g. a session's closing messages).
  // Safe to call from another thread than the one sending.
  void set_enabled(bool enabled) { enabled_.store(enabled, std::memory_order_relaxed); }
  [[nodiscard]] FaultStats fault_stats() const;
  [[nodiscard]] std::size_t held() const;
  // Sends held frames that are due; returns how many went out.
  std::size_t pump();
  [[nodiscard]] Link& inner() { return *inner_; }

 private:
  struct Held {
    std::int64_t due_ns;
    std::uint64_t order;
    Frame frame;
    std::vector<std::uint8_t> bytes;
  };
  [[nodiscard]] double uniform();
  [[nodiscard]] std::int64_t now() const;
  void hold(const Frame& frame, std::span<const std::uint8_t> bytes, std::int64_t due_ns);

  std::unique_ptr<Link> inner_;
  FaultConfig config_;
  std::uint64_t rng_state_;
  bool in_burst_ = false;
  std::atomic<bool> enabled_{true};
  bool disconnected_ = false;
  std::uint64_t order_ = 0;
  std::vector<Held> held_;
  std::vector<std::uint8_t> scratch_;
  FaultStats stats_;
  LinkCounters own_;  // sent/backpressure/errors as seen by our caller
};

}  // namespace lidar_hil::drivers
