// The closed loop over the real kernel stacks (issue 8), run inside the VM rig: the same landing
// over the in-process loopback, over vcan0 with CAN FD frames and with classic CAN frames (ISO-TP
// both), and over USB (the
// emulator a FunctionFS gadget, the target a libusb host, through dummy_hcd). Lockstep makes the
// landing bit-identical on every link for one seed.

#include <algorithm>
#include <cstdio>
#include <vector>

#include <gtest/gtest.h>

#include "drivers/recording/capture.hpp"
#include "hil_bridge/landing.hpp"

namespace lidar_hil::bridge {
namespace {

LandingConfig config(LinkKind link) {
  LandingConfig c;  // Table 1 nominal, 500 m, the default scene
  c.link = link;
  c.images = false;
  c.progress = false;
  c.reply_timeout_s = 60.0;  // software emulation is slow; a hang still ends
  return c;
}

void print(const char* name, const LandingOutcome& o) {
  std::printf(
      "%s: landed %d safe %d at (%.6f, %.6f) t %.3f s, %d redesignations, %llu frames out, "
      "%.1f s wall\n",
      name, o.landed, o.judgement.truly_safe, o.touchdown.footpad_centroid_m.x(),
      o.touchdown.footpad_centroid_m.y(), o.touchdown.time_s, o.session.redesignations,
      static_cast<unsigned long long>(o.session.frames_sent), o.session.wall_time_s);
  const HeartbeatStats& h = o.session.heartbeats;
  std::vector<double> rt = h.round_trip_s;
  std::sort(rt.begin(), rt.end());
  if (!rt.empty()) {
    std::printf("%s: heartbeats %zu of %d echoed, round trip min %.0f median %.0f max %.0f us\n",
                name, rt.size(), h.sent, 1e6 * rt.front(), 1e6 * rt[rt.size() / 2],
                1e6 * rt.back());
  }
}

TEST(ClosedLoopVm, SameLandingOverLoopbackCanFdClassicCanAndUsb) {
  const LandingOutcome loop = run_landing(config(LinkKind::loopback));
  print("loopback", loop);
  ASSERT_TRUE(loop.landed) << loop.session.error;
  EXPECT_TRUE(loop.judgement.truly_safe);
  for (const LinkKind link : {LinkKind::canfd, LinkKind::can, LinkKind::usb}) {
    LandingConfig c = config(link);
    // The CAN landings recorded (--record): CAN FD as a pcap, classic CAN as a candump log.
    if (link == LinkKind::canfd) c.record_path = "/tmp/closed_loop_canfd.pcap";
    if (link == LinkKind::can) c.record_path = "/tmp/closed_loop_can.log";
    const LandingOutcome o = run_landing(c);
    print(to_string(link).c_str(), o);
    ASSERT_TRUE(o.landed) << to_string(link) << ": " << o.session.error;
    EXPECT_EQ(o.touchdown.footpad_centroid_m, loop.touchdown.footpad_centroid_m) << to_string(link);
    EXPECT_EQ(o.touchdown.time_s, loop.touchdown.time_s) << to_string(link);
    EXPECT_EQ(o.session.redesignations, loop.session.redesignations) << to_string(link);
    EXPECT_EQ(o.propellant_used_kg, loop.propellant_used_kg) << to_string(link);
    EXPECT_EQ(o.target_assembly.samples_missing, 0U) << to_string(link);
    EXPECT_EQ(o.target_assembly.scans_crc_mismatch, 0U) << to_string(link);
    EXPECT_EQ(o.session.channel.decode.rejected(), 0U) << to_string(link);
    if (c.record_path.empty()) continue;
    // Every frame the emulator's socket sent and received, in the file, each of its kind.
    std::vector<drivers::CapturedFrame> frames;
    if (link == LinkKind::canfd) {
      const drivers::PcapFile f = drivers::read_pcap(c.record_path.string());
      EXPECT_EQ(f.linktype, drivers::kLinktypeCanSocketcan);
      frames = f.frames;
    } else {
      frames = drivers::read_candump_log(c.record_path.string());
    }
    EXPECT_EQ(frames.size(), o.session.frames_sent + o.session.frames_received) << to_string(link);
    EXPECT_EQ(o.recorded_frames, frames.size()) << to_string(link);
    const auto fd = std::count_if(
        frames.begin(), frames.end(),
        [](const drivers::CapturedFrame& f) { return (f.flags & drivers::kFrameCanFd) != 0; });
    EXPECT_EQ(static_cast<std::size_t>(fd), link == LinkKind::canfd ? frames.size() : 0U)
        << to_string(link);
    std::printf("%s: recorded %zu frames to %s\n", to_string(link).c_str(), frames.size(),
                c.record_path.c_str());
  }
}

}  // namespace
}  // namespace lidar_hil::bridge
