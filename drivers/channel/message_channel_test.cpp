#include "drivers/channel/message_channel.hpp"

#include <array>
#include <optional>
#include <thread>
#include <variant>
#include <vector>

#include <gtest/gtest.h>

#include "drivers/link/loopback_link.hpp"
#include "protocols/body_codec.hpp"
#include "protocols/can_link.hpp"
#include "protocols/ccsds.hpp"
#include "protocols/envelope.hpp"
#include "protocols/usb_framing.hpp"

namespace lidar_hil::drivers {
namespace {

using protocols::Node;
using std::chrono::milliseconds;

class MessageChannelTest : public ::testing::Test {
 protected:
  MessageChannelTest()
      : pair(make_loopback_pair(LoopbackConfig{})),
        emulator(*pair.a, Framing::ccsds_datagram, Node::kEmulator),
        target(*pair.b, Framing::ccsds_datagram, Node::kTarget) {}

  LoopbackPair pair;
  MessageChannel emulator;
  MessageChannel target;
};

TEST_F(MessageChannelTest, EveryKindArrivesWithItsStreamsOwnSequence) {
  protocols::NavState nav;
  nav.time_ns = 42;
  nav.mass_g = 1'000'000;
  protocols::SampleBlock block;
  block.scan_id = 7;
  block.count = 3;
  block.samples[2].range = 12345;
  ASSERT_EQ(emulator.send(nav), ChannelStatus::ok);
  ASSERT_EQ(emulator.send(nav), ChannelStatus::ok);
  ASSERT_EQ(emulator.send(block), ChannelStatus::ok);

  protocols::Message m;
  ASSERT_EQ(target.receive_blocking(m, milliseconds(100)), ChannelStatus::ok);
  EXPECT_EQ(m.source, Node::kEmulator);
  EXPECT_EQ(m.sequence, 0);
  EXPECT_EQ(std::get<protocols::NavState>(m.body).time_ns, 42U);
  ASSERT_EQ(target.receive_blocking(m, milliseconds(100)), ChannelStatus::ok);
  EXPECT_EQ(m.sequence, 1);  // second NavState
  ASSERT_EQ(target.receive_blocking(m, milliseconds(100)), ChannelStatus::ok);
  EXPECT_EQ(m.sequence, 0);  // first SampleBlock: its own stream
  const auto& b = std::get<protocols::SampleBlock>(m.body);
  EXPECT_EQ(b.count, 3);
  EXPECT_EQ(b.samples[2].range, 12345U);
  EXPECT_EQ(target.receive(m), ChannelStatus::would_block);
  EXPECT_EQ(target.counters().received[static_cast<std::size_t>(protocols::MessageKind::kNavState)],
            2U);
  EXPECT_EQ(
      emulator.counters().sent[static_cast<std::size_t>(protocols::MessageKind::kSampleBlock)], 1U);

  // And back: the target's messages are numbered independently.
  ASSERT_EQ(target.send(protocols::ThrustCommand{}), ChannelStatus::ok);
  ASSERT_EQ(emulator.receive_blocking(m, milliseconds(100)), ChannelStatus::ok);
  EXPECT_EQ(m.source, Node::kTarget);
  EXPECT_TRUE(std::holds_alternative<protocols::ThrustCommand>(m.body));
}

TEST_F(MessageChannelTest, CorruptedForeignAndLostFramesAreCounted) {
  // A corrupted datagram, sent around the channel: bad CRC.
  std::vector<std::uint8_t> bytes(protocols::kMaxDatagramBytes);
  std::size_t n = 0;
  ASSERT_EQ(protocols::encode_datagram(protocols::Message{Node::kEmulator, 0, protocols::ScanEnd{}},
                                       bytes, n),
            protocols::EncodeStatus::kOk);
  bytes[n - 5] ^= 0x10;
  ASSERT_EQ(pair.a->send(Frame{0, 0, std::span<const std::uint8_t>(bytes.data(), n)}),
            LinkStatus::ok);
  protocols::Message m;
  EXPECT_EQ(target.receive_blocking(m, milliseconds(100)), ChannelStatus::decode_error);
  EXPECT_EQ(target.counters().decode[protocols::DecodeStatus::kBadCrc], 1U);

  // A well-formed message claiming the target's own identity.
  ASSERT_EQ(protocols::encode_datagram(protocols::Message{Node::kTarget, 0, protocols::Heartbeat{}},
                                       bytes, n),
            protocols::EncodeStatus::kOk);
  ASSERT_EQ(pair.a->send(Frame{0, 0, std::span<const std::uint8_t>(bytes.data(), n)}),
            LinkStatus::ok);
  EXPECT_EQ(target.receive_blocking(m, milliseconds(100)), ChannelStatus::wrong_source);

  // Sequence 0, 1, then 5: three lost on that stream, and the total says so.
  for (const int seq : {0, 1, 5}) {
    ASSERT_EQ(protocols::encode_datagram(
                  protocols::Message{Node::kEmulator, static_cast<std::uint16_t>(seq),
                                     protocols::Status{}},
                  bytes, n),
              protocols::EncodeStatus::kOk);
    ASSERT_EQ(pair.a->send(Frame{0, 0, std::span<const std::uint8_t>(bytes.data(), n)}),
              LinkStatus::ok);
    ASSERT_EQ(target.receive_blocking(m, milliseconds(100)), ChannelStatus::ok);
  }
  const protocols::StreamId status_stream{Node::kEmulator, protocols::MessageKind::kStatus};
  EXPECT_EQ(target.stream_counts(status_stream).lost, 3U);
  EXPECT_EQ(target.stream_counts(status_stream).received, 3U);
  EXPECT_EQ(target.total_counts().lost, 3U);
}

// ICD §10: a count further behind than the window is stale, not accepted. An emulator that
// starts over (its counts from 0 again) against a target that kept listening is taken from its
// second message on, the one after the stale one.
TEST_F(MessageChannelTest, StaleCountsAreRefusedAndASenderStartingOverIsTakenFromItsSecond) {
  const protocols::StreamId nav{Node::kEmulator, protocols::MessageKind::kNavState};
  protocols::Message m;
  emulator.set_next_sequence(nav, 3000);
  ASSERT_EQ(emulator.send(protocols::NavState{}), ChannelStatus::ok);
  ASSERT_EQ(target.receive_blocking(m, milliseconds(100)), ChannelStatus::ok);
  EXPECT_EQ(m.sequence, 3000U);
  // An old message replayed: refused.
  emulator.set_next_sequence(nav, 2000);
  ASSERT_EQ(emulator.send(protocols::NavState{}), ChannelStatus::ok);
  EXPECT_EQ(target.receive_blocking(m, milliseconds(100)), ChannelStatus::stale);
  emulator.set_next_sequence(nav, 3001);
  ASSERT_EQ(emulator.send(protocols::NavState{}), ChannelStatus::ok);
  ASSERT_EQ(target.receive_blocking(m, milliseconds(100)), ChannelStatus::ok);
  // A new session: 0 is stale, 1 is the restart, and the stream goes on from it.
  emulator.set_next_sequence(nav, 0);
  for (const ChannelStatus want : {ChannelStatus::stale, ChannelStatus::ok, ChannelStatus::ok}) {
    ASSERT_EQ(emulator.send(protocols::NavState{}), ChannelStatus::ok);
    EXPECT_EQ(target.receive_blocking(m, milliseconds(100)), want);
  }
  EXPECT_EQ(m.sequence, 2U);
  EXPECT_EQ(target.stream_counts(nav).stale, 2U);
  EXPECT_EQ(target.stream_counts(nav).received, 4U);
  EXPECT_EQ(target.stream_counts(nav).lost, 0U);
  EXPECT_EQ(target.counters().received[static_cast<std::size_t>(protocols::MessageKind::kNavState)],
            4U);
  EXPECT_EQ(target.counters().decode[protocols::DecodeStatus::kBadSequence], 2U);  // in rx_bad
}

TEST_F(MessageChannelTest, TooManySamplesForADatagramIsAnEncodeError) {
  protocols::SampleBlock block;
  block.count = protocols::kUdpSamplesPerBlock + 1;
  EXPECT_EQ(emulator.send(block), ChannelStatus::encode_error);
  EXPECT_EQ(emulator.counters().encode_errors, 1U);
}

TEST(MessageChannelBackPressure, SendBlockingTimesOutOnAFullQueueAndLinkErrorsAfterClose) {
  LoopbackConfig config;
  config.capacity = 2;
  LoopbackPair pair = make_loopback_pair(config);
  MessageChannel a(*pair.a, Framing::ccsds_datagram, Node::kEmulator);
  ASSERT_EQ(a.send(protocols::Heartbeat{}), ChannelStatus::ok);
  ASSERT_EQ(a.send(protocols::Heartbeat{}), ChannelStatus::ok);
  EXPECT_EQ(a.send(protocols::Heartbeat{}), ChannelStatus::would_block);
  EXPECT_EQ(a.send_blocking(protocols::Heartbeat{}, milliseconds(5)), ChannelStatus::timed_out);
  EXPECT_GT(a.counters().send_retries, 0U);
  pair.b->close();
  EXPECT_EQ(a.send(protocols::Heartbeat{}), ChannelStatus::link_error);
}

}  // namespace
}  // namespace lidar_hil::drivers

namespace lidar_hil::drivers {
namespace {

// The same message sequence through every framing: a scan (header, samples, end) interleaved
// with navigation, and commands back. Both ends are pumped from this one thread, as the
// lockstep session does, so ISO-TP flow control crosses in both directions.
class EveryFraming : public ::testing::TestWithParam<Framing> {
 protected:
  EveryFraming()
      : pair(make_loopback_pair(LoopbackConfig{})),
        emulator(*pair.a, GetParam(), Node::kEmulator),
        target(*pair.b, GetParam(), Node::kTarget) {}

  // Receives on `to` while pumping `from`, until a message arrives or 2 s pass.
  protocols::Message next(MessageChannel& to, MessageChannel& from) {
    protocols::Message m;
    for (int i = 0; i < 20000; ++i) {
      (void)from.flush();
      protocols::Message ignored;
      (void)from.receive(ignored);  // flow control for `from`'s transfers
      const ChannelStatus s = to.receive(m);
      if (s == ChannelStatus::ok) return m;
      EXPECT_TRUE(s == ChannelStatus::would_block) << to_string(s);
      std::this_thread::sleep_for(std::chrono::microseconds(100));
    }
    ADD_FAILURE() << "no message within 2 s";
    return m;
  }

  protocols::ScanHeader header() const {
    protocols::ScanHeader h;
    h.scan_id = 0x10003;
    h.start_time_ns = 5'000'000'000ULL;
    h.pulse_period_ns = 100'000;
    h.samples_per_line = 10;
    h.lines = 10;
    h.fov_theta_nrad = 174'532'925;  // 10 deg
    h.fov_phi_nrad = 174'532'925;
    return h;
  }

  // Samples near the raster's nominal angles (classic CAN carries 4-bit deviations), no
  // intensity (classic CAN does not carry it).
  protocols::SampleBlock samples(std::uint32_t first, std::uint16_t count) const {
    const auto ctx = protocols::CompactScanContext::from(header());
    protocols::SampleBlock b;
    b.scan_id = 0x10003;
    b.first_sample_index = first;
    b.count = count;
    for (std::uint16_t i = 0; i < count; ++i) {
      auto& s = b.samples[i];
      s.range = 25'000U + first + i;
      s.theta = ctx.nominal_theta_code(first + i) + (i % 5) - 2;
      s.phi = ctx.nominal_phi_code(first + i) - (i % 3);
      s.flags = i == 3 ? protocols::kFlagNoReturn : std::uint8_t{0};
    }
    return b;
  }

  LoopbackPair pair;
  MessageChannel emulator;
  MessageChannel target;
};

TEST_P(EveryFraming, ScanAndCommandsArriveInOrderAndIntact) {
  ASSERT_EQ(emulator.send(header()), ChannelStatus::ok);
  ASSERT_EQ(emulator.send(samples(0, 60)), ChannelStatus::ok);
  protocols::NavState nav;
  nav.time_ns = 5'050'000'000ULL;
  nav.mass_g = 999'000;
  ASSERT_EQ(emulator.send(nav), ChannelStatus::ok);
  ASSERT_EQ(emulator.send(samples(60, 40)), ChannelStatus::ok);
  protocols::ScanEnd end;
  end.scan_id = 0x10003;
  end.sample_count = 100;
  ASSERT_EQ(emulator.send(end), ChannelStatus::ok);

  const protocols::Message h = next(target, emulator);
  ASSERT_TRUE(std::holds_alternative<protocols::ScanHeader>(h.body));
  EXPECT_EQ(std::get<protocols::ScanHeader>(h.body), header());

  std::vector<protocols::SampleCode> got;
  bool nav_seen = false;
  while (got.size() < 100) {
    const protocols::Message m = next(target, emulator);
    if (const auto* b = std::get_if<protocols::SampleBlock>(&m.body)) {
      EXPECT_EQ(b->first_sample_index, got.size());  // in order, nothing overtakes
      EXPECT_EQ(b->scan_id & 0xFFFFU, 0x0003U);
      for (int i = 0; i < b->count; ++i) got.push_back(b->samples[static_cast<std::size_t>(i)]);
    } else if (const auto* n = std::get_if<protocols::NavState>(&m.body)) {
      EXPECT_EQ(got.size(), 60U);  // between the two blocks, as sent
      EXPECT_EQ(*n, nav);
      nav_seen = true;
    } else {
      ADD_FAILURE() << "unexpected kind " << m.body.index();
      break;
    }
  }
  EXPECT_TRUE(nav_seen);
  const auto first = samples(0, 60);
  const auto second = samples(60, 40);
  // The ScanEnd CRC of the samples as the link carried them is the one the receiver computes
  // over what it got (classic CAN carries less than the codes: no intensity).
  protocols::ScanCrc carried;
  add_carried_samples(carried, GetParam(), header(), 0,
                      std::span<const protocols::SampleCode>(first.samples.data(), 60));
  add_carried_samples(carried, GetParam(), header(), 60,
                      std::span<const protocols::SampleCode>(second.samples.data(), 40));
  protocols::ScanCrc received;
  received.add(std::span<const protocols::SampleCode>(got.data(), got.size()));
  EXPECT_EQ(carried.value(), received.value());
  for (std::size_t k = 0; k < got.size(); ++k) {
    const auto& want = k < 60 ? first.samples[k] : second.samples[k - 60];
    EXPECT_EQ(got[k].range, want.range) << k;
    EXPECT_EQ(got[k].theta, want.theta) << k;
    EXPECT_EQ(got[k].phi, want.phi) << k;
    EXPECT_EQ(got[k].flags, want.flags) << k;
  }
  const protocols::Message e = next(target, emulator);
  ASSERT_TRUE(std::holds_alternative<protocols::ScanEnd>(e.body));
  EXPECT_EQ(std::get<protocols::ScanEnd>(e.body).sample_count, 100U);

  // Commands back, including the multi-frame ScanRequest.
  protocols::ScanRequest req;
  req.scan_id = 9;
  req.samples_per_line = 100;
  req.lines = 100;
  ASSERT_EQ(target.send(req), ChannelStatus::ok);
  ASSERT_EQ(target.send(protocols::ThrustCommand{7, {1, 2, 3}, true}), ChannelStatus::ok);
  const protocols::Message r = next(emulator, target);
  ASSERT_TRUE(std::holds_alternative<protocols::ScanRequest>(r.body));
  EXPECT_EQ(std::get<protocols::ScanRequest>(r.body), req);
  const protocols::Message t = next(emulator, target);
  ASSERT_TRUE(std::holds_alternative<protocols::ThrustCommand>(t.body));
  EXPECT_TRUE(std::get<protocols::ThrustCommand>(t.body).engine_on);

  EXPECT_EQ(target.total_counts().lost, 0U);
  EXPECT_EQ(emulator.total_counts().lost, 0U);
  EXPECT_EQ(target.counters().decode.rejected(), 0U);
  EXPECT_EQ(emulator.counters().isotp_aborted, 0U);
}

// The conformance checker's hooks: counts set by hand, and units sent as given (a damaged one
// is refused and counted by the receiver, a good one arrives with the count it carries).
TEST_P(EveryFraming, SetCountsAndRawUnits) {
  const protocols::StreamId nav_stream{Node::kEmulator, protocols::MessageKind::kNavState};
  const protocols::StreamId hb_stream{Node::kEmulator, protocols::MessageKind::kHeartbeat};
  emulator.set_next_sequence(nav_stream, 40);
  EXPECT_EQ(emulator.next_sequence(nav_stream), 40U);
  ASSERT_EQ(emulator.send(protocols::NavState{}), ChannelStatus::ok);
  EXPECT_EQ(emulator.next_sequence(nav_stream), 41U);
  protocols::Message m = next(target, emulator);
  ASSERT_TRUE(std::holds_alternative<protocols::NavState>(m.body));
  EXPECT_EQ(m.sequence, 40);

  const protocols::Message hb{Node::kEmulator, 7, protocols::Heartbeat{}};
  std::vector<std::uint8_t> unit(protocols::kMaxDatagramBytes);
  std::size_t n = 0;
  ASSERT_EQ(encode_unit(GetParam(), hb, unit, n), protocols::EncodeStatus::kOk);
  unit.resize(n);
  ASSERT_EQ(emulator.send_raw(hb_stream, unit), ChannelStatus::ok);
  EXPECT_EQ(emulator.next_sequence(hb_stream), 0U);  // no count taken
  m = next(target, emulator);
  ASSERT_TRUE(std::holds_alternative<protocols::Heartbeat>(m.body));
  EXPECT_EQ(m.sequence, 7);

  // Damaged: the CRC trailer (datagram, USB frame) or, on CAN, the envelope's version byte.
  const bool can = GetParam() == Framing::can_fd || GetParam() == Framing::can_classic;
  if (can) {
    unit[0] = 0x7F;
  } else {
    unit[unit.size() - 1] ^= 0x01U;
  }
  ASSERT_EQ(emulator.send_raw(hb_stream, unit), ChannelStatus::ok);
  // (USB goes on hunting past a bad frame within one receive(): it answers would_block.)
  for (int i = 0; i < 20000 && target.counters().decode.rejected() == 0; ++i) {
    (void)emulator.flush();
    protocols::Message ignored;
    (void)emulator.receive(ignored);
    const ChannelStatus r = target.receive(m);
    EXPECT_TRUE(r == ChannelStatus::decode_error || r == ChannelStatus::would_block)
        << to_string(r);
    std::this_thread::sleep_for(std::chrono::microseconds(100));
  }
  EXPECT_EQ(target.counters().decode.rejected(), 1U);
  EXPECT_EQ(target.counters().decode[can ? protocols::DecodeStatus::kBadVersion
                                         : protocols::DecodeStatus::kBadCrc],
            1U);
  // CAN: a stream without ISO-TP identifiers (SampleBlock has sample frames) has no unit.
  if (can) {
    EXPECT_EQ(emulator.send_raw({Node::kEmulator, protocols::MessageKind::kSampleBlock}, unit),
              ChannelStatus::encode_error);
  }
}

INSTANTIATE_TEST_SUITE_P(Framings, EveryFraming,
                         ::testing::Values(Framing::ccsds_datagram, Framing::usb_bulk,
                                           Framing::can_fd, Framing::can_classic),
                         [](const auto& p) { return std::string(to_string(p.param)); });

TEST(CanFraming, TransferWithoutFlowControlIsAbortedAndTheQueueMovesOn) {
  LoopbackPair pair = make_loopback_pair(LoopbackConfig{});
  MessageChannel emulator(*pair.a, Framing::can_fd, Node::kEmulator);
  protocols::ScanHeader h;  // 90-byte envelope: needs flow control on CAN FD
  h.samples_per_line = 2;
  h.lines = 2;
  ASSERT_EQ(emulator.send(h), ChannelStatus::ok);
  ASSERT_EQ(emulator.send(protocols::NavState{}), ChannelStatus::ok);
  // Nobody answers: after N_Bs the transfer is given up and the NavState goes out.
  std::this_thread::sleep_for(kIsoTpFlowControlTimeout + std::chrono::milliseconds(50));
  EXPECT_TRUE(emulator.flush());
  EXPECT_EQ(emulator.counters().isotp_aborted, 1U);
  EXPECT_EQ(pair.a->counters().sent, 2U);  // the first frame of the header, then the NavState
}

// ICD §10: classic CAN's compact sample frames are counted by their 12-bit frame count, from 0
// in each scan: a skipped frame is lost, a late one reordered, a repeated one duplicated, and
// frames missing before a scan's first one arrived, or after its last one, are lost too. Before,
// these frames were placed by their count but counted nowhere (a loss showed only as the scan's
// missing samples).
TEST(CanFraming, CompactSampleFramesAreCountedPerScan) {
  LoopbackPair pair = make_loopback_pair(LoopbackConfig{});
  MessageChannel emulator(*pair.a, Framing::can_classic, Node::kEmulator);
  MessageChannel target(*pair.b, Framing::can_classic, Node::kTarget);
  protocols::ScanHeader h;
  h.scan_id = 7;
  h.samples_per_line = 10;
  h.lines = 10;
  h.fov_theta_nrad = 174'532'925;
  h.fov_phi_nrad = 174'532'925;
  const auto ctx = protocols::CompactScanContext::from(h);
  // The header (ISO-TP, with the target's flow control), pumping both ends.
  const auto header_arrives = [&] {
    EXPECT_EQ(emulator.send(h), ChannelStatus::ok);
    protocols::Message m;
    for (int i = 0; i < 20000; ++i) {
      (void)emulator.flush();
      protocols::Message ignored;
      (void)emulator.receive(ignored);
      if (target.receive(m) == ChannelStatus::ok) {
        return std::holds_alternative<protocols::ScanHeader>(m.body);
      }
      std::this_thread::sleep_for(std::chrono::microseconds(100));
    }
    return false;
  };
  // Compact frame f (samples 2f, 2f + 1) straight onto the bus, and the target takes it.
  const auto frame = [&](std::uint32_t f) {
    std::array<protocols::SampleCode, 2> two{};
    for (std::uint32_t i = 0; i < 2; ++i) {
      two[i].range = 1000 + f;
      two[i].theta = ctx.nominal_theta_code(2 * f + i);
      two[i].phi = ctx.nominal_phi_code(2 * f + i);
    }
    protocols::CanFrame cf;
    ASSERT_EQ(protocols::encode_compact_sample_frame(ctx, 2 * f, two, cf),
              protocols::EncodeStatus::kOk);
    ASSERT_EQ(pair.a->send(Frame{cf.id, 0, cf.payload()}), LinkStatus::ok);
    protocols::Message m;
    ASSERT_EQ(target.receive_blocking(m, milliseconds(100)), ChannelStatus::ok);
    EXPECT_EQ(std::get<protocols::SampleBlock>(m.body).first_sample_index, 2 * f);
  };
  const protocols::StreamId samples{Node::kEmulator, protocols::MessageKind::kSampleBlock};

  ASSERT_TRUE(header_arrives());
  for (const std::uint32_t f : {0U, 1U, 4U, 5U, 3U, 3U}) frame(f);  // 2 lost, 3 late, then again
  EXPECT_EQ(target.stream_counts(samples).received, 5U);
  EXPECT_EQ(target.stream_counts(samples).lost, 1U);
  EXPECT_EQ(target.stream_counts(samples).reordered, 1U);
  EXPECT_EQ(target.stream_counts(samples).duplicated, 1U);
  EXPECT_EQ(target.total_counts().lost, 1U);

  // The next scan numbers its frames from 0 again. The scan before is over: its 50 frames past
  // frame 5 (44) are lost. The new scan's first two are lost and its frame 0, late, is taken off
  // the losses; nothing of the scan before reads as behind.
  h.scan_id = 8;
  ASSERT_TRUE(header_arrives());
  for (const std::uint32_t f : {2U, 3U, 0U}) frame(f);
  EXPECT_EQ(target.stream_counts(samples).received, 8U);
  EXPECT_EQ(target.stream_counts(samples).lost, 1U + 44U + 1U);
  EXPECT_EQ(target.stream_counts(samples).reordered, 2U);
  EXPECT_EQ(target.stream_counts(samples).stale, 0U);
  EXPECT_EQ(target.total_counts().lost, 46U);
  // The same header again changes nothing: frame 4 follows frame 3.
  ASSERT_TRUE(header_arrives());
  frame(4);
  EXPECT_EQ(target.stream_counts(samples).received, 9U);
  EXPECT_EQ(target.stream_counts(samples).lost, 46U);
  // Nor does a header the channel refuses (a stale count): frame 5 is still scan 8's.
  const protocols::StreamId headers{Node::kEmulator, protocols::MessageKind::kScanHeader};
  const std::uint32_t next_header = emulator.next_sequence(headers);
  emulator.set_next_sequence(headers, next_header + 65536 - 1000);
  h.scan_id = 9;
  ASSERT_EQ(emulator.send(h), ChannelStatus::ok);
  ChannelStatus got = ChannelStatus::would_block;
  for (int i = 0; i < 20000 && got == ChannelStatus::would_block; ++i) {
    (void)emulator.flush();
    protocols::Message m;
    (void)emulator.receive(m);
    got = target.receive(m);
    std::this_thread::sleep_for(std::chrono::microseconds(100));
  }
  EXPECT_EQ(got, ChannelStatus::stale);
  frame(5);
  EXPECT_EQ(target.stream_counts(samples).lost, 46U);
  EXPECT_EQ(target.stream_counts(samples).received, 10U);
}

// ISO-TP flow control on classic CAN, with the test as the other end, frame by frame.
class IsoTpFlowControl : public ::testing::Test {
 protected:
  explicit IsoTpFlowControl(std::size_t capacity = 1024)
      : pair(make_loopback_pair(config(capacity))),
        emulator(*pair.a, Framing::can_classic, Node::kEmulator),
        target(*pair.b, Framing::can_classic, Node::kTarget) {}

  static LoopbackConfig config(std::size_t capacity) {
    LoopbackConfig c;
    c.capacity = capacity;
    return c;
  }
  // The emulator's ScanHeader stream: its data and flow-control identifiers.
  static protocols::IsoTpIds header_ids() {
    return *protocols::isotp_ids({Node::kEmulator, protocols::MessageKind::kScanHeader});
  }
  // A ScanHeader is a 90-byte envelope: a first frame and 12 consecutive frames on classic CAN.
  static protocols::ScanHeader header() {
    protocols::ScanHeader h;
    h.samples_per_line = 2;
    h.lines = 2;
    return h;
  }
  // The next frame `side` receives, if any (nullopt when none is queued).
  static std::optional<std::vector<std::uint8_t>> frame_at(Link& side,
                                                           std::uint32_t* id = nullptr) {
    std::vector<std::uint8_t> buf(64);
    ReceivedFrame rx;
    if (side.receive(buf, rx) != LinkStatus::ok) return std::nullopt;
    if (id != nullptr) *id = rx.id;
    buf.resize(rx.size);
    return buf;
  }
  // Flow control from "the receiver" (the test) to the emulator's sender: FS, BS, STmin.
  void send_fc(std::uint8_t fs, std::uint8_t bs = 0, std::uint8_t st_min = 0) {
    const std::array<std::uint8_t, 8> fc{
        static_cast<std::uint8_t>(0x30 | fs), bs, st_min, 0xCC, 0xCC, 0xCC, 0xCC, 0xCC};
    ASSERT_EQ(pair.b->send(Frame{header_ids().flow_control, 0, fc}), LinkStatus::ok);
    protocols::Message ignored;
    (void)emulator.receive(ignored);  // takes the FC and flushes
  }
  // The emulator's frames on the bus now, counted (`id` of the last).
  int drain(Link& side) {
    int n = 0;
    while (frame_at(side)) ++n;
    return n;
  }

  LoopbackPair pair;
  MessageChannel emulator;
  MessageChannel target;
};

// ISO 15765-2: each FC(WAIT) starts N_Bs again. WAITs at 0, 0.6 and 1.2 s and CTS at 1.5 s
// (the last FC 1.5 s after the first frame, each within 1 s of the one before) carry the
// transfer through; before, N_Bs ran from the first frame and the transfer was aborted at 1 s.
TEST_F(IsoTpFlowControl, EachWaitRestartsTheFlowControlTimeout) {
  ASSERT_EQ(emulator.send(header()), ChannelStatus::ok);
  std::uint32_t id = 0;
  const auto ff = frame_at(*pair.b, &id);
  ASSERT_TRUE(ff);
  EXPECT_EQ(id, header_ids().data);
  EXPECT_EQ((*ff)[0] >> 4, 1);  // a first frame
  const auto t0 = std::chrono::steady_clock::now();
  for (const int at_ms : {0, 600, 1200}) {
    std::this_thread::sleep_until(t0 + milliseconds(at_ms));
    send_fc(1);  // WAIT
  }
  std::this_thread::sleep_until(t0 + milliseconds(1500));
  EXPECT_FALSE(emulator.flush());  // still waiting for flow control, not aborted
  EXPECT_EQ(emulator.counters().isotp_aborted, 0U);
  send_fc(0);  // CTS, no block limit, no STmin: the 12 consecutive frames
  EXPECT_TRUE(emulator.flush());
  EXPECT_EQ(drain(*pair.b), 12);
  EXPECT_EQ(emulator.counters().isotp_aborted, 0U);
}

// A refused transfer (FC(OVFLW)) ends at once: the NavState queued behind it goes out now, not
// after N_Bs.
TEST_F(IsoTpFlowControl, ARefusedTransferEndsAtOnceAndTheQueueMovesOn) {
  ASSERT_EQ(emulator.send(header()), ChannelStatus::ok);
  ASSERT_EQ(emulator.send(protocols::NavState{}), ChannelStatus::ok);
  ASSERT_TRUE(frame_at(*pair.b));   // the first frame
  EXPECT_FALSE(frame_at(*pair.b));  // the NavState waits behind the transfer
  send_fc(2);                       // OVFLW
  EXPECT_EQ(emulator.counters().isotp_aborted, 1U);
  std::uint32_t id = 0;
  ASSERT_TRUE(frame_at(*pair.b, &id));  // the NavState's first frame, at once
  EXPECT_EQ(id, protocols::isotp_ids({Node::kEmulator, protocols::MessageKind::kNavState})->data);
}

// A consecutive frame refused by a full bus queue and sent again later keeps the receiver's
// STmin to the next one (before, the next went out right behind it).
class IsoTpSmallQueue : public IsoTpFlowControl {
 protected:
  IsoTpSmallQueue() : IsoTpFlowControl(3) {}
  void fill_to_target() {
    const std::array<std::uint8_t, 1> junk{0};
    while (pair.a->send(Frame{0x7FF, 0, junk}) == LinkStatus::ok) {
    }
  }
};
TEST_F(IsoTpSmallQueue, AConsecutiveFrameSentAfterBackPressureKeepsStMin) {
  ASSERT_EQ(emulator.send(header()), ChannelStatus::ok);
  ASSERT_TRUE(frame_at(*pair.b));  // the first frame
  fill_to_target();                // another node's frames fill the bus queue
  send_fc(0, 0, 50);               // CTS, STmin 50 ms: the first CF is refused and waits
  EXPECT_EQ(drain(*pair.b), 3);    // the other node's frames
  EXPECT_FALSE(emulator.flush());  // the CF that waited goes out, and then STmin
  EXPECT_EQ(drain(*pair.b), 1);
  EXPECT_FALSE(emulator.flush());
  EXPECT_EQ(drain(*pair.b), 0);
  std::this_thread::sleep_for(milliseconds(60));
  EXPECT_FALSE(emulator.flush());
  EXPECT_EQ(drain(*pair.b), 1);
}

// Our receiver's flow control waits out back-pressure: refused by a full queue, it goes out
// when the queue has room, before anything else (the peer's sender waits on it).
TEST_F(IsoTpSmallQueue, FlowControlRefusedByAFullQueueGoesOutLater) {
  // Fill the target's way to the emulator.
  const std::array<std::uint8_t, 1> junk{0};
  while (pair.b->send(Frame{0x7FF, 0, junk}) == LinkStatus::ok) {
  }
  // The emulator's first frame of a ScanHeader reaches the target, which must answer FC(CTS).
  const std::array<std::uint8_t, 8> ff{0x10, 90, 1, 0, 0, 0, 0, 0};
  ASSERT_EQ(pair.a->send(Frame{header_ids().data, 0, ff}), LinkStatus::ok);
  protocols::Message m;
  EXPECT_EQ(target.receive(m), ChannelStatus::would_block);
  EXPECT_FALSE(target.flush());  // the FC waits
  EXPECT_EQ(drain(*pair.a), 3);  // the junk
  EXPECT_TRUE(target.flush());
  std::uint32_t id = 0;
  const auto fc = frame_at(*pair.a, &id);
  ASSERT_TRUE(fc);
  EXPECT_EQ(id, header_ids().flow_control);
  EXPECT_EQ((*fc)[0], 0x30);  // CTS
  EXPECT_EQ(target.counters().link_errors, 0U);
}

// A reception cut short is a message lost, counted: by a new single frame, and by silence
// longer than N_Cr.
TEST_F(IsoTpFlowControl, ReceptionsCutShortAreCounted) {
  const std::array<std::uint8_t, 8> ff{0x10, 90, 1, 0, 0, 0, 0, 0};
  const std::array<std::uint8_t, 8> sf{0x01, 0, 0xCC, 0xCC, 0xCC, 0xCC, 0xCC, 0xCC};
  protocols::Message m;
  ASSERT_EQ(pair.a->send(Frame{header_ids().data, 0, ff}), LinkStatus::ok);
  EXPECT_EQ(target.receive(m), ChannelStatus::would_block);
  ASSERT_EQ(pair.a->send(Frame{header_ids().data, 0, sf}), LinkStatus::ok);
  (void)target.receive(m);  // a one-byte envelope: refused itself, and the transfer lost
  EXPECT_EQ(target.counters().decode[protocols::DecodeStatus::kBadSequence], 1U);
  ASSERT_EQ(pair.a->send(Frame{header_ids().data, 0, ff}), LinkStatus::ok);
  EXPECT_EQ(target.receive(m), ChannelStatus::would_block);
  std::this_thread::sleep_for(kIsoTpConsecutiveTimeout + milliseconds(50));
  EXPECT_EQ(target.receive(m), ChannelStatus::would_block);
  EXPECT_EQ(target.counters().decode[protocols::DecodeStatus::kBadSequence], 2U);
  EXPECT_EQ(target.receive(m), ChannelStatus::would_block);  // counted once
  EXPECT_EQ(target.counters().decode[protocols::DecodeStatus::kBadSequence], 2U);
}

// USB is a byte stream (ICD §7: frames may straddle packets and transfers): whatever pieces
// the link hands up, every frame in them is decoded, none lost behind another in one piece.
TEST(UsbFraming, PiecesOfTheStreamHoldingSeveralFramesOrPartOfOne) {
  LoopbackPair pair = make_loopback_pair(LoopbackConfig{});
  MessageChannel target(*pair.b, Framing::usb_bulk, Node::kTarget);
  std::vector<std::uint8_t> stream;
  for (std::uint64_t t = 1; t <= 5; ++t) {
    protocols::Heartbeat hb;
    hb.transmit_time_ns = t;
    std::array<std::uint8_t, 256> frame{};
    std::size_t n = 0;
    ASSERT_EQ(protocols::encode_usb_frame(
                  protocols::Message{Node::kEmulator, static_cast<std::uint16_t>(t), hb}, frame, n),
              protocols::EncodeStatus::kOk);
    if (t == 3) stream.insert(stream.end(), {0x4C, 0x48, 0x00, 0x17});  // junk, a false start
    stream.insert(stream.end(), frame.begin(), frame.begin() + static_cast<std::ptrdiff_t>(n));
  }
  // Pieces: the first two frames and half the third; the rest of it and the last two.
  const std::size_t cut = stream.size() / 2 + 3;
  ASSERT_EQ(pair.a->send(Frame{0, 0, std::span(stream).first(cut)}), LinkStatus::ok);
  ASSERT_EQ(pair.a->send(Frame{0, 0, std::span(stream).subspan(cut)}), LinkStatus::ok);
  std::vector<std::uint64_t> times;
  protocols::Message m;
  for (int i = 0; i < 20 && times.size() < 5; ++i) {
    if (target.receive(m) == ChannelStatus::ok) {
      times.push_back(std::get<protocols::Heartbeat>(m.body).transmit_time_ns);
    }
  }
  EXPECT_EQ(times, (std::vector<std::uint64_t>{1, 2, 3, 4, 5}));
  EXPECT_EQ(target.total_counts().lost, 0U);
}

}  // namespace
}  // namespace lidar_hil::drivers
