#include "hil_bridge/conformance.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iomanip>
#include <optional>
#include <sstream>
#include <thread>
#include <utility>
#include <variant>

#include "drivers/channel/message_channel.hpp"
#include "hil_bridge/text.hpp"
#include "protocols/body_codec.hpp"
#include "protocols/byte_io.hpp"
#include "protocols/can_link.hpp"
#include "protocols/ccsds.hpp"
#include "protocols/crc.hpp"
#include "protocols/envelope.hpp"
#include "protocols/isotp.hpp"
#include "protocols/quantization.hpp"
#include "protocols/status_codes.hpp"
#include "protocols/usb_framing.hpp"

namespace lidar_hil::bridge {
namespace {

using Clock = std::chrono::steady_clock;
using protocols::Message;
using protocols::Node;

// The checker's side: one MessageChannel of the link's framing (it frames our messages, reads the
// target's and, on CAN, answers and awaits ISO-TP flow control), whose sequence counts it sets
// to send counts out of order on purpose, and raw units and frames for bad input.
class Checker {
 public:
  Checker(drivers::Link& link, drivers::Framing framing, const ConformanceOptions& o)
      : link_(link), framing_(framing), ch_(link, framing, Node::kEmulator), options_(o) {}

  [[nodiscard]] drivers::Framing framing() const { return framing_; }

  // The framing's unit for message m (a datagram, a USB frame, or on CAN the envelope an ISO-TP
  // transfer carries), without taking a count.
  [[nodiscard]] std::vector<std::uint8_t> unit(const Message& m) const {
    std::vector<std::uint8_t> bytes(protocols::kIsoTpMaxPayload);
    std::size_t n = 0;
    (void)drivers::encode_unit(framing_, m, bytes, n);
    bytes.resize(n);
    return bytes;
  }
  // The unit of a message of ours with the count its stream takes next (not taken).
  [[nodiscard]] std::vector<std::uint8_t> next_unit(const protocols::MessageBody& body) const {
    Message m{Node::kEmulator, 0, body};
    m.sequence = static_cast<std::uint16_t>(ch_.next_sequence(m.stream()));
    return unit(m);
  }

  // A unit in the place of one message of `stream`, as given.
  bool raw(protocols::StreamId stream, std::span<const std::uint8_t> bytes) {
    const auto deadline = Clock::now() + deadline_duration();
    for (;;) {
      const drivers::ChannelStatus s = ch_.send_raw(stream, bytes);
      if (s != drivers::ChannelStatus::would_block) return s == drivers::ChannelStatus::ok;
      if (Clock::now() >= deadline) return false;
      pump();
    }
  }
  // CAN: one frame straight onto the bus, after everything queued before it has gone.
  bool raw_frame(std::uint32_t id, std::span<const std::uint8_t> payload) {
    const auto deadline = Clock::now() + deadline_duration();
    while (!ch_.flush()) {
      if (Clock::now() >= deadline) return false;
      pump();
    }
    std::uint32_t flags = 0;
    if (framing_ == drivers::Framing::can_fd) {
      flags = drivers::kFrameCanFd | drivers::kFrameBitRateSwitch;
    }
    for (;;) {
      const drivers::LinkStatus s = link_.send(drivers::Frame{id, flags, payload});
      if (s == drivers::LinkStatus::ok) return true;
      if ((s != drivers::LinkStatus::would_block && s != drivers::LinkStatus::queue_full) ||
          Clock::now() >= deadline) {
        return false;
      }
      pump();
    }
  }
  bool send(const protocols::MessageBody& body) {
    return ch_.send_blocking(body, deadline_duration()) == drivers::ChannelStatus::ok;
  }

  // Waits up to the deadline for a message of type T matching `accept`; keeps what else came.
  template <class T, class Pred>
  std::optional<T> await(Pred accept, double deadline_s) {
    const auto deadline = Clock::now() + std::chrono::duration_cast<Clock::duration>(
                                             std::chrono::duration<double>(deadline_s));
    Message m;
    while (Clock::now() < deadline) {
      if (ch_.receive_blocking(m, deadline - Clock::now()) != drivers::ChannelStatus::ok) continue;
      note(m);
      if (const auto* x = std::get_if<T>(&m.body); x != nullptr && accept(*x)) return *x;
    }
    return std::nullopt;
  }
  template <class T>
  std::optional<T> await(double deadline_s) {
    return await<T>([](const T&) { return true; }, deadline_s);
  }
  // The echo of our Heartbeat stamped `sent_ns`, within wait_s, and (our clock) when it arrived.
  std::optional<protocols::Heartbeat> await_echo(std::uint64_t sent_ns, double wait_s,
                                                 std::uint64_t& arrival_ns) {
    std::optional<protocols::Heartbeat> e = await<protocols::Heartbeat>(
        [&](const protocols::Heartbeat& h) { return h.echo_origin_time_ns == sent_ns; }, wait_s);
    arrival_ns = drivers::realtime_ns();
    return e;
  }

  [[nodiscard]] const ConformanceOptions& options() const { return options_; }

  void note(const Message& m) {
    if (std::getenv("LIDAR_HIL_CONFORMANCE_TRACE") != nullptr) {
      std::fprintf(stderr, "rx kind %d seq %u\n", static_cast<int>(protocols::kind_of(m.body)),
                   m.sequence);
    }
    if (const auto* c = std::get_if<protocols::ThrustCommand>(&m.body)) {
      command_times_.push_back(c->time_ns);
    }
    if (const auto* s = std::get_if<protocols::Status>(&m.body)) {
      last_rx_bad_ = s->rx_bad;
      last_rx_lost_ = s->rx_lost;
      if (s->code == protocols::kStatusClockUnsynced) clock_reports_.push_back(*s);
      if (s->code == protocols::kStatusScanIncomplete ||
          s->code == protocols::kStatusScanCrcMismatch ||
          s->code == protocols::kStatusHazardFault) {
        scan_fault_ = *s;
      }
    } else if (const auto* r = std::get_if<protocols::ScanRequest>(&m.body)) {
      request_ = *r;
    }
  }

  // The NavState of time t (hovering at the checker's altitude).
  [[nodiscard]] protocols::NavState nav_state(double t) const {
    protocols::NavState n;
    n.time_ns = protocols::time_to_ns(t);
    n.position_mm = protocols::vec3_to_code(0, 0, options_.altitude_m + 1.0, 1e-3);
    n.attitude = protocols::quat_to_code(1, 0, 0, 0);
    n.mass_g = 1'000'000;
    return n;
  }
  // A NavState at time t and the reply to it.
  std::optional<protocols::ThrustCommand> nav(double t) {
    const protocols::NavState n = nav_state(t);
    if (!send(n)) return std::nullopt;
    return await<protocols::ThrustCommand>(
        [&](const protocols::ThrustCommand& c) { return c.time_ns == n.time_ns; },
        options_.deadline_s);
  }

  drivers::MessageChannel& channel() { return ch_; }

  // CAN: the next frame with identifier `id` straight off the bus, unseen by the channel, or
  // nothing by `until` (frames with other identifiers are dropped).
  struct RawFrame {
    std::array<std::uint8_t, 64> data{};
    std::size_t size = 0;
    std::int64_t rx_time_ns = 0;  // CLOCK_REALTIME at reception (the kernel's on SocketCAN)
  };
  std::optional<RawFrame> raw_receive(std::uint32_t id, Clock::time_point until) {
    RawFrame f;
    drivers::ReceivedFrame r;
    for (;;) {
      if (link_.receive(f.data, r) == drivers::LinkStatus::ok) {
        if (r.id != id) continue;
        f.size = r.size;
        f.rx_time_ns = r.rx_time_ns;
        return f;
      }
      const auto now = Clock::now();
      if (now >= until) return std::nullopt;
      (void)link_.wait_readable(until - now);
    }
  }
  // Takes in, for `seconds`, whatever the target still sends (so that the bus is quiet).
  void drain(double seconds) {
    (void)await<protocols::Status>([](const protocols::Status&) { return false; }, seconds);
  }
  // Waits (up to the deadline) until everything queued has gone out: on CAN a multi-frame ISO-TP
  // transfer needs the target's flow control before its consecutive frames can follow.
  void finish() {
    const auto deadline = Clock::now() + deadline_duration();
    while (!ch_.flush() && Clock::now() < deadline) pump();
  }

  // ThrustCommands seen so far stamped time_ns.
  [[nodiscard]] std::size_t commands_for(std::uint64_t time_ns) const {
    return static_cast<std::size_t>(
        std::count(command_times_.begin(), command_times_.end(), time_ns));
  }

  std::uint32_t last_rx_bad_ = 0;
  std::uint32_t last_rx_lost_ = 0;
  std::vector<std::uint64_t> command_times_;  // of every ThrustCommand seen
  std::optional<protocols::ScanRequest> request_;
  std::optional<protocols::Status> scan_fault_;   // the last scan incomplete / CRC / hazard fault
  std::vector<protocols::Status> clock_reports_;  // every Status clock unsynced seen

 private:
  [[nodiscard]] Clock::duration deadline_duration() const {
    return std::chrono::duration_cast<Clock::duration>(
        std::chrono::duration<double>(options_.deadline_s));
  }
  // Takes in what the target sent (flow control among it) while we wait to send.
  void pump() {
    Message m;
    if (ch_.receive(m) == drivers::ChannelStatus::ok) {
      note(m);
    } else {
      std::this_thread::sleep_for(std::chrono::microseconds(50));
    }
  }

  drivers::Link& link_;
  drivers::Framing framing_;
  drivers::MessageChannel ch_;
  ConformanceOptions options_;
};

// One bad input: a unit in the place of a message of `stream`, or (CAN) raw frames; the
// rejections the ICD has the target count for it (one, or none for bytes that are no message).
struct Bad {
  std::string name;
  std::vector<std::uint8_t> unit;
  protocols::StreamId stream{};
  std::vector<std::pair<std::uint32_t, std::vector<std::uint8_t>>> frames;
  std::uint32_t rejections = 1;
};

// A copy of `bytes` whose CRC-32C trailer (the last four bytes, big-endian) is made good again.
std::vector<std::uint8_t> with_crc(std::vector<std::uint8_t> b) {
  protocols::store_be32(b.data() + b.size() - 4,
                        protocols::crc32c(std::span<const std::uint8_t>(b.data(), b.size() - 4)));
  return b;
}

// The bad input of each framing (docs/protocol.md, "Bad input"), built from a valid Heartbeat of
// ours (`good`, its count not taken: every damaged copy is refused before sequence accounting,
// so taking it would leave a real gap behind).
std::vector<Bad> bad_inputs(const Checker& k) {
  const protocols::StreamId hb{Node::kEmulator, protocols::MessageKind::kHeartbeat};
  const protocols::StreamId nav{Node::kEmulator, protocols::MessageKind::kNavState};
  const std::vector<std::uint8_t> good = k.next_unit(protocols::Heartbeat{});
  // A ThrustCommand (target -> emulator) as the target would send it, and the stream byte that
  // claims the emulator sent it.
  const std::vector<std::uint8_t> thrust =
      k.unit(Message{Node::kTarget, 0, protocols::ThrustCommand{}});
  const std::uint8_t thrust_from_emulator =
      protocols::stream_byte({Node::kEmulator, protocols::MessageKind::kThrustCommand});
  // `good` with the last bit of its CRC-32C trailer flipped.
  const auto bad_crc = [&] {
    auto b = good;
    if (!b.empty()) b[b.size() - 1] ^= 0x01U;
    return b;
  };
  std::vector<Bad> bad;
  auto add = [&](std::string name, std::vector<std::uint8_t> unit, std::uint32_t rejections = 1) {
    bad.push_back({std::move(name), std::move(unit), hb, {}, rejections});
  };
  switch (k.framing()) {
    case drivers::Framing::ccsds_datagram: {
      add("wrong CRC", bad_crc());
      add("truncated", std::vector<std::uint8_t>(good.begin(), good.begin() + 9));
      auto o = good;
      o.push_back(0);
      add("oversized (trailing byte)", o);
      auto v = good;
      v[0] = static_cast<std::uint8_t>(v[0] | 0x20U);  // CCSDS version 1
      add("wrong CCSDS version", v);
      add("empty datagram", {});
      add("garbage", std::vector<std::uint8_t>(300, 0xA5));
      // Re-encoded with a valid CRC:
      auto pv = good;
      pv[6] = 0x7F;  // secondary header: protocol version
      add("wrong protocol version", with_crc(pv));
      auto ap = good;
      ap[1] = 0x7E;  // APID 0x17E: not in the plan
      add("unknown APID", with_crc(ap));
      // The ThrustCommand as if the emulator had sent it: telemetry type bit, the emulator's
      // APID and stream byte.
      auto wd = thrust;
      const std::uint16_t apid =
          protocols::apid_of({Node::kEmulator, protocols::MessageKind::kThrustCommand});
      wd[0] = static_cast<std::uint8_t>((wd[0] & 0xE8U) | ((apid >> 8U) & 0x7U));  // type bit 0
      wd[1] = static_cast<std::uint8_t>(apid & 0xFFU);
      wd[7] = thrust_from_emulator;
      add("wrong direction (ThrustCommand from the emulator)", with_crc(wd));
      break;
    }
    case drivers::Framing::usb_bulk: {
      // Frame: sync (0-3), envelope length (4-5), envelope (6..), CRC-32C.
      add("wrong CRC", bad_crc());
      // Completed by the next frame's first bytes, its CRC fails; the hunt finds that frame.
      add("truncated frame (last 2 bytes missing)",
          std::vector<std::uint8_t>(good.begin(), good.end() - 2));
      auto l = good;
      l[4] = 0;
      l[5] = 2;  // L < 4
      add("impossible length (envelope of 2 bytes)", l);
      auto h = good;
      h[4] = 0xFF;
      h[5] = 0xFF;  // frame > 2048 bytes
      add("impossible length (frame over 2048 bytes)", h);
      auto pv = good;
      pv[6] = 0x7F;
      add("wrong protocol version", with_crc(pv));
      auto uk = good;
      uk[7] = static_cast<std::uint8_t>((uk[7] & 0x80U) | 0x7FU);  // kind 0x7F
      add("unknown kind", with_crc(uk));
      auto wd = thrust;
      wd[7] = thrust_from_emulator;
      add("wrong direction (ThrustCommand from the emulator)", with_crc(wd));
      // No sync word in it: skipped while hunting, no message to count.
      add("garbage without a sync word (skipped, not counted)",
          std::vector<std::uint8_t>(300, 0xA5), 0);
      break;
    }
    case drivers::Framing::can_fd:
    case drivers::Framing::can_classic: {
      // Envelopes over ISO-TP on the Heartbeat stream's identifiers: version (0), stream byte
      // (1), sequence (2-3), body.
      auto pv = good;
      pv[0] = 0x7F;
      add("wrong protocol version", pv);
      auto uk = good;
      uk[1] = static_cast<std::uint8_t>((uk[1] & 0x80U) | 0x7FU);
      add("unknown kind", uk);
      auto wd = thrust;
      wd[1] = thrust_from_emulator;
      add("wrong direction (ThrustCommand from the emulator)", wd);
      add("truncated envelope", std::vector<std::uint8_t>(good.begin(), good.end() - 1));
      auto o = good;
      o.push_back(0);
      add("oversized envelope (trailing byte)", o);
      bad.push_back({"envelope on another stream's identifiers (a Heartbeat on NavState's)",
                     good,
                     nav,
                     {},
                     1});
      // Raw frames.
      const bool fd = k.framing() == drivers::Framing::can_fd;
      const std::uint32_t data_id = protocols::isotp_ids(hb)->data;
      const std::uint8_t pad = 0xCC;
      auto frame = [&](std::initializer_list<std::uint8_t> head) {
        std::vector<std::uint8_t> f(head);
        f.resize(8, pad);
        return f;
      };
      bad.push_back({"ISO-TP consecutive frame without a first frame",
                     {},
                     hb,
                     {{data_id, frame({0x21, 1, 2, 3, 4, 5, 6, 7})}},
                     1});
      // A first frame announcing 100 bytes (FD: the escape-free FF carries 62 of them), then a
      // consecutive frame numbered 2 where 1 is due: the transfer is dropped.
      std::vector<std::uint8_t> ff(fd ? 64 : 8, 0);
      ff[0] = 0x10;
      ff[1] = 100;
      std::vector<std::uint8_t> cf = frame({0x22, 1, 2, 3, 4, 5, 6, 7});
      cf.resize(fd ? 64 : 8, pad);  // FD: a CF before the last fills TX_DL
      bad.push_back(
          {"ISO-TP consecutive frame out of sequence", {}, hb, {{data_id, ff}, {data_id, cf}}, 1});
      if (fd) {
        bad.push_back({"sample frame with sample count 0",
                       {},
                       hb,
                       {{protocols::kSampleFrameId, std::vector<std::uint8_t>(8, 0)}},
                       1});
      } else {
        bad.push_back({"ISO-TP single frame of length 0", {}, hb, {{data_id, frame({0x00})}}, 1});
      }
      bad.push_back({"frame on an identifier outside the plan (0x7F0)",
                     {},
                     hb,
                     {{0x7F0, frame({0x01, 0})}},
                     1});
      break;
    }
  }
  return bad;
}

std::string milliseconds(double ms) {
  std::ostringstream o;
  o << std::fixed << std::setprecision(1) << ms << " ms";
  return o.str();
}

// ISO-TP flow control frames (ISO 15765-2; docs/protocol.md §9), padded as ours are.
std::vector<std::uint8_t> flow_control(std::uint8_t flag, std::uint8_t block_size,
                                       std::uint8_t st_min) {
  std::vector<std::uint8_t> f(8, 0xCC);
  f[0] = static_cast<std::uint8_t>(0x30U | flag);
  f[1] = block_size;
  f[2] = st_min;
  return f;
}

template <class Check>
void check_isotp_sender(Checker& k, Check& check, double& t, double dt) {
  constexpr double kStMin_ms = 20.0;
  constexpr double kQuiet_s = 0.15;  // no consecutive frame may come in this long
  const protocols::StreamId ours{Node::kEmulator, protocols::MessageKind::kHeartbeat};
  const protocols::IsoTpIds status_ids =
      *protocols::isotp_ids({Node::kTarget, protocols::MessageKind::kStatus});
  // A single frame the target refuses (an envelope of protocol version 0x7F, no body): it
  // answers with Status rx rejected, a multi-frame transfer on classic CAN.
  std::vector<std::uint8_t> refused(8, 0xCC);
  refused[0] = 0x04;
  refused[1] = 0x7F;
  refused[2] = protocols::stream_byte(ours);
  refused[3] = 0;
  refused[4] = 0;
  const auto after = [](double s) {
    return Clock::now() +
           std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(s));
  };
  const double deadline_s = k.options().deadline_s;
  // Sends the refused frame and returns the first frame of the target's answer.
  const auto provoke = [&]() -> std::optional<Checker::RawFrame> {
    k.finish();
    k.drain(0.05);
    if (!k.raw_frame(protocols::isotp_ids(ours)->data, refused)) return std::nullopt;
    auto ff = k.raw_receive(status_ids.data, after(deadline_s));
    if (ff && (ff->size < 8 || (ff->data[0] & 0xF0U) != 0x10U)) ff.reset();
    return ff;
  };

  const auto ff = provoke();
  if (!ff) {
    check("ISO-TP sender: block size 1 honoured", false,
          "no first frame of a Status within " + seconds(deadline_s) + " of a refused frame");
    return;
  }
  const std::size_t length = ((ff->data[0] & 0x0FU) << 8U) | ff->data[1];
  if (length < 8) {
    check("ISO-TP sender: block size 1 honoured", false,
          "a first frame announcing " + std::to_string(length) + " bytes (a single frame's)");
    return;
  }
  std::vector<std::uint8_t> payload(ff->data.begin() + 2, ff->data.begin() + 8);
  std::vector<Checker::RawFrame> cfs;
  const auto take = [&](Clock::time_point until) {
    auto cf = k.raw_receive(status_ids.data, until);
    if (cf) {
      cfs.push_back(*cf);
      payload.insert(payload.end(), cf->data.begin() + 1, cf->data.begin() + 8);
    }
    return cf.has_value();
  };
  const std::size_t cf_count = (length - 6 + 6) / 7;  // the bytes after the first frame's six

  // Block size 1: one consecutive frame, then nothing until the next flow control.
  (void)k.raw_frame(status_ids.flow_control, flow_control(0, 1, 0));
  const bool one = take(after(deadline_s));
  const bool held = !take(after(kQuiet_s));
  check("ISO-TP sender: block size 1 honoured", one && held,
        std::string(one ? "one consecutive frame" : "no consecutive frame") +
            (held ? ", then it waited" : ", then another without flow control"));

  // FC(WAIT) twice, 0.6 s apart, and clear to send 1.2 s after the first: nothing meanwhile,
  // and the transfer still under way (each FC(WAIT) starts N_Bs, 1 s, again: a sender timing
  // N_Bs from the first would have given up); then STmin 20 ms, no further flow control.
  const std::size_t before_wait = cfs.size();
  (void)k.raw_frame(status_ids.flow_control, flow_control(1, 0, 0));
  const auto first_wait = Clock::now();
  (void)take(first_wait + std::chrono::milliseconds(600));
  (void)k.raw_frame(status_ids.flow_control, flow_control(1, 0, 0));
  (void)take(first_wait + std::chrono::milliseconds(1200));
  const bool waited = cfs.size() == before_wait;
  (void)k.raw_frame(status_ids.flow_control,
                    flow_control(0, 0, static_cast<std::uint8_t>(kStMin_ms)));
  const std::size_t gaps_from = cfs.size();
  const bool resumed = take(after(deadline_s + 0.1));
  check("ISO-TP sender: FC(WAIT) honoured, each starting N_Bs again", waited && resumed,
        !waited   ? "a consecutive frame after FC(WAIT)"
        : resumed ? "no consecutive frame while told to wait twice, 0.6 s apart, then on"
                  : "no consecutive frame after clear to send: the transfer was given up while "
                    "told to wait (N_Bs from the first FC(WAIT), not restarted)");
  while (resumed && cfs.size() < cf_count && take(after(deadline_s + 0.1))) {
  }
  double min_gap_ms = 1e9;
  for (std::size_t i = gaps_from; i < cfs.size(); ++i) {
    const double gap_ms = static_cast<double>(cfs[i].rx_time_ns - cfs[i - 1].rx_time_ns) * 1e-6;
    min_gap_ms = std::min(min_gap_ms, gap_ms);
  }
  bool in_sequence = true;
  for (std::size_t i = 0; i < cfs.size(); ++i) {
    in_sequence = in_sequence && cfs[i].data[0] == (0x20U | ((i + 1) & 0x0FU));
  }
  payload.resize(std::min(payload.size(), length));
  Message m;
  const bool decoded = cfs.size() == cf_count && payload.size() == length &&
                       protocols::decode_envelope(payload, m) == protocols::DecodeStatus::kOk &&
                       std::holds_alternative<protocols::Status>(m.body);
  if (decoded) k.note(m);
  // Measured where the frames arrive: a gap may come out shorter than the sender's by the
  // jitter of the path, so 10 % of STmin is allowed.
  const bool paced = cfs.size() - gaps_from >= 2 && min_gap_ms >= 0.9 * kStMin_ms;
  check("ISO-TP sender: STmin " + milliseconds(kStMin_ms) + " honoured",
        paced && in_sequence && decoded,
        "shortest gap " +
            (cfs.size() - gaps_from >= 2 ? milliseconds(min_gap_ms) : std::string("not measured")) +
            ", " + std::to_string(cfs.size()) + " of " + std::to_string(cf_count) +
            " consecutive frames" + (in_sequence ? "" : " (out of sequence)") +
            (decoded ? ", a Status when reassembled" : ", not a Status when reassembled"));

  // No flow control at all: the sender gives the transfer up after N_Bs and goes on.
  const auto ff2 = provoke();
  std::this_thread::sleep_for(drivers::kIsoTpFlowControlTimeout);
  t += dt;
  const auto start = Clock::now();
  const bool alive = ff2 && k.nav(t).has_value();
  check("ISO-TP sender: gives up without flow control (N_Bs) and goes on", alive,
        !ff2    ? "no first frame of a Status"
        : alive ? "NavState answered " +
                      milliseconds(
                          std::chrono::duration<double, std::milli>(Clock::now() - start).count()) +
                      " after N_Bs"
                : "NavState unanswered after N_Bs");
}

// The target's measure of our clock (ICD "Heartbeat rules", 0x0301). First 8 plain Heartbeats:
// the echo with the shortest round trip gives the target clock's offset from ours to within half
// of it (e). Then our Heartbeats echo its echoes with our clock stamps moved by that offset, so
// that the offsets below are the ones the target sees whatever the two clocks' real one:
//  - one held H = max(4 x limit + 10 ms, 8 e) before it leaves, stamped as received and sent a
//    quarter of the way through the hold: the target sees a round trip of about H and an offset
//    of about H / 4 (more than the limit) that the round trip leaves in step on one of its splits
//    (for any error of ours in [-H / 4, 3 H / 4]): no report;
//  - then two stamped 10 x limit + 20 ms ahead, each sent at once: one report (the ICD's "once"),
//    Status clock unsynced, its detail the offset in us to within e and half their round trips
//    as the target measured them (their echoes carry its receive times).
template <class Check>
void check_clock_reports(Checker& k, Check& check) {
  const double limit_s = k.options().clock_offset_limit_s;
  const std::int64_t skew_ns = std::llround((10.0 * limit_s + 0.02) * 1e9);
  const double wait_s = k.options().deadline_s;
  protocols::TimeTransfer best;
  std::optional<protocols::Heartbeat> last_echo;
  std::uint64_t arrival_ns = 0;
  for (int i = 0; i < 8; ++i) {
    protocols::Heartbeat plain;
    plain.mode = 1;
    plain.transmit_time_ns = drivers::realtime_ns();
    if (!k.send(plain)) continue;
    std::optional<protocols::Heartbeat> e =
        k.await_echo(plain.transmit_time_ns, wait_s, arrival_ns);
    if (!e) continue;
    const protocols::TimeTransfer tt = protocols::heartbeat_time_transfer(*e, arrival_ns);
    if (!best.valid || tt.round_trip_ns < best.round_trip_ns) best = tt;
    last_echo = e;
  }
  if (!last_echo) {
    check("clock offset within the round trip's uncertainty not reported", false,
          "no echo of 8 Heartbeats");
    check("clock offset beyond the limit reported once, with its size", false,
          "no echo of 8 Heartbeats");
    return;
  }
  const double error_s = 0.5e-9 * static_cast<double>(best.round_trip_ns);
  const auto hold = std::chrono::duration<double>(std::max(4.0 * limit_s + 0.01, 8.0 * error_s));
  const auto hold_ns = static_cast<std::int64_t>(hold.count() * 1e9);
  // Our clock's time `ours_ns` on the target's clock, moved by `shift_ns`.
  const auto stamp = [&](std::uint64_t ours_ns, std::int64_t shift_ns) {
    return static_cast<std::uint64_t>(static_cast<std::int64_t>(ours_ns) + best.offset_ns +
                                      shift_ns);
  };
  const std::size_t reports_before = k.clock_reports_.size();

  protocols::Heartbeat held;
  held.mode = 1;
  held.echo_origin_time_ns = last_echo->transmit_time_ns;
  held.echo_receive_time_ns = stamp(arrival_ns, hold_ns / 4);
  held.transmit_time_ns = held.echo_receive_time_ns;
  std::this_thread::sleep_until(std::chrono::system_clock::time_point(
      std::chrono::duration_cast<std::chrono::system_clock::duration>(
          std::chrono::nanoseconds(static_cast<std::int64_t>(arrival_ns) + hold_ns))));
  const bool held_sent = k.send(held);
  const std::optional<protocols::Heartbeat> held_echo =
      k.await_echo(held.transmit_time_ns, wait_s, arrival_ns);
  k.drain(0.2);  // a report of it would come now
  const std::size_t held_reports = k.clock_reports_.size() - reports_before;
  std::ostringstream held_text;
  held_text << "a Heartbeat held " << hold.count() * 1e3 << " ms";
  if (held_sent && held_echo && held_reports == 0) {
    held_text << " (an offset of " << hold.count() * 0.25e3 << " +- " << hold.count() * 0.5e3
              << " ms): no report";
  } else if (held_sent && held_echo) {
    held_text << ": reported (the round trip not taken into account)";
  }
  check("clock offset within the round trip's uncertainty not reported",
        held_sent && held_echo && held_reports == 0,
        !held_sent   ? std::string("could not send a Heartbeat")
        : !held_echo ? "no echo of " + held_text.str()
                     : held_text.str());

  // Two Heartbeats ahead, each echoing the echo before it. Each one's echo carries when the
  // target received it, so its round trip as the target measured it is known here: the target's
  // estimate is within half of it (a scheduling delay on either side can make it long).
  last_echo = held_echo;
  std::int64_t target_trip_ns = 0;
  int echoed = 0;
  for (int i = 0; i < 2 && last_echo; ++i) {
    protocols::Heartbeat ahead;
    ahead.mode = 1;
    ahead.echo_origin_time_ns = last_echo->transmit_time_ns;
    ahead.echo_receive_time_ns = stamp(arrival_ns, skew_ns);
    ahead.transmit_time_ns = stamp(drivers::realtime_ns(), skew_ns);
    if (!k.send(ahead)) break;
    last_echo = k.await_echo(ahead.transmit_time_ns, wait_s, arrival_ns);
    if (!last_echo) break;
    ++echoed;
    target_trip_ns = std::max(
        target_trip_ns,
        protocols::heartbeat_time_transfer(ahead, last_echo->echo_receive_time_ns).round_trip_ns);
  }
  if (k.clock_reports_.size() == reports_before) {
    (void)k.await<protocols::Status>(
        [](const protocols::Status& s) { return s.code == protocols::kStatusClockUnsynced; },
        k.options().deadline_s);
  }
  k.drain(0.2);  // a second report would come now
  const std::size_t reports = k.clock_reports_.size() - reports_before;
  const double skew_us = static_cast<double>(skew_ns) * 1e-3;
  const double tolerance_us =
      0.5e-3 * static_cast<double>(best.round_trip_ns + target_trip_ns) + 1.0;
  const bool sized = reports > 0 && std::abs(static_cast<double>(k.clock_reports_.back().detail) -
                                             skew_us) <= tolerance_us;
  std::ostringstream d;
  d << std::fixed << std::setprecision(0);
  if (echoed < 2) {
    d << "Heartbeats " << std::lround(skew_us * 1e-3) << " ms ahead: " << echoed << " of 2 echoed";
  } else if (reports == 0) {
    d << "no Status clock unsynced for Heartbeats " << std::lround(skew_us * 1e-3) << " ms ahead";
  } else {
    d << "reported " << (reports == 1 ? "once" : std::to_string(reports) + " times") << ", detail "
      << k.clock_reports_.back().detail << " us for " << skew_us << " +- " << tolerance_us << " us";
  }
  check("clock offset beyond the limit reported once, with its size",
        echoed == 2 && reports == 1 && sized, d.str());
}

}  // namespace

int ConformanceReport::failed() const {
  int n = 0;
  for (const ConformanceCheck& c : checks) n += c.passed ? 0 : 1;
  return n;
}

std::string ConformanceReport::text() const {
  std::ostringstream o;
  for (const ConformanceCheck& c : checks) {
    o << (c.passed ? "  PASS  " : "  FAIL  ") << c.name << ": " << c.detail << "\n";
  }
  o << checks.size() - static_cast<std::size_t>(failed()) << " passed, " << failed() << " failed\n";
  return o.str();
}

ConformanceReport run_conformance(drivers::Link& link, drivers::Framing framing,
                                  const ConformanceOptions& options) {
  ConformanceReport report;
  Checker k(link, framing, options);
  auto check = [&](std::string name, bool passed, std::string detail) {
    report.checks.push_back({std::move(name), passed, std::move(detail)});
  };
  double t = 0.0;
  const double dt = 0.1;

  // 1. Handshake and time transfer: the echo names our Heartbeat (echo_origin_time_ns) and
  //    carries the target's clock (not 0) when ours arrived and when the echo left, in that
  //    order and no further apart than our own round trip (ICD "Heartbeat").
  protocols::Heartbeat hb;
  hb.mode = 1;
  std::optional<protocols::Heartbeat> echo;
  std::uint64_t t4 = 0;
  for (int i = 0; i < 20 && !echo; ++i) {
    hb.transmit_time_ns = drivers::realtime_ns();
    (void)k.send(hb);
    echo = k.await_echo(hb.transmit_time_ns, 0.1, t4);
  }
  if (!echo) {
    check("heartbeat echoed", false, "no echo of our Heartbeat within 2 s");
    return report;
  }
  {
    const protocols::TimeTransfer tt = protocols::heartbeat_time_transfer(*echo, t4);
    const std::int64_t held_ns =
        static_cast<std::int64_t>(echo->transmit_time_ns - echo->echo_receive_time_ns);
    const std::int64_t ours_ns = static_cast<std::int64_t>(t4 - hb.transmit_time_ns);
    std::ostringstream d;
    d << std::fixed << std::setprecision(1) << "round trip "
      << static_cast<double>(tt.round_trip_ns) * 1e-3 << " us, target clock " << std::showpos
      << static_cast<double>(tt.offset_ns) * 1e-3 << std::noshowpos << " +- "
      << static_cast<double>(tt.round_trip_ns) * 0.5e-3 << " us from ours, held "
      << static_cast<double>(held_ns) * 1e-3 << " us";
    check("heartbeat echoed with the target's receive and transmit times",
          echo->echo_receive_time_ns != 0 && held_ns >= 0 && held_ns <= ours_ns,
          (echo->echo_receive_time_ns == 0 ? "no receive time (0), " : "") + d.str());
  }

  // 1b. The target's measure of our clock (ICD "Heartbeat rules", 0x0301).
  if (options.clock_offset_limit_s > 0.0) {
    check_clock_reports(k, check);
  }

  // 2. NavState answered by a ThrustCommand stamped with its time, within the deadline.
  const auto first = k.nav(t);
  check(
      "NavState answered", first.has_value(),
      first ? "ThrustCommand for t = 0" : "no ThrustCommand within " + seconds(options.deadline_s));
  if (!first) return report;

  // 3. The target asks for a scan (at the latest a few guidance cycles later).
  const auto await_request = [&] {
    k.request_.reset();
    for (int i = 0; i < 30 && !k.request_; ++i) {
      t += dt;
      (void)k.nav(t);
    }
    return k.request_;
  };
  const std::optional<protocols::ScanRequest> first_request = await_request();
  check("ScanRequest sent", first_request.has_value(),
        first_request ? std::to_string(first_request->samples_per_line) + " x " +
                            std::to_string(first_request->lines) + " samples"
                      : "none within 3 s of navigation");

  // 4. Scans of flat ground, as requested: a well-formed one is answered by a SiteReport, safe,
  //    with no scan fault reported; one whose ScanEnd CRC is wrong, and one with a SampleBlock
  //    missing, are reported (Status scan CRC mismatch with the scan id, scan incomplete with the
  //    samples missing).
  enum class Flaw : std::uint8_t { none, wrong_crc, block_missing, no_returns };
  struct ScanOutcome {
    std::uint32_t scan_id = 0;
    int missing = 0;  // samples not sent
    std::optional<protocols::SiteReport> report;
    std::optional<protocols::Status> fault;
  };
  const auto send_scan = [&](const protocols::ScanRequest& r, Flaw flaw) {
    ScanOutcome out;
    out.scan_id = r.scan_id;
    const int n = r.samples_per_line;
    const int m = r.lines;
    const double f = r.fov_theta_nrad * protocols::kFovLsb_rad;
    protocols::ScanHeader h;
    h.scan_id = r.scan_id;
    t += dt;
    const double start_s = t;
    h.start_time_ns = protocols::time_to_ns(start_s);
    h.pulse_period_ns = 100'000;
    h.sensor_position_mm = protocols::vec3_to_code(0, 0, options.altitude_m + 1.0, 1e-3);
    h.sensor_attitude = protocols::quat_to_code(0, 1, 0, 0);
    h.samples_per_line = static_cast<std::uint16_t>(n);
    h.lines = static_cast<std::uint16_t>(m);
    h.fov_theta_nrad = r.fov_theta_nrad;
    h.fov_phi_nrad = r.fov_phi_nrad;
    k.scan_fault_.reset();
    (void)k.send(h);
    protocols::ScanCrc crc;
    protocols::SampleBlock b;
    b.scan_id = r.scan_id;
    const int per_block =
        static_cast<int>(framing == drivers::Framing::usb_bulk ? protocols::kUsbSamplesPerBlock
                                                               : protocols::kUdpSamplesPerBlock);
    const int dropped_block = flaw == Flaw::block_missing ? 3 : -1;
    for (int first_k = 0, index = 0; first_k < n * m; first_k += per_block, ++index) {
      b.first_sample_index = static_cast<std::uint32_t>(first_k);
      b.count = static_cast<std::uint16_t>(std::min(per_block, n * m - first_k));
      for (int i = 0; i < b.count; ++i) {
        const int s = first_k + i;
        const double th = -f / 2 + (s % n + 0.5) * f / n;
        const double ph = -f / 2 + (s / n + 0.5) * f / m;
        const double range = (options.altitude_m + 1.0) / (std::cos(th) * std::cos(ph));
        b.samples[static_cast<std::size_t>(i)] =
            flaw == Flaw::no_returns
                ? protocols::sample_to_code(0.0, th, ph, 0.0, protocols::kFlagNoReturn,
                                            h.quantization)
                : protocols::sample_to_code(range, th, ph, 0.5, 0, h.quantization);
      }
      drivers::add_carried_samples(
          crc, framing, h, b.first_sample_index,
          std::span<const protocols::SampleCode>(b.samples.data(), b.count));
      if (index == dropped_block) {
        out.missing += b.count;  // lost on the way, as far as the target can tell
      } else {
        (void)k.send(b);
      }
      const double pulse_t = start_s + (first_k + b.count) * 1e-4;
      while (t + dt <= pulse_t) {
        t += dt;
        (void)k.nav(t);
      }
    }
    protocols::ScanEnd e;
    e.scan_id = r.scan_id;
    e.sample_count = static_cast<std::uint32_t>(n * m);
    e.samples_crc32c = crc.value() ^ (flaw == Flaw::wrong_crc ? 0x1U : 0x0U);
    e.end_time_ns = protocols::time_to_ns(t);
    (void)k.send(e);
    out.report = k.await<protocols::SiteReport>(
        [&](const protocols::SiteReport& s) { return s.scan_id == r.scan_id; }, options.deadline_s);
    out.fault = k.scan_fault_;
    return out;
  };
  const auto fault_text = [](const std::optional<protocols::Status>& s) {
    if (!s) return std::string("no scan fault reported");
    return std::string(s->code == protocols::kStatusScanIncomplete    ? "scan incomplete"
                       : s->code == protocols::kStatusScanCrcMismatch ? "scan CRC mismatch"
                                                                      : "hazard fault") +
           " reported (detail " + std::to_string(s->detail) + ")";
  };
  if (first_request) {
    const ScanOutcome o = send_scan(*first_request, Flaw::none);
    check("well-formed scan answered by a SiteReport, no scan fault",
          o.report.has_value() && o.report->safe && !o.fault,
          (o.report ? std::string("site safe = ") + (o.report->safe ? "true" : "false")
                    : "no SiteReport within " + seconds(options.deadline_s) + " of ScanEnd") +
              ", " + fault_text(o.fault));
  }
  for (const Flaw flaw : {Flaw::wrong_crc, Flaw::block_missing, Flaw::no_returns}) {
    const std::string name =
        flaw == Flaw::wrong_crc       ? "scan with a wrong ScanEnd CRC: scan CRC mismatch reported"
        : flaw == Flaw::block_missing ? "scan with a SampleBlock missing: scan incomplete reported"
                                      : "scan without a return: hazard fault reported, not safe";
    const std::optional<protocols::ScanRequest> r = await_request();
    if (!r) {
      check(name, false, "no ScanRequest within 3 s of navigation");
      continue;
    }
    const ScanOutcome o = send_scan(*r, flaw);
    bool reported = false;
    std::string seen = fault_text(o.fault);
    switch (flaw) {
      case Flaw::wrong_crc:
        reported = o.fault && o.fault->code == protocols::kStatusScanCrcMismatch &&
                   o.fault->detail == o.scan_id;
        seen += " for scan " + std::to_string(o.scan_id);
        break;
      case Flaw::block_missing:
        reported = o.fault && o.fault->code == protocols::kStatusScanIncomplete &&
                   o.fault->detail == static_cast<std::uint32_t>(o.missing);
        seen += ", " + std::to_string(o.missing) + " samples not sent";
        break;
      case Flaw::no_returns:
      case Flaw::none:
        reported = o.fault && o.fault->code == protocols::kStatusHazardFault &&
                   o.fault->detail == o.scan_id && o.report && !o.report->safe;
        seen += " for scan " + std::to_string(o.scan_id) +
                (!o.report        ? ", no SiteReport"
                 : o.report->safe ? ", the site called safe"
                                  : ", the site not called safe");
        break;
    }
    check(name, reported, seen);
  }

  // 5. Bad input: each is counted as the ICD says (Status rx_bad up by one, or not at all for
  //    bytes that are no message) and the target keeps working. The NavState after it comes
  //    first: on USB a partial frame is only found bad when the next frame's bytes arrive.
  for (const Bad& b : bad_inputs(k)) {
    const std::uint32_t before = k.last_rx_bad_;
    const std::uint32_t expected = before + b.rejections;
    bool sent = true;
    if (b.frames.empty()) {
      sent = k.raw(b.stream, b.unit);
    } else {
      for (const auto& [id, payload] : b.frames) sent = sent && k.raw_frame(id, payload);
    }
    t += dt;
    const bool alive = sent && k.nav(t).has_value();
    if (k.last_rx_bad_ != expected) {
      (void)k.await<protocols::Status>(
          [&](const protocols::Status& s) { return s.rx_bad == expected; }, options.deadline_s);
    }
    if (b.rejections == 0) {
      // Anything counted for it is reported by the time the next NavState is answered.
      t += dt;
      (void)k.nav(t);
    }
    const bool counted = k.last_rx_bad_ == expected;
    const std::string what = b.rejections == 0 ? "not counted" : "counted once";
    check(std::string("bad input: ") + b.name, counted && alive,
          std::string(!sent     ? "could not be sent"
                      : counted ? what
                                : "not " + what + " (rx_bad " + std::to_string(before) + " -> " +
                                      std::to_string(k.last_rx_bad_) + ")") +
              (alive ? ", still answering" : ", then NavState unanswered"));
  }

  // 6. Sequence: a skipped count is a loss, the late one a reordering; a repeated count is a
  //    duplicate. The target keeps answering and reports its loss total.
  {
    drivers::MessageChannel& ch = k.channel();
    const protocols::StreamId hb_stream{Node::kEmulator, protocols::MessageKind::kHeartbeat};
    const std::uint32_t n = ch.next_sequence(hb_stream);
    const std::uint32_t lost_before = k.last_rx_lost_;
    ch.set_next_sequence(hb_stream, n + 1);
    (void)k.send(protocols::Heartbeat{});
    const auto loss = k.await<protocols::Status>(
        [&](const protocols::Status& s) { return s.rx_lost == lost_before + 1; },
        options.deadline_s);
    ch.set_next_sequence(hb_stream, n);
    (void)k.send(protocols::Heartbeat{});  // the late one: no longer lost
    ch.set_next_sequence(hb_stream, n + 2);
    const auto found = k.await<protocols::Status>(
        [&](const protocols::Status& s) { return s.rx_lost == lost_before; }, options.deadline_s);
    t += dt;
    const bool alive = k.nav(t).has_value();
    check("out-of-order count: lost, then reordered", loss && found && alive,
          std::string(loss ? "gap counted" : "gap not reported") +
              (found ? ", late arrival taken off the losses" : ", late arrival not accounted") +
              (alive ? ", still answering" : ", then NavState unanswered"));

    t += dt;
    const protocols::NavState dup = k.nav_state(t);
    const protocols::StreamId nav_stream{Node::kEmulator, protocols::MessageKind::kNavState};
    const std::vector<std::uint8_t> bytes = k.next_unit(dup);
    ch.set_next_sequence(nav_stream, ch.next_sequence(nav_stream) + 1);
    (void)k.raw(nav_stream, bytes);
    (void)k.raw(nav_stream, bytes);
    int answers = 0;
    while (k.await<protocols::ThrustCommand>(
        [&](const protocols::ThrustCommand& c) { return c.time_ns == dup.time_ns; }, 0.3)) {
      ++answers;
    }
    check("duplicated NavState answered once", answers == 1,
          std::to_string(answers) + " ThrustCommands for the same NavState");

    // A count further behind than the 128-message window is stale: not accepted (ICD §10), so
    // not answered; the next NavState, counted as usual, is.
    {
      t += dt;
      const protocols::NavState old = k.nav_state(t);
      const std::uint32_t nav_next = ch.next_sequence(nav_stream);
      ch.set_next_sequence(nav_stream, nav_next + 65536 - 1000);  // 1000 behind (14 or 16 bits)
      const bool sent = k.send(old);
      ch.set_next_sequence(nav_stream, nav_next);
      k.drain(0.3);  // a ThrustCommand for it would be seen here
      const bool unanswered = k.commands_for(old.time_ns) == 0;
      t += dt;
      const bool answering = k.nav(t).has_value();
      check("NavState with a stale count not accepted", sent && unanswered && answering,
            std::string(!sent        ? "could not be sent"
                        : unanswered ? "not answered"
                                     : "answered by a ThrustCommand") +
                (answering ? ", the next one answered" : ", then NavState unanswered"));
    }

    // The emulator sending the last NavState again (a new count: its ThrustCommand may have been
    // lost) gets the same command again (ICD "NavState rules").
    t += dt;
    const std::optional<protocols::ThrustCommand> original = k.nav(t);
    const bool resent = k.send(k.nav_state(t));
    const std::optional<protocols::ThrustCommand> again = k.await<protocols::ThrustCommand>(
        [&](const protocols::ThrustCommand& c) { return c.time_ns == protocols::time_to_ns(t); },
        options.deadline_s);
    const bool same = original && again &&
                      again->acceleration_um_s2 == original->acceleration_um_s2 &&
                      again->engine_on == original->engine_on;
    check("NavState sent again answered again, with the same command", resent && same,
          !original ? "the first NavState unanswered"
          : !again  ? "no ThrustCommand for the NavState sent again"
          : same    ? "the same ThrustCommand"
                    : "a different ThrustCommand");

    // NavStates the target cannot fly by (ICD "NavState rules"): one without mass, one older
    // than the last answered. Each is refused with Status guidance fault stamped with its time
    // and the reason, is not answered, and the next one is.
    struct Refusal {
      const char* name;
      double time_s;
      std::uint32_t mass_g;
      std::uint32_t reason;
    };
    t += dt;
    for (const Refusal& r : {Refusal{"NavState without mass", t, 0, protocols::kNavRefusedMass},
                             Refusal{"NavState older than the last answered", t - 3 * dt, 1'000'000,
                                     protocols::kNavRefusedStale}}) {
      protocols::NavState bad_nav = k.nav_state(r.time_s);
      bad_nav.mass_g = r.mass_g;
      const bool sent = k.send(bad_nav);
      const std::size_t commands_before = k.commands_for(bad_nav.time_ns);
      const std::optional<protocols::Status> refusal = k.await<protocols::Status>(
          [&](const protocols::Status& st) {
            return st.code == protocols::kStatusGuidanceFault && st.time_ns == bad_nav.time_ns;
          },
          options.deadline_s);
      k.drain(0.2);  // a ThrustCommand after the refusal would be seen here
      const bool unanswered = k.commands_for(bad_nav.time_ns) == commands_before;
      t += dt;
      const bool answering = k.nav(t).has_value();
      const bool reason = refusal && refusal->detail == r.reason;
      check(std::string(r.name) + " refused with its reason",
            sent && reason && unanswered && answering,
            std::string(!refusal ? "no Status guidance fault stamped with its time"
                        : reason ? "Status guidance fault, detail " + std::to_string(r.reason)
                                 : "Status guidance fault with detail " +
                                       std::to_string(refusal->detail) + ", expected " +
                                       std::to_string(r.reason)) +
                (unanswered ? "" : ", and answered by a ThrustCommand") +
                (answering ? ", still answering" : ", then NavState unanswered"));
    }
  }

  // 6b. Classic CAN: the target's ISO-TP sender honours the flow control we send (ISO 15765-2):
  //     a block size of 1 (one consecutive frame, then it waits), FC(WAIT) (it keeps waiting),
  //     STmin (20 ms between consecutive frames), and without any flow control it gives up after
  //     N_Bs (1 s) and keeps working. Its Status about a refused single frame is a 28-byte
  //     transfer (a first frame and four consecutive frames), read here frame by frame.
  if (framing == drivers::Framing::can_classic) check_isotp_sender(k, check, t, dt);

  // 7. Peer silence (ICD "Status codes", 0x0302): once we have said nothing for the timeout, the
  //    target says so, once, with the silence in ms, and it still answers afterwards.
  if (options.peer_timeout_s > 0.0) {
    const auto silent_from = Clock::now();  // the target hears the NavState after this
    t += dt;
    const bool answered = k.nav(t).has_value();
    const auto silence = k.await<protocols::Status>(
        [](const protocols::Status& s) { return s.code == protocols::kStatusPeerSilent; },
        options.peer_timeout_s + options.deadline_s);
    const double waited_ms =
        std::chrono::duration<double, std::milli>(Clock::now() - silent_from).count();
    const auto again = k.await<protocols::Status>(
        [](const protocols::Status& s) { return s.code == protocols::kStatusPeerSilent; }, 0.2);
    t += dt;
    const bool alive = k.nav(t).has_value();
    const double timeout_ms = options.peer_timeout_s * 1e3;
    const bool in_time =
        silence && silence->detail + 1.0 >= timeout_ms && silence->detail <= waited_ms + 1.0;
    std::ostringstream d;
    if (silence) {
      d << "reported after " << std::lround(waited_ms) << " ms, detail " << silence->detail
        << " ms";
    } else {
      d << "no Status peer silent within " << seconds(options.peer_timeout_s + options.deadline_s);
    }
    d << (again ? ", reported twice" : "") << (alive ? ", still answering" : ", then unanswered");
    check("silence for " + seconds(options.peer_timeout_s) + " reported once",
          answered && in_time && !again && alive, d.str());
  }

  // 8. The session ends cleanly.
  protocols::Status end;
  end.code = protocols::kStatusSessionEnd;
  k.channel().stamp_receive_counters(end);  // every Status carries them (ICD "Status")
  (void)k.send(end);
  k.finish();  // on classic CAN the Status is a multi-frame transfer: see it out
  return report;
}

}  // namespace lidar_hil::bridge
