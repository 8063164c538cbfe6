#include "hil_bridge/landing_config.hpp"

#include <algorithm>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "hil_bridge/landing.hpp"

namespace lidar_hil::bridge {
namespace {

std::string error_of(const nlohmann::json& j) {
  LandingConfig c;
  try {
    apply_json(j, c);
    validate(c);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

TEST(LandingConfig, DefaultsAreTable1AndValid) {
  const LandingConfig c;
  EXPECT_NO_THROW(validate(c));
  EXPECT_EQ(c.lidar.field_of_view_deg, 10.0);
  EXPECT_EQ(c.lidar.resolution, 100);
  EXPECT_EQ(c.lidar.range_noise_m, 0.02);
  EXPECT_EQ(c.lidar.divergence_deg, 0.1);
  EXPECT_EQ(c.scene.rock_density, 0.1);
  EXPECT_EQ(c.vehicle.altitude_m, 500.0);
}

TEST(LandingConfig, JsonOverridesOnlyWhatItNames) {
  LandingConfig c;
  apply_json(nlohmann::json::parse(R"({"scene": {"rock_density": 0.2, "seed": 42},
                                      "link": "udp", "fsw": {"hazard_variant": "least_squares"},
                                      "lidar": {"resolution": 200}})"),
             c);
  EXPECT_EQ(c.scene.rock_density, 0.2);
  EXPECT_EQ(c.scene.seed, 42U);
  EXPECT_EQ(c.link, LinkKind::udp);
  EXPECT_EQ(c.fsw.hazard_variant, HazardVariant::least_squares);
  EXPECT_EQ(c.lidar.resolution, 200);
  EXPECT_EQ(c.lidar.field_of_view_deg, 10.0);
}

// Every 64-bit seed is one (a range check in doubles once refused those above 1.8e19), and a
// negative one is refused, not wrapped.
TEST(LandingConfig, EverySixtyFourBitSeedIsValid) {
  LandingConfig c;
  apply_json(nlohmann::json::parse(R"({"scene": {"seed": 18446744073709551615},
                                      "faults": {"seed": 18446744073709551615}})"),
             c);
  EXPECT_EQ(c.scene.seed, 18446744073709551615U);
  EXPECT_NO_THROW(validate(c));
  EXPECT_EQ(error_of(nlohmann::json::parse(R"({"scene": {"seed": -1}})")),
            "landing config: scene.seed = -1 does not fit");
}

TEST(LandingConfig, ErrorsNameTheFieldAndTheRange) {
  EXPECT_EQ(error_of(nlohmann::json::parse(R"({"lidar": {"range_noise_m": -0.1}})")),
            "landing config: lidar.range_noise_m = -0.1 is outside [0, 10]");
  EXPECT_EQ(error_of(nlohmann::json::parse(R"({"scene": {"rock_density": "high"}})")),
            "landing config: scene.rock_density must be a number, got \"high\"");
  EXPECT_EQ(error_of(nlohmann::json::parse(R"({"lidar": {"resolution": 12.5}})")),
            "landing config: lidar.resolution must be an integer, got 12.5");
  EXPECT_EQ(error_of(nlohmann::json::parse(R"({"lidar": {"colour": 3}})")),
            "landing config: lidar.colour is not a field of the landing configuration");
  EXPECT_EQ(error_of(nlohmann::json::parse(R"({"link": "carrier-pigeon"})")),
            "landing config: link = 'carrier-pigeon' is not one of loopback, udp, can, canfd, usb");
  EXPECT_NE(error_of(nlohmann::json::parse(R"({"vehicle": {"max_thrust_n": 1000}})"))
                .find("cannot hover"),
            std::string::npos);
  EXPECT_NE(error_of(nlohmann::json::parse(R"({"fsw": {"guidance_rate_hz": 0}})"))
                .find("fsw.guidance_rate_hz = 0 is outside [1, 100]"),
            std::string::npos);
  EXPECT_NE(error_of(nlohmann::json::parse("[1, 2]")).find("JSON object"), std::string::npos);
}

// The heartbeat settings (ICD "Heartbeat rules", "Peer silence") are fields like any other, and
// the peer timeout reaches an external target through its arguments.
TEST(LandingConfig, HeartbeatSettingsAreCheckedAndTheTargetGetsThePeerTimeout) {
  EXPECT_EQ(error_of(nlohmann::json::parse(R"({"heartbeat_period_s": 61})")),
            "landing config: heartbeat_period_s = 61 is outside [0, 60]");
  EXPECT_EQ(error_of(nlohmann::json::parse(R"({"clock_offset_limit_s": 0})")),
            "landing config: clock_offset_limit_s = 0 is outside (0, 10]");
  EXPECT_EQ(error_of(nlohmann::json::parse(R"({"peer_timeout_s": -1})")),
            "landing config: peer_timeout_s = -1 is outside [0, 600]");
  EXPECT_EQ(error_of(nlohmann::json::parse(
                R"({"heartbeat_period_s": 0, "clock_offset_limit_s": 0.25, "peer_timeout_s": 0})")),
            "");
  LandingConfig c;
  c.peer_timeout_s = 12.5;
  c.clock_offset_limit_s = 0.25;
  const std::vector<std::string> args = target_arguments(c, Eigen::Vector3d(1.0, 2.0, 3.0));
  const auto at = std::find(args.begin(), args.end(), "--peer-timeout");
  ASSERT_NE(at, args.end());
  ASSERT_NE(at + 1, args.end());
  EXPECT_EQ(*(at + 1), "12.5");
  const auto limit = std::find(args.begin(), args.end(), "--clock-offset-limit");
  ASSERT_NE(limit, args.end());
  ASSERT_NE(limit + 1, args.end());
  EXPECT_EQ(*(limit + 1), "0.25");
}

TEST(LandingConfig, JsonRoundTrip) {
  LandingConfig c;
  c.scene.seed = 99;
  c.clock = ClockMode::real_time;
  c.faults.drop_probability = 0.01;
  LandingConfig back;
  apply_json(to_json(c), back);
  EXPECT_EQ(back.scene.seed, 99U);
  EXPECT_EQ(back.clock, ClockMode::real_time);
  EXPECT_EQ(back.faults.drop_probability, 0.01);
  EXPECT_EQ(to_json(back), to_json(c));
}

// faults.direction: which way the faults go; the target's side reaches a target process as
// --faults (drawn from a seed of its own), and needs a target this run starts.
TEST(LandingConfig, FaultDirectionIsReadAndTheTargetSideReachesTheTargetProcess) {
  LandingConfig c;
  apply_json(nlohmann::json::parse(
                 R"({"faults": {"drop_probability": 0.02, "direction": "to_emulator"}})"),
             c);
  EXPECT_EQ(c.faults.direction, FaultDirection::to_emulator);
  EXPECT_TRUE(c.faults.to_emulator());
  EXPECT_FALSE(c.faults.to_target());
  const std::vector<std::string> args = target_arguments(c, Vec3::Zero());
  const auto at = std::find(args.begin(), args.end(), "--faults");
  ASSERT_NE(at, args.end());
  ASSERT_NE(at + 1, args.end());
  const drivers::FaultConfig f = drivers::parse_fault_spec(*(at + 1));
  EXPECT_EQ(f.drop_probability, 0.02);
  EXPECT_NE(f.seed, c.faults.seed);
  // No faults, or only the emulator's: no --faults.
  c.faults.direction = FaultDirection::to_target;
  const std::vector<std::string> none = target_arguments(c, Vec3::Zero());
  EXPECT_EQ(std::find(none.begin(), none.end(), "--faults"), none.end());
  EXPECT_EQ(to_json(c)["faults"]["direction"], "to_target");
  EXPECT_NE(error_of(nlohmann::json::parse(R"({"faults": {"direction": "up"}})"))
                .find("faults.direction = 'up' is not one of to_target, to_emulator, both"),
            std::string::npos);
  EXPECT_NE(error_of(nlohmann::json::parse(
                         R"({"target": "external", "target_link": "udp:9000:9001",
                    "faults": {"drop_probability": 0.1, "direction": "both"}})"))
                .find("faults.direction = 'both' needs a target this run starts"),
            std::string::npos);
}

// The flight software's roughness limit reaches its site selection; the truth keeps Table 1's.
TEST(LandingConfig, TheFlightSoftwaresRoughnessLimitReachesSiteSelectionOnly) {
  LandingConfig c;
  EXPECT_EQ(executive_config(c, Vec3::Zero()).hazard.max_roughness_m, c.fsw.max_roughness_m);
  apply_json(nlohmann::json::parse(R"({"fsw": {"max_roughness_m": 0.3}})"), c);
  EXPECT_EQ(executive_config(c, Vec3::Zero()).hazard.max_roughness_m, 0.3);
  EXPECT_EQ(terrain::TruthLimits{}.max_roughness_m, 0.5);
  EXPECT_NE(error_of(nlohmann::json::parse(R"({"fsw": {"max_roughness_m": 0}})"))
                .find("fsw.max_roughness_m = 0 is outside (0, 2]"),
            std::string::npos);
}

}  // namespace
}  // namespace lidar_hil::bridge
