#include "fsw_under_test/target/executive.hpp"

#include <cmath>
#include <functional>
#include <variant>
#include <vector>

#include <gtest/gtest.h>

#include "protocols/body_codec.hpp"
#include "protocols/quantization.hpp"
#include "protocols/status_codes.hpp"
#include "tests/support/allocation_counter.hpp"

namespace lidar_hil::target {
namespace {

using protocols::Message;

constexpr double kAltitudeM = 100.0;  // sensor height above flat ground at z = 0
constexpr double kMassKg = 1000.0;

// Ground truth for the synthetic scans: flat ground at z = 0 with an optional flat-topped block
// (a "rock") of the given half-width and height centred on (bx, by).
struct Scene {
  double block_x_m = 0.0;
  double block_y_m = 0.0;
  double block_half_m = 0.0;  // 0: no block
  double block_height_m = 0.0;
  bool no_returns = false;  // every pulse lost (flag no-return, no range)

  // Range along the unit direction d from p, to the block top if the top is hit, else the ground.
  [[nodiscard]] double range(const Eigen::Vector3d& p, const Eigen::Vector3d& d) const {
    if (block_half_m > 0.0) {
      const double t = (p.z() - block_height_m) / -d.z();
      const Eigen::Vector3d hit = p + t * d;
      if (std::abs(hit.x() - block_x_m) <= block_half_m &&
          std::abs(hit.y() - block_y_m) <= block_half_m) {
        return t;
      }
    }
    return p.z() / -d.z();
  }
};

Message nav_at(double t_s) {
  protocols::NavState nav;
  nav.time_ns = protocols::time_to_ns(t_s);
  nav.position_mm = protocols::vec3_to_code(0.0, 0.0, kAltitudeM, protocols::kPositionLsb_m);
  nav.attitude = protocols::quat_to_code(1.0, 0.0, 0.0, 0.0);  // erect
  nav.mass_g = static_cast<std::uint32_t>(kMassKg * 1000.0);
  return Message{protocols::Node::kEmulator, 0, nav};
}

Message nav_at_velocity(double t_s, const Eigen::Vector3d& v_mps) {
  Message m = nav_at(t_s);
  std::get<protocols::NavState>(m.body).velocity_um_s =
      protocols::vec3_to_code(v_mps.x(), v_mps.y(), v_mps.z(), protocols::kVelocityLsb_m_s);
  return m;
}

Message nav_at_height(double t_s, double z_m, double vz_mps) {
  Message m = nav_at(t_s);
  auto& nav = std::get<protocols::NavState>(m.body);
  nav.position_mm = protocols::vec3_to_code(0.0, 0.0, z_m, protocols::kPositionLsb_m);
  nav.velocity_um_s = protocols::vec3_to_code(0.0, 0.0, vz_mps, protocols::kVelocityLsb_m_s);
  return m;
}

class ExecutiveTest : public ::testing::Test {
 protected:
  void SetUp() override {
    config.initial_site_m = Eigen::Vector3d::Zero();
    ASSERT_TRUE(exec.initialise(config).ok());
  }

  // Feeds one message and collects the replies.
  void feed(const Message& m) {
    exec.handle(m, out);
    for (int i = 0; i < out.size(); ++i) {
      replies.push_back(out[i]);
    }
  }

  template <class T>
  [[nodiscard]] std::vector<T> replies_of() const {
    std::vector<T> v;
    for (const Message& m : replies) {
      if (const auto* x = std::get_if<T>(&m.body)) v.push_back(*x);
    }
    return v;
  }

  // The ScanHeader of a 100 x 100 raster scan from (0, 0, kAltitudeM) looking straight down,
  // its first pulse at start_s, 0.1 ms apart.
  [[nodiscard]] protocols::ScanHeader header(std::uint32_t id, double start_s) const {
    protocols::ScanHeader h;
    h.scan_id = id;
    h.start_time_ns = protocols::time_to_ns(start_s);
    h.pulse_period_ns = 100'000;
    h.sensor_position_mm = protocols::vec3_to_code(0, 0, kAltitudeM, protocols::kPositionLsb_m);
    h.sensor_attitude = protocols::quat_to_code(0.0, 1.0, 0.0, 0.0);
    h.samples_per_line = static_cast<std::uint16_t>(config.samples_per_line);
    h.lines = static_cast<std::uint16_t>(config.lines);
    h.fov_theta_nrad = protocols::to_code_u32(config.field_of_view_rad, protocols::kFovLsb_rad);
    h.fov_phi_nrad = h.fov_theta_nrad;
    return h;
  }

  // Streams a 100 x 100 raster scan of `scene` from (0, 0, kAltitudeM), looking straight down,
  // with NavStates every 50 ms, as the emulator would; `drop_block` loses one block.
  // `crc_flip` is XORed into the ScanEnd's CRC.
  void stream_scan(std::uint32_t id, double start_s, const Scene& scene, int drop_block = -1,
                   std::uint32_t crc_flip = 0) {
    const int n = config.samples_per_line;
    const int m = config.lines;
    const double f = config.field_of_view_rad;
    const protocols::SampleQuantization q;
    feed(Message{protocols::Node::kEmulator, 0, header(id, start_s)});

    protocols::ScanCrc crc;
    const Eigen::Vector3d p(0.0, 0.0, kAltitudeM);
    double next_nav_s = start_s;
    constexpr int kPerBlock = 100;
    for (int first = 0, b = 0; first < n * m; first += kPerBlock, ++b) {
      protocols::SampleBlock block;
      block.scan_id = id;
      block.first_sample_index = static_cast<std::uint32_t>(first);
      block.count = kPerBlock;
      for (int k = first; k < first + kPerBlock; ++k) {
        const double theta = -f / 2 + (k % n + 0.5) * f / n;
        const double phi = -f / 2 + (k / n + 0.5) * f / m;
        // d_L = q_LS d_S with q_LS = 180 deg about x: (x, y, z) -> (x, -y, -z).
        const Eigen::Vector3d d(std::sin(theta), std::sin(phi) * std::cos(theta),
                                -std::cos(phi) * std::cos(theta));
        const protocols::SampleCode c =
            scene.no_returns
                ? protocols::sample_to_code(0.0, theta, phi, 0.0, protocols::kFlagNoReturn, q)
                : protocols::sample_to_code(scene.range(p, d), theta, phi, 0.5, 0, q);
        block.samples[static_cast<std::size_t>(k - first)] = c;
        crc.add(std::span<const protocols::SampleCode>(&c, 1));
      }
      const double block_end_s = start_s + (first + kPerBlock) * 1e-4;
      while (next_nav_s <= block_end_s) {
        feed(nav_at_velocity(next_nav_s, nav_velocity_mps));
        next_nav_s += 0.05;
      }
      if (b != drop_block) {
        feed(Message{protocols::Node::kEmulator, 0, block});
      }
    }
    feed(nav_at_velocity(next_nav_s, nav_velocity_mps));
    protocols::ScanEnd e;
    e.scan_id = id;
    e.sample_count = static_cast<std::uint32_t>(n * m);
    e.samples_crc32c = crc.value() ^ crc_flip;
    e.end_time_ns = protocols::time_to_ns(start_s + (n * m - 1) * 1e-4);
    feed(Message{protocols::Node::kEmulator, 0, e});
  }

  // The site reports of one scan of flat ground, with the pre-planned site at (x, 0, 0).
  std::vector<protocols::SiteReport> scan_flat_ground_with_site_at(double x_m) {
    config.initial_site_m = Eigen::Vector3d(x_m, 0.0, 0.0);
    EXPECT_TRUE(exec.initialise(config).ok());
    feed(nav_at(0.0));
    stream_scan(1, 0.05, Scene{});
    return replies_of<protocols::SiteReport>();
  }

  // A vehicle whose thrust may tilt only 0.1 rad from the vertical, 100 m up with velocity v:
  // the executive initialised for it, its first NavState taken, and then a scan of a 1 m block
  // of half-width half_m on the site (the NavStates during the scan with the same velocity).
  void narrow_cone_vehicle_scans_block(const Eigen::Vector3d& v_mps, double half_m) {
    config.guidance.limits.cone_half_angle_rad = 0.1;
    ASSERT_TRUE(exec.initialise(config).ok());
    nav_velocity_mps = v_mps;
    feed(nav_at_velocity(0.0, nav_velocity_mps));
    Scene scene;
    scene.block_half_m = half_m;
    scene.block_height_m = 1.0;
    stream_scan(1, 0.05, scene);
  }

  // What guidance, configured as the executive's, says of a site from that vehicle's state.
  [[nodiscard]] guidance::DivertAssessment assess(const Eigen::Vector3d& site_m) const {
    guidance::LandingGuidance g;
    EXPECT_EQ(g.configure(config.guidance), guidance::ConfigStatus::ok);
    guidance::NavigationState state;
    state.position_m = Eigen::Vector3d(0.0, 0.0, kAltitudeM);
    state.velocity_mps = nav_velocity_mps;
    state.mass_kg = kMassKg;
    return g.assess(state, site_m);
  }

  // The replies hold exactly one Status, with this code, detail and severity.
  void expect_one_status(std::uint16_t code, std::uint32_t detail, protocols::Severity severity) {
    const auto statuses = replies_of<protocols::Status>();
    ASSERT_EQ(statuses.size(), 1U);
    EXPECT_EQ(statuses[0].code, code);
    EXPECT_EQ(statuses[0].detail, detail);
    EXPECT_EQ(statuses[0].severity, severity);
  }

  ExecutiveConfig config;
  Executive exec;
  Outbox out;
  std::vector<Message> replies;
  Eigen::Vector3d nav_velocity_mps = Eigen::Vector3d::Zero();  // of stream_scan's NavStates
};

TEST(ExecutiveConfig, ErrorsNameTheField) {
  ExecutiveConfig c;
  c.scan_period_s = 0.0;
  EXPECT_EQ(check_config(c).field, "scan_period_s");
  c = ExecutiveConfig{};
  c.lines = 200;  // 100 x 200 > 10 000 samples
  EXPECT_EQ(check_config(c).field, "samples_per_line*lines");
  c = ExecutiveConfig{};
  c.initial_site_m.x() = std::nan("");
  EXPECT_EQ(check_config(c).field, "initial_site_m");
  c = ExecutiveConfig{};
  c.hazard.max_roughness_m = -1.0;
  Executive e;
  EXPECT_FALSE(e.initialise(c).ok());
  EXPECT_TRUE(check_config(ExecutiveConfig{}).ok());
}

TEST_F(ExecutiveTest, EveryNavStateGetsAThrustCommandAndScansAreRequestedOncePerPeriod) {
  for (int i = 0; i <= 10; ++i) {  // 0 .. 0.5 s
    feed(nav_at(0.05 * i));
  }
  EXPECT_EQ(replies_of<protocols::ThrustCommand>().size(), 11U);
  const auto requests = replies_of<protocols::ScanRequest>();
  ASSERT_EQ(requests.size(), 1U);  // the first scan is still outstanding
  EXPECT_EQ(requests[0].samples_per_line, 100);
  EXPECT_EQ(requests[0].landing_site_mm, (protocols::Vec3Code{0, 0, 0}));
  EXPECT_TRUE(replies_of<protocols::ThrustCommand>().front().engine_on);
  // A NavState going back in time is refused: no command, a Status that says why.
  const std::size_t before = replies.size();
  feed(nav_at(0.1));
  ASSERT_EQ(replies.size(), before + 1);
  const auto* s = std::get_if<protocols::Status>(&replies.back().body);
  ASSERT_NE(s, nullptr);
  EXPECT_EQ(s->code, protocols::kStatusGuidanceFault);
  EXPECT_EQ(s->detail, protocols::kNavRefusedStale);
  EXPECT_EQ(s->time_ns, protocols::time_to_ns(0.1));
  EXPECT_EQ(exec.counters().nav_rejected, 1U);
}

// A scan whose data stops is not waited for until its header's last pulse: a header that starts
// its 100 x 100 scan 1e6 s ahead (ICD-legal), with no block or ScanEnd after it, would have held
// off every scan request for 11 days. Nothing of it for the request timeout (3 s): it is
// processed with what arrived (nothing: Status hazard fault and scan incomplete) and scans are
// requested again.
TEST_F(ExecutiveTest, AScanWhoseDataStopsIsGivenUpAfterTheRequestTimeout) {
  feed(nav_at(0.0));
  ASSERT_EQ(replies_of<protocols::ScanRequest>().size(), 1U);
  feed(Message{protocols::Node::kEmulator, 0, header(1, 1e6)});  // no end by its times till then
  ASSERT_TRUE(exec.assembly_in_progress());
  for (int i = 1; i <= 58; ++i) feed(nav_at(0.05 * i));  // to 2.9 s
  EXPECT_TRUE(exec.assembly_in_progress());
  EXPECT_EQ(replies_of<protocols::ScanRequest>().size(), 1U);
  for (int i = 59; i <= 70; ++i) feed(nav_at(0.05 * i));  // to 3.5 s
  EXPECT_FALSE(exec.assembly_in_progress());
  EXPECT_EQ(exec.assembly().scans_stalled, 1U);
  EXPECT_EQ(exec.counters().scans_processed, 1U);
  EXPECT_EQ(replies_of<protocols::ScanRequest>().size(), 2U);  // asked for again
}

// Data that comes before the first NavState has no time yet: it counts from that NavState, not
// from time zero (a target joining at t = 100 s gives the scan under way its 3 s, not none).
TEST_F(ExecutiveTest, ScanDataBeforeTheFirstNavStateCountsFromIt) {
  feed(Message{protocols::Node::kEmulator, 0, header(1, 1e6)});  // no end by its times till then
  feed(nav_at(100.0));
  EXPECT_TRUE(exec.assembly_in_progress());
  feed(nav_at(103.5));
  EXPECT_FALSE(exec.assembly_in_progress());
  EXPECT_EQ(exec.assembly().scans_stalled, 1U);
}

TEST_F(ExecutiveTest, TheLastNavStateSentAgainIsAnsweredAgainUnlessItIsADuplicate) {
  Message first = nav_at(0.0);
  first.sequence = 7;
  feed(first);
  Message next = nav_at(0.05);
  next.sequence = 8;
  feed(next);
  ASSERT_EQ(replies_of<protocols::ThrustCommand>().size(), 2U);
  const protocols::ThrustCommand answer = replies_of<protocols::ThrustCommand>().back();
  const std::uint64_t cycles = exec.counters().guidance_cycles;
  // The same frame twice on the link (its count again): answered once.
  replies.clear();
  feed(next);
  EXPECT_TRUE(replies.empty());
  EXPECT_EQ(exec.counters().nav_duplicates, 1U);
  // The emulator sending it again (a new count; our answer may have been lost): the same
  // command again, without a second guidance cycle; and again for a second retransmission.
  for (const std::uint16_t count : {std::uint16_t{9}, std::uint16_t{10}}) {
    Message again = next;
    again.sequence = count;
    replies.clear();
    feed(again);
    ASSERT_EQ(replies.size(), 1U);
    const auto* c = std::get_if<protocols::ThrustCommand>(&replies[0].body);
    ASSERT_NE(c, nullptr);
    EXPECT_EQ(c->time_ns, answer.time_ns);
    EXPECT_EQ(c->acceleration_um_s2, answer.acceleration_um_s2);
    EXPECT_EQ(c->engine_on, answer.engine_on);
  }
  EXPECT_EQ(exec.counters().nav_answered_again, 2U);
  EXPECT_EQ(exec.counters().guidance_cycles, cycles);
  EXPECT_EQ(exec.counters().nav_rejected, 0U);
  // An older one is refused, and the stream goes on.
  Message old = first;
  old.sequence = 11;
  replies.clear();
  feed(old);
  ASSERT_EQ(replies.size(), 1U);
  ASSERT_NE(std::get_if<protocols::Status>(&replies[0].body), nullptr);
  EXPECT_EQ(std::get<protocols::Status>(replies[0].body).detail, protocols::kNavRefusedStale);
  Message later = nav_at(0.1);
  later.sequence = 12;
  replies.clear();
  feed(later);
  EXPECT_EQ(replies_of<protocols::ThrustCommand>().size(), 1U);
  EXPECT_EQ(exec.counters().guidance_cycles, cycles + 1);
}

TEST_F(ExecutiveTest, ANavStateWithoutAttitudeOrMassIsRefusedWithItsReason) {
  feed(nav_at(0.0));
  Message no_attitude = nav_at(0.05);
  std::get<protocols::NavState>(no_attitude.body).attitude = protocols::quat_to_code(0.4, 0, 0, 0);
  Message no_mass = nav_at(0.1);
  std::get<protocols::NavState>(no_mass.body).mass_g = 0;
  for (const auto& [m, reason] : {std::pair{no_attitude, protocols::kNavRefusedAttitude},
                                  std::pair{no_mass, protocols::kNavRefusedMass}}) {
    replies.clear();
    feed(m);
    ASSERT_EQ(replies.size(), 1U);
    const auto* s = std::get_if<protocols::Status>(&replies[0].body);
    ASSERT_NE(s, nullptr);
    EXPECT_EQ(s->code, protocols::kStatusGuidanceFault);
    EXPECT_EQ(s->severity, protocols::Severity::kWarning);
    EXPECT_EQ(s->detail, reason);
    EXPECT_EQ(s->time_ns, std::get<protocols::NavState>(m.body).time_ns);
  }
  EXPECT_EQ(exec.counters().nav_rejected, 2U);
  // Neither moved the clock: the next NavState, even at 0.05 s, is answered.
  replies.clear();
  feed(nav_at(0.05));
  EXPECT_EQ(replies_of<protocols::ThrustCommand>().size(), 1U);
}

TEST_F(ExecutiveTest, SafeSiteOnFlatGroundIsKept) {
  feed(nav_at(0.0));
  stream_scan(1, 0.05, Scene{});
  const auto reports = replies_of<protocols::SiteReport>();
  ASSERT_EQ(reports.size(), 1U);
  EXPECT_TRUE(reports[0].safe);
  EXPECT_FALSE(reports[0].retarget);
  EXPECT_EQ(reports[0].scan_id, 1U);
  EXPECT_EQ(exec.counters().redesignations, 0U);
  EXPECT_EQ(exec.assembly().scans_complete, 1U);
}

TEST_F(ExecutiveTest, RockOnTheSiteCausesARedesignationToSafeGround) {
  feed(nav_at(0.0));
  Scene scene;
  scene.block_half_m = 1.5;    // a 3 m block...
  scene.block_height_m = 1.0;  // ...1 m tall (R_max = 0.5 m) on the pre-planned site
  stream_scan(1, 0.05, scene);
  const auto reports = replies_of<protocols::SiteReport>();
  ASSERT_EQ(reports.size(), 1U);
  EXPECT_TRUE(reports[0].retarget);
  EXPECT_TRUE(reports[0].safe);
  const Eigen::Vector3d site = exec.site_m();
  // The new site's lander footprint (radius 1.25 m) must clear the block (half-width 1.5 m).
  EXPECT_GT(std::max(std::abs(site.x()), std::abs(site.y())), 1.5 + 1.25);
  EXPECT_NEAR(site.z(), 0.0, 0.1);
  EXPECT_EQ(exec.counters().redesignations, 1U);
  EXPECT_NEAR(reports[0].site_mm.x * 1e-3, site.x(), 1e-3);
}

// The paper replaces a site that is hazardous. One the map does not show is not known to be:
// it is kept (before, it was replaced by the best site of a map that did not contain it, which
// sent a diverting vehicle back and forth: the scans look along the body, away from the new
// site). The map of a scan from 100 m spans +-8.7 m; the site is 40 m away.
TEST_F(ExecutiveTest, ASiteTheMapDoesNotShowIsKept) {
  const auto reports = scan_flat_ground_with_site_at(40.0);
  ASSERT_EQ(reports.size(), 1U);
  EXPECT_FALSE(reports[0].retarget);
  EXPECT_FALSE(reports[0].safe);  // not seen, so not checked
  EXPECT_EQ(exec.site_m().x(), 40.0);
  EXPECT_EQ(exec.counters().redesignations, 0U);
  EXPECT_EQ(exec.counters().sites_not_in_map, 1U);
}

// A site in the keep-out band along the map's edge (7.5 m out, the edge at 8.7 m, the buffer
// 2.5 m) is kept too: the edge is where the map ends, not a hazard.
TEST_F(ExecutiveTest, ASiteInTheBandAlongTheMapsEdgeIsKept) {
  const auto reports = scan_flat_ground_with_site_at(7.5);
  ASSERT_EQ(reports.size(), 1U);
  EXPECT_FALSE(reports[0].retarget);
  EXPECT_EQ(exec.site_m().x(), 7.5);
  EXPECT_EQ(exec.counters().sites_not_in_map, 0U);
}

// A hazard within the keep-out distance of the site, not on it, makes it hazardous: a 1 m
// block 2 m away (its near edge 1.75 m from the site; buffer 2.5 m) causes a redesignation.
TEST_F(ExecutiveTest, AHazardWithinTheBufferOfTheSiteCausesARedesignation) {
  feed(nav_at(0.0));
  Scene scene;
  scene.block_x_m = 2.0;
  scene.block_half_m = 0.25;
  scene.block_height_m = 1.0;
  stream_scan(1, 0.05, scene);
  const auto reports = replies_of<protocols::SiteReport>();
  ASSERT_EQ(reports.size(), 1U);
  EXPECT_TRUE(reports[0].retarget);
  EXPECT_TRUE(reports[0].safe);
  EXPECT_EQ(exec.counters().redesignations, 1U);
}

// A redesignation goes to a site guidance can reach. A vehicle whose thrust may tilt only
// 0.1 rad from the vertical, 100 m up, descending at 15 m/s and flying 3.75 m/s north, cannot
// come back south: of the cells clear of a 3 m block on the site, equally good on flat ground,
// the selector's best is the south one (ties go to the lower row), which guidance reports beyond
// its limits. The executive takes the next one guidance can reach (before, it retargeted to the
// best, and guidance flew a partial divert towards it, to a point no scan had checked).
TEST_F(ExecutiveTest, ARedesignationGoesToASiteGuidanceCanReach) {
  narrow_cone_vehicle_scans_block(Eigen::Vector3d(0.0, 3.75, -15.0), 1.5);
  ASSERT_TRUE(assess(Eigen::Vector3d::Zero()).reachable);  // the site flown so far
  // The best site of the map is south of the block, and out of reach.
  const Eigen::Vector3d best = exec.last_hazard().site_m;
  ASSERT_LT(best.y(), -1.5);
  ASSERT_FALSE(assess(best).reachable);

  const auto reports = replies_of<protocols::SiteReport>();
  ASSERT_EQ(reports.size(), 1U);
  EXPECT_TRUE(reports[0].retarget);
  EXPECT_TRUE(reports[0].safe);
  const Eigen::Vector3d site = exec.site_m();
  EXPECT_GT(std::max(std::abs(site.x()), std::abs(site.y())), 1.5 + 1.25);  // clear of the block
  EXPECT_GT(site.y(), best.y() + 1.0);
  EXPECT_TRUE(assess(site).reachable);
  EXPECT_GE(exec.counters().candidates_unreachable, 1U);
  EXPECT_EQ(exec.counters().redesignations, 1U);
  EXPECT_EQ(exec.counters().redesignations_unreachable, 0U);
  // Guidance flies the site itself, not a point short of it.
  feed(nav_at_velocity(1.2, nav_velocity_mps));
  EXPECT_TRUE(exec.guidance_status().reachable);
  EXPECT_EQ(exec.guidance_status().flown_site_m, site);
  EXPECT_EQ(exec.counters().unreachable_sites, 0U);
}

// With no safe site within reach the site is kept, not flown towards a point no scan checked:
// the same vehicle descending at 24 m/s, straight down, reaches its site but nothing 5 m away,
// and a 5 m block leaves safe ground only 5.7 m or more from it.
TEST_F(ExecutiveTest, WithNoReachableSafeSiteTheSiteIsKept) {
  narrow_cone_vehicle_scans_block(Eigen::Vector3d(0.0, 0.0, -24.0), 2.5);
  ASSERT_TRUE(assess(Eigen::Vector3d::Zero()).reachable);
  ASSERT_FALSE(assess(Eigen::Vector3d(5.0, 0.0, 0.0)).reachable);
  ASSERT_TRUE(exec.last_hazard().any_safe);
  ASSERT_GT(exec.last_hazard().site_m.head<2>().norm(), 5.0);
  const auto reports = replies_of<protocols::SiteReport>();
  ASSERT_EQ(reports.size(), 1U);
  EXPECT_FALSE(reports[0].retarget);
  EXPECT_FALSE(reports[0].safe);
  EXPECT_EQ(exec.site_m(), Eigen::Vector3d::Zero());
  EXPECT_EQ(exec.counters().redesignations, 0U);
  EXPECT_EQ(exec.counters().redesignations_unreachable, 1U);
  // Every candidate tried and passed over (fewer than eight fit, a footprint apart, in the
  // narrow band of safe ground).
  EXPECT_GE(exec.counters().candidates_unreachable, 4U);
}

// A vehicle at its limits, whose plans to every site break them a little (guidance keeps to the
// site flown until a plan fits again, and still gets near its sites), takes the best site as
// before: descending at 20 m/s and flying 3.75 m/s north, the site flown is out of reach as
// well. (Passing over such sites kept a 4400 N vehicle on its first site: 4 of 12 landings on a
// hazard where the rule before diverted it safely; campaigns/weak_vehicle.json.)
TEST_F(ExecutiveTest, WhenTheSiteFlownIsOutOfReachTooTheBestSiteIsTaken) {
  narrow_cone_vehicle_scans_block(Eigen::Vector3d(0.0, 3.75, -20.0), 1.5);
  ASSERT_FALSE(assess(Eigen::Vector3d::Zero()).reachable);
  const auto reports = replies_of<protocols::SiteReport>();
  ASSERT_EQ(reports.size(), 1U);
  EXPECT_TRUE(reports[0].retarget);
  EXPECT_EQ(exec.site_m(), exec.last_hazard().site_m);
  EXPECT_EQ(exec.counters().redesignations, 1U);
  EXPECT_EQ(exec.counters().redesignations_at_limits, 1U);
  EXPECT_EQ(exec.counters().candidates_unreachable, 0U);
  EXPECT_EQ(exec.counters().redesignations_unreachable, 0U);
}

TEST_F(ExecutiveTest, LostBlockStillGivesADecision) {
  feed(nav_at(0.0));
  stream_scan(1, 0.05, Scene{}, /*drop_block=*/40);
  ASSERT_EQ(replies_of<protocols::SiteReport>().size(), 1U);
  EXPECT_EQ(exec.assembly().scans_partial, 1U);
  EXPECT_EQ(exec.assembly().samples_missing, 100U);
  EXPECT_GT(exec.last_hazard().cells_unknown, 0);
  // Reported before the SiteReport: scan incomplete, the samples missing as detail.
  expect_one_status(protocols::kStatusScanIncomplete, 100U, protocols::Severity::kWarning);
  EXPECT_EQ(exec.counters().scans_flawed, 1U);
}

TEST_F(ExecutiveTest, ScanFaultsAreReportedAndAGoodScanDrawsNone) {
  feed(nav_at(0.0));
  stream_scan(1, 0.05, Scene{});
  EXPECT_TRUE(replies_of<protocols::Status>().empty());
  EXPECT_EQ(exec.counters().scans_flawed, 0U);
  // Every sample there, the ScanEnd's CRC one bit off: scan CRC mismatch, the scan id as detail.
  stream_scan(2, 1.2, Scene{}, -1, 0x80000000U);
  expect_one_status(protocols::kStatusScanCrcMismatch, 2U, protocols::Severity::kWarning);
  EXPECT_EQ(exec.assembly().scans_crc_mismatch, 1U);
  EXPECT_EQ(replies_of<protocols::SiteReport>().size(), 2U);  // still decided on
  EXPECT_EQ(exec.counters().scans_flawed, 1U);
}

// A scan without a single return cannot be mapped: Status hazard fault (a fault, the scan id as
// detail) before the SiteReport, which keeps the site and does not call it safe.
TEST_F(ExecutiveTest, AScanWithoutReturnsIsAHazardFault) {
  feed(nav_at(0.0));
  Scene dark;
  dark.no_returns = true;
  stream_scan(3, 0.05, dark);
  expect_one_status(protocols::kStatusHazardFault, 3U, protocols::Severity::kFault);
  const auto reports = replies_of<protocols::SiteReport>();
  ASSERT_EQ(reports.size(), 1U);
  EXPECT_FALSE(reports[0].safe);
  EXPECT_FALSE(reports[0].retarget);
  EXPECT_EQ(reports[0].site_mm.x, 0);
  EXPECT_EQ(reports[0].site_mm.y, 0);
  EXPECT_EQ(exec.counters().hazard_faults, 1U);
  stream_scan(4, 1.2, Scene{});  // the next, good, scan draws none
  EXPECT_EQ(replies_of<protocols::Status>().size(), 1U);
  EXPECT_EQ(exec.counters().hazard_faults, 1U);
}

// No scan is requested that hazard detection would refuse: with Table 1's 10 deg field of view,
// 100 samples a line and the smallest cell of 0.05 m, Eq. (1) maps nothing below
// R = 0.05 * 100 / (2 tan 5 deg) = 28.575 m (by hand), so a scan must not end below that height
// over the site (the sensor's height less one scan period of descent).
TEST_F(ExecutiveTest, NoScanIsRequestedThatCouldNotBeMapped) {
  const auto requests_at = [&](double z_m, double vz_mps) {
    Executive e;
    EXPECT_TRUE(e.initialise(config).ok());
    Outbox o;
    e.handle(nav_at_height(0.0, z_m, vz_mps), o);
    int n = 0;
    for (int i = 0; i < o.size(); ++i)
      n += std::holds_alternative<protocols::ScanRequest>(o[i].body);
    return n;
  };
  ASSERT_GT(28.0 - config.guidance.reference_height_m, config.min_redesignation_height_m);
  EXPECT_EQ(requests_at(28.4, 0.0), 0);
  EXPECT_EQ(requests_at(28.8, 0.0), 1);
  EXPECT_EQ(requests_at(33.0, -5.0), 0);  // 28.0 m at the end of the scan
  EXPECT_EQ(requests_at(33.0, -4.0), 1);  // 29.0 m
  EXPECT_EQ(requests_at(33.0, +4.0), 1);  // climbing: 33 m
}

// Flight-software discipline: after initialise(), a whole scan cycle (NavStates, guidance,
// request, reassembly, hazard detection, redesignation, reports) allocates nothing.
TEST_F(ExecutiveTest, ScanCycleAllocatesNothingAfterInitialise) {
  Scene scene;
  scene.block_half_m = 1.5;
  scene.block_height_m = 1.0;
  replies.reserve(2000);  // the test's own bookkeeping, outside the counted scope
  test_support::CountAllocations count;
  feed(nav_at(0.0));
  stream_scan(1, 0.05, scene, /*drop_block=*/7);
  EXPECT_EQ(count.allocations(), 0);
  EXPECT_EQ(exec.counters().redesignations, 1U);
}

TEST_F(ExecutiveTest, HeartbeatIsEchoedForTimeTransfer) {
  feed(nav_at(1.5));
  replies.clear();
  protocols::Heartbeat hb;
  hb.transmit_time_ns = 123;
  hb.mode = 1;
  feed(Message{protocols::Node::kEmulator, 0, hb});
  const auto echoes = replies_of<protocols::Heartbeat>();
  ASSERT_EQ(echoes.size(), 1U);
  EXPECT_EQ(echoes[0].echo_origin_time_ns, 123U);
  EXPECT_EQ(echoes[0].transmit_time_ns, 1'500'000'000U);
  EXPECT_EQ(echoes[0].mode, 1);
}

}  // namespace
}  // namespace lidar_hil::target
