#pragma once
// Messages over a link: the one place where the protocol's per-link framing (protocols/) meets a
// transport (drivers/). Both the emulator's bridge and the flight software's target speak
// through a MessageChannel, so they share one implementation of framing, sequence numbering and
// loss accounting.
//
//   send(body)    ──▶ next sequence count of the stream ──▶ link framing ──▶ Link::send
//   receive(msg)  ◀── per-stream SequenceTracker ◀── decode ◀── Link::receive
//
// Framings (docs/protocol.md):
//   ccsds_datagram  one CCSDS Space Packet per frame (UDP; the in-process loopback by default)
//   usb_bulk        LHIL-framed envelopes, one frame per send; received as a byte stream
//                   (a piece may hold several frames, part of one, or junk), resynchronising
//   can_fd          sample blocks as dense 64-byte sample frames (7 samples each); every other
//                   message as an envelope over ISO-TP (TX_DL 64) on its stream's identifiers
//   can_classic     sample blocks as compact 2-sample frames; the rest over ISO-TP (TX_DL 8)
// On CAN the channel keeps the order of messages: while an ISO-TP transfer waits for the
// receiver's flow control, later messages wait in a bounded queue behind it (a sample frame
// never overtakes the ScanHeader it belongs to). A transfer whose flow control does not come
// within kIsoTpFlowControlTimeout (ISO 15765-2's N_Bs; each FC(WAIT) starts it again) is aborted
// and counted; one the receiver refuses (FC(OVFLW), a bad flow status, a WAIT too many) at once.
// Our receivers' flow control goes out before anything else and waits out back-pressure; a
// reception cut short (a new first or single frame, or no consecutive frame within
// kIsoTpConsecutiveTimeout, N_Cr) is counted as kBadSequence.
// Every frame that fails to decode is counted by status, never thrown.
//
// Not thread-safe: one thread sends and receives on a channel (the link below may be shared
// with the other end's thread, as a loopback is).

#include <array>
#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <span>
#include <string_view>
#include <vector>

#include "drivers/link/link.hpp"
#include "protocols/body_codec.hpp"
#include "protocols/messages.hpp"
#include "protocols/sequence.hpp"
#include "protocols/status.hpp"
#include "protocols/usb_framing.hpp"

namespace lidar_hil::drivers {

enum class Framing : std::uint8_t { ccsds_datagram, usb_bulk, can_fd, can_classic };

[[nodiscard]] std::string_view to_string(Framing framing);
// Bits of the sequence counter a framing carries for a kind (CAN FD sample frames carry 8 bits,
// ISO-TP envelopes 16; on classic CAN the sample frames carry a position, not a sequence, and
// their losses show as holes in the scan).
[[nodiscard]] unsigned sequence_bits(Framing framing, protocols::MessageKind kind);

inline constexpr std::chrono::milliseconds kIsoTpFlowControlTimeout{1000};
// ISO 15765-2's N_Cr: a reception whose next consecutive frame does not come within it is
// given up and counted (kBadSequence), as one interrupted by a new first or single frame is.
inline constexpr std::chrono::milliseconds kIsoTpConsecutiveTimeout{1000};

// Nanoseconds of CLOCK_REALTIME (std::chrono::system_clock), the clock Heartbeats are stamped
// with (docs/protocol.md, "Heartbeat"): the one two machines keep in step (NTP, PTP), so the
// offset a peer measures against it is the two clocks' disagreement.
[[nodiscard]] std::uint64_t realtime_ns();

// The unit one message takes on `framing` (a datagram, a USB frame, or on CAN the envelope an
// ISO-TP transfer carries; CAN FD sample frames are not units), written to `out`.
[[nodiscard]] protocols::EncodeStatus encode_unit(Framing framing, const protocols::Message& m,
                                                  std::span<std::uint8_t> out,
                                                  std::size_t& written);

// Adds samples [first, first + samples.size()) of the scan `header` announced to `crc` as
// `framing` carries them (ScanEnd's CRC covers the samples "as the link carried them", ICD §4):
// the codes themselves, except on classic CAN, whose compact frames carry less
// (protocols::compact_as_carried).
void add_carried_samples(protocols::ScanCrc& crc, Framing framing,
                         const protocols::ScanHeader& header, std::uint32_t first,
                         std::span<const protocols::SampleCode> samples);

enum class ChannelStatus : std::uint8_t {
  ok,
  would_block,   // nothing received yet / the link cannot take the frame now (retry)
  decode_error,  // a frame arrived and was rejected (counted in decode counters)
  encode_error,  // the message cannot be framed for this link (e.g. too many samples)
  wrong_source,  // a well-formed message claiming to come from our own side
  stale,         // a count further behind than the sequence window (ICD §10): not accepted
                 // (`out` holds it, decoded), counted in the stream's SequenceCounts::stale and
                 // as a kBadSequence rejection
  link_error,    // the link reported closed, peer_closed or io_error: see last_link_status()
  timed_out,     // a blocking call ran out of time
};
[[nodiscard]] std::string_view to_string(ChannelStatus status);

struct ChannelCounters {
  std::array<std::uint64_t, protocols::kKindCount> sent{};      // by kind
  std::array<std::uint64_t, protocols::kKindCount> received{};  // by kind, decoded and accepted
  std::uint64_t send_retries = 0;  // back-pressure waits in send_blocking()
  std::uint64_t encode_errors = 0;
  std::uint64_t link_errors = 0;
  std::uint64_t wrong_source = 0;
  std::uint64_t queue_full = 0;      // CAN: the order-keeping queue was full
  std::uint64_t isotp_aborted = 0;   // CAN: transfers given up (no or refused flow control)
  std::uint64_t clamped_fields = 0;  // classic CAN: compact sample fields that saturated
  protocols::DecodeCounters decode;
};

class MessageChannel {
 public:
  // `self` is the node this end speaks for; messages from it are refused on receive.
  MessageChannel(Link& link, Framing framing, protocols::Node self);
  ~MessageChannel();
  MessageChannel(const MessageChannel&) = delete;
  MessageChannel& operator=(const MessageChannel&) = delete;

  // Frames and sends one message on its stream (sequence numbers are the channel's).
  [[nodiscard]] ChannelStatus send(const protocols::MessageBody& body);
  // As send(), but waits out back-pressure (would_block / queue_full) up to `timeout`.
  [[nodiscard]] ChannelStatus send_blocking(const protocols::MessageBody& body,
                                            std::chrono::nanoseconds timeout);
  // CAN: moves queued frames onto the link (send and receive do this too). True when nothing
  // is left waiting.
  bool flush();

  // For conformance checks (hil_bridge/conformance.hpp), which send out of order, repeated and
  // damaged input on purpose:
  // The count the next message of `stream` takes (send() then goes on from it).
  [[nodiscard]] std::uint32_t next_sequence(protocols::StreamId stream) const;
  void set_next_sequence(protocols::StreamId stream, std::uint32_t count);
  // Sends `unit` as given in the place of one framed message of `stream` (taking no count): a
  // datagram (ccsds_datagram), a bulk message (usb_bulk), or an ISO-TP payload on the stream's
  // identifiers, queued in order with everything else (CAN: `unit` is an envelope's place, at
  // most protocols::kIsoTpMaxPayload bytes). encode_error when CAN has no identifiers for the
  // stream or the unit is empty or too long; otherwise as send().
  [[nodiscard]] ChannelStatus send_raw(protocols::StreamId stream,
                                       std::span<const std::uint8_t> unit);
  // Takes at most one frame off the link and decodes it.
  [[nodiscard]] ChannelStatus receive(protocols::Message& out);
  // Waits for a frame up to `timeout`, then receive(); would_block becomes timed_out.
  [[nodiscard]] ChannelStatus receive_blocking(protocols::Message& out,
                                               std::chrono::nanoseconds timeout);

  [[nodiscard]] const ChannelCounters& counters() const { return counters_; }
  [[nodiscard]] const protocols::SequenceCounts& stream_counts(protocols::StreamId s) const {
    return trackers_[protocols::stream_index(s)].counts();
  }
  // The unwrapped sequence count of the newest message seen on a stream (valid when its counts
  // show at least one received). Classic CAN's sample stream counts compact frames, by their
  // number in the scan (SequenceTracker::restart at each scan); a restarted sender's count
  // jumps on by the modulus less its age.
  [[nodiscard]] std::uint64_t stream_highest(protocols::StreamId s) const {
    return trackers_[protocols::stream_index(s)].highest();
  }
  // Sums of the per-stream counts over every stream received.
  [[nodiscard]] protocols::SequenceCounts total_counts() const;
  // Puts this channel's receive counters on `status` (ICD "Status": every Status carries the
  // sender's rx_bad and rx_lost), saturating at the fields' 32 bits.
  void stamp_receive_counters(protocols::Status& status) const;
  [[nodiscard]] LinkStatus last_link_status() const { return last_link_status_; }
  [[nodiscard]] Framing framing() const { return framing_; }
  [[nodiscard]] Link& link() { return link_; }
  // The receive timestamp of the last frame received [ns, CLOCK_REALTIME].
  [[nodiscard]] std::int64_t last_rx_time_ns() const { return last_rx_time_ns_; }

 private:
  struct CanState;
  [[nodiscard]] ChannelStatus send_can(const protocols::Message& m);
  // Datagram and USB framings: one unit, one frame.
  [[nodiscard]] ChannelStatus send_unit(std::span<const std::uint8_t> unit);
  [[nodiscard]] ChannelStatus receive_can(const ReceivedFrame& frame, protocols::Message& out);
  // USB: the next message in the bytes taken off the link so far (in the deframer, or received
  // and not yet pushed into it), or nullopt when they hold none yet.
  [[nodiscard]] std::optional<ChannelStatus> next_usb_message(protocols::Message& out);
  // CAN: gives up the receptions whose next frame is later than kIsoTpConsecutiveTimeout.
  void expire_receptions();
  [[nodiscard]] ChannelStatus accept(protocols::Message& out);

  Link& link_;
  Framing framing_;
  protocols::Node self_;
  std::array<std::uint32_t, protocols::kStreamCount> next_sequence_{};
  std::vector<protocols::SequenceTracker> trackers_;
  std::vector<std::uint8_t> tx_buffer_;
  std::vector<std::uint8_t> rx_buffer_;
  ChannelCounters counters_{};
  LinkStatus last_link_status_ = LinkStatus::ok;
  std::int64_t last_rx_time_ns_ = 0;
  std::unique_ptr<protocols::UsbDeframer> usb_;
  // USB: the last piece of the stream received, rx_buffer_[0, usb_rest_end_), pushed into the
  // deframer up to usb_rest_at_ (the link is read again once it is all pushed, or once the
  // deframer takes no more).
  std::size_t usb_rest_at_ = 0;
  std::size_t usb_rest_end_ = 0;
  std::unique_ptr<CanState> can_;
};

}  // namespace lidar_hil::drivers
