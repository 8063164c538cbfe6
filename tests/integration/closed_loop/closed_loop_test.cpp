// The closed loop end to end (issue 8): the simulator and the target, each speaking only the
// protocol, over the in-process loopback and over real UDP sockets on 127.0.0.1, in lockstep.
// Expected values come from the requirements (Table 1 limits, the guidance's touchdown targets),
// not from a previous run.

#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <thread>
#include <unistd.h>
#include <variant>

#include <gtest/gtest.h>

#include "drivers/link/loopback_link.hpp"
#include "drivers/recording/capture.hpp"
#include "fsw_under_test/target/target_loop.hpp"
#include "hil_bridge/landing.hpp"
#include "protocols/ccsds.hpp"
#include "protocols/status_codes.hpp"

namespace lidar_hil::bridge {
namespace {

LandingConfig quick_config(LinkKind link) {
  LandingConfig c;  // Table 1 nominal: 500 m, 100 x 100 samples, rock density 0.1
  c.link = link;
  c.images = false;
  c.progress = false;
  return c;
}

// The emulator's side of a session over the in-process loopback, for the tests that play the
// target by hand on pair.b.
struct EmulatorRig {
  explicit EmulatorRig(const LandingConfig& c) : sim(c) {}
  Simulator sim;
  drivers::LoopbackPair pair = drivers::make_loopback_pair(drivers::LoopbackConfig{});
  drivers::MessageChannel channel{*pair.a, drivers::Framing::ccsds_datagram,
                                  protocols::Node::kEmulator};
};

TEST(ClosedLoop, LandsSafelyOnTheDefaultSceneOverLoopback) {
  const LandingOutcome o = run_landing(quick_config(LinkKind::loopback));
  ASSERT_TRUE(o.session.error.empty()) << o.session.error;
  ASSERT_TRUE(o.landed);
  EXPECT_TRUE(o.judgement.truly_safe) << "slope " << o.judgement.site_truth.slope_rad
                                      << " rad, roughness " << o.judgement.site_truth.roughness_m;
  // Guidance's touchdown requirements (issue 7): within 0.1 m of the site, horizontal speed
  // <= 0.1 m/s, vertical about the 1 m/s descent rate, erect.
  EXPECT_LT(o.judgement.miss_distance_m, 0.1);
  EXPECT_LT(o.touchdown.horizontal_speed_mps, 0.1);
  EXPECT_NEAR(o.touchdown.vertical_speed_mps, 1.0, 0.2);
  EXPECT_LT(o.touchdown.tilt_rad, 0.01);
  // The paper's loop: a scan about once a second from 500 m down to the redesignation floor.
  EXPECT_GT(o.session.scans.size(), 20U);
  EXPECT_EQ(o.target_counters.scans_processed, o.session.scans.size());
  EXPECT_EQ(o.target_assembly.samples_missing, 0U);
  EXPECT_EQ(o.target_assembly.scans_complete, o.session.scans.size());
  EXPECT_EQ(o.session.received_from_target.lost, 0U);
  EXPECT_EQ(o.session.channel.decode.rejected(), 0U);
  EXPECT_GT(o.propellant_used_kg, 0.0);
  EXPECT_LT(o.propellant_used_kg, 300.0);  // of 300 kg usable (1000 kg wet, 700 kg dry)
}

// A free-running lidar: scans come once per period without requests; the target takes them.
// A touchdown the legs cannot take is no safe landing, whatever the ground: from 30 m at 25 m/s
// the full thrust cannot stop the vehicle. By hand, with the deceleration of full thrust on the
// initial mass (a = 8000 N / 1000 kg - 3.711 m/s^2; the mass burnt in ~1.3 s raises it under
// 2 %): v^2 = 25^2 - 2 a 30, v = 19.2 m/s, over the 3 m/s limit. The chosen site is the planned
// one (no scan was flown), not the frame's origin.
TEST(ClosedLoop, AHardTouchdownIsNotASafeLanding) {
  LandingConfig c = quick_config(LinkKind::loopback);
  c.vehicle.altitude_m = 30.0;
  const LandingOutcome o = run_landing(c);
  ASSERT_TRUE(o.landed);
  const double a = c.vehicle.max_thrust_n / c.vehicle.mass_kg - 3.711;
  const double v = std::sqrt(25.0 * 25.0 - 2.0 * a * 30.0);
  EXPECT_NEAR(o.touchdown.vertical_speed_mps, v, 1.0);  // the terrain under the pads: +- 0.5 m
  EXPECT_FALSE(o.judgement.within_touchdown_limits);
  EXPECT_FALSE(o.judgement.truly_safe);
  EXPECT_NE(o.judgement.beyond_limits.find("vertical 19"), std::string::npos)
      << o.judgement.beyond_limits;
  EXPECT_LT(o.judgement.miss_distance_m, 0.5);
  // Within limits raised past it, the same touchdown is judged by the ground alone.
  c.vehicle.max_touchdown_vertical_mps = 25.0;
  const LandingOutcome soft = run_landing(c);
  EXPECT_TRUE(soft.judgement.within_touchdown_limits);
  EXPECT_EQ(soft.judgement.truly_safe, soft.judgement.site_truth.safe);
}

TEST(ClosedLoop, LandsSafelyWithAFreeRunningLidar) {
  LandingConfig c = quick_config(LinkKind::loopback);
  c.fsw.free_running_lidar = true;
  const LandingOutcome o = run_landing(c);
  ASSERT_TRUE(o.landed) << o.session.error;
  EXPECT_TRUE(o.judgement.truly_safe);
  EXPECT_EQ(
      o.session.channel.received[static_cast<std::size_t>(protocols::MessageKind::kScanRequest)],
      0U);
  EXPECT_GT(o.session.scans.size(), 40U);  // every second down to touchdown, not to 20 m only
  // All but the scan cut short by the touchdown.
  EXPECT_EQ(o.target_counters.scans_processed + 1, o.session.scans.size());
}

// Lockstep: every step waits for both sides, so the landing is bit-identical on any link and
// whether the target is a thread of this process or the lidar-hil-target program.
TEST(ClosedLoop, SameSeedGivesTheSameLandingOnLoopbackUdpAndATargetProcess) {
  const LandingOutcome a = run_landing(quick_config(LinkKind::loopback));
  const LandingOutcome b = run_landing(quick_config(LinkKind::udp));
  LandingConfig pc = quick_config(LinkKind::udp);
  pc.target = TargetMode::process;
  pc.target_program = LIDAR_HIL_TARGET_PROGRAM;
  const LandingOutcome c = run_landing(pc);
  ASSERT_TRUE(a.landed && b.landed && c.landed)
      << a.session.error << " / " << b.session.error << " / " << c.session.error;
  for (const LandingOutcome* o : {&b, &c}) {
    EXPECT_EQ(a.touchdown.footpad_centroid_m, o->touchdown.footpad_centroid_m);
    EXPECT_EQ(a.touchdown.time_s, o->touchdown.time_s);
    EXPECT_EQ(a.session.redesignations, o->session.redesignations);
    EXPECT_EQ(a.propellant_used_kg, o->propellant_used_kg);
    EXPECT_EQ(a.session.steps, o->session.steps);
  }
  EXPECT_EQ(c.target_exit, "lidar-hil-target exit code 0");  // ended by the session's Status
}

TEST(ClosedLoop, ASilentTargetIsAReportedErrorNotAHang) {
  LandingConfig c = quick_config(LinkKind::loopback);
  c.reply_timeout_s = 0.3;
  EmulatorRig rig(c);
  SessionOptions options;
  options.reply_timeout_s = c.reply_timeout_s;
  Session session(rig.sim, rig.channel, options);  // nobody reads rig.pair.b
  const SessionResult r = session.run();
  EXPECT_FALSE(r.completed);
  EXPECT_EQ(r.error,
            "the target did not answer a Heartbeat within 0.3 s (is it running, on this link?)");
}

// Issue 8: with 1 % frame loss, a burst of 100 lost frames, 1 % duplicated and 1 % reordered
// frames on the way to the target, the landing is still safe, and what the target's channel
// counted matches what was injected: every lost frame is a gap in its stream or lies after the
// stream's last message (nothing later could reveal it), every duplicate is seen as one.
TEST(ClosedLoop, LandsSafelyThroughInjectedFaultsAndCountsThemExactly) {
  LandingConfig c = quick_config(LinkKind::loopback);
  c.faults.drop_probability = 0.01;
  c.faults.burst_at_frame = 1000;  // in the middle of the descent's scans
  c.faults.burst_length = 100;
  c.faults.duplicate_probability = 0.01;
  c.faults.reorder_probability = 0.01;
  // The 100-frame burst can fall while the session waits for a ThrustCommand; then it is crossed
  // only by NavState retransmissions, one per 20 ms of wall time: 2 s on a quiet machine, more
  // than the default 5 s reply timeout on a loaded one (seen in CI). This test counts faults; it
  // is not about the timeout, so give the retransmissions the time they need.
  c.reply_timeout_s = 30.0;
  const LandingOutcome o = run_landing(c);
  ASSERT_TRUE(o.session.error.empty()) << o.session.error;
  ASSERT_TRUE(o.landed);
  EXPECT_TRUE(o.judgement.truly_safe);
  const drivers::FaultStats& f = o.faults;
  EXPECT_EQ(f.window_dropped, 100U);
  EXPECT_GT(f.dropped, 10U);  // ~1 % of ~3000 frames
  EXPECT_GT(f.duplicated, 10U);
  EXPECT_GT(f.reordered, 10U);
  EXPECT_EQ(o.target_received.lost + o.unrevealed_tail, f.dropped + f.window_dropped);
  EXPECT_EQ(o.target_received.duplicated, f.duplicated);
  // A frame held back overtakes only frames of its own stream as a reordering the stream can
  // see; overtaking another stream's frame is invisible per stream.
  EXPECT_LE(o.target_received.reordered, f.reordered);
  EXPECT_GT(o.target_received.reordered, 0U);
  // Lost sample blocks are holes in the scans, never made-up samples.
  EXPECT_GT(o.target_assembly.samples_missing, 0U);
  EXPECT_GT(o.target_assembly.scans_partial, 0U);
  EXPECT_EQ(o.target_assembly.samples_duplicated % 2, 0U);  // whole blocks of an even size
}

// Faults on the way back: 2 % of the target's frames lost (ThrustCommands, ScanRequests,
// SiteReports and echoes among them). A NavState whose command was lost is sent again, and the
// target answers it again with the same command (ICD "NavState rules"), without a second
// guidance cycle: one cycle per step, as without faults. (The landing itself differs from the
// run without faults: a lost ScanRequest is made again only after its timeout.)
TEST(ClosedLoop, LandsThroughLostRepliesByAnsweringANavStateSentAgain) {
  const LandingOutcome clean = run_landing(quick_config(LinkKind::loopback));
  LandingConfig c = quick_config(LinkKind::loopback);
  c.faults.drop_probability = 0.02;
  c.faults.direction = FaultDirection::to_emulator;
  c.reply_timeout_s = 30.0;  // a loaded machine: retransmissions every 20 ms of wall time
  const LandingOutcome o = run_landing(c);
  ASSERT_TRUE(o.session.error.empty()) << o.session.error;
  ASSERT_TRUE(clean.landed && o.landed);
  EXPECT_EQ(o.faults.frames, 0U);          // nothing drawn on the emulator's side
  EXPECT_GT(o.target_faults.dropped, 5U);  // ~2 % of ~800 frames
  EXPECT_GT(o.session.received_from_target.lost, 0U);
  EXPECT_GT(o.target_counters.nav_answered_again, 0U);
  EXPECT_GE(o.session.nav_retransmissions, o.target_counters.nav_answered_again);
  EXPECT_EQ(o.target_counters.nav_rejected, 0U);
  EXPECT_EQ(o.session.target_nav_refused, 0U);
  EXPECT_TRUE(o.judgement.truly_safe);
  EXPECT_EQ(clean.target_counters.guidance_cycles, static_cast<std::uint64_t>(clean.session.steps));
  EXPECT_EQ(o.target_counters.guidance_cycles, static_cast<std::uint64_t>(o.session.steps));
}

// The same through the lidar-hil-target program, which injects its side's faults itself
// (--faults from the landing's configuration), both ways at once.
TEST(ClosedLoop, ATargetProcessInjectsItsSidesFaults) {
  LandingConfig c = quick_config(LinkKind::udp);
  c.target = TargetMode::process;
  c.target_program = LIDAR_HIL_TARGET_PROGRAM;
  c.faults.drop_probability = 0.02;
  c.faults.direction = FaultDirection::both;
  c.reply_timeout_s = 30.0;
  const LandingOutcome o = run_landing(c);
  ASSERT_TRUE(o.session.error.empty()) << o.session.error;
  ASSERT_TRUE(o.landed);
  EXPECT_TRUE(o.judgement.truly_safe);
  EXPECT_GT(o.faults.dropped, 10U);                    // ours, to the target
  EXPECT_GT(o.session.received_from_target.lost, 0U);  // its, to us
  EXPECT_EQ(o.target_exit, "lidar-hil-target exit code 0");
}

// A target that refuses a NavState says why (Status guidance fault stamped with its time): the
// session ends at once with that reason instead of waiting out the reply timeout.
TEST(ClosedLoop, ARefusedNavStateEndsTheRunWithTheTargetsReason) {
  LandingConfig c = quick_config(LinkKind::loopback);
  EmulatorRig rig(c);
  std::thread target([&] {
    drivers::MessageChannel t(*rig.pair.b, drivers::Framing::ccsds_datagram,
                              protocols::Node::kTarget);
    protocols::Message m;
    while (t.receive_blocking(m, std::chrono::seconds(2)) == drivers::ChannelStatus::ok) {
      if (std::holds_alternative<protocols::Heartbeat>(m.body)) {
        (void)t.send(protocols::Heartbeat{});
      } else if (const auto* n = std::get_if<protocols::NavState>(&m.body)) {
        protocols::Status s;
        s.time_ns = n->time_ns + 1;  // another NavState's refusal: not this one's
        s.severity = protocols::Severity::kWarning;
        s.code = protocols::kStatusGuidanceFault;
        s.detail = protocols::kNavRefusedStale;
        (void)t.send(s);
        s.time_ns = n->time_ns;
        s.detail = protocols::kNavRefusedMass;
        (void)t.send(s);
      } else if (const auto* s = std::get_if<protocols::Status>(&m.body);
                 s != nullptr && s->code == protocols::kStatusSessionEnd) {
        return;
      }
    }
  });
  SessionOptions options;
  options.reply_timeout_s = 60.0;
  Session session(rig.sim, rig.channel, options);
  const SessionResult r = session.run();
  target.join();
  EXPECT_FALSE(r.completed);
  EXPECT_EQ(r.error, "the target refused NavState t = 0 s (Status guidance fault, its mass is 0)");
  EXPECT_EQ(r.target_nav_refused, 2U);
  EXPECT_LT(r.wall_time_s, 30.0);  // not the reply timeout
}

// A target that answers the handshake and then goes silent: the session names what it waited for.
TEST(ClosedLoop, ATargetThatStopsAnsweringIsNamedWithWhatWasAwaited) {
  LandingConfig c = quick_config(LinkKind::loopback);
  EmulatorRig rig(c);
  std::vector<protocols::Status> told;  // what the silent target is told meanwhile
  std::thread target([&] {
    drivers::MessageChannel t(*rig.pair.b, drivers::Framing::ccsds_datagram,
                              protocols::Node::kTarget);
    protocols::Message m;
    bool answered = false;
    while (t.receive_blocking(m, std::chrono::seconds(2)) == drivers::ChannelStatus::ok) {
      if (!answered && std::holds_alternative<protocols::Heartbeat>(m.body)) {
        (void)t.send(protocols::Heartbeat{});  // and never answer again
        answered = true;
      } else if (const auto* s = std::get_if<protocols::Status>(&m.body)) {
        told.push_back(*s);
        if (s->code == protocols::kStatusSessionEnd) return;
      }
    }
  });
  SessionOptions options;
  options.reply_timeout_s = 0.3;
  options.peer_timeout_s = 0.1;
  Session session(rig.sim, rig.channel, options);
  const SessionResult r = session.run();
  target.join();
  EXPECT_FALSE(r.completed);
  EXPECT_EQ(r.error,
            "the target did not answer NavState t = 0 s with a ThrustCommand within 0.3 s");
  // Told once that it fell silent (after 0.1 s, before the run gave up at 0.3 s), then that the
  // session is over; its echo echoed nothing of ours, so nothing was measured.
  EXPECT_EQ(r.heartbeats.peer_silent_sent, 1);
  ASSERT_EQ(told.size(), 2U);
  EXPECT_EQ(told[0].code, protocols::kStatusPeerSilent);
  EXPECT_GE(told[0].detail, 100U);
  EXPECT_LT(told[0].detail, 300U);
  EXPECT_EQ(told[1].code, protocols::kStatusSessionEnd);
  EXPECT_TRUE(r.heartbeats.round_trip_s.empty());
}

// `--record FILE.pcap`: every frame the emulator's link sent and received is in the file, in
// order, the datagrams as IPv4/UDP between the loopback's placeholder ports (50000 the emulator,
// 50001 the target); the first is the handshake's Heartbeat and the last one sent the closing
// Status, each decoding as what it was.
TEST(ClosedLoop, RecordsTheLinkTrafficAsPcap) {
  LandingConfig c = quick_config(LinkKind::loopback);
  c.record_path = std::filesystem::temp_directory_path() /
                  ("lidar_hil_closed_loop_" + std::to_string(::getpid()) + ".pcap");
  const LandingOutcome o = run_landing(c);
  ASSERT_TRUE(o.landed) << o.session.error;
  const drivers::PcapFile f = drivers::read_pcap(c.record_path.string());
  std::filesystem::remove(c.record_path);
  EXPECT_EQ(f.linktype, drivers::kLinktypeRaw);
  ASSERT_EQ(f.frames.size(), o.session.frames_sent + o.session.frames_received);
  EXPECT_EQ(o.recorded_frames, f.frames.size());
  const auto from_emulator = [](const drivers::CapturedFrame& x) { return x.src_port == 50000; };
  EXPECT_EQ(
      static_cast<std::uint64_t>(std::count_if(f.frames.begin(), f.frames.end(), from_emulator)),
      o.session.frames_sent);
  protocols::Message first;
  ASSERT_EQ(protocols::decode_datagram(f.frames.front().payload, first),
            protocols::DecodeStatus::kOk);
  EXPECT_TRUE(std::holds_alternative<protocols::Heartbeat>(first.body));
  const auto last_sent = std::find_if(f.frames.rbegin(), f.frames.rend(), from_emulator);
  protocols::Message last;
  ASSERT_EQ(protocols::decode_datagram(last_sent->payload, last), protocols::DecodeStatus::kOk);
  const auto* end = std::get_if<protocols::Status>(&last.body);
  ASSERT_NE(end, nullptr);
  EXPECT_EQ(end->code, protocols::kStatusSessionEnd);
  for (const drivers::CapturedFrame& x : f.frames) {
    EXPECT_TRUE(x.src_port == 50000 ? x.dst_port == 50001
                                    : x.src_port == 50001 && x.dst_port == 50000);
  }
}

TEST(ClosedLoop, ARecordingNeedsAFormatTheLinkHas) {
  LandingConfig c = quick_config(LinkKind::loopback);
  c.record_path = "x.log";  // a candump log on a datagram link
  EXPECT_THROW(validate(c), std::invalid_argument);
  c.record_path = "x.txt";
  EXPECT_THROW(validate(c), std::invalid_argument);
  c.link = LinkKind::usb;  // usbmon records in a pcap, no candump log
  c.record_path = "x.log";
  EXPECT_THROW(validate(c), std::invalid_argument);
  c.record_path = "x.pcap";
  EXPECT_NO_THROW(validate(c));
  c.link = LinkKind::canfd;
  c.record_path = "x.log";
  EXPECT_NO_THROW(validate(c));
}

struct ClockedRun {
  SessionResult session;
  target::ExecutiveCounters target;
  target::LoopCounters loop;
};

// A landing against our target run as a thread whose wall clock is `ahead_ns` ahead of ours.
ClockedRun land_with_target_clock_ahead(std::uint64_t ahead_ns) {
  const LandingConfig c = quick_config(LinkKind::loopback);
  Simulator sim(c);
  drivers::LoopbackPair pair = drivers::make_loopback_pair(drivers::LoopbackConfig{});
  drivers::MessageChannel emulator(*pair.a, drivers::Framing::ccsds_datagram,
                                   protocols::Node::kEmulator);
  drivers::MessageChannel target_channel(*pair.b, drivers::Framing::ccsds_datagram,
                                         protocols::Node::kTarget);
  target::Executive executive;
  EXPECT_TRUE(executive.initialise(executive_config(c, sim.planned_site_m())).ok());
  target::TargetLoopOptions loop_options;
  loop_options.wall_clock_ns = [ahead_ns] { return drivers::realtime_ns() + ahead_ns; };
  target::TargetLoop loop(target_channel, executive, loop_options);
  std::atomic<bool> stop{false};
  std::thread thread([&] { (void)loop.run(stop); });  // ends on the closing Status
  Session session(sim, emulator, SessionOptions{});
  ClockedRun run{session.run(), {}, {}};
  thread.join();
  run.target = executive.counters();
  run.loop = loop.counters();
  return run;
}

// Heartbeats (docs/protocol.md, "Heartbeat"): one a simulated second after the handshake's, each
// echoed and measured; the target's clock offset is found to within half the round trip (the
// bound holds on any split of the round trip between the directions), and an offset beyond the
// 1 ms limit on every split is reported to the target once, as Status clock unsynced; the target,
// measuring our clock from our Heartbeats, reports it to us once too.
TEST(ClosedLoop, HeartbeatsMeasureTheTargetClockAndReportAnOffsetBeyondTheLimit) {
  for (const std::uint64_t ahead_ns : {std::uint64_t{0}, std::uint64_t{5'000'000}}) {
    SCOPED_TRACE("target clock ahead by " + std::to_string(ahead_ns) + " ns");
    const ClockedRun run = land_with_target_clock_ahead(ahead_ns);
    const SessionResult& r = run.session;
    ASSERT_TRUE(r.completed) << r.error;
    const HeartbeatStats& h = r.heartbeats;
    // After the handshake's (one, or a few if the target was slow to start), one at every whole
    // simulated second a step began at.
    const int periodic = static_cast<int>(std::floor((r.steps - 1) * 0.1 + 1e-9));
    EXPECT_GE(h.sent, 1 + periodic);
    EXPECT_LE(h.sent, 4 + periodic);
    EXPECT_GT(periodic, 50);                                             // a 60 s descent
    EXPECT_EQ(h.round_trip_s.size(), static_cast<std::size_t>(h.sent));  // a lossless link
    for (const double rt : h.round_trip_s) EXPECT_GE(rt, 0.0);
    const std::size_t b = h.best().value();
    EXPECT_NEAR(h.offset_s[b], static_cast<double>(ahead_ns) * 1e-9,
                0.5 * h.round_trip_s[b] + 1e-6);
    EXPECT_EQ(h.clock_unsynced_sent, ahead_ns > 1'000'000);
    // The target saw that Status, and the closing one; it measured our clock from our
    // Heartbeats, which echo its echoes, and reported it unsynced once too.
    EXPECT_EQ(run.target.status_received, ahead_ns > 1'000'000 ? 2U : 1U);
    EXPECT_EQ(h.target_clock_unsynced, ahead_ns > 1'000'000 ? 1 : 0);
    EXPECT_GT(run.loop.clock_measurements, 50U);
    EXPECT_NEAR(static_cast<double>(run.loop.peer_clock_offset_ns), -static_cast<double>(ahead_ns),
                0.5 * static_cast<double>(run.loop.best_round_trip_ns) + 1.0);
    EXPECT_EQ(run.target.heartbeats, static_cast<std::uint64_t>(h.sent));
    EXPECT_EQ(h.peer_silent_sent + h.target_peer_silent, 0);
  }
}

// The landing configuration's heartbeat settings reach the session: a heartbeat every 10 s of
// simulated time instead of every second, and a peer timeout of 1 ms, shorter than the target
// takes to map a scan, so that the bridge reports the target's silence (Status 0x0302) while it
// waits for a command. The landing is still a safe one: those reports change nothing. (The
// in-process target looks for silence when its 20 ms poll runs out, and a lockstep landing never
// pauses that long; its side of the setting is checked with the arguments, LandingConfig tests.)
TEST(ClosedLoop, TheHeartbeatSettingsReachTheBridgeAndTheTarget) {
  LandingConfig c = quick_config(LinkKind::loopback);
  c.heartbeat_period_s = 10.0;
  c.peer_timeout_s = 0.001;
  const LandingOutcome o = run_landing(c);
  ASSERT_TRUE(o.session.error.empty()) << o.session.error;
  ASSERT_TRUE(o.landed);
  EXPECT_TRUE(o.judgement.truly_safe);
  const HeartbeatStats& h = o.session.heartbeats;
  const int periodic = static_cast<int>(std::floor((o.session.steps - 1) * 0.1 / 10.0 + 1e-9));
  EXPECT_GE(periodic, 5);  // a 60 s descent
  EXPECT_GE(h.sent, 1 + periodic);
  EXPECT_LE(h.sent, 4 + periodic);
  EXPECT_GE(h.peer_silent_sent, 1);
}

}  // namespace
}  // namespace lidar_hil::bridge
