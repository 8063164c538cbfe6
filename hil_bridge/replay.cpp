#include "hil_bridge/replay.hpp"

#include <algorithm>
#include <chrono>
#include <cinttypes>
#include <cstdio>
#include <iterator>
#include <optional>
#include <stdexcept>
#include <thread>
#include <type_traits>
#include <utility>
#include <variant>

#include "hil_bridge/text.hpp"
#include "protocols/can_link.hpp"
#include "protocols/status_codes.hpp"
#include "protocols/usb_framing.hpp"

namespace lidar_hil::bridge {
namespace {

using drivers::CapturedFrame;
using drivers::ChannelStatus;
using drivers::Framing;
using drivers::LinkStatus;
using protocols::Message;
using protocols::Node;

// A link that hands a decoder the recorded frames one at a time; what the decoder would send
// (flow control on CAN) goes nowhere: the recording already holds the peer's. A `stream` link's
// frames are pieces of a byte stream (USB transfers): one longer than the decoder's receive buffer
// is handed out in pieces that fit, where any other is refused as oversized.
class ScriptLink final : public drivers::Link {
 public:
  ScriptLink(std::size_t max_payload, bool stream) : max_payload_(max_payload), stream_(stream) {}
  void put(const CapturedFrame& frame) {
    frame_ = &frame;
    taken_ = 0;
  }
  // Bytes of the frame put are still to be received.
  [[nodiscard]] bool pending() const { return frame_ != nullptr; }

  [[nodiscard]] LinkStatus send(const drivers::Frame& /*frame*/) override {
    ++counters_.sent;
    return LinkStatus::ok;
  }
  [[nodiscard]] LinkStatus receive(std::span<std::uint8_t> buffer,
                                   drivers::ReceivedFrame& out) override {
    if (frame_ == nullptr) return LinkStatus::would_block;
    const CapturedFrame& f = *frame_;
    std::size_t n = f.payload.size() - taken_;
    if (n > buffer.size()) {
      if (!stream_) {
        frame_ = nullptr;
        ++counters_.rejected;
        return LinkStatus::oversized;
      }
      n = buffer.size();
    }
    std::copy_n(f.payload.begin() + static_cast<std::ptrdiff_t>(taken_), n, buffer.begin());
    taken_ += n;
    if (taken_ == f.payload.size()) frame_ = nullptr;
    out = drivers::ReceivedFrame{};
    out.id = f.id;
    out.flags = f.flags;
    out.size = n;
    out.rx_time_ns = f.time_ns;
    ++counters_.received;
    return LinkStatus::ok;
  }
  [[nodiscard]] bool wait_readable(std::chrono::nanoseconds /*timeout*/) override {
    return frame_ != nullptr;
  }
  [[nodiscard]] drivers::LinkCounters counters() const override { return counters_; }
  [[nodiscard]] std::size_t max_payload_bytes() const override { return max_payload_; }
  void close() override {}

 private:
  const CapturedFrame* frame_ = nullptr;
  std::size_t taken_ = 0;  // [bytes] of frame_ received
  std::size_t max_payload_;
  bool stream_;
  drivers::LinkCounters counters_{};
};

bool is_can(Framing f) { return f == Framing::can_fd || f == Framing::can_classic; }

// Who sent a CAN frame, from the identifier plan (protocols/can_link.hpp); flow_control is set
// for an ISO-TP flow-control frame (the receiver of the stream sends it).
std::optional<Node> can_sender(const CapturedFrame& f, bool& flow_control) {
  flow_control = false;
  if ((f.flags & drivers::kFrameExtendedId) != 0) return std::nullopt;
  if ((f.id & protocols::kSampleFrameIdMask) == protocols::kSampleFrameId) return Node::kEmulator;
  if (const auto s = protocols::stream_of_isotp_id(f.id)) return s->source;
  if ((f.id & 1U) != 0) {
    if (const auto s = protocols::stream_of_isotp_id(f.id - 1U)) {
      flow_control = true;
      return s->source == Node::kEmulator ? Node::kTarget : Node::kEmulator;
    }
  }
  return std::nullopt;
}

bool is_heartbeat(const Message& m) { return std::holds_alternative<protocols::Heartbeat>(m.body); }

// Status reports whose sending depends on the wall clock, not on the flight software's inputs.
bool is_timing_status(const Message& m) {
  const auto* s = std::get_if<protocols::Status>(&m.body);
  return s != nullptr &&
         (s->code == protocols::kStatusClockUnsynced || s->code == protocols::kStatusPeerSilent);
}

std::string seconds_text(std::uint64_t ns) {
  char b[40];
  std::snprintf(b, sizeof b, "%.9f s", static_cast<double>(ns) * 1e-9);
  return b;
}

std::string vec_text(const protocols::Vec3Code& v) {
  char b[64];
  std::snprintf(b, sizeof b, "(%d, %d, %d)", v.x, v.y, v.z);
  return b;
}

std::chrono::nanoseconds to_duration(double s) {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::duration<double>(s));
}

}  // namespace

std::uint64_t Recording::count(Node source) const {
  return static_cast<std::uint64_t>(
      std::count_if(messages.begin(), messages.end(),
                    [source](const RecordedMessage& m) { return m.message.source == source; }));
}

namespace {

// decode_recording() of `frames` (on USB, one device's transfers).
Recording decode_frames(const std::vector<const CapturedFrame*>& frames, Framing framing) {
  Recording rec;
  rec.framing = framing;
  rec.frames = frames.size();
  const bool usb = framing == Framing::usb_bulk;
  const std::size_t max_payload = framing == Framing::can_classic ? 8
                                  : framing == Framing::can_fd    ? 64
                                  : usb                           ? protocols::kUsbMaxFrameBytes
                                                                  : 65507;
  // Each side's messages through the other side's decoder.
  ScriptLink to_target(max_payload, usb);
  ScriptLink to_emulator(max_payload, usb);
  drivers::MessageChannel at_target(to_target, framing, Node::kTarget);
  drivers::MessageChannel at_emulator(to_emulator, framing, Node::kEmulator);
  // CAN carries a SampleBlock as sample frames of `piece` samples (the last one shorter); a run of
  // them is put back into one block while each but the last is full, which the channel splits
  // into the same frames again (and a recording of a landing keeps ~2 000 blocks, not ~100 000).
  const std::size_t piece = framing == Framing::can_classic ? protocols::kCompactSamplesPerFrame
                                                            : protocols::kCanFdSamplesPerFrame;
  const auto joined = [&](const Message& next) {
    const auto* b = std::get_if<protocols::SampleBlock>(&next.body);
    if (!is_can(framing) || b == nullptr || rec.messages.empty()) return false;
    auto* a = std::get_if<protocols::SampleBlock>(&rec.messages.back().message.body);
    if (a == nullptr || a->scan_id != b->scan_id || a->count % piece != 0 ||
        a->first_sample_index + a->count != b->first_sample_index ||
        std::size_t{a->count} + b->count > protocols::kMaxSamplesPerBlock) {
      return false;
    }
    std::copy_n(b->samples.begin(), b->count, a->samples.begin() + a->count);
    a->count = static_cast<std::uint16_t>(a->count + b->count);
    return true;
  };
  Message m;
  const auto keep = [&](const CapturedFrame& f) {
    if (joined(m)) {
      rec.messages.back().time_ns = f.time_ns;  // the block is complete at its last frame
    } else {
      rec.messages.push_back({f.time_ns, m});
    }
  };
  const auto take = [&](ScriptLink& link, drivers::MessageChannel& channel,
                        const CapturedFrame& f) {
    link.put(f);
    const ChannelStatus s = channel.receive(m);
    // A recording is taken as recorded: a count the channel would refuse as stale (a sender
    // that started over, say) is still a message of it.
    if (s == ChannelStatus::ok || s == ChannelStatus::stale) {
      keep(f);
      return ChannelStatus::ok;
    }
    return s;
  };
  for (const CapturedFrame* frame : frames) {
    const CapturedFrame& f = *frame;
    if (is_can(framing)) {
      bool flow_control = false;
      const std::optional<Node> sender = can_sender(f, flow_control);
      if (!sender) {
        ++rec.undecodable_frames;
        continue;
      }
      if (flow_control) {
        ++rec.flow_control_frames;
        continue;
      }
      const ChannelStatus s = *sender == Node::kEmulator ? take(to_target, at_target, f)
                                                         : take(to_emulator, at_emulator, f);
      // would_block: a frame of a transfer still being put together.
      if (s != ChannelStatus::ok && s != ChannelStatus::would_block) ++rec.undecodable_frames;
      continue;
    }
    if (usb) {
      // The emulator is the device: what goes IN to the host is its. A transfer is a piece of
      // that direction's byte stream: it may hold several frames, or end inside one, which the
      // channel keeps for the next transfer; receive() hands out one message at a time.
      const bool in = drivers::usb_capture_in(f.id);
      ScriptLink& link = in ? to_target : to_emulator;
      drivers::MessageChannel& channel = in ? at_target : at_emulator;
      link.put(f);
      for (;;) {
        const ChannelStatus s = channel.receive(m);
        if (s == ChannelStatus::ok || s == ChannelStatus::stale) {  // as recorded (above)
          keep(f);
        } else if (s == ChannelStatus::would_block) {
          if (!link.pending()) break;
        } else {
          ++rec.undecodable_frames;  // a message of the other side in this direction
        }
      }
      continue;
    }
    if (take(to_target, at_target, f) == ChannelStatus::ok) continue;
    if (take(to_emulator, at_emulator, f) != ChannelStatus::ok) ++rec.undecodable_frames;
  }
  if (usb) {
    // The frames the deframers found and refused (bad length, CRC or envelope).
    rec.undecodable_frames +=
        at_target.counters().decode.rejected() + at_emulator.counters().decode.rejected();
  }
  return rec;
}

}  // namespace

Recording decode_recording(const std::vector<CapturedFrame>& frames, Framing framing) {
  std::vector<const CapturedFrame*> all;
  all.reserve(frames.size());
  for (const CapturedFrame& f : frames) all.push_back(&f);
  if (framing != Framing::usb_bulk) return decode_frames(all, framing);
  // USB: each device's transfers (a capture of a whole bus holds other devices' too, which no
  // framing tells apart) decoded on their own; the session is the device whose transfers carry
  // the most messages, the first of them on a tie. The rest are other records.
  std::vector<std::uint32_t> devices;  // bus << 8 | address, in the order they first appear
  for (const CapturedFrame& f : frames) {
    if (std::find(devices.begin(), devices.end(), f.id >> 8U) == devices.end()) {
      devices.push_back(f.id >> 8U);
    }
  }
  Recording best = decode_frames({}, framing);
  for (const std::uint32_t device : devices) {
    std::vector<const CapturedFrame*> its;
    std::copy_if(all.begin(), all.end(), std::back_inserter(its),
                 [device](const CapturedFrame* f) { return f->id >> 8U == device; });
    Recording r = decode_frames(its, framing);
    if (best.frames == 0 || r.messages.size() > best.messages.size()) best = std::move(r);
  }
  best.other_records = frames.size() - best.frames;
  return best;
}

Recording read_recording(const std::string& path) {
  std::vector<CapturedFrame> frames;
  std::uint64_t other_records = 0;
  bool cut_short = false;
  bool can = true;
  bool usb = false;
  const bool candump = path.size() >= 4 && path.compare(path.size() - 4, 4, ".log") == 0;
  if (candump) {
    frames = drivers::read_candump_log(path);
  } else {
    drivers::PcapFile file = drivers::read_pcap(path);  // refuses link types it cannot read
    can = file.linktype == drivers::kLinktypeCanSocketcan;
    usb = drivers::carries_usb(file.linktype);
    frames = std::move(file.frames);
    other_records = file.skipped;
    cut_short = file.cut_short;
  }
  const bool fd = std::any_of(frames.begin(), frames.end(), [](const CapturedFrame& f) {
    return (f.flags & drivers::kFrameCanFd) != 0;
  });
  const Framing framing = usb    ? Framing::usb_bulk
                          : !can ? Framing::ccsds_datagram
                          : fd   ? Framing::can_fd
                                 : Framing::can_classic;
  Recording rec = decode_recording(frames, framing);
  rec.other_records += other_records;
  rec.cut_short = cut_short;
  if (rec.count(Node::kEmulator) == 0) {
    throw std::runtime_error("replay: " + path + ": " + std::to_string(rec.frames) +
                             " frames, none an emulator message of docs/protocol.md as " +
                             std::string(drivers::to_string(framing)) + " carries it");
  }
  return rec;
}

const char* to_string(DifferenceKind k) {
  switch (k) {
    case DifferenceKind::kChanged:
      return "changed";
    case DifferenceKind::kMissing:
      return "missing";
    case DifferenceKind::kExtra:
      return "extra";
  }
  return "?";
}

namespace {

// What pairs a replayed target message with its recorded counterpart: its kind and, for the
// kinds a session has many of, what it answers (a ThrustCommand the NavState of its time, a
// SiteReport and a ScanRequest their scan, a Status its code).
std::pair<std::size_t, std::uint64_t> counterpart_key(const protocols::MessageBody& body) {
  const std::uint64_t key = std::visit(
      [](const auto& b) -> std::uint64_t {
        using T = std::decay_t<decltype(b)>;
        if constexpr (std::is_same_v<T, protocols::ThrustCommand>) {
          return b.time_ns;
        } else if constexpr (std::is_same_v<T, protocols::SiteReport> ||
                             std::is_same_v<T, protocols::ScanRequest>) {
          return b.scan_id;
        } else if constexpr (std::is_same_v<T, protocols::Status>) {
          return b.code;
        } else {
          return 0;
        }
      },
      body);
  return {body.index(), key};
}

}  // namespace

ReplayReport replay_session(const Recording& recording, drivers::MessageChannel& channel,
                            const ReplayOptions& options) {
  if (channel.framing() != recording.framing) {
    throw std::invalid_argument(
        "replay: the recording is " + std::string(drivers::to_string(recording.framing)) +
        " traffic, the link carries " + std::string(drivers::to_string(channel.framing())));
  }
  using Clock = std::chrono::steady_clock;
  const std::chrono::nanoseconds timeout = to_duration(options.reply_timeout_s);
  const std::chrono::nanoseconds settle = std::min(timeout, to_duration(options.settle_s));
  ReplayReport r;
  std::vector<const Message*> expected;  // the recorded target's messages to compare, in order
  // Of those, the ones not answered yet, in order, with their counterpart_key; overtaken: a
  // later one was answered first.
  struct Outstanding {
    std::size_t index;
    std::pair<std::size_t, std::uint64_t> key;
    bool overtaken;
  };
  std::vector<Outstanding> outstanding;
  const auto difference = [&](DifferenceKind kind, std::int64_t recorded_index,
                              std::int64_t replayed_index, const protocols::MessageBody* replayed) {
    ++(kind == DifferenceKind::kChanged   ? r.changed
       : kind == DifferenceKind::kMissing ? r.missing
                                          : r.extra);
    if (r.differences.size() < options.differences_kept) {
      r.differences.push_back(
          {kind, recorded_index, replayed_index,
           recorded_index < 0 ? "(none)"
                              : describe(expected[static_cast<std::size_t>(recorded_index)]->body),
           replayed == nullptr ? "(none)" : describe(*replayed)});
    }
  };
  // A target message: paired with an equal outstanding one, else with its counterpart (changed),
  // else extra. True when it is one to compare (not a Heartbeat or timing Status).
  const auto take = [&](const Message& m) {
    if (is_heartbeat(m)) {
      ++r.heartbeats_replayed;
      return false;
    }
    if (is_timing_status(m)) {
      ++r.timing_status_replayed;
      return false;
    }
    const auto index = static_cast<std::int64_t>(r.compared++);
    const auto equal =
        std::find_if(outstanding.begin(), outstanding.end(),
                     [&](const Outstanding& e) { return expected[e.index]->body == m.body; });
    if (equal != outstanding.end()) {
      ++r.matched;
      if (equal->overtaken) ++r.reordered;
      for (auto e = outstanding.begin(); e != equal; ++e) e->overtaken = true;
      outstanding.erase(equal);
      return true;
    }
    const auto key = counterpart_key(m.body);
    const auto same = std::find_if(outstanding.begin(), outstanding.end(),
                                   [&](const Outstanding& e) { return e.key == key; });
    if (same != outstanding.end()) {
      difference(DifferenceKind::kChanged, static_cast<std::int64_t>(same->index), index, &m.body);
      outstanding.erase(same);
    } else {
      difference(DifferenceKind::kExtra, -1, index, &m.body);
    }
    return true;
  };
  // Receives until every outstanding recorded message is answered. What is still outstanding when
  // the target has said nothing for reply_timeout_s (nothing since the emulator's last message)
  // or for settle_s (it has said something) is missing. False (and r.error) after kSilentWaits
  // silent waits in a row, or when the link fails.
  Message in;
  int silent_waits = 0;
  bool answered = false;  // a message to compare since the emulator's last one
  const auto await = [&] {
    auto deadline = Clock::now() + (answered ? settle : timeout);
    while (!outstanding.empty()) {
      const auto left = std::max(deadline - Clock::now(), Clock::duration::zero());
      const ChannelStatus s = channel.receive_blocking(in, left);
      if (s == ChannelStatus::ok) {
        if (take(in)) {
          answered = true;
          silent_waits = 0;
          deadline = Clock::now() + settle;
        }
      } else if (s == ChannelStatus::timed_out) {
        const std::size_t first = outstanding.front().index;
        for (const Outstanding& e : outstanding) {
          difference(DifferenceKind::kMissing, static_cast<std::int64_t>(e.index), -1, nullptr);
        }
        outstanding.clear();
        if (!answered && ++silent_waits >= kSilentWaits) {
          r.error = "the target said nothing in " + std::to_string(kSilentWaits) + " waits of " +
                    seconds(options.reply_timeout_s) +
                    " in a row (the last recorded answer it did not send: " +
                    describe(expected[first]->body) + ")";
          return false;
        }
      } else if (s == ChannelStatus::link_error) {
        r.error = "the link failed: " + std::string(drivers::to_string(channel.last_link_status()));
        return false;
      }
      // decode_error, wrong_source, stale: counted by the channel; the replay goes on.
    }
    return true;
  };

  const Clock::time_point start = Clock::now();
  const std::int64_t first_ns = recording.messages.empty() ? 0 : recording.messages.front().time_ns;
  bool stopped = false;
  for (const RecordedMessage& rm : recording.messages) {
    const Message& m = rm.message;
    if (m.source == Node::kTarget) {
      if (is_heartbeat(m)) {
        ++r.heartbeats_recorded;
      } else if (is_timing_status(m)) {
        ++r.timing_status_recorded;
      } else {
        outstanding.push_back({expected.size(), counterpart_key(m.body), false});
        expected.push_back(&m);
      }
      continue;
    }
    if (!await()) {
      stopped = true;
      break;
    }
    if (options.keep_timing) {
      std::this_thread::sleep_until(start + std::chrono::nanoseconds(rm.time_ns - first_ns));
    }
    const ChannelStatus s = channel.send_blocking(m.body, timeout);
    if (s != ChannelStatus::ok) {
      r.error = "sending the emulator's message " + std::to_string(r.sent + 1) + " (" +
                describe(m.body) + "): " + std::string(drivers::to_string(s));
      if (s == ChannelStatus::link_error) {
        r.error += " (" + std::string(drivers::to_string(channel.last_link_status())) + ")";
      }
      stopped = true;
      break;
    }
    ++r.sent;
    answered = false;
  }
  r.expected = expected.size();
  if (!stopped && await()) {
    // Whatever else the target says shortly after its last recorded message is extra.
    const auto quiet_until =
        Clock::now() + std::min(timeout, std::chrono::nanoseconds(200'000'000));
    while (Clock::now() < quiet_until) {
      const ChannelStatus s = channel.receive_blocking(in, quiet_until - Clock::now());
      if (s == ChannelStatus::ok) (void)take(in);
      if (s == ChannelStatus::timed_out || s == ChannelStatus::link_error) break;
    }
  }
  const auto flush_until = Clock::now() + timeout;
  while (!channel.flush() && Clock::now() < flush_until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return r;
}

nlohmann::json to_json(const std::string& path, const Recording& recording,
                       const ReplayReport& report) {
  nlohmann::json differences = nlohmann::json::array();
  const auto index = [](std::int64_t i) { return i < 0 ? nlohmann::json() : nlohmann::json(i); };
  for (const ReplayDifference& d : report.differences) {
    differences.push_back({{"kind", to_string(d.kind)},
                           {"recorded_index", index(d.recorded_index)},
                           {"replayed_index", index(d.replayed_index)},
                           {"recorded", d.recorded},
                           {"replayed", d.replayed}});
  }
  return {{"recording",
           {{"path", path},
            {"framing", std::string(drivers::to_string(recording.framing))},
            {"frames", recording.frames},
            {"messages", recording.messages.size()},
            {"from_emulator", recording.count(Node::kEmulator)},
            {"from_target", recording.count(Node::kTarget)},
            {"flow_control_frames", recording.flow_control_frames},
            {"undecodable_frames", recording.undecodable_frames},
            {"other_records", recording.other_records},
            {"cut_short", recording.cut_short}}},
          {"identical", report.identical()},
          {"sent", report.sent},
          {"expected", report.expected},
          {"compared", report.compared},
          {"matched", report.matched},
          {"reordered", report.reordered},
          {"changed", report.changed},
          {"missing", report.missing},
          {"extra", report.extra},
          {"differing", report.differing()},
          {"heartbeats_recorded", report.heartbeats_recorded},
          {"heartbeats_replayed", report.heartbeats_replayed},
          {"timing_status_recorded", report.timing_status_recorded},
          {"timing_status_replayed", report.timing_status_replayed},
          {"differences", differences},
          {"error", report.error}};
}

std::string describe(const protocols::MessageBody& body) {
  return std::visit(
      [](const auto& b) -> std::string {
        using T = std::decay_t<decltype(b)>;
        char s[256];
        if constexpr (std::is_same_v<T, protocols::ScanRequest>) {
          std::snprintf(s, sizeof s, "ScanRequest scan %" PRIu32 " at %s, %ux%u samples, %s",
                        b.scan_id, seconds_text(b.request_time_ns).c_str(),
                        unsigned{b.samples_per_line}, unsigned{b.lines},
                        vec_text(b.landing_site_mm).c_str());
          return std::string(s) + " mm site";
        } else if constexpr (std::is_same_v<T, protocols::ScanHeader>) {
          std::snprintf(s, sizeof s, "ScanHeader scan %" PRIu32, b.scan_id);
        } else if constexpr (std::is_same_v<T, protocols::SampleBlock>) {
          std::snprintf(s, sizeof s, "SampleBlock scan %" PRIu32 " from %" PRIu32 ", %zu samples",
                        b.scan_id, b.first_sample_index, static_cast<std::size_t>(b.count));
        } else if constexpr (std::is_same_v<T, protocols::ScanEnd>) {
          std::snprintf(s, sizeof s, "ScanEnd scan %" PRIu32, b.scan_id);
        } else if constexpr (std::is_same_v<T, protocols::NavState>) {
          return "NavState at " + seconds_text(b.time_ns);
        } else if constexpr (std::is_same_v<T, protocols::ThrustCommand>) {
          return "ThrustCommand at " + seconds_text(b.time_ns) + ", " +
                 vec_text(b.acceleration_um_s2) + " um/s^2, engine " + (b.engine_on ? "on" : "off");
        } else if constexpr (std::is_same_v<T, protocols::SiteReport>) {
          return "SiteReport at " + seconds_text(b.time_ns) + ", scan " +
                 std::to_string(b.scan_id) + ", site " + vec_text(b.site_mm) + " mm, cost " +
                 std::to_string(b.cost_micro) + "e-6, " + (b.safe ? "safe" : "not safe") +
                 (b.retarget ? ", retarget" : "");
        } else if constexpr (std::is_same_v<T, protocols::Heartbeat>) {
          std::snprintf(
              s, sizeof s,
              "Heartbeat sent %" PRIu64 " ns, echoing %" PRIu64 " (got %" PRIu64 "), mode %u",
              b.transmit_time_ns, b.echo_origin_time_ns, b.echo_receive_time_ns, unsigned{b.mode});
        } else {
          static_assert(std::is_same_v<T, protocols::Status>);
          std::snprintf(s, sizeof s,
                        "Status 0x%04x at %s, severity %u, detail %" PRIu32 ", rx_lost %" PRIu32
                        ", rx_bad %" PRIu32,
                        unsigned{b.code}, seconds_text(b.time_ns).c_str(),
                        static_cast<unsigned>(b.severity), b.detail, b.rx_lost, b.rx_bad);
        }
        return s;
      },
      body);
}

}  // namespace lidar_hil::bridge
