#include "fsw_under_test/guidance/landing_guidance.hpp"

#include <cmath>
#include <numbers>
#include <random>

#include <gtest/gtest.h>

#include "tests/support/allocation_counter.hpp"

namespace lidar_hil::guidance {
namespace {

constexpr double kDt = 0.1;  // [s] guidance cycle in these tests (10 Hz)

// Exact propagation of a point mass over one cycle with the command held (no truth model here:
// that is emulator/dynamics, exercised in tests/integration/guidance).
void propagate(NavigationState& s, const GuidanceCommand& c, double gravity, double dt) {
  const Vec3 a =
      (c.engine_on ? Vec3(c.thrust_n / s.mass_kg) : Vec3::Zero()) + Vec3(0.0, 0.0, -gravity);
  s.position_m += s.velocity_mps * dt + a * (0.5 * dt * dt);
  s.velocity_mps += a * dt;
  s.mass_kg -= (c.engine_on ? c.mass_flow_kgps : 0.0) * dt;
  s.time_s += dt;
}

struct Flight {
  NavigationState final_state;
  GuidanceStatus final_status;
  bool any_nan = false;
  bool limits_held = true;
  bool reported_unreachable = false;
  int cycles = 0;
};

// Flies until engine off and the footpads reach the site height (ground = site z, flat).
Flight fly(LandingGuidance& g, NavigationState s, double retarget_height_m = -1.0,
           Vec3 new_site = Vec3::Zero()) {
  Flight f;
  GuidanceCommand c;
  bool retargeted = retarget_height_m < 0.0;
  const GuidanceConfig& cfg = g.config();
  for (int i = 0; i < 20000; ++i) {
    if (!retargeted && s.position_m.z() - cfg.reference_height_m <= retarget_height_m) {
      EXPECT_EQ(g.retarget(new_site), RetargetStatus::accepted);
      retargeted = true;
    }
    const StepStatus st = g.step(s, c);
    EXPECT_EQ(st, StepStatus::ok);
    f.any_nan = f.any_nan || !c.thrust_n.allFinite() || !std::isfinite(g.status().time_to_go_s);
    f.reported_unreachable = f.reported_unreachable || !g.status().reachable;
    if (c.engine_on) {
      const double thrust = c.thrust_n.norm();
      const double angle = std::acos(std::clamp(c.thrust_direction.z(), -1.0, 1.0));
      f.limits_held = f.limits_held && thrust <= cfg.limits.max_thrust_n * (1 + 1e-9) &&
                      thrust >= cfg.limits.min_throttle * cfg.limits.max_thrust_n * (1 - 1e-9) &&
                      angle <= cfg.limits.cone_half_angle_rad + 1e-9;
    }
    if (g.status().phase == Phase::engine_off) {
      // Free fall from the cut-off to the (flat) ground at the site's height, in closed form.
      const double h = s.position_m.z() - cfg.reference_height_m - g.status().flown_site_m.z();
      const double vz = s.velocity_mps.z();
      const double fall_s =
          (vz + std::sqrt(vz * vz + 2.0 * cfg.gravity_mps2 * std::max(h, 0.0))) / cfg.gravity_mps2;
      s.position_m += s.velocity_mps * fall_s;
      s.position_m.z() -= std::max(h, 0.0);
      s.velocity_mps.z() = -std::sqrt(vz * vz + 2.0 * cfg.gravity_mps2 * std::max(h, 0.0));
      break;
    }
    propagate(s, c, cfg.gravity_mps2, kDt);
    ++f.cycles;
    if (s.position_m.z() - cfg.reference_height_m < -1.0) {
      break;  // crashed through the ground: the assertions below will say so
    }
  }
  f.final_state = s;
  f.final_status = g.status();
  return f;
}

NavigationState start_state(double altitude_m = 500.0, double vz_mps = -25.0,
                            double mass_kg = 1000.0) {
  NavigationState s;
  s.position_m = Vec3(0.0, 0.0, altitude_m + GuidanceConfig{}.reference_height_m);
  s.velocity_mps = Vec3(0.0, 0.0, vz_mps);
  s.mass_kg = mass_kg;
  return s;
}

LandingGuidance configured(const GuidanceConfig& cfg = {}) {
  LandingGuidance g;
  EXPECT_EQ(g.configure(cfg), ConfigStatus::ok);
  return g;
}

TEST(GuidanceConfig, DefaultsValidateAndBadFieldsAreNamedByStatus) {
  EXPECT_EQ(validate(GuidanceConfig{}), ConfigStatus::ok);
  GuidanceConfig c;
  c.limits.min_throttle = 1.0;
  EXPECT_EQ(validate(c), ConfigStatus::bad_limits);
  c = {};
  c.limits.cone_half_angle_rad = std::numbers::pi / 2.0;
  EXPECT_EQ(validate(c), ConfigStatus::bad_limits);
  c = {};
  c.gravity_mps2 = std::nan("");
  EXPECT_EQ(validate(c), ConfigStatus::bad_gravity);
  c = {};
  c.cutoff_height_m = 20.0;
  EXPECT_EQ(validate(c), ConfigStatus::bad_phase_target);
  c = {};
  c.descent_rate_mps = 0.0;
  EXPECT_EQ(validate(c), ConfigStatus::bad_phase_target);
  c = {};
  c.freeze_time_s = 3.0;  // above min_time_to_go_s
  EXPECT_EQ(validate(c), ConfigStatus::bad_timing);
  c = {};
  c.thrust_margin = 0.6;
  EXPECT_EQ(validate(c), ConfigStatus::bad_margin);
  LandingGuidance g;
  EXPECT_EQ(g.configure(c), ConfigStatus::bad_margin);
  GuidanceCommand cmd;
  EXPECT_EQ(g.step(start_state(), cmd), StepStatus::not_configured);
  EXPECT_EQ(g.retarget(Vec3::Zero()), RetargetStatus::not_configured);
}

TEST(LandingGuidance, WithoutASiteTheEngineStaysOff) {
  LandingGuidance g = configured();
  GuidanceCommand c;
  c.engine_on = true;
  EXPECT_EQ(g.step(start_state(), c), StepStatus::no_target);
  EXPECT_FALSE(c.engine_on);
  EXPECT_EQ(g.retarget(Vec3(std::nan(""), 0.0, 0.0)), RetargetStatus::invalid_site);
}

TEST(LandingGuidance, InvalidStateHoldsTheLastCommand) {
  LandingGuidance g = configured();
  ASSERT_EQ(g.retarget(Vec3::Zero()), RetargetStatus::accepted);
  GuidanceCommand c;
  NavigationState s = start_state();
  ASSERT_EQ(g.step(s, c), StepStatus::ok);
  const GuidanceCommand held = c;
  NavigationState bad = s;
  bad.velocity_mps.x() = std::numeric_limits<double>::infinity();
  bad.time_s = 0.1;
  EXPECT_EQ(g.step(bad, c), StepStatus::invalid_state);
  EXPECT_EQ(c.thrust_n, held.thrust_n);
  bad = s;
  bad.mass_kg = 0.0;
  EXPECT_EQ(g.step(bad, c), StepStatus::invalid_state);
  bad = s;
  bad.time_s = -1.0;  // time going backwards
  EXPECT_EQ(g.step(bad, c), StepStatus::invalid_state);
}

TEST(LandingGuidance, VerticalStartLandsOnTheSiteThroughBothPhases) {
  LandingGuidance g = configured();
  ASSERT_EQ(g.retarget(Vec3::Zero()), RetargetStatus::accepted);
  const Flight f = fly(g, start_state());
  EXPECT_FALSE(f.any_nan);
  EXPECT_TRUE(f.limits_held);
  EXPECT_EQ(f.final_status.phase, Phase::engine_off);
  EXPECT_LT(f.final_state.position_m.head<2>().norm(), 1e-9);  // nothing ever pushes sideways
  EXPECT_LT(f.final_state.velocity_mps.head<2>().norm(), 1e-9);
  // Cut at 5 cm at 1 m/s, then a short free fall: v = sqrt(1 + 2 g h) at the ground.
  EXPECT_NEAR(f.final_state.velocity_mps.z(), -1.0, 0.25);
  EXPECT_GT(f.final_status.propellant_used_kg, 0.0);
}

TEST(LandingGuidance, ApproachFromTheQuadraticEndsOnTheApproachTarget) {
  // Stop at the phase change and compare with the approach target conditions.
  GuidanceConfig cfg;
  LandingGuidance g = configured(cfg);
  ASSERT_EQ(g.retarget(Vec3(30.0, -20.0, 0.0)), RetargetStatus::accepted);
  NavigationState s = start_state();
  GuidanceCommand c;
  bool saw_quadratic = false;
  for (int i = 0; i < 5000 && g.status().phase != Phase::vertical_descent; ++i) {
    ASSERT_EQ(g.step(s, c), StepStatus::ok);
    saw_quadratic = saw_quadratic || g.status().time_to_go_source == TimeToGoSource::quadratic;
    if (g.status().phase == Phase::vertical_descent) {
      break;
    }
    propagate(s, c, cfg.gravity_mps2, kDt);
  }
  EXPECT_TRUE(saw_quadratic);
  ASSERT_EQ(g.status().phase, Phase::vertical_descent);
  // Discretisation: the command is held for a cycle, so the arrival is good to O(dt^2 J).
  EXPECT_NEAR(s.position_m.x(), 30.0, 0.05);
  EXPECT_NEAR(s.position_m.y(), -20.0, 0.05);
  EXPECT_NEAR(s.position_m.z(), cfg.reference_height_m + cfg.approach_height_m, 0.15);
  EXPECT_NEAR(s.velocity_mps.z(), -cfg.descent_rate_mps, 0.05);
  EXPECT_LT(s.velocity_mps.head<2>().norm(), 0.02);
}

TEST(LandingGuidance, RetargetsOfTwentyFiftyAndHundredMetresLand) {
  for (double divert : {0.0, 20.0, 50.0, 100.0}) {
    for (double at_height : {400.0, 200.0, 100.0}) {
      LandingGuidance g = configured();
      ASSERT_EQ(g.retarget(Vec3::Zero()), RetargetStatus::accepted);
      const Vec3 site(divert * 0.6, divert * 0.8, 0.0);
      const Flight f = fly(g, start_state(), at_height, site);
      SCOPED_TRACE(testing::Message() << "divert " << divert << " m at " << at_height << " m");
      EXPECT_FALSE(f.any_nan);
      EXPECT_TRUE(f.limits_held);
      EXPECT_EQ(f.final_status.phase, Phase::engine_off);
      EXPECT_LT((f.final_state.position_m - site).head<2>().norm(), 0.05);
      EXPECT_LT(f.final_state.velocity_mps.head<2>().norm(), 0.05);
    }
  }
}

TEST(LandingGuidance, RetargetBeyondReachIsReportedAndFlownPartway) {
  // 5 km sideways at 60 m height with 150 kg of usable propellant (a landing from 500 m takes
  // about 100 kg): the traverse alone needs tens of seconds of hovering, beyond the tank.
  GuidanceConfig cfg;
  cfg.limits.dry_mass_kg = 850.0;
  LandingGuidance g = configured(cfg);
  ASSERT_EQ(g.retarget(Vec3::Zero()), RetargetStatus::accepted);
  const Vec3 far(5000.0, 0.0, 0.0);
  const Flight f = fly(g, start_state(), 60.0, far);
  EXPECT_TRUE(f.reported_unreachable);
  EXPECT_FALSE(f.any_nan);
  EXPECT_TRUE(f.limits_held);
  EXPECT_FALSE(f.final_status.reachable);
  EXPECT_EQ(f.final_status.requested_site_m, far);
  // It flew towards the request and landed erect and slow where it could.
  const double x = f.final_state.position_m.x();
  EXPECT_GT(x, 5.0);
  EXPECT_LT(x, 5000.0);
  EXPECT_GT(f.final_state.mass_kg, cfg.limits.dry_mass_kg);
  EXPECT_NEAR(x, f.final_status.flown_site_m.x(), 0.1);
  EXPECT_LT(f.final_state.velocity_mps.head<2>().norm(), 0.1);
  EXPECT_EQ(f.final_status.phase, Phase::engine_off);
}

TEST(LandingGuidance, RetargetAtTwentyMetresAndInVerticalDescent) {
  for (double at_height : {20.0, 6.0}) {
    LandingGuidance g = configured();
    ASSERT_EQ(g.retarget(Vec3::Zero()), RetargetStatus::accepted);
    const Vec3 site(8.0, -6.0, 0.0);
    const Flight f = fly(g, start_state(), at_height, site);
    SCOPED_TRACE(at_height);
    EXPECT_FALSE(f.any_nan);
    EXPECT_TRUE(f.limits_held);
    EXPECT_EQ(f.final_status.phase, Phase::engine_off);
    EXPECT_LT((f.final_state.position_m - site).head<2>().norm(), 0.05);
    EXPECT_LT(f.final_state.velocity_mps.head<2>().norm(), 0.05);
    EXPECT_NEAR(f.final_state.velocity_mps.z(), -1.0, 0.25);
  }
}

TEST(LandingGuidance, LargeInitialHorizontalVelocityIsNulled) {
  LandingGuidance g = configured();
  ASSERT_EQ(g.retarget(Vec3(0.0, 0.0, 0.0)), RetargetStatus::accepted);
  NavigationState s = start_state();
  s.velocity_mps = Vec3(30.0, -20.0, -25.0);
  const Flight f = fly(g, s);
  EXPECT_FALSE(f.any_nan);
  EXPECT_TRUE(f.limits_held);
  EXPECT_LT(f.final_state.position_m.head<2>().norm(), 0.05);
  EXPECT_LT(f.final_state.velocity_mps.head<2>().norm(), 0.05);
}

TEST(LandingGuidance, HardStatesNeverGiveNaN) {
  // At the target (time-to-go -> 0), climbing (no negative root), below the target, hovering,
  // a negative discriminant from a descending target acceleration.
  struct Case {
    Vec3 r;
    Vec3 v;
    double az;
  };
  const GuidanceConfig base;
  const double ref = base.reference_height_m;
  const Case cases[] = {
      {Vec3(0.0, 0.0, ref + base.approach_height_m), Vec3(0.0, 0.0, -1.0), 0.0},
      {Vec3(0.0, 0.0, ref + base.approach_height_m + 1e-9), Vec3(0.0, 0.0, -1.0), 0.0},
      {Vec3(0.0, 0.0, 200.0), Vec3(0.0, 0.0, 15.0), 0.0},
      {Vec3(0.0, 0.0, ref + 3.0), Vec3(0.0, 0.0, -2.0), 0.0},
      {Vec3(5.0, 5.0, 100.0), Vec3::Zero(), 0.0},
      // D = 2 V_z + v_z = -3, D^2 + 6 A_z dz = 9 - 6 * 289 < 0.
      {Vec3(0.0, 0.0, 300.0), Vec3(0.0, 0.0, -1.0), -1.0},
  };
  for (const Case& k : cases) {
    GuidanceConfig cfg;
    cfg.approach_vertical_acceleration_mps2 = k.az;
    LandingGuidance g = configured(cfg);
    ASSERT_EQ(g.retarget(Vec3::Zero()), RetargetStatus::accepted);
    NavigationState s;
    s.position_m = k.r;
    s.velocity_mps = k.v;
    s.mass_kg = 1000.0;
    const Flight f = fly(g, s);
    SCOPED_TRACE(testing::Message() << k.r.transpose() << " / " << k.v.transpose());
    EXPECT_FALSE(f.any_nan);
    EXPECT_TRUE(f.limits_held);
    EXPECT_EQ(f.final_status.phase, Phase::engine_off);
    EXPECT_LT(f.final_state.velocity_mps.norm(), 3.0);
  }
}

TEST(LandingGuidance, CommandsAreClippedToTheLimitsVerticalFirst) {
  // Random demanded accelerations through a one-cycle plan are always within the limits.
  LandingGuidance g = configured();
  ASSERT_EQ(g.retarget(Vec3::Zero()), RetargetStatus::accepted);
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> pos(-300.0, 300.0);
  std::uniform_real_distribution<double> vel(-60.0, 60.0);
  const VehicleLimits& l = g.config().limits;
  for (int i = 0; i < 300; ++i) {
    NavigationState s;
    s.time_s = i;
    s.position_m = Vec3(pos(rng), pos(rng), 50.0 + std::abs(pos(rng)));
    s.velocity_mps = Vec3(vel(rng), vel(rng), vel(rng));
    s.mass_kg = 1000.0;
    ASSERT_EQ(g.retarget(Vec3(pos(rng), pos(rng), 0.0)), RetargetStatus::accepted);
    GuidanceCommand c;
    ASSERT_EQ(g.step(s, c), StepStatus::ok);
    ASSERT_TRUE(c.engine_on);
    const double thrust = c.thrust_n.norm();
    EXPECT_LE(thrust, l.max_thrust_n * (1.0 + 1e-12));
    EXPECT_GE(thrust, l.min_throttle * l.max_thrust_n * (1.0 - 1e-12));
    EXPECT_LE(std::acos(c.thrust_direction.z()), l.cone_half_angle_rad + 1e-12);
    EXPECT_NEAR(c.mass_flow_kgps, thrust / (l.isp_s * kStandardGravityMps2), 1e-12);
  }
}

TEST(LandingGuidance, AssessmentSeparatesReachableFromUnreachable) {
  GuidanceConfig cfg;
  cfg.limits.dry_mass_kg = 950.0;  // 50 kg usable: about 25 s of hovering
  LandingGuidance g = configured(cfg);
  NavigationState s = start_state(100.0, -10.0);
  const DivertAssessment near = g.assess(s, Vec3(20.0, 0.0, 0.0));
  const DivertAssessment far = g.assess(s, Vec3(1000.0, 0.0, 0.0));
  EXPECT_TRUE(near.reachable);
  EXPECT_GT(near.predicted_propellant_kg, 0.0);
  EXPECT_FALSE(far.reachable);
  EXPECT_GT(far.worst_violation, 0.0);
}

TEST(LandingGuidance, MinimumFuelModeUsesLessPropellant) {
  GuidanceConfig fuel_cfg;
  fuel_cfg.mode = TimeToGoMode::minimum_fuel;
  LandingGuidance a = configured();
  LandingGuidance b = configured(fuel_cfg);
  ASSERT_EQ(a.retarget(Vec3::Zero()), RetargetStatus::accepted);
  ASSERT_EQ(b.retarget(Vec3::Zero()), RetargetStatus::accepted);
  const Vec3 site(40.0, 30.0, 0.0);
  const Flight fa = fly(a, start_state(), 300.0, site);
  const Flight fb = fly(b, start_state(), 300.0, site);
  EXPECT_TRUE(fb.limits_held);
  EXPECT_LT((fb.final_state.position_m - site).head<2>().norm(), 0.05);
  // Vertical delta-v is g |T| + 24 m/s for either profile, so the shorter feasible transfer wins.
  EXPECT_LT(fb.final_status.propellant_used_kg, 0.8 * fa.final_status.propellant_used_kg);
}

TEST(LandingGuidance, ConfirmingTheSiteKeepsTheTrajectory) {
  // The paper's loop sends the current site back every scan when it is safe.
  GuidanceConfig cfg;
  cfg.mode = TimeToGoMode::minimum_fuel;  // a held (fixed final time) plan: a re-plan would show
  LandingGuidance a = configured(cfg);
  LandingGuidance b = configured(cfg);
  ASSERT_EQ(a.retarget(Vec3(10.0, 0.0, 0.0)), RetargetStatus::accepted);
  ASSERT_EQ(b.retarget(Vec3(10.0, 0.0, 0.0)), RetargetStatus::accepted);
  NavigationState sa = start_state();
  NavigationState sb = sa;
  GuidanceCommand ca;
  GuidanceCommand cb;
  for (int i = 0; i < 200; ++i) {
    if (i % 10 == 0) {
      ASSERT_EQ(b.retarget(Vec3(10.0, 0.0, 0.0)), RetargetStatus::accepted);
    }
    ASSERT_EQ(a.step(sa, ca), StepStatus::ok);
    ASSERT_EQ(b.step(sb, cb), StepStatus::ok);
    ASSERT_EQ(ca.thrust_n, cb.thrust_n) << i;
    propagate(sa, ca, cfg.gravity_mps2, kDt);
    propagate(sb, cb, cfg.gravity_mps2, kDt);
  }
  EXPECT_EQ(b.status().retarget_count, 1U);
}

TEST(LandingGuidance, DeterministicToTheBit) {
  const auto run = [] {
    LandingGuidance g = configured();
    EXPECT_EQ(g.retarget(Vec3::Zero()), RetargetStatus::accepted);
    return fly(g, start_state(), 150.0, Vec3(33.0, -44.0, 1.5));
  };
  const Flight a = run();
  const Flight b = run();
  EXPECT_EQ(a.cycles, b.cycles);
  EXPECT_EQ(a.final_state.position_m, b.final_state.position_m);
  EXPECT_EQ(a.final_state.mass_kg, b.final_state.mass_kg);
}

class NoHeap : public testing::TestWithParam<TimeToGoMode> {};

TEST_P(NoHeap, OnTheCyclePath) {
  GuidanceConfig cfg;
  cfg.mode = GetParam();
  LandingGuidance g = configured(cfg);
  ASSERT_EQ(g.retarget(Vec3::Zero()), RetargetStatus::accepted);
  NavigationState s = start_state();
  GuidanceCommand c;
  bool ok = true;
  long allocations = 0;
  {
    lidar_hil::test_support::CountAllocations count;
    for (int i = 0; i < 800 && g.status().phase != Phase::engine_off; ++i) {
      if (i == 100) {
        ok = ok && g.retarget(Vec3(60.0, 10.0, 0.0)) == RetargetStatus::accepted;
      }
      if (i == 200) {
        ok = ok && g.retarget(Vec3(900.0, 10.0, 0.0)) == RetargetStatus::accepted;  // unreachable
      }
      ok = ok && g.step(s, c) == StepStatus::ok;
      (void)g.assess(s, Vec3(-30.0, 0.0, 0.0));
      propagate(s, c, g.config().gravity_mps2, kDt);
    }
    allocations = count.allocations();
  }
  EXPECT_TRUE(ok);
  EXPECT_EQ(allocations, 0);
  // The counter itself works.
  lidar_hil::test_support::CountAllocations control;
  int* volatile p = new int(3);  // volatile: the compiler may not elide the pair
  delete p;
  EXPECT_EQ(control.allocations(), 1);
}

INSTANTIATE_TEST_SUITE_P(BothModes, NoHeap,
                         testing::Values(TimeToGoMode::constant_vertical_jerk,
                                         TimeToGoMode::minimum_fuel),
                         [](const testing::TestParamInfo<TimeToGoMode>& p) {
                           return std::string(p.param == TimeToGoMode::minimum_fuel
                                                  ? "minimum_fuel"
                                                  : "constant_vertical_jerk");
                         });

}  // namespace
}  // namespace lidar_hil::guidance
