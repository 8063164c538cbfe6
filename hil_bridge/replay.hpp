#pragma once
// Replay of a recorded session against a target: a regression check for flight software.
//
// A recording (`lidar-hil-land --record`, or any pcap or pcapng of the UDP, CAN or USB traffic,
// or a candump log) holds both sides of a session. read_recording() turns its frames back into
// messages with the framing the frames show (datagrams: CCSDS; CAN: ISO-TP envelopes and sample
// frames, CAN FD or classic), each side's with the other side's decoder, so the sender of every
// message is known (a datagram from its CCSDS header; a CAN frame from its identifier,
// docs/protocol.md "CAN"; a USB transfer from its direction, IN to the host being the emulator's,
// the lidar being the device). On USB each direction is a byte stream of frames (docs/protocol.md
// §7): a transfer may carry several frames or part of one. A usbmon capture of a whole bus holds
// other devices' bulk transfers too, which no framing tells apart: each device's transfers are
// decoded on their own, and the session is the device (bus, address) whose transfers carry the
// most messages; the other devices' transfers are counted as other records. On CAN, runs of sample
// frames are joined back into SampleBlocks of up to kMaxSamplesPerBlock samples wherever the
// channel splits such a block into the same frames (each frame but the last full), so that
// replaying them puts the recorded frames on the bus.
//
// replay_session() then plays the emulator's side of it, message for message, to a target at the
// other end of a link, and compares what the target answers with what the recorded one did:
//   - lockstep: before sending each emulator message it waits until every target message the
//     recorded session had by then has come back (up to reply_timeout_s while the target says
//     nothing, settle_s once it has answered something since the emulator's last message), so
//     the target sees its inputs in the recorded order relative to its own outputs;
//   - each target message is paired with a recorded one not yet answered: an equal one (in any
//     order within what is outstanding), else its counterpart (the same kind and key: a
//     ThrustCommand's time, a SiteReport's or ScanRequest's scan, a Status's code), which it then
//     differs from ("changed"); with neither it is "extra". A recorded message still unanswered
//     when the wait ends is "missing". So one message more or fewer is one difference, not a shift
//     of every later one;
//   - Heartbeat echoes (their times; the emulator's handshake may also have sent more of them
//     before the recorded target was up) and Status clock unsynced (0x0301) and peer silent
//     (0x0302) are the wall clock's, not the flight software's: counted, not compared;
//   - with keep_timing, the emulator's messages also keep their recorded spacing (a real-time
//     session); otherwise they go as fast as the target's answers allow (a lockstep session).
// The replay stops (error) when the target says nothing for kSilentWaits waits in a row. The
// emulator's messages are sent as recorded, retransmissions and all (new sequence counts: the
// channel's own, from 0, as the recorded session's were).

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "drivers/channel/message_channel.hpp"
#include "drivers/recording/capture.hpp"
#include "protocols/messages.hpp"

namespace lidar_hil::bridge {

struct RecordedMessage {
  std::int64_t time_ns = 0;  // [ns] CLOCK_REALTIME of the frame that completed it
  protocols::Message message;
};

struct Recording {
  drivers::Framing framing = drivers::Framing::ccsds_datagram;
  std::vector<RecordedMessage> messages;  // both sides, in the order they were completed
  std::uint64_t frames = 0;  // the session's (USB: the transfers of the device replayed)
  std::uint64_t flow_control_frames = 0;  // CAN: ISO-TP flow control (not messages)
  // frames neither side's decoder took; USB: frames the deframer refused (bad length, CRC or
  // envelope) and messages of the other side in a direction
  std::uint64_t undecodable_frames = 0;
  // pcap records that are no frame of the link (ARP, TCP, ...; USB: control transfers, the
  // data-less halves of bulk ones, another device's bulk transfers)
  std::uint64_t other_records = 0;
  bool cut_short = false;  // the pcap ends inside its last record (a capture killed), left out
  [[nodiscard]] std::uint64_t count(protocols::Node source) const;
};

// The messages in `frames` as `framing` carries them (USB: a transfer IN to the host is the
// emulator's, the device's; only the device whose transfers carry the most messages, the others'
// transfers counted in other_records). CAN frames outside the identifier plan, datagrams their
// side's decoder does not accept and USB frames the deframer refuses are counted in
// undecodable_frames.
[[nodiscard]] Recording decode_recording(const std::vector<drivers::CapturedFrame>& frames,
                                         drivers::Framing framing);

// Reads FILE.pcap or .pcapng (UDP: ours, or tcpdump's or dumpcap's of an interface,
// drivers::read_pcap; CAN: LINKTYPE_CAN_SOCKETCAN; USB: usbmon's, ours or one on a host's
// usbmonN) or FILE.log (a candump log), the framing from the frames (CAN FD when any frame is
// one), and decodes it.
// Throws std::runtime_error naming the file for an unreadable one or one without a message.
[[nodiscard]] Recording read_recording(const std::string& path);

struct ReplayOptions {
  double reply_timeout_s = 5.0;  // [s] the longest wait for the target's next message
  // [s] the longest wait for the rest of the target's answers once it has sent one since the
  // emulator's last message (what is still outstanding then is missing)
  double settle_s = 1.0;
  bool keep_timing = false;  // send the emulator's messages with their recorded spacing
  std::size_t differences_kept = 10;
};

// The target's silent waits in a row (each reply_timeout_s) after which a replay stops.
constexpr int kSilentWaits = 3;

enum class DifferenceKind : std::uint8_t {
  kChanged,  // the replayed message differs from its recorded counterpart
  kMissing,  // a recorded message the replayed target did not send
  kExtra,    // a replayed message with no recorded counterpart
};
[[nodiscard]] const char* to_string(DifferenceKind k);

struct ReplayDifference {
  DifferenceKind kind = DifferenceKind::kChanged;
  // From 0, among the recorded target messages compared and among the replayed target's
  // messages compared; -1 where that side has no message (missing: replayed; extra: recorded).
  std::int64_t recorded_index = -1;
  std::int64_t replayed_index = -1;
  std::string recorded;  // describe() of each; "(none)" where that side has no message
  std::string replayed;
};

struct ReplayReport {
  std::uint64_t sent = 0;       // emulator messages sent
  std::uint64_t expected = 0;   // recorded target messages to compare
  std::uint64_t compared = 0;   // target messages received and compared
  std::uint64_t matched = 0;    // of those, equal to a recorded one
  std::uint64_t reordered = 0;  // of those, answered after a later one (no difference)
  std::uint64_t changed = 0;
  std::uint64_t missing = 0;
  std::uint64_t extra = 0;
  std::uint64_t heartbeats_recorded = 0;
  std::uint64_t heartbeats_replayed = 0;
  std::uint64_t timing_status_recorded = 0;  // Status 0x0301, 0x0302: not compared
  std::uint64_t timing_status_replayed = 0;
  std::vector<ReplayDifference> differences;  // the first differences_kept
  std::string error;  // the target stopped answering, or the link failed; empty otherwise
  [[nodiscard]] std::uint64_t differing() const { return changed + missing + extra; }
  // Every recorded target message came back, equal, and nothing else.
  [[nodiscard]] bool identical() const {
    return error.empty() && differing() == 0 && matched == expected;
  }
};

// Plays `recording`'s emulator side through `channel` (the emulator's end, the recording's
// framing) and compares the target's answers. Throws std::invalid_argument when the channel's
// framing is not the recording's.
[[nodiscard]] ReplayReport replay_session(const Recording& recording,
                                          drivers::MessageChannel& channel,
                                          const ReplayOptions& options = {});

// The recording's counts and the report as one JSON object (lidar-hil-replay --json): "recording"
// {path, framing, frames, messages, from_emulator, from_target, flow_control_frames,
// undecodable_frames, other_records, cut_short}, then identical, sent, expected, compared, matched,
// reordered, changed, missing, extra, differing, heartbeats_recorded, heartbeats_replayed,
// timing_status_recorded, timing_status_replayed, differences [{kind, recorded_index,
// replayed_index (null where none), recorded, replayed}] and error.
[[nodiscard]] nlohmann::json to_json(const std::string& path, const Recording& recording,
                                     const ReplayReport& report);

// One line of a message for a person: its kind and fields ("ThrustCommand t=12.300000000 s
// a=(1,2,3) um/s2 on").
[[nodiscard]] std::string describe(const protocols::MessageBody& body);

}  // namespace lidar_hil::bridge
