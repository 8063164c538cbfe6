#include "drivers/channel/message_channel.hpp"

#include <algorithm>
#include <thread>

#include "protocols/can_link.hpp"
#include "protocols/ccsds.hpp"
#include "protocols/envelope.hpp"
#include "protocols/isotp.hpp"

namespace lidar_hil::drivers {
namespace {

using protocols::CanFrame;
using protocols::MessageKind;

constexpr std::chrono::microseconds kBackPressureWait{50};
constexpr std::size_t kCanQueueFrames = 16384;  // order-keeping queue of ready frames
constexpr std::size_t kCanQueuedPayloads = 64;  // ISO-TP messages waiting their turn
constexpr std::size_t kMaxFrameBytes =
    std::max(protocols::kMaxDatagramBytes, protocols::kUsbMaxFrameBytes);

bool is_link_failure(LinkStatus s) {
  return s == LinkStatus::closed || s == LinkStatus::peer_closed || s == LinkStatus::io_error;
}

bool is_back_pressure(LinkStatus s) {
  return s == LinkStatus::would_block || s == LinkStatus::queue_full;
}

Frame to_link_frame(const CanFrame& f) {
  std::uint32_t flags = 0;
  if (f.fd) flags |= kFrameCanFd;
  if (f.brs) flags |= kFrameBitRateSwitch;
  if (f.extended) flags |= kFrameExtendedId;
  return Frame{f.id, flags, f.payload()};
}

CanFrame from_link_frame(const ReceivedFrame& r, std::span<const std::uint8_t> bytes) {
  CanFrame f;
  f.id = r.id;
  f.fd = (r.flags & kFrameCanFd) != 0;
  f.brs = (r.flags & kFrameBitRateSwitch) != 0;
  f.extended = (r.flags & kFrameExtendedId) != 0;
  f.len = static_cast<std::uint8_t>(std::min(bytes.size(), f.data.size()));
  std::copy_n(bytes.begin(), f.len, f.data.begin());
  return f;
}

}  // namespace

void MessageChannel::stamp_receive_counters(protocols::Status& status) const {
  const auto saturate = [](std::uint64_t v) {
    return static_cast<std::uint32_t>(std::min<std::uint64_t>(v, 0xFFFFFFFFU));
  };
  status.rx_bad = saturate(counters().decode.rejected());
  status.rx_lost = saturate(total_counts().lost);
}

std::uint64_t realtime_ns() {
  return static_cast<std::uint64_t>(std::chrono::duration_cast<std::chrono::nanoseconds>(
                                        std::chrono::system_clock::now().time_since_epoch())
                                        .count());
}

// CAN framing state: an order-keeping queue of ready frames and ISO-TP payloads, one ISO-TP
// sender per outgoing stream, one receiver per incoming stream, and the classic-CAN scan context.
struct MessageChannel::CanState {
  struct Item {
    bool isotp = false;       // true: payloads[payload] goes out over ISO-TP on `stream`
    CanFrame frame;           // the ready frame when !isotp
    std::size_t stream = 0;   // stream index of an ISO-TP item
    std::size_t payload = 0;  // slot in payloads
  };
  struct Payload {
    std::array<std::uint8_t, protocols::kIsoTpMaxPayload> bytes{};
    std::size_t size = 0;
  };

  explicit CanState(bool is_fd, protocols::Node self) : fd(is_fd) {
    items.resize(kCanQueueFrames);
    payloads.resize(kCanQueuedPayloads);
    pending_fc.reserve(protocols::kStreamCount);
    for (std::size_t i = 0; i < protocols::kStreamCount; ++i) {
      const auto source = static_cast<protocols::Node>(i / protocols::kKindCount);
      const auto kind = static_cast<MessageKind>(i % protocols::kKindCount);
      if (!protocols::is_known_kind(static_cast<std::uint8_t>(kind))) continue;
      const auto ids = protocols::isotp_ids({source, kind});
      if (!ids) continue;
      protocols::IsoTpConfig c;
      c.tx_dl = fd ? 64 : 8;
      c.brs = fd;
      c.padding = true;
      if (source == self) {
        c.tx_id = ids->data;
        senders[i] = std::make_unique<protocols::IsoTpSender>(c);
      } else {
        c.tx_id = ids->flow_control;
        receivers[i] = std::make_unique<protocols::IsoTpReceiver>(c);
      }
    }
  }

  [[nodiscard]] bool empty() const { return count == 0 && !pending_frame && pending_fc.empty(); }
  Item* push() {
    if (count == items.size()) return nullptr;
    Item* it = &items[(head + count) % items.size()];
    ++count;
    return it;
  }
  Item& front() { return items[head]; }
  // The slot the next ISO-TP payload on `stream` goes to; nullptr, and in `why` the reason
  // (counted), when the stream has no ISO-TP identifiers or the queues are full.
  Payload* next_payload(protocols::StreamId stream, ChannelCounters& counters, ChannelStatus& why) {
    if (!protocols::isotp_ids(stream)) {
      ++counters.encode_errors;
      why = ChannelStatus::encode_error;
      return nullptr;
    }
    if (payloads_used == payloads.size() || count == items.size()) {
      ++counters.queue_full;
      why = ChannelStatus::would_block;
      return nullptr;
    }
    return &payloads[(payload_head + payloads_used) % payloads.size()];
  }
  // Queues the payload next_payload() gave, `size` bytes of it, as a transfer on `stream`.
  void queue_payload(std::size_t stream, std::size_t size) {
    const std::size_t slot = (payload_head + payloads_used) % payloads.size();
    payloads[slot].size = size;
    ++payloads_used;
    Item* item = push();
    item->isotp = true;
    item->stream = stream;
    item->payload = slot;
  }
  void pop() {
    head = (head + 1) % items.size();
    --count;
  }

  bool fd;
  std::vector<Item> items;
  std::size_t head = 0;
  std::size_t count = 0;
  std::vector<Payload> payloads;
  std::size_t payload_head = 0;
  std::size_t payloads_used = 0;
  std::array<std::unique_ptr<protocols::IsoTpSender>, protocols::kStreamCount> senders{};
  std::array<std::unique_ptr<protocols::IsoTpReceiver>, protocols::kStreamCount> receivers{};
  // The transfer under way (front item): waiting for flow control on fc_id until the deadline.
  bool transfer_active = false;
  bool waiting_fc = false;
  std::uint32_t fc_id = 0;
  std::chrono::steady_clock::time_point fc_deadline{};
  std::chrono::steady_clock::time_point next_cf_time{};
  std::optional<CanFrame> pending_frame;  // taken from a sender, refused by the link: resend
  // Our receivers' flow-control frames the link refused under back-pressure, oldest first: sent
  // before anything else (the peer's sender waits on them). At most one a receiver: a newer one
  // replaces its older one still waiting (room reserved for all, so none allocates).
  std::vector<CanFrame> pending_fc;
  // When each receiver took its last frame of a transfer under way (N_Cr).
  std::array<std::chrono::steady_clock::time_point, protocols::kStreamCount> rx_frame_time{};
  protocols::CompactScanContext tx_context;
  protocols::CompactSampleDecoder rx_decoder;
  protocols::SampleBlock chunk{};  // scratch for CAN FD sample frames
};

std::string_view to_string(Framing framing) {
  switch (framing) {
    case Framing::ccsds_datagram:
      return "ccsds_datagram";
    case Framing::usb_bulk:
      return "usb_bulk";
    case Framing::can_fd:
      return "can_fd";
    case Framing::can_classic:
      return "can_classic";
  }
  return "unknown";
}

unsigned sequence_bits(Framing framing, MessageKind kind) {
  switch (framing) {
    case Framing::ccsds_datagram:
      return 14;
    case Framing::usb_bulk:
      return 16;
    case Framing::can_fd:
      return kind == MessageKind::kSampleBlock ? 8 : 16;
    case Framing::can_classic:
      // The compact frames' 12-bit count, as CompactSampleDecoder unwraps it (per scan, from 0):
      // the tracker takes the unwrapped frame number.
      return kind == MessageKind::kSampleBlock ? 32 : 16;
  }
  return 16;
}

protocols::EncodeStatus encode_unit(Framing framing, const protocols::Message& m,
                                    std::span<std::uint8_t> out, std::size_t& written) {
  switch (framing) {
    case Framing::ccsds_datagram:
      return protocols::encode_datagram(m, out, written);
    case Framing::usb_bulk:
      return protocols::encode_usb_frame(m, out, written);
    case Framing::can_fd:
    case Framing::can_classic:
      return protocols::encode_envelope(m, out, written);
  }
  return protocols::EncodeStatus::kBadField;
}

void add_carried_samples(protocols::ScanCrc& crc, Framing framing,
                         const protocols::ScanHeader& header, std::uint32_t first,
                         std::span<const protocols::SampleCode> samples) {
  if (framing != Framing::can_classic) {
    crc.add(samples);
    return;
  }
  const protocols::CompactScanContext ctx = protocols::CompactScanContext::from(header);
  for (std::size_t i = 0; i < samples.size(); ++i) {
    const protocols::SampleCode c =
        protocols::compact_as_carried(ctx, first + static_cast<std::uint32_t>(i), samples[i]);
    crc.add(std::span<const protocols::SampleCode>(&c, 1));
  }
}

std::string_view to_string(ChannelStatus status) {
  switch (status) {
    case ChannelStatus::ok:
      return "ok";
    case ChannelStatus::would_block:
      return "would_block";
    case ChannelStatus::decode_error:
      return "decode_error";
    case ChannelStatus::encode_error:
      return "encode_error";
    case ChannelStatus::wrong_source:
      return "wrong_source";
    case ChannelStatus::stale:
      return "stale";
    case ChannelStatus::link_error:
      return "link_error";
    case ChannelStatus::timed_out:
      return "timed_out";
  }
  return "unknown";
}

MessageChannel::MessageChannel(Link& link, Framing framing, protocols::Node self)
    : link_(link),
      framing_(framing),
      self_(self),
      tx_buffer_(kMaxFrameBytes),
      rx_buffer_(kMaxFrameBytes + 1) {
  trackers_.reserve(protocols::kStreamCount);
  for (std::size_t i = 0; i < protocols::kStreamCount; ++i) {
    const auto kind = static_cast<MessageKind>(i % protocols::kKindCount);
    // The compact frames' numbers restart with each scan by rule, not by a sender starting over.
    const bool per_scan = framing == Framing::can_classic && kind == MessageKind::kSampleBlock;
    trackers_.emplace_back(sequence_bits(framing, kind), !per_scan);
  }
  if (framing == Framing::usb_bulk) {
    usb_ = std::make_unique<protocols::UsbDeframer>();
  }
  if (framing == Framing::can_fd || framing == Framing::can_classic) {
    can_ = std::make_unique<CanState>(framing == Framing::can_fd, self);
  }
}

MessageChannel::~MessageChannel() = default;

ChannelStatus MessageChannel::send(const protocols::MessageBody& body) {
  protocols::Message m{self_, 0, body};
  const std::size_t stream = protocols::stream_index(m.stream());
  m.sequence = static_cast<std::uint16_t>(next_sequence_[stream]);
  if (can_) {
    const ChannelStatus s = send_can(m);
    if (s == ChannelStatus::ok) {
      ++counters_.sent[static_cast<std::size_t>(protocols::kind_of(body))];
    }
    return s;
  }
  std::size_t written = 0;
  const protocols::EncodeStatus e = encode_unit(framing_, m, tx_buffer_, written);
  if (e != protocols::EncodeStatus::kOk) {
    ++counters_.encode_errors;
    return ChannelStatus::encode_error;
  }
  const ChannelStatus s = send_unit(std::span<const std::uint8_t>(tx_buffer_.data(), written));
  if (s != ChannelStatus::ok) {
    return s;
  }
  ++next_sequence_[stream];
  ++counters_.sent[static_cast<std::size_t>(protocols::kind_of(body))];
  return ChannelStatus::ok;
}

std::uint32_t MessageChannel::next_sequence(protocols::StreamId stream) const {
  return next_sequence_[protocols::stream_index(stream)];
}

void MessageChannel::set_next_sequence(protocols::StreamId stream, std::uint32_t count) {
  next_sequence_[protocols::stream_index(stream)] = count;
}

ChannelStatus MessageChannel::send_raw(protocols::StreamId stream,
                                       std::span<const std::uint8_t> unit) {
  if (can_) {
    CanState& c = *can_;
    if (unit.empty() || unit.size() > protocols::kIsoTpMaxPayload) {
      ++counters_.encode_errors;
      return ChannelStatus::encode_error;
    }
    ChannelStatus why = ChannelStatus::ok;
    CanState::Payload* p = c.next_payload(stream, counters_, why);
    if (p == nullptr) return why;
    std::copy(unit.begin(), unit.end(), p->bytes.begin());
    c.queue_payload(protocols::stream_index(stream), unit.size());
    (void)flush();
    return ChannelStatus::ok;
  }
  return send_unit(unit);
}

ChannelStatus MessageChannel::send_unit(std::span<const std::uint8_t> unit) {
  const LinkStatus s = link_.send(Frame{0, 0, unit});
  last_link_status_ = s;
  if (is_back_pressure(s)) {
    return ChannelStatus::would_block;
  }
  if (s != LinkStatus::ok) {
    ++counters_.link_errors;
    return ChannelStatus::link_error;
  }
  return ChannelStatus::ok;
}

ChannelStatus MessageChannel::send_can(const protocols::Message& m) {
  CanState& c = *can_;
  const std::size_t stream = protocols::stream_index(m.stream());
  if (const auto* block = std::get_if<protocols::SampleBlock>(&m.body)) {
    // Sample frames: queued as ready frames, each with its own sequence (CAN FD) or position.
    const std::size_t per_frame =
        c.fd ? protocols::kCanFdSamplesPerFrame : protocols::kCompactSamplesPerFrame;
    const std::size_t frames = (block->count + per_frame - 1) / per_frame;
    if (block->count == 0 || (!c.fd && block->first_sample_index % 2 != 0)) {
      ++counters_.encode_errors;  // classic frames start at even sample indices
      return ChannelStatus::encode_error;
    }
    if (c.count + frames > c.items.size()) {
      ++counters_.queue_full;
      return ChannelStatus::would_block;
    }
    for (std::size_t first = 0; first < block->count; first += per_frame) {
      const std::size_t n = std::min<std::size_t>(per_frame, block->count - first);
      CanState::Item* item = c.push();
      item->isotp = false;
      protocols::EncodeStatus e = protocols::EncodeStatus::kOk;
      if (c.fd) {
        c.chunk.scan_id = block->scan_id;
        c.chunk.first_sample_index = block->first_sample_index + static_cast<std::uint32_t>(first);
        c.chunk.count = static_cast<std::uint16_t>(n);
        std::copy_n(block->samples.begin() + static_cast<std::ptrdiff_t>(first), n,
                    c.chunk.samples.begin());
        e = protocols::encode_canfd_sample_frame(
            c.chunk, static_cast<std::uint8_t>(next_sequence_[stream]++), item->frame);
      } else {
        unsigned clamped = 0;
        e = protocols::encode_compact_sample_frame(
            c.tx_context, block->first_sample_index + static_cast<std::uint32_t>(first),
            std::span<const protocols::SampleCode>(block->samples.data() + first, n), item->frame,
            &clamped);
        counters_.clamped_fields += clamped;
      }
      if (e != protocols::EncodeStatus::kOk) {
        --c.count;  // take the slot back
        ++counters_.encode_errors;
        return ChannelStatus::encode_error;
      }
    }
    (void)flush();
    return ChannelStatus::ok;
  }

  // Everything else: an envelope over ISO-TP on the stream's identifiers.
  ChannelStatus why = ChannelStatus::ok;
  CanState::Payload* p = c.next_payload(m.stream(), counters_, why);
  if (p == nullptr) return why;
  std::size_t written = 0;
  if (protocols::encode_envelope(m, p->bytes, written) != protocols::EncodeStatus::kOk) {
    ++counters_.encode_errors;
    return ChannelStatus::encode_error;
  }
  c.queue_payload(stream, written);
  ++next_sequence_[stream];
  if (const auto* header = std::get_if<protocols::ScanHeader>(&m.body)) {
    c.tx_context = protocols::CompactScanContext::from(*header);
  }
  (void)flush();
  return ChannelStatus::ok;
}

std::optional<ChannelStatus> MessageChannel::next_usb_message(protocols::Message& out) {
  for (;;) {
    for (;;) {
      const protocols::DecodeStatus d = usb_->poll(out);
      if (d == protocols::DecodeStatus::kIncomplete) break;
      counters_.decode.count(d);
      if (d == protocols::DecodeStatus::kOk) return accept(out);
    }
    if (usb_rest_at_ == usb_rest_end_) return std::nullopt;
    const std::size_t taken = usb_->push(std::span<const std::uint8_t>(rx_buffer_)
                                             .subspan(usb_rest_at_, usb_rest_end_ - usb_rest_at_));
    if (taken == 0) return std::nullopt;  // the deframer is full: poll() first, next time
    usb_rest_at_ += taken;
  }
}

void MessageChannel::expire_receptions() {
  CanState& c = *can_;
  const auto now = std::chrono::steady_clock::now();
  for (std::size_t i = 0; i < c.receivers.size(); ++i) {
    protocols::IsoTpReceiver* rx = c.receivers[i].get();
    if (rx != nullptr && rx->receiving() && now - c.rx_frame_time[i] > kIsoTpConsecutiveTimeout) {
      rx->reset();
      counters_.decode.count(protocols::DecodeStatus::kBadSequence);
    }
  }
}

bool MessageChannel::flush() {
  if (!can_) return true;
  CanState& c = *can_;
  const auto now = std::chrono::steady_clock::now();
  auto send_frame = [&](const CanFrame& f) {
    const LinkStatus s = link_.send(to_link_frame(f));
    last_link_status_ = s;
    if (is_back_pressure(s)) return false;
    if (s != LinkStatus::ok) ++counters_.link_errors;
    return true;  // sent, or lost to an error that was counted
  };
  while (!c.pending_fc.empty()) {
    if (!send_frame(c.pending_fc.front())) return false;
    c.pending_fc.erase(c.pending_fc.begin());
  }
  if (c.pending_frame) {
    if (!send_frame(*c.pending_frame)) return false;
    c.pending_frame.reset();
    // A consecutive frame that waited out back-pressure keeps the receiver's STmin to the next.
    const protocols::IsoTpSender& sender = *c.senders[c.front().stream];
    if (sender.separation_time_us() > 0 && sender.busy()) {
      c.next_cf_time =
          std::chrono::steady_clock::now() + std::chrono::microseconds(sender.separation_time_us());
      return false;
    }
  }
  while (c.count > 0) {
    CanState::Item& item = c.front();
    if (!item.isotp) {
      if (!send_frame(item.frame)) return false;
      c.pop();
      continue;
    }
    protocols::IsoTpSender& sender = *c.senders[item.stream];
    if (!c.transfer_active) {
      const CanState::Payload& p = c.payloads[item.payload];
      if (sender.start(std::span<const std::uint8_t>(p.bytes.data(), p.size)) !=
          protocols::EncodeStatus::kOk) {
        ++counters_.encode_errors;
        c.pop();
        c.payload_head = (c.payload_head + 1) % c.payloads.size();
        --c.payloads_used;
        continue;
      }
      c.transfer_active = true;
      c.waiting_fc = false;
    }
    if (c.waiting_fc) {
      if (now < c.fc_deadline) return false;
      sender.abort();  // next() answers kAborted, counted below
    }
    if (now < c.next_cf_time) return false;
    bool finished = false;
    while (!finished) {
      CanFrame f;
      const protocols::IsoTpTxStep step = sender.next(f);
      if (step == protocols::IsoTpTxStep::kFrame) {
        if (!send_frame(f)) {
          c.pending_frame = f;
          return false;
        }
        if (sender.separation_time_us() > 0 && sender.busy()) {
          c.next_cf_time = std::chrono::steady_clock::now() +
                           std::chrono::microseconds(sender.separation_time_us());
          return false;
        }
      } else if (step == protocols::IsoTpTxStep::kWaitFlowControl) {
        const auto ids =
            protocols::isotp_ids({static_cast<protocols::Node>(item.stream / protocols::kKindCount),
                                  static_cast<MessageKind>(item.stream % protocols::kKindCount)});
        c.fc_id = ids ? ids->flow_control : 0;
        c.waiting_fc = true;
        c.fc_deadline = std::chrono::steady_clock::now() + kIsoTpFlowControlTimeout;
        return false;
      } else {
        if (step == protocols::IsoTpTxStep::kAborted) ++counters_.isotp_aborted;
        finished = true;
      }
    }
    c.transfer_active = false;
    c.waiting_fc = false;
    c.pop();
    c.payload_head = (c.payload_head + 1) % c.payloads.size();
    --c.payloads_used;
  }
  return true;
}

ChannelStatus MessageChannel::send_blocking(const protocols::MessageBody& body,
                                            std::chrono::nanoseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    const ChannelStatus s = send(body);
    if (s != ChannelStatus::would_block) {
      return s;
    }
    if (std::chrono::steady_clock::now() >= deadline) {
      return ChannelStatus::timed_out;
    }
    ++counters_.send_retries;
    if (can_) {
      // Let flow control in while the queue is full.
      protocols::Message ignored;
      (void)receive(ignored);
    }
    std::this_thread::sleep_for(kBackPressureWait);
  }
}

ChannelStatus MessageChannel::accept(protocols::Message& out) {
  if (out.source == self_) {
    ++counters_.wrong_source;
    return ChannelStatus::wrong_source;
  }
  const std::size_t stream = protocols::stream_index(out.stream());
  // Classic CAN's compact frames are counted by their frame number (receive_can).
  const bool positional =
      framing_ == Framing::can_classic && protocols::kind_of(out.body) == MessageKind::kSampleBlock;
  // A stale count is not accepted (ICD §10); a sender that started its count over is taken
  // from its second message on (SequenceTracker).
  if (!positional && trackers_[stream].observe(out.sequence) == protocols::SequenceEvent::kStale) {
    counters_.decode.count(protocols::DecodeStatus::kBadSequence);  // refused: in rx_bad
    return ChannelStatus::stale;
  }
  ++counters_.received[static_cast<std::size_t>(protocols::kind_of(out.body))];
  return ChannelStatus::ok;
}

ChannelStatus MessageChannel::receive(protocols::Message& out) {
  if (can_) {
    (void)flush();
    expire_receptions();
  }
  if (usb_) {
    // Messages in the bytes already taken off the link come first.
    if (const auto m = next_usb_message(out)) return *m;
  }
  ReceivedFrame frame;
  const LinkStatus s = link_.receive(rx_buffer_, frame);
  last_link_status_ = s;
  if (s == LinkStatus::would_block) {
    return ChannelStatus::would_block;
  }
  if (s == LinkStatus::oversized) {
    counters_.decode.count(protocols::DecodeStatus::kOversized);
    return ChannelStatus::decode_error;
  }
  if (is_link_failure(s) || s != LinkStatus::ok) {
    ++counters_.link_errors;
    return ChannelStatus::link_error;
  }
  last_rx_time_ns_ = frame.rx_time_ns;
  const std::span<const std::uint8_t> bytes(rx_buffer_.data(), frame.size);
  if (can_) {
    return receive_can(frame, out);
  }
  if (usb_) {
    // A piece of the byte stream: it may hold several frames, part of one, or junk.
    usb_rest_at_ = 0;
    usb_rest_end_ = bytes.size();
    if (const auto m = next_usb_message(out)) return *m;
    return ChannelStatus::would_block;
  }
  // An empty datagram is bad input like any other (the decoder's kNoData means "nothing yet").
  const protocols::DecodeStatus d =
      bytes.empty() ? protocols::DecodeStatus::kTruncated : protocols::decode_datagram(bytes, out);
  counters_.decode.count(d);
  if (d != protocols::DecodeStatus::kOk) {
    return ChannelStatus::decode_error;
  }
  return accept(out);
}

ChannelStatus MessageChannel::receive_can(const ReceivedFrame& received, protocols::Message& out) {
  CanState& c = *can_;
  if ((received.flags & kFrameErrorReport) != 0) {
    ++counters_.link_errors;
    return ChannelStatus::would_block;
  }
  const CanFrame f =
      from_link_frame(received, std::span<const std::uint8_t>(rx_buffer_.data(), received.size));
  // Flow control for our transfer under way.
  if (c.transfer_active && c.waiting_fc && f.id == c.fc_id) {
    protocols::IsoTpSender& sender = *c.senders[c.front().stream];
    const protocols::DecodeStatus d = sender.on_flow_control(f);
    if (d == protocols::DecodeStatus::kOk) {
      c.waiting_fc = false;
    } else if (d == protocols::DecodeStatus::kIncomplete) {
      // FC(WAIT): N_Bs starts again (ISO 15765-2), up to the sender's limit of WAITs in a row.
      c.fc_deadline = std::chrono::steady_clock::now() + kIsoTpFlowControlTimeout;
    } else {
      counters_.decode.count(d);
      // Refused (FC(OVFLW), an unknown flow status, one WAIT too many): the transfer ends now,
      // in the flush below, not at the deadline (the messages behind it would wait for nothing).
      if (!sender.busy()) c.waiting_fc = false;
    }
    (void)flush();
    return ChannelStatus::would_block;
  }
  // Sample frames.
  if (c.fd && f.id == protocols::kSampleFrameId) {
    const protocols::DecodeStatus d = protocols::decode_canfd_sample_frame(f, out);
    counters_.decode.count(d);
    return d == protocols::DecodeStatus::kOk ? accept(out) : ChannelStatus::decode_error;
  }
  if (!c.fd && (f.id & protocols::kSampleFrameIdMask) == protocols::kSampleFrameId) {
    if (!c.rx_decoder.scan_started()) {
      counters_.decode.count(protocols::DecodeStatus::kUnexpectedFrame);
      return ChannelStatus::decode_error;
    }
    const protocols::DecodeStatus d = c.rx_decoder.decode(f, out);
    counters_.decode.count(d);
    if (d != protocols::DecodeStatus::kOk) {
      return ChannelStatus::decode_error;
    }
    // The frame number (frame f holds samples 2f, 2f + 1) in the scan's count of frames.
    const auto& block = std::get<protocols::SampleBlock>(out.body);
    (void)trackers_[protocols::stream_index(out.stream())].observe(block.first_sample_index / 2);
    return accept(out);
  }
  // ISO-TP data frames of the peer's streams.
  const auto stream = protocols::stream_of_isotp_id(f.id);
  if (!stream || stream->source == self_) {
    // Our own data identifiers, or flow control for a transfer no longer under way.
    const bool stale_fc = protocols::stream_of_isotp_id(f.id - 1).has_value();
    counters_.decode.count(stale_fc ? protocols::DecodeStatus::kUnexpectedFrame
                                    : protocols::DecodeStatus::kUnknownKind);
    return ChannelStatus::decode_error;
  }
  const std::size_t rx_stream = protocols::stream_index(*stream);
  protocols::IsoTpReceiver& rx = *c.receivers[rx_stream];
  CanFrame fc;
  bool send_fc = false;
  const std::uint64_t dropped_before = rx.dropped();
  const protocols::DecodeStatus d = rx.on_frame(f, fc, send_fc);
  c.rx_frame_time[rx_stream] = std::chrono::steady_clock::now();
  if (rx.dropped() != dropped_before &&
      (d == protocols::DecodeStatus::kOk || d == protocols::DecodeStatus::kIncomplete)) {
    // A new single or first frame cut a transfer under way short: that message is lost (a
    // rejected consecutive frame drops its transfer too, and is counted as itself below).
    counters_.decode.count(protocols::DecodeStatus::kBadSequence);
  }
  if (send_fc) {
    const LinkStatus s = link_.send(to_link_frame(fc));
    if (is_back_pressure(s)) {
      // A receiver's newer flow control replaces its older one still waiting.
      const auto same = std::find_if(c.pending_fc.begin(), c.pending_fc.end(),
                                     [&](const CanFrame& p) { return p.id == fc.id; });
      if (same != c.pending_fc.end()) {
        *same = fc;
      } else {
        c.pending_fc.push_back(fc);
      }
    } else if (s != LinkStatus::ok) {
      ++counters_.link_errors;
    }
  }
  if (d == protocols::DecodeStatus::kIncomplete) {
    return ChannelStatus::would_block;
  }
  if (d != protocols::DecodeStatus::kOk) {
    counters_.decode.count(d);
    return ChannelStatus::decode_error;
  }
  const protocols::DecodeStatus e = protocols::decode_envelope(rx.payload(), out);
  counters_.decode.count(e);
  if (e != protocols::DecodeStatus::kOk) {
    return ChannelStatus::decode_error;
  }
  if (protocols::stream_index(out.stream()) != protocols::stream_index(*stream)) {
    counters_.decode.count(protocols::DecodeStatus::kBadField);  // envelope on the wrong id
    return ChannelStatus::decode_error;
  }
  const ChannelStatus accepted = accept(out);
  const auto* header = std::get_if<protocols::ScanHeader>(&out.body);
  if (accepted == ChannelStatus::ok && header != nullptr && !c.fd &&
      !(c.rx_decoder.scan_started() && c.rx_decoder.scan_id() == header->scan_id)) {
    // A new scan (a header sent again changes nothing): its compact frames are numbered from 0,
    // and the scan before is over, its frames after the last one received lost.
    protocols::SequenceTracker& frames =
        trackers_[protocols::stream_index({out.source, MessageKind::kSampleBlock})];
    if (c.rx_decoder.scan_started()) frames.count_lost(c.rx_decoder.frames_after_highest());
    frames.restart(0);
    c.rx_decoder.start_scan(protocols::CompactScanContext::from(*header));
  }
  return accepted;
}

ChannelStatus MessageChannel::receive_blocking(protocols::Message& out,
                                               std::chrono::nanoseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  for (;;) {
    const ChannelStatus s = receive(out);
    if (s != ChannelStatus::would_block) {
      return s;
    }
    const auto now = std::chrono::steady_clock::now();
    if (now >= deadline) {
      return ChannelStatus::timed_out;
    }
    // While our own frames wait (flow control, separation time), poll rather than sleep long.
    const auto wait = can_ && !can_->empty()
                          ? std::chrono::nanoseconds(std::chrono::microseconds(200))
                          : deadline - now;
    (void)link_.wait_readable(std::min<std::chrono::nanoseconds>(wait, deadline - now));
  }
}

protocols::SequenceCounts MessageChannel::total_counts() const {
  protocols::SequenceCounts sum;
  for (const protocols::SequenceTracker& t : trackers_) {
    sum.received += t.counts().received;
    sum.lost += t.counts().lost;
    sum.duplicated += t.counts().duplicated;
    sum.reordered += t.counts().reordered;
    sum.stale += t.counts().stale;
  }
  return sum;
}

}  // namespace lidar_hil::drivers
