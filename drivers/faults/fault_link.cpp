#include "drivers/faults/fault_link.hpp"

#include <algorithm>
#include <charconv>
#include <cstdio>
#include <stdexcept>
#include <string>

namespace lidar_hil::drivers {

namespace {
constexpr double kNsPerS = 1.0e9;
constexpr double kTwoPow53 = 9007199254740992.0;

void check_probability(double p, const char* field) {
  if (!(p >= 0.0 && p <= 1.0)) {
    throw std::invalid_argument(std::string("FaultConfig.") + field + " must be in [0, 1], got " +
                                std::to_string(p));
  }
}
}  // namespace

std::string fault_spec(const FaultConfig& c) {
  char text[256];
  std::snprintf(text, sizeof text,
                "drop=%.17g,burst=%llu:%llu,duplicate=%.17g,reorder=%.17g,corrupt=%.17g,seed=%llu",
                c.drop_probability, static_cast<unsigned long long>(c.drop_window_at_frame),
                static_cast<unsigned long long>(c.drop_window_frames), c.duplicate_probability,
                c.reorder_probability, c.corrupt_probability,
                static_cast<unsigned long long>(c.seed));
  return text;
}

FaultConfig parse_fault_spec(std::string_view spec) {
  FaultConfig c;
  const auto bad = [](std::string_view item, const char* why) {
    return std::invalid_argument("fault spec item '" + std::string(item) + "': " + why);
  };
  const auto whole = [](std::string_view text, auto& value) {
    const char* end = text.data() + text.size();
    const auto [ptr, ec] = std::from_chars(text.data(), end, value);
    return !text.empty() && ec == std::errc{} && ptr == end;
  };
  while (!spec.empty()) {
    const std::size_t comma = spec.find(',');
    const std::string_view item = spec.substr(0, comma);
    spec = comma == std::string_view::npos ? std::string_view{} : spec.substr(comma + 1);
    const std::size_t eq = item.find('=');
    if (eq == std::string_view::npos) throw bad(item, "expected NAME=VALUE");
    const std::string_view name = item.substr(0, eq);
    const std::string_view value = item.substr(eq + 1);
    double* probability = name == "drop"        ? &c.drop_probability
                          : name == "duplicate" ? &c.duplicate_probability
                          : name == "reorder"   ? &c.reorder_probability
                          : name == "corrupt"   ? &c.corrupt_probability
                                                : nullptr;
    if (probability != nullptr) {
      if (!whole(value, *probability) || !(*probability >= 0.0 && *probability <= 1.0)) {
        throw bad(item, "expected a probability in [0, 1]");
      }
    } else if (name == "burst") {
      const std::size_t colon = value.find(':');
      if (colon == std::string_view::npos ||
          !whole(value.substr(0, colon), c.drop_window_at_frame) ||
          !whole(value.substr(colon + 1), c.drop_window_frames)) {
        throw bad(item, "expected AT:LENGTH, two frame counts");
      }
    } else if (name == "seed") {
      if (!whole(value, c.seed)) throw bad(item, "expected an unsigned integer");
    } else {
      throw bad(item, "not one of drop, burst, duplicate, reorder, corrupt, seed");
    }
  }
  return c;
}

FaultLink::FaultLink(std::unique_ptr<Link> inner, FaultConfig config)
    : inner_(std::move(inner)), config_(std::move(config)), rng_state_(config_.seed) {
  if (!inner_) throw std::invalid_argument("FaultLink: no inner link");
  check_probability(config_.drop_probability, "drop_probability");
  check_probability(config_.burst_start_probability, "burst_start_probability");
  check_probability(config_.burst_end_probability, "burst_end_probability");
  check_probability(config_.corrupt_probability, "corrupt_probability");
  check_probability(config_.duplicate_probability, "duplicate_probability");
  check_probability(config_.reorder_probability, "reorder_probability");
  if (!(config_.delay_s >= 0.0) || !(config_.jitter_s >= 0.0)) {
    throw std::invalid_argument("FaultConfig.delay_s and jitter_s must be >= 0 s, got " +
                                std::to_string(config_.delay_s) + " and " +
                                std::to_string(config_.jitter_s));
  }
  if (config_.corrupt_bits < 1)
    throw std::invalid_argument("FaultConfig.corrupt_bits must be >= 1, got 0");
  scratch_.resize(inner_->max_payload_bytes());
  held_.reserve(config_.max_held);
}

FaultLink::~FaultLink() = default;

double FaultLink::uniform() {
  // splitmix64 (Steele, Lea, Flood 2014), top 53 bits as a double in [0, 1).
  std::uint64_t z = (rng_state_ += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  z ^= z >> 31;
  return static_cast<double>(z >> 11) / kTwoPow53;
}

std::int64_t FaultLink::now() const {
  return config_.clock_ns ? config_.clock_ns() : realtime_now_ns();
}

void FaultLink::hold(const Frame& frame, std::span<const std::uint8_t> bytes, std::int64_t due_ns) {
  Held h{due_ns, order_++, frame, std::vector<std::uint8_t>(bytes.begin(), bytes.end())};
  h.frame.payload = {};
  held_.push_back(std::move(h));
}

std::size_t FaultLink::pump() {
  std::size_t sent = 0;
  const std::int64_t t = now();
  for (;;) {
    auto it = std::min_element(held_.begin(), held_.end(), [](const Held& a, const Held& b) {
      return a.due_ns != b.due_ns ? a.due_ns < b.due_ns : a.order < b.order;
    });
    if (it == held_.end() || it->due_ns > t) return sent;
    Frame f = it->frame;
    f.payload = it->bytes;
    if (inner_->send(f) != LinkStatus::ok) return sent;  // back-pressure: retry at the next pump
    held_.erase(it);
    ++sent;
  }
}

LinkStatus FaultLink::send(const Frame& frame) {
  static_cast<void>(pump());
  const LinkStatus check = check_frame(frame, inner_->max_payload_bytes());
  if (check != LinkStatus::ok) {
    ++own_.errors;
    return check;
  }
  if (!enabled_.load(std::memory_order_relaxed)) {
    const LinkStatus s = inner_->send(frame);
    if (s == LinkStatus::ok) ++own_.sent;
    if (s == LinkStatus::would_block || s == LinkStatus::queue_full) ++own_.backpressure;
    // A frame held for reordering goes out after this later one, as it would with faults on.
    for (Held& h : held_) {
      if (h.due_ns == INT64_MAX) h.due_ns = now();
    }
    static_cast<void>(pump());
    return s;
  }
  const std::uint64_t index = stats_.frames++;
  const bool in_window = config_.disconnect_frames > 0 && index >= config_.disconnect_at_frame &&
                         index < config_.disconnect_at_frame + config_.disconnect_frames;
  if (disconnected_ || in_window) {
    ++stats_.refused_disconnected;
    return LinkStatus::peer_closed;
  }
  ++own_.sent;  // from here on the caller sees the frame as taken; faults may still lose it
  if (config_.drop_window_frames > 0 && index >= config_.drop_window_at_frame &&
      index < config_.drop_window_at_frame + config_.drop_window_frames) {
    ++stats_.window_dropped;
    return LinkStatus::ok;
  }
  // Draw every decision for every frame, so that one fault's setting does not shift the others.
  const double u_drop = uniform();
  const double u_burst = uniform();
  const double u_corrupt = uniform();
  const double u_dup = uniform();
  const double u_reorder = uniform();
  const double u_jitter = uniform();
  in_burst_ = in_burst_ ? !(u_burst < config_.burst_end_probability)
                        : u_burst < config_.burst_start_probability;
  if (in_burst_) {
    ++stats_.burst_dropped;
    return LinkStatus::ok;
  }
  if (u_drop < config_.drop_probability) {
    ++stats_.dropped;
    return LinkStatus::ok;
  }
  std::span<const std::uint8_t> bytes = frame.payload;
  if (u_corrupt < config_.corrupt_probability && !frame.payload.empty()) {
    std::copy(frame.payload.begin(), frame.payload.end(), scratch_.begin());
    const std::size_t nbits = frame.payload.size() * 8;
    const unsigned flips =
        static_cast<unsigned>(std::min<std::size_t>(config_.corrupt_bits, nbits));
    std::vector<std::size_t> chosen;
    while (chosen.size() < flips) {
      const auto bit = static_cast<std::size_t>(uniform() * static_cast<double>(nbits));
      if (std::find(chosen.begin(), chosen.end(), bit) != chosen.end()) continue;
      chosen.push_back(bit);
      scratch_[bit / 8] = static_cast<std::uint8_t>(scratch_[bit / 8] ^ (1U << (bit % 8)));
    }
    bytes = {scratch_.data(), frame.payload.size()};
    ++stats_.corrupted;
  }
  const int copies = u_dup < config_.duplicate_probability ? 2 : 1;
  if (copies == 2) ++stats_.duplicated;
  const double delay = config_.delay_s + config_.jitter_s * u_jitter;
  const bool reorder = u_reorder < config_.reorder_probability;
  Frame out = frame;
  out.payload = bytes;
  for (int k = 0; k < copies; ++k) {
    if ((delay > 0.0 || reorder) && held_.size() < config_.max_held) {
      // A reordered frame waits for the next frame (due when the next one is sent, see below).
      const std::int64_t due =
          reorder ? INT64_MAX : now() + static_cast<std::int64_t>(delay * kNsPerS);
      hold(out, bytes, due);
      if (reorder)
        ++stats_.reordered;
      else
        ++stats_.delayed;
      continue;
    }
    const LinkStatus s = inner_->send(out);
    if (s != LinkStatus::ok) {
      if (k == 0) --own_.sent;
      if (s == LinkStatus::would_block || s == LinkStatus::queue_full) ++own_.backpressure;
      return s;
    }
  }
  // Frames held for reordering become due now that a later frame went out before them.
  if (!reorder) {
    for (Held& h : held_) {
      if (h.due_ns == INT64_MAX) h.due_ns = now();
    }
    static_cast<void>(pump());
  }
  return LinkStatus::ok;
}

LinkStatus FaultLink::receive(std::span<std::uint8_t> buffer, ReceivedFrame& out) {
  static_cast<void>(pump());
  return inner_->receive(buffer, out);
}

bool FaultLink::wait_readable(std::chrono::nanoseconds timeout) {
  static_cast<void>(pump());
  return inner_->wait_readable(timeout);
}

LinkCounters FaultLink::counters() const {
  LinkCounters c = inner_->counters();
  c.sent = own_.sent;
  c.backpressure += own_.backpressure;
  c.errors += own_.errors;
  return c;
}

std::size_t FaultLink::max_payload_bytes() const { return inner_->max_payload_bytes(); }

void FaultLink::close() { inner_->close(); }

void FaultLink::set_disconnected(bool disconnected) { disconnected_ = disconnected; }

FaultStats FaultLink::fault_stats() const { return stats_; }

std::size_t FaultLink::held() const { return held_.size(); }

}  // namespace lidar_hil::drivers
