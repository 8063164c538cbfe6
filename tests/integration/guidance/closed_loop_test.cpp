// Closed-loop landings: guidance (flight software) against the truth dynamics (emulator), from
// the paper's start (500 m above the site, purely vertical velocity). Requirements (issue 7):
// touchdown within 0.1 m of the site, horizontal speed <= 0.1 m/s, vertical speed about 1 m/s,
// erect; retargets of 0, 20, 50 and 100 m at several altitudes; hard cases; no NaN ever.

#include <cmath>
#include <numbers>
#include <ostream>
#include <string>

#include <gtest/gtest.h>

#include "emulator/dynamics/terrain_height.hpp"
#include "emulator/terrain/function_height_source.hpp"
#include "emulator/terrain/terrain_config.hpp"
#include "emulator/terrain/tiled_terrain.hpp"
#include "tests/integration/guidance/landing_run.hpp"

namespace lidar_hil::guidance_run {
namespace {

constexpr double kSiteToleranceM = 0.1;                       // [m] issue 7
constexpr double kHorizontalSpeedMps = 0.1;                   // [m/s] issue 7
constexpr double kErectRad = 0.5 * std::numbers::pi / 180.0;  // [rad] "erect": within 0.5 deg
// Vertical speed "about 1 m/s": the 1 m/s descent plus the free fall from the 5 cm cut-off,
// sqrt(1 + 2 g 0.05) = 1.17 m/s; accept 0.9 to 1.3.
constexpr double kMinVerticalMps = 0.9;
constexpr double kMaxVerticalMps = 1.3;

const terrain::HeightSource& flat_ground() {
  static const auto ground = terrain::FunctionHeightSource::flat(0.0, 800.0, 0.1);
  return *ground;
}

void expect_good_landing(const LandingResult& r) {
  ASSERT_TRUE(r.landed);
  EXPECT_FALSE(r.any_non_finite);
  EXPECT_LT(r.position_error_m, kSiteToleranceM);
  EXPECT_LE(r.touchdown.horizontal_speed_mps, kHorizontalSpeedMps);
  EXPECT_GE(r.touchdown.vertical_speed_mps, kMinVerticalMps);
  EXPECT_LE(r.touchdown.vertical_speed_mps, kMaxVerticalMps);
  EXPECT_LT(r.touchdown.tilt_rad, kErectRad);
  EXPECT_GT(r.touchdown.mass_kg, paper_scenario().vehicle.dry_mass_kg);
}

TEST(ClosedLoopLanding, PaperStartLandsOnTheSite) {
  const LandingResult r = fly(paper_scenario(), flat_ground());
  expect_good_landing(r);
  EXPECT_FALSE(r.ever_unreachable);
  // Guidance's own ledger and the truth agree when there are no control errors: both are the
  // rocket equation on the same thrust (guidance integrates it at its 10 Hz, truth with RK4).
  EXPECT_GT(r.approach_propellant_kg, 0.0);
  EXPECT_GT(r.propellant_kg, r.approach_propellant_kg);
}

struct DivertCase {
  double divert_m;
  double at_height_m;
};

// ctest's test names end with this (gtest would print the struct's bytes).
void PrintTo(const DivertCase& c, std::ostream* os) {
  *os << c.divert_m << " m at " << c.at_height_m << " m";
}

class Diverts : public testing::TestWithParam<DivertCase> {};

TEST_P(Diverts, LandWithinTheRequirement) {
  const DivertCase c = GetParam();
  LandingScenario sc = paper_scenario();
  // Diverts in a direction that is not along an axis, so both horizontal channels work.
  const Vec3 site(c.divert_m * 0.6, -c.divert_m * 0.8, 0.0);
  sc.retargets.push_back({c.at_height_m, site});
  const LandingResult r = fly(sc, flat_ground());
  expect_good_landing(r);
  EXPECT_FALSE(r.ever_unreachable);
  EXPECT_EQ(r.flown_site_m, site);
}

INSTANTIATE_TEST_SUITE_P(ZeroTwentyFiftyHundredMetres, Diverts,
                         testing::Values(DivertCase{0, 400}, DivertCase{20, 400},
                                         DivertCase{50, 400}, DivertCase{100, 400},
                                         DivertCase{0, 250}, DivertCase{20, 250},
                                         DivertCase{50, 250}, DivertCase{100, 250},
                                         DivertCase{0, 100}, DivertCase{20, 100},
                                         DivertCase{50, 100}, DivertCase{100, 100},
                                         DivertCase{20, 20}, DivertCase{50, 20}),
                         [](const testing::TestParamInfo<DivertCase>& i) {
                           return std::to_string(static_cast<int>(i.param.divert_m)) + "m_at_" +
                                  std::to_string(static_cast<int>(i.param.at_height_m)) + "m";
                         });

TEST(ClosedLoopLanding, SeveralRetargetsInARow) {
  LandingScenario sc = paper_scenario();
  sc.retargets = {{450.0, Vec3(30.0, 0.0, 0.0)},
                  {300.0, Vec3(30.0, 60.0, 0.0)},
                  {120.0, Vec3(-20.0, 50.0, 0.0)},
                  {40.0, Vec3(-25.0, 45.0, 0.0)}};
  const LandingResult r = fly(sc, flat_ground());
  expect_good_landing(r);
}

TEST(ClosedLoopLanding, RetargetInVerticalDescentGoesBackToApproach) {
  LandingScenario sc = paper_scenario();
  sc.retargets = {{5.0, Vec3(3.0, 0.0, 0.0)}};
  const LandingResult r = fly(sc, flat_ground());
  expect_good_landing(r);
}

TEST(ClosedLoopLanding, RetargetBeyondReachIsReportedAndLandsSafelyShortOfIt) {
  LandingScenario sc = paper_scenario();
  sc.guidance.limits.dry_mass_kg = 850.0;  // 150 kg usable
  sc.vehicle.dry_mass_kg = 850.0;
  const Vec3 far(5000.0, 0.0, 0.0);
  sc.retargets = {{60.0, far}};
  const LandingResult r = fly(sc, flat_ground());
  ASSERT_TRUE(r.landed);
  EXPECT_FALSE(r.any_non_finite);
  EXPECT_TRUE(r.ever_unreachable);
  EXPECT_FALSE(r.reachable_at_end);
  // It went part of the way, and landed where it said it would, slowly and erect.
  EXPECT_GT(r.flown_site_m.x(), 10.0);
  EXPECT_LT(r.flown_site_m.x(), 5000.0);
  EXPECT_LT((r.touchdown.footpad_centroid_m - r.flown_site_m).head<2>().norm(), kSiteToleranceM);
  EXPECT_LE(r.touchdown.horizontal_speed_mps, kHorizontalSpeedMps);
  EXPECT_LE(r.touchdown.vertical_speed_mps, kMaxVerticalMps);
  EXPECT_LT(r.touchdown.tilt_rad, kErectRad);
  EXPECT_GT(r.touchdown.mass_kg, 850.0);
}

TEST(ClosedLoopLanding, LargeInitialHorizontalVelocity) {
  LandingScenario sc = paper_scenario();
  sc.initial_velocity_mps = Vec3(40.0, -30.0, -25.0);
  const LandingResult r = fly(sc, flat_ground());
  expect_good_landing(r);
}

struct FuelVariant {
  guidance::TimeToGoMode mode;
  double approach_acceleration_mps2;
};

std::string name_of(const FuelVariant& v) {
  return std::string(v.mode == guidance::TimeToGoMode::minimum_fuel ? "min_fuel" : "const_vjerk") +
         "_az" + std::to_string(static_cast<int>(v.approach_acceleration_mps2));
}

// What --gtest_list_tests prints after the name, and so what ctest's test names end with
// (without it, the struct's bytes, padding and all: names that changed from build to build).
void PrintTo(const FuelVariant& v, std::ostream* os) { *os << name_of(v); }

class FuelVariants : public testing::TestWithParam<FuelVariant> {};

TEST_P(FuelVariants, LandWithinTheRequirementOnLessPropellant) {
  for (const DivertCase c : {DivertCase{0, 400}, DivertCase{50, 250}, DivertCase{100, 100}}) {
    LandingScenario sc = paper_scenario();
    sc.guidance.mode = GetParam().mode;
    sc.guidance.approach_vertical_acceleration_mps2 = GetParam().approach_acceleration_mps2;
    sc.retargets.push_back({c.at_height_m, Vec3(c.divert_m, 0.0, 0.0)});
    const LandingResult r = fly(sc, flat_ground());
    SCOPED_TRACE(testing::Message() << c.divert_m << " m at " << c.at_height_m << " m");
    expect_good_landing(r);
    // Less propellant than the paper's profile (constant vertical jerk, A_T,z = 0) for the
    // early diverts. A late large divert (100 m at 100 m) is another matter: the faster profiles
    // are lower and quicker there and must hover longer to get across (bench/guidance reports
    // it; the divert may even be out of reach at first and flown partway until it is not), so
    // only the landing is required of them.
    if (c.at_height_m >= 250.0) {
      EXPECT_FALSE(r.ever_unreachable);
      LandingScenario base = sc;
      base.guidance.mode = guidance::TimeToGoMode::constant_vertical_jerk;
      base.guidance.approach_vertical_acceleration_mps2 = 0.0;
      EXPECT_LT(r.propellant_kg, 0.8 * fly(base, flat_ground()).propellant_kg);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(
    TimeToGoAndApproachAcceleration, FuelVariants,
    testing::Values(FuelVariant{guidance::TimeToGoMode::minimum_fuel, 0.0},
                    FuelVariant{guidance::TimeToGoMode::minimum_fuel, 2.0},
                    FuelVariant{guidance::TimeToGoMode::constant_vertical_jerk, 2.0}),
    [](const testing::TestParamInfo<FuelVariant>& i) { return name_of(i.param); });

TEST(ClosedLoopLanding, SiteOnATiltedPlaneAndNextToABump) {
  // A 5 degree slope rising to the north-east; the site's height comes from the terrain.
  const double slope = std::tan(5.0 * std::numbers::pi / 180.0);
  terrain::FunctionHeightSource plane(
      [slope](double x, double y) { return 30.0 + slope * (x + y) / std::sqrt(2.0); }, 0.1, 256,
      {-4, -4}, {3, 3}, -20.0F, 80.0F);
  // A 0.4 m bump 2 m east of the site.
  terrain::FunctionHeightSource bump(
      [](double x, double y) {
        const double r2 = (x - 22.0) * (x - 22.0) + (y - 10.0) * (y - 10.0);
        return 0.4 * std::exp(-r2 / 0.5);
      },
      0.1, 256, {-4, -4}, {3, 3}, 0.0F, 0.5F);
  for (const terrain::HeightSource* ground : {static_cast<const terrain::HeightSource*>(&plane),
                                              static_cast<const terrain::HeightSource*>(&bump)}) {
    const dynamics::TerrainHeight height(*ground);
    LandingScenario sc = paper_scenario();
    sc.site_m = Vec3(0.0, 0.0, *height.surface_m(0.0, 0.0));
    sc.initial_position_m.z() += sc.site_m.z();
    const Vec3 site(20.0, 10.0, *height.surface_m(20.0, 10.0));
    sc.retargets.push_back({200.0, site});
    const LandingResult r = fly(sc, *ground);
    ASSERT_TRUE(r.landed);
    EXPECT_FALSE(r.any_non_finite);
    EXPECT_LT(r.position_error_m, kSiteToleranceM);
    EXPECT_LE(r.touchdown.horizontal_speed_mps, kHorizontalSpeedMps);
    EXPECT_LE(r.touchdown.vertical_speed_mps, kMaxVerticalMps);
    EXPECT_LT(r.touchdown.tilt_rad, kErectRad);
  }
}

TEST(ClosedLoopLanding, OnTheGeneratedMarsTerrain) {
  // The project's terrain (emulator/terrain, Table 1's scene: rocks k = 0.1, craters, DEM):
  // touchdown is detected against the real bilinear surface under the footpads.
  const terrain::TiledTerrain mars(terrain::default_scene());
  const dynamics::TerrainHeight height(mars);
  LandingScenario sc = paper_scenario();
  sc.site_m = Vec3(250.0, 250.0, *height.surface_m(250.0, 250.0));
  sc.initial_position_m = sc.site_m + Vec3(0.0, 0.0, 500.0 + sc.guidance.reference_height_m);
  const Vec3 site(280.0, 230.0, *height.surface_m(280.0, 230.0));
  sc.retargets.push_back({200.0, site});
  const LandingResult r = fly(sc, mars);
  ASSERT_TRUE(r.landed);
  EXPECT_FALSE(r.any_non_finite);
  EXPECT_LT(r.position_error_m, kSiteToleranceM);
  EXPECT_LE(r.touchdown.horizontal_speed_mps, kHorizontalSpeedMps);
  EXPECT_LE(r.touchdown.vertical_speed_mps, kMaxVerticalMps);
  EXPECT_LT(r.touchdown.tilt_rad, kErectRad);
  // Heights under the pads differ on real ground: the first pad touches at most a rock's height
  // before the cut-off height (0.05 m) is reached over the site point.
  EXPECT_LT(std::abs(r.touchdown.footpad_centroid_m.z() - site.z()), 1.0);
}

TEST(ClosedLoopLanding, ActuatorLagAndThrustNoiseStillLandSafely) {
  // Off by default; on here (50 ms lag, 1 % magnitude and 0.2 deg pointing noise per command):
  // guidance closes the loop on the navigated (= true) state and still lands close.
  LandingScenario sc = paper_scenario();
  sc.vehicle.actuator_time_constant_s = 0.05;
  sc.vehicle.thrust_magnitude_noise = 0.01;
  sc.vehicle.thrust_direction_noise_rad = 0.2 * std::numbers::pi / 180.0;
  sc.vehicle.noise_seed = 42;
  sc.retargets.push_back({250.0, Vec3(30.0, 40.0, 0.0)});
  const LandingResult r = fly(sc, flat_ground());
  ASSERT_TRUE(r.landed);
  EXPECT_FALSE(r.any_non_finite);
  EXPECT_LT(r.position_error_m, 0.3);
  EXPECT_LE(r.touchdown.horizontal_speed_mps, 0.2);
  EXPECT_LE(r.touchdown.vertical_speed_mps, 1.5);
  EXPECT_LT(r.touchdown.tilt_rad, 2.0 * std::numbers::pi / 180.0);
  // Same seed, same landing.
  const LandingResult again = fly(sc, flat_ground());
  EXPECT_EQ(again.touchdown.position_m, r.touchdown.position_m);
}

TEST(ClosedLoopLanding, SlowGuidanceRatesStillLand) {
  // At 1 Hz a command is held for a whole second: the freeze starts two cycles from the end.
  for (const double period_s : {1.0, 0.5}) {
    LandingScenario sc = paper_scenario();
    sc.guidance_period_s = period_s;
    sc.retargets.push_back({250.0, Vec3(30.0, -40.0, 0.0)});
    const LandingResult r = fly(sc, flat_ground());
    SCOPED_TRACE(period_s);
    expect_good_landing(r);
  }
}

TEST(ClosedLoopLanding, InconsistentScenarioIsRejectedByName) {
  LandingScenario sc = paper_scenario();
  sc.footpads.height_below_com_m = 2.0;
  try {
    (void)fly(sc, flat_ground());
    FAIL() << "no throw";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("height_below_com_m"), std::string::npos);
  }
}

}  // namespace
}  // namespace lidar_hil::guidance_run
