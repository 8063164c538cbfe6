#pragma once
// Replay of a recorded session against a target: a regression check for flight software.
//
// A recording (`lidar-hil-land --record`, or any pcap or pcapng of the UDP or CAN traffic, or a
// candump log) holds both sides of a session. read_recording() turns its frames back into messages with
// the framing the frames show (datagrams: CCSDS; CAN: ISO-TP envelopes and sample frames, CAN FD
// or classic), each side's with the other side's decoder, so the sender of every message is known
// (a datagram from its CCSDS header; a CAN frame from its identifier, docs/protocol.md "CAN").
// On CAN, runs of sample frames are joined back into SampleBlocks of up to kMaxSamplesPerBlock
// samples wherever the channel splits such a block into the same frames (each frame but the last
// full), so that replaying them puts the recorded frames on the bus.
//
// replay_session() then plays the emulator's side of it, message for message, to a target at the
// other end of a link, and compares what the target answers with what the recorded one did:
//   - in order, before sending each emulator message it waits (up to reply_timeout_s) until the
//     target has sent as many messages as the recorded one had by then, so the target sees its
//     inputs in the recorded order relative to its own outputs, as in the recorded session;
//   - every target message is compared field by field with the recorded one in the same place,
//     except the ones whose content or number is the wall clock's, not the flight software's:
//     Heartbeat echoes (their times; the emulator's handshake may also have sent more of them
//     before the recorded target was up) and Status clock unsynced (0x0301) and peer silent
//     (0x0302); those are counted, not compared;
//   - with keep_timing, the emulator's messages also keep their recorded spacing (a real-time
//     session); otherwise they go as fast as the target's answers allow (a lockstep session).
// The emulator's messages are sent as recorded, retransmissions and all (new sequence counts:
// the channel's own, from 0, as the recorded session's were).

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
  std::uint64_t frames = 0;
  std::uint64_t flow_control_frames = 0;  // CAN: ISO-TP flow control (not messages)
  std::uint64_t undecodable_frames = 0;   // frames neither side's decoder took
  std::uint64_t other_records = 0;        // pcap records that are no UDP datagram (ARP, TCP, ...)
  [[nodiscard]] std::uint64_t count(protocols::Node source) const;
};

// The messages in `frames` as `framing` carries them. CAN frames outside the identifier plan, and
// datagrams neither side's decoder accepts, are counted in undecodable_frames. Throws
// std::invalid_argument for a framing without a capture format (usb_bulk).
[[nodiscard]] Recording decode_recording(const std::vector<drivers::CapturedFrame>& frames,
                                         drivers::Framing framing);

// Reads FILE.pcap or .pcapng (UDP: ours, or tcpdump's or dumpcap's of an interface,
// drivers::read_pcap; CAN:
// LINKTYPE_CAN_SOCKETCAN) or FILE.log (a candump log), the framing from the frames (CAN FD when
// any frame is one), and decodes it.
// Throws std::runtime_error naming the file for an unreadable one or one without a message.
[[nodiscard]] Recording read_recording(const std::string& path);

struct ReplayOptions {
  double reply_timeout_s = 5.0;  // [s] the longest wait for the target's next message
  bool keep_timing = false;      // send the emulator's messages with their recorded spacing
  std::size_t differences_kept = 10;
};

struct ReplayDifference {
  std::size_t index = 0;  // among the compared target messages, from 0
  std::string recorded;   // describe() of each; "(none)" where one side has no message there
  std::string replayed;
};

struct ReplayReport {
  std::uint64_t sent = 0;             // emulator messages sent
  std::uint64_t expected = 0;         // recorded target messages to compare
  std::uint64_t compared = 0;         // target messages received and compared
  std::uint64_t differing = 0;        // of those, not equal to the recorded one (or extra)
  std::uint64_t heartbeats_recorded = 0;
  std::uint64_t heartbeats_replayed = 0;
  std::uint64_t timing_status_recorded = 0;  // Status 0x0301, 0x0302: not compared
  std::uint64_t timing_status_replayed = 0;
  std::vector<ReplayDifference> differences;  // the first differences_kept
  std::string error;  // the target stopped answering, or the link failed; empty otherwise
  // Every recorded target message came back, equal, and nothing else.
  [[nodiscard]] bool identical() const {
    return error.empty() && differing == 0 && compared == expected;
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
// undecodable_frames, other_records}, then identical, sent, expected, compared, differing,
// heartbeats_recorded, heartbeats_replayed, timing_status_recorded, timing_status_replayed,
// differences [{index, recorded, replayed}] and error.
[[nodiscard]] nlohmann::json to_json(const std::string& path, const Recording& recording,
                                     const ReplayReport& report);

// One line of a message for a person: its kind and fields ("ThrustCommand t=12.300000000 s
// a=(1,2,3) um/s2 on").
[[nodiscard]] std::string describe(const protocols::MessageBody& body);

}  // namespace lidar_hil::bridge
