// Replay of recorded sessions (hil_bridge/replay.hpp). A recording must decode to the messages
// each side's channel took during the session, and a replay must find a target that answers as
// the recorded one did identical, and a differently configured one, or a silent one, not.

#include "hil_bridge/replay.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <unistd.h>
#include <vector>

#include <gtest/gtest.h>

#include "drivers/link/loopback_link.hpp"
#include "fsw_under_test/target/executive.hpp"
#include "fsw_under_test/target/target_loop.hpp"
#include "hil_bridge/landing.hpp"
#include "hil_bridge/simulator.hpp"
#include "protocols/status_codes.hpp"
#include "protocols/usb_framing.hpp"

namespace lidar_hil::bridge {
namespace {

using drivers::ChannelStatus;
using drivers::Framing;
using protocols::Message;
using protocols::Node;

std::filesystem::path temp_path(const std::string& name) {
  return std::filesystem::temp_directory_path() /
         ("lidar_hil_replay_" + std::to_string(::getpid()) + "_" + name);
}

// Moves frames both ways until `to` has received `n` messages (the CAN channels need both sides
// polled for ISO-TP's flow control).
std::vector<Message> pump(drivers::MessageChannel& from, drivers::MessageChannel& to,
                          std::size_t n) {
  std::vector<Message> got;
  Message m;
  for (int round = 0; round < 100000 && got.size() < n; ++round) {
    (void)from.flush();
    if (to.receive(m) == ChannelStatus::ok) got.push_back(m);
    if (from.receive(m) == ChannelStatus::ok) ADD_FAILURE() << "unexpected message back";
  }
  return got;
}

protocols::ScanHeader scan_header() {
  protocols::ScanHeader h;
  h.scan_id = 3;
  h.pulse_period_ns = 100'000;
  h.samples_per_line = 4;
  h.lines = 2;
  h.fov_theta_nrad = 174'532'925;
  h.fov_phi_nrad = 174'532'925;
  return h;
}

class ReplayFramings : public testing::TestWithParam<Framing> {};

// Every capture format the rig writes: both sides' messages come back out of the file, in the
// order the emulator's end sent and received them, each as the other side's channel decoded it
// (so classic CAN's compact samples come back as the target saw them), a block's sample frames
// joined into the block again.
TEST_P(ReplayFramings, ARecordingDecodesToTheMessagesEachSideTook) {
  const Framing framing = GetParam();
  const bool can = framing == Framing::can_fd || framing == Framing::can_classic;
  const std::filesystem::path path = temp_path(std::string(drivers::to_string(framing)) + ".pcap");
  const std::filesystem::path log_path =
      temp_path(std::string(drivers::to_string(framing)) + ".log");
  std::vector<Message> at_target;
  std::vector<Message> at_emulator;
  {
    drivers::LoopbackPair pair = drivers::make_loopback_pair(drivers::LoopbackConfig{});
    const bool usb = framing == Framing::usb_bulk;
    drivers::PcapWriter pcap(path.string(), can   ? drivers::kLinktypeCanSocketcan
                                            : usb ? drivers::kLinktypeUsbLinuxMmapped
                                                  : drivers::kLinktypeRaw);
    // CAN: a candump log as well, which must give the same messages.
    std::ofstream candump;
    if (can) candump.open(log_path);
    drivers::RecordingLink recorded(
        *pair.a, {&pcap, candump.is_open() ? &candump : nullptr, "vcan0", 50000, 50001, usb});
    drivers::MessageChannel emulator(recorded, framing, Node::kEmulator);
    drivers::MessageChannel target(*pair.b, framing, Node::kTarget);

    protocols::Heartbeat hb;
    hb.transmit_time_ns = 1'700'000'000'000'000'000ULL;
    hb.mode = 1;
    protocols::SampleBlock block;
    block.scan_id = 3;
    block.count = 8;
    for (std::uint16_t k = 0; k < 8; ++k) block.samples[k].range = 100'000U + k;
    protocols::ScanEnd end;
    end.scan_id = 3;
    end.sample_count = 8;
    protocols::NavState nav;
    nav.time_ns = 2'500'000'000ULL;
    for (const protocols::MessageBody& b :
         {protocols::MessageBody{hb}, protocols::MessageBody{scan_header()},
          protocols::MessageBody{block}, protocols::MessageBody{end},
          protocols::MessageBody{nav}}) {
      ASSERT_EQ(emulator.send(b), ChannelStatus::ok);
    }
    // Classic CAN: 4 compact sample frames (2 samples each); CAN FD: 2 (7 + 1); UDP and USB: 1.
    const std::size_t blocks = framing == Framing::can_classic ? 4
                               : framing == Framing::can_fd    ? 2
                                                               : 1;
    at_target = pump(emulator, target, 4 + blocks);
    ASSERT_EQ(at_target.size(), 4 + blocks);

    protocols::ScanRequest request;  // a multi-frame ISO-TP transfer on classic CAN
    request.scan_id = 4;
    request.samples_per_line = 100;
    request.lines = 100;
    protocols::ThrustCommand command;
    command.time_ns = nav.time_ns;
    command.acceleration_um_s2 = {1, -2, 3'700'000};
    command.engine_on = true;
    protocols::SiteReport site;
    site.scan_id = 3;
    site.site_mm = {250'000, 250'000, -1'424};
    site.safe = true;
    protocols::Status status;
    status.code = protocols::kStatusHazardFault;
    status.detail = 3;
    for (const protocols::MessageBody& b :
         {protocols::MessageBody{request}, protocols::MessageBody{command},
          protocols::MessageBody{site}, protocols::MessageBody{status}}) {
      ASSERT_EQ(target.send(b), ChannelStatus::ok);
    }
    at_emulator = pump(target, emulator, 4);
    ASSERT_EQ(at_emulator.size(), 4U);
    pcap.flush();
  }
  const Recording rec = read_recording(path.string());
  std::filesystem::remove(path);
  EXPECT_EQ(rec.framing, framing);
  EXPECT_EQ(rec.undecodable_frames, 0U);
  // The ScanHeader and ScanRequest envelopes take several frames on CAN, each with a flow
  // control frame back; they are not messages.
  EXPECT_EQ(rec.flow_control_frames > 0, can);
  // The messages as each side's channel took them, but the sample frames of one block joined
  // again (CAN), as the emulator sent them: one SampleBlock of 8.
  std::vector<Message> want;
  for (const auto* side : {&at_target, &at_emulator}) {
    for (const Message& m : *side) {
      const auto* b = std::get_if<protocols::SampleBlock>(&m.body);
      auto* last = want.empty() ? nullptr : std::get_if<protocols::SampleBlock>(&want.back().body);
      if (b != nullptr && last != nullptr) {
        std::copy_n(b->samples.begin(), b->count, last->samples.begin() + last->count);
        last->count = static_cast<std::uint16_t>(last->count + b->count);
      } else {
        want.push_back(m);
      }
    }
  }
  ASSERT_EQ(want.size(), 9U);
  ASSERT_EQ(rec.messages.size(), want.size());
  for (std::size_t i = 0; i < rec.messages.size(); ++i) {
    SCOPED_TRACE("message " + std::to_string(i));
    const Message& got = rec.messages[i].message;
    EXPECT_EQ(got.source, want[i].source);
    EXPECT_EQ(got.sequence, want[i].sequence);
    EXPECT_TRUE(got.body == want[i].body) << describe(got.body) << " / " << describe(want[i].body);
    EXPECT_GT(rec.messages[i].time_ns, 0);
  }
  if (can) {
    const Recording log = read_recording(log_path.string());
    std::filesystem::remove(log_path);
    EXPECT_EQ(log.framing, framing);
    ASSERT_EQ(log.messages.size(), rec.messages.size());
    for (std::size_t i = 0; i < log.messages.size(); ++i) {
      EXPECT_TRUE(log.messages[i].message.body == rec.messages[i].message.body) << i;
      // candump logs keep microseconds.
      EXPECT_LT(std::llabs(log.messages[i].time_ns - rec.messages[i].time_ns), 1000) << i;
    }
  }
}

INSTANTIATE_TEST_SUITE_P(CaptureFormats, ReplayFramings,
                         testing::Values(Framing::ccsds_datagram, Framing::can_fd,
                                         Framing::can_classic, Framing::usb_bulk),
                         [](const auto& p) { return std::string(drivers::to_string(p.param)); });

// A file that is no recording of the protocol is refused with its name.
TEST(Replay, AFileWithoutAnEmulatorMessageIsRefused) {
  const std::filesystem::path path = temp_path("empty.pcap");
  { drivers::PcapWriter pcap(path.string(), drivers::kLinktypeRaw); }
  try {
    (void)read_recording(path.string());
    ADD_FAILURE() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(path.string()), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("none an emulator message"), std::string::npos);
  }
  std::filesystem::remove(path);
}

// A usbmon capture of a whole bus, as a host's `tcpdump -i usbmon1` takes it: the lidar's
// transfers are the ICD's byte stream (several frames in one transfer, a frame split across two),
// and other devices' bulk transfers (a disk's, a second lidar-like device with fewer messages on
// another bus at the same address) are in it too. The replay takes the device whose transfers
// carry the most messages, decodes each direction as one stream (a transfer longer than the
// decoder's buffer too: three full SampleBlocks), and counts the rest as other records.
TEST(Replay, ABusCaptureDecodesTheDeviceWhoseTransfersCarryTheProtocol) {
  const auto frame = [](Node source, std::uint16_t sequence, const protocols::MessageBody& body) {
    std::vector<std::uint8_t> out(protocols::kUsbMaxFrameBytes);
    std::size_t n = 0;
    EXPECT_EQ(protocols::encode_usb_frame(protocols::Message{source, sequence, body}, out, n),
              protocols::EncodeStatus::kOk);
    out.resize(n);
    return out;
  };
  const auto cat = [](std::initializer_list<std::vector<std::uint8_t>> parts) {
    std::vector<std::uint8_t> all;
    for (const auto& p : parts) all.insert(all.end(), p.begin(), p.end());
    return all;
  };
  protocols::Heartbeat hb;
  hb.transmit_time_ns = 1'000'000'000;
  protocols::SampleBlock block;
  block.scan_id = 3;
  block.count = 8;
  for (std::uint16_t k = 0; k < 8; ++k) block.samples[k].range = 100'000U + k;
  protocols::ScanEnd end;
  end.scan_id = 3;
  end.sample_count = 8;
  protocols::ThrustCommand command;
  command.time_ns = 2'000'000'000;
  command.engine_on = true;
  protocols::SiteReport site;
  site.scan_id = 3;
  site.safe = true;
  const auto header = frame(Node::kEmulator, 0, scan_header());
  const auto in_stream = cat({frame(Node::kEmulator, 0, hb), header,
                              frame(Node::kEmulator, 0, block), frame(Node::kEmulator, 0, end)});
  const std::size_t cut = frame(Node::kEmulator, 0, hb).size() + header.size() / 2;
  const auto out_stream = cat({frame(Node::kTarget, 0, command), frame(Node::kTarget, 0, site)});
  protocols::SampleBlock full = block;
  full.count = protocols::kUsbSamplesPerBlock;
  std::vector<std::vector<std::uint8_t>> fulls;
  for (std::uint32_t k = 0; k < 3; ++k) {
    full.first_sample_index = 8 + k * full.count;
    fulls.push_back(frame(Node::kEmulator, 0, full));
  }
  const auto big = cat({fulls[0], fulls[1], fulls[2]});
  ASSERT_GT(big.size(), 2 * protocols::kUsbMaxFrameBytes);
  std::vector<drivers::CapturedFrame> frames;
  std::int64_t t = 1'700'000'000'000'000'000LL;
  const auto add = [&](std::uint32_t bus, std::uint32_t device, std::uint32_t endpoint,
                       std::vector<std::uint8_t> bytes) {
    drivers::CapturedFrame f;
    f.time_ns = t += 1000;
    f.id = drivers::usb_capture_id(bus, device, endpoint);
    f.payload = std::move(bytes);
    frames.push_back(std::move(f));
  };
  const std::vector<std::uint8_t> disk_block(512, 0x4C);  // a disk's data, 'L' after 'L'
  add(1, 3, 0x02, {0x55, 0x53, 0x42, 0x43, 1, 0, 0, 0});  // the disk's command block
  add(1, 3, 0x81, disk_block);
  add(1, 7, 0x81, {in_stream.begin(), in_stream.begin() + static_cast<std::ptrdiff_t>(cut)});
  add(2, 7, 0x81, frame(Node::kEmulator, 0, hb));  // another bus: another device
  add(1, 7, 0x81, {in_stream.begin() + static_cast<std::ptrdiff_t>(cut), in_stream.end()});
  add(1, 3, 0x81, {0x55, 0x53, 0x42, 0x53, 1, 0, 0, 0});  // the disk's status
  add(1, 7, 0x81, big);
  add(1, 7, 0x02, out_stream);
  const Recording rec = decode_recording(frames, Framing::usb_bulk);
  EXPECT_EQ(rec.frames, 4U);
  EXPECT_EQ(rec.other_records, 4U);
  EXPECT_EQ(rec.undecodable_frames, 0U);
  using protocols::MessageKind;
  const std::vector<MessageKind> kinds = {
      MessageKind::kHeartbeat,   MessageKind::kScanHeader,    MessageKind::kSampleBlock,
      MessageKind::kScanEnd,     MessageKind::kSampleBlock,   MessageKind::kSampleBlock,
      MessageKind::kSampleBlock, MessageKind::kThrustCommand, MessageKind::kSiteReport};
  ASSERT_EQ(rec.messages.size(), kinds.size());
  for (std::size_t i = 0; i < kinds.size(); ++i) {
    EXPECT_EQ(protocols::kind_of(rec.messages[i].message.body), kinds[i]) << i;
    EXPECT_EQ(rec.messages[i].message.source, i < 7 ? Node::kEmulator : Node::kTarget) << i;
  }
  const auto* last = std::get_if<protocols::SampleBlock>(&rec.messages[6].message.body);
  ASSERT_NE(last, nullptr);
  EXPECT_EQ(last->first_sample_index, 8U + 2U * protocols::kUsbSamplesPerBlock);
  // The ScanHeader is complete with the second transfer, the one after the other bus's.
  EXPECT_EQ(rec.messages[0].time_ns, frames[2].time_ns);
  EXPECT_EQ(rec.messages[1].time_ns, frames[4].time_ns);
  EXPECT_TRUE(rec.messages[2].message.body == protocols::MessageBody{block});
}

// Our target, in-process on the loopback, configured from the landing configuration (or with
// `change` applied to it), answering a replay.
struct InProcessTarget {
  drivers::LoopbackPair pair = drivers::make_loopback_pair(drivers::LoopbackConfig{});
  drivers::MessageChannel emulator{*pair.a, Framing::ccsds_datagram, Node::kEmulator};
  drivers::MessageChannel target{*pair.b, Framing::ccsds_datagram, Node::kTarget};
  target::Executive executive;
  std::atomic<bool> stop{false};
  std::thread thread;
  explicit InProcessTarget(const target::ExecutiveConfig& config) {
    EXPECT_TRUE(executive.initialise(config).ok());
    thread = std::thread([this] {
      target::TargetLoop loop(target, executive);
      (void)loop.run(stop);
    });
  }
  ~InProcessTarget() {
    stop = true;
    thread.join();
  }
};

// The landing of the default scene, recorded, replayed to the same target: identical; to a target
// told another pre-planned site (1 m east): its commands differ from the first one on, and the
// replay says so message by message; to nobody: the replay stops at the first answer it misses.
TEST(Replay, ATargetAnsweringAsRecordedIsIdenticalAndAnotherIsNot) {
  const std::filesystem::path path = temp_path("landing.pcap");
  LandingConfig config;
  config.images = false;
  config.progress = false;
  config.record_path = path;
  const LandingOutcome landed = run_landing(config);
  ASSERT_TRUE(landed.session.error.empty()) << landed.session.error;
  const Recording rec = read_recording(path.string());
  std::filesystem::remove(path);
  EXPECT_EQ(rec.frames, landed.recorded_frames);
  EXPECT_EQ(rec.count(Node::kEmulator) + rec.count(Node::kTarget), rec.frames);  // one a datagram
  const target::ExecutiveConfig same = executive_config(config, landed.planned_site_m);

  {
    InProcessTarget t(same);
    const ReplayReport r = replay_session(rec, t.emulator);
    EXPECT_TRUE(r.identical()) << r.error
                               << (r.differences.empty() ? "" : r.differences[0].replayed);
    EXPECT_EQ(r.sent, rec.count(Node::kEmulator));
    EXPECT_EQ(r.heartbeats_recorded, static_cast<std::uint64_t>(landed.session.heartbeats.sent));
    EXPECT_EQ(r.expected + r.heartbeats_recorded + r.timing_status_recorded,
              rec.count(Node::kTarget));
    EXPECT_EQ(r.compared, r.expected);
    EXPECT_EQ(r.matched, r.expected);
    EXPECT_GT(r.expected, 600U);  // a command a step over a 60 s descent, and the scans
    EXPECT_EQ(r.differing(), 0U);
    EXPECT_EQ(r.reordered, 0U);
  }
  {
    target::ExecutiveConfig moved = same;
    moved.initial_site_m.x() += 1.0;
    InProcessTarget t(moved);
    ReplayOptions options;
    options.differences_kept = 3;
    const ReplayReport r = replay_session(rec, t.emulator, options);
    EXPECT_FALSE(r.identical());
    EXPECT_GT(r.differing(), 0U);
    ASSERT_EQ(r.differences.size(), 3U);
    // Its first answer is already another: guidance flies toward the other site. Each of its
    // commands answers the NavState the recorded one did, so each is changed, none missing or
    // extra.
    EXPECT_EQ(r.differences[0].kind, DifferenceKind::kChanged);
    EXPECT_EQ(r.differences[0].recorded_index, 0);
    EXPECT_EQ(r.differences[0].replayed_index, 0);
    EXPECT_NE(r.differences[0].recorded, r.differences[0].replayed);
    EXPECT_NE(r.differences[0].recorded.find("ThrustCommand"), std::string::npos);
    EXPECT_EQ(r.changed, r.differing());
    EXPECT_EQ(r.missing + r.extra, 0U);
    // The same as JSON (lidar-hil-replay --json).
    const nlohmann::json j = to_json("landing.pcap", rec, r);
    EXPECT_EQ(j["recording"]["path"], "landing.pcap");
    EXPECT_EQ(j["recording"]["framing"], "ccsds_datagram");
    EXPECT_EQ(j["recording"]["from_emulator"], rec.count(Node::kEmulator));
    EXPECT_EQ(j["identical"], false);
    EXPECT_EQ(j["differing"], r.differing());
    EXPECT_EQ(j["changed"], r.changed);
    EXPECT_EQ(j["compared"], r.compared);
    ASSERT_EQ(j["differences"].size(), 3U);
    EXPECT_EQ(j["differences"][0]["kind"], "changed");
    EXPECT_EQ(j["differences"][0]["recorded_index"], 0);
    EXPECT_EQ(j["differences"][0]["recorded"], r.differences[0].recorded);
    EXPECT_EQ(j["error"], "");
  }
  {
    // With the recorded spacing, the replay takes as long as the recorded session did.
    InProcessTarget t(same);
    ReplayOptions options;
    options.keep_timing = true;
    const auto t0 = std::chrono::steady_clock::now();
    const ReplayReport r = replay_session(rec, t.emulator, options);
    const double took_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_TRUE(r.identical()) << r.error;
    const double span_s =
        static_cast<double>(rec.messages.back().time_ns - rec.messages.front().time_ns) * 1e-9;
    EXPECT_GT(span_s, 0.1);
    EXPECT_GE(took_s, 0.9 * span_s);  // the last messages are the target's
  }
  {
    drivers::LoopbackPair nobody = drivers::make_loopback_pair(drivers::LoopbackConfig{});
    drivers::MessageChannel emulator(*nobody.a, Framing::ccsds_datagram, Node::kEmulator);
    ReplayOptions options;
    options.reply_timeout_s = 0.2;
    const auto t0 = std::chrono::steady_clock::now();
    const ReplayReport r = replay_session(rec, emulator, options);
    const double took_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    EXPECT_FALSE(r.identical());
    EXPECT_EQ(r.compared, 0U);
    // Three waits in vain (each for one answer or more), then it stops.
    EXPECT_GE(r.missing, 3U);
    EXPECT_LT(r.sent, 20U);
    EXPECT_GE(took_s, 3 * 0.2);
    EXPECT_NE(r.error.find("the target said nothing in 3 waits"), std::string::npos) << r.error;
    EXPECT_NE(r.error.find("ThrustCommand"), std::string::npos) << r.error;
  }
  {
    drivers::LoopbackPair pair = drivers::make_loopback_pair(drivers::LoopbackConfig{});
    drivers::MessageChannel can(*pair.a, Framing::can_fd, Node::kEmulator);
    EXPECT_THROW((void)replay_session(rec, can), std::invalid_argument);
  }
}

// A target played from a script: it answers each emulator message with the target messages the
// script has after it, as soon as it has received it.
struct ScriptedTarget {
  drivers::LoopbackPair pair = drivers::make_loopback_pair(drivers::LoopbackConfig{});
  drivers::MessageChannel emulator{*pair.a, Framing::ccsds_datagram, Node::kEmulator};
  drivers::MessageChannel target{*pair.b, Framing::ccsds_datagram, Node::kTarget};
  std::thread thread;
  explicit ScriptedTarget(std::vector<RecordedMessage> script) {
    thread = std::thread([this, script = std::move(script)] {
      Message in;
      for (const RecordedMessage& m : script) {
        if (m.message.source == Node::kEmulator) {
          if (target.receive_blocking(in, std::chrono::seconds(5)) != ChannelStatus::ok) return;
        } else if (target.send(m.message.body) != ChannelStatus::ok) {
          ADD_FAILURE() << "the scripted target could not send";
          return;
        }
      }
      // What the replay still says (nothing expected) until it closes.
      while (target.receive_blocking(in, std::chrono::milliseconds(400)) == ChannelStatus::ok) {
      }
    });
  }
  ~ScriptedTarget() { thread.join(); }
};

RecordedMessage emulator_says(protocols::MessageBody body) {
  return {0, Message{Node::kEmulator, 0, std::move(body)}};
}
RecordedMessage target_says(protocols::MessageBody body) {
  return {0, Message{Node::kTarget, 0, std::move(body)}};
}

// A short session: eight NavStates, each answered by a ThrustCommand, a scan's end answered by a
// SiteReport, a guidance warning after the fifth command.
Recording short_session() {
  Recording rec;
  for (std::uint64_t k = 1; k <= 8; ++k) {
    protocols::NavState nav;
    nav.time_ns = k * 100'000'000ULL;
    rec.messages.push_back(emulator_says(nav));
    protocols::ThrustCommand c;
    c.time_ns = nav.time_ns;
    c.acceleration_um_s2 = {static_cast<std::int32_t>(k), 0, 3'700'000};
    c.engine_on = true;
    rec.messages.push_back(target_says(c));
    if (k == 5) {
      protocols::Status s;
      s.code = protocols::kStatusGuidanceFault;
      s.time_ns = nav.time_ns;
      rec.messages.push_back(target_says(s));
    }
    if (k == 3) {
      protocols::ScanEnd end;
      end.scan_id = 1;
      rec.messages.push_back(emulator_says(end));
      protocols::SiteReport site;
      site.scan_id = 1;
      site.safe = true;
      rec.messages.push_back(target_says(site));
    }
  }
  return rec;
}

// One message more, fewer, changed or out of order is one finding, and the rest of the session
// is still compared message by message: each answer is paired with the recorded one it answers,
// not with the one in its place.
TEST(Replay, OneMessageMoreOrFewerIsOneDifferenceNotAShiftOfTheRest) {
  const Recording rec = short_session();
  ReplayOptions options;
  options.reply_timeout_s = 0.3;
  options.settle_s = 0.1;
  const auto replay = [&](std::vector<RecordedMessage> script) {
    ScriptedTarget t(std::move(script));
    return replay_session(rec, t.emulator, options);
  };
  const auto at = [&](const char* kind, int nth) {  // the index of the nth message of a kind
    int seen = 0;
    for (std::size_t i = 0; i < rec.messages.size(); ++i) {
      if (describe(rec.messages[i].message.body).rfind(kind, 0) == 0 && ++seen == nth) return i;
    }
    return rec.messages.size();
  };
  {
    const ReplayReport r = replay(rec.messages);
    EXPECT_TRUE(r.identical()) << r.error;
    EXPECT_EQ(r.expected, 10U);
    EXPECT_EQ(r.matched, 10U);
  }
  {
    // The SiteReport left out: it is missing; the commands after it still match.
    std::vector<RecordedMessage> script = rec.messages;
    script.erase(script.begin() + static_cast<std::ptrdiff_t>(at("SiteReport", 1)));
    const ReplayReport r = replay(script);
    EXPECT_FALSE(r.identical());
    EXPECT_TRUE(r.error.empty()) << r.error;
    EXPECT_EQ(r.missing, 1U);
    EXPECT_EQ(r.differing(), 1U);
    EXPECT_EQ(r.matched, 9U);
    ASSERT_EQ(r.differences.size(), 1U);
    EXPECT_EQ(r.differences[0].kind, DifferenceKind::kMissing);
    EXPECT_EQ(r.differences[0].recorded_index, 3);  // after the first three commands
    EXPECT_EQ(r.differences[0].replayed, "(none)");
    EXPECT_NE(r.differences[0].recorded.find("SiteReport"), std::string::npos);
  }
  {
    // A Status more after the second command: extra, the rest matched.
    std::vector<RecordedMessage> script = rec.messages;
    protocols::Status s;
    s.code = protocols::kStatusHazardFault;
    script.insert(script.begin() + static_cast<std::ptrdiff_t>(at("ThrustCommand", 2)) + 1,
                  target_says(s));
    const ReplayReport r = replay(script);
    EXPECT_EQ(r.extra, 1U);
    EXPECT_EQ(r.differing(), 1U);
    EXPECT_EQ(r.matched, 10U);
    EXPECT_EQ(r.compared, 11U);
    ASSERT_EQ(r.differences.size(), 1U);
    EXPECT_EQ(r.differences[0].recorded_index, -1);
    EXPECT_EQ(r.differences[0].replayed_index, 2);
    EXPECT_EQ(r.differences[0].recorded, "(none)");
  }
  {
    // The fourth command another: changed, paired with the recorded command for its NavState.
    std::vector<RecordedMessage> script = rec.messages;
    std::get<protocols::ThrustCommand>(script[at("ThrustCommand", 4)].message.body)
        .acceleration_um_s2.y = 7;
    const ReplayReport r = replay(script);
    EXPECT_EQ(r.changed, 1U);
    EXPECT_EQ(r.differing(), 1U);
    EXPECT_EQ(r.matched, 9U);
    ASSERT_EQ(r.differences.size(), 1U);
    EXPECT_EQ(r.differences[0].kind, DifferenceKind::kChanged);
    EXPECT_NE(r.differences[0].replayed.find("(4, 7, 3700000)"), std::string::npos)
        << r.differences[0].replayed;
  }
  {
    // The fifth command and its warning in the other order: no difference, counted.
    std::vector<RecordedMessage> script = rec.messages;
    const std::size_t c5 = at("ThrustCommand", 5);
    std::swap(script[c5], script[c5 + 1]);
    const ReplayReport r = replay(script);
    EXPECT_TRUE(r.identical()) << r.error;
    EXPECT_EQ(r.reordered, 1U);
  }
  {
    // The fifth command lost, its warning sent: the command missing, the warning not reordered.
    std::vector<RecordedMessage> script = rec.messages;
    script.erase(script.begin() + static_cast<std::ptrdiff_t>(at("ThrustCommand", 5)));
    const ReplayReport r = replay(script);
    EXPECT_EQ(r.missing, 1U);
    EXPECT_EQ(r.differing(), 1U);
    EXPECT_EQ(r.reordered, 0U);
    EXPECT_EQ(r.matched, 9U);
  }
  {
    // Every command after the sixth NavState left out: missing, and the target silent three
    // times in a row ends the replay.
    std::vector<RecordedMessage> script(
        rec.messages.begin(),
        rec.messages.begin() + static_cast<std::ptrdiff_t>(at("ThrustCommand", 6)));
    const ReplayReport r = replay(script);
    EXPECT_EQ(r.missing, 3U);
    EXPECT_EQ(r.matched, 7U);
    EXPECT_NE(r.error.find("said nothing in 3 waits"), std::string::npos) << r.error;
  }
}

TEST(Replay, DescribeNamesTheKindAndTheFields) {
  protocols::ThrustCommand c;
  c.time_ns = 12'300'000'000ULL;
  c.acceleration_um_s2 = {1, 2, 3};
  c.engine_on = true;
  EXPECT_EQ(describe(c), "ThrustCommand at 12.300000000 s, (1, 2, 3) um/s^2, engine on");
  protocols::Status s;
  s.code = protocols::kStatusPeerSilent;
  s.detail = 3000;
  EXPECT_EQ(describe(s),
            "Status 0x0302 at 0.000000000 s, severity 0, detail 3000, rx_lost 0, rx_bad 0");
}

}  // namespace
}  // namespace lidar_hil::bridge
