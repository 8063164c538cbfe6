#include "emulator/dynamics/touchdown.hpp"

#include <cmath>

#include <gtest/gtest.h>

#include "emulator/terrain/function_height_source.hpp"

namespace lidar_hil::dynamics {
namespace {

constexpr double kGround = 2.0;  // [m]

VehicleState dropping(double z_m, double vz_mps, double vx_mps = 0.0) {
  VehicleState s;
  s.position_m = Vec3(3.0, 4.0, z_m);
  s.velocity_mps = Vec3(vx_mps, 0.0, vz_mps);
  s.mass_kg = 1000.0;
  return s;
}

TEST(Touchdown, FreeFallOntoFlatGroundAtTheClosedFormTime) {
  const auto ground = terrain::FunctionHeightSource::flat(kGround, 50.0);
  const FootpadGeometry pads;
  Touchdown td(*ground, pads);
  VehicleParameters p;
  const double z0 = 10.0;
  const double v0 = -1.0;
  VehicleDynamics d(p, dropping(z0, v0, 0.2));
  ASSERT_TRUE(d.advance_to(10.0, td.gap_function()));
  // Pads at z - 1 reach the ground when z0 + v0 t - g t^2 / 2 = ground + 1.
  const double g = p.gravity_mps2;
  const double h = z0 - pads.height_below_com_m - kGround;
  const double t = (v0 + std::sqrt(v0 * v0 + 2.0 * g * h)) / g;
  const TouchdownReport r = td.report(d.state());
  EXPECT_TRUE(d.state().landed);
  EXPECT_NEAR(r.time_s, t, 2e-6);
  EXPECT_NEAR(r.vertical_speed_mps, std::sqrt(v0 * v0 + 2.0 * g * h), 1e-5);
  EXPECT_NEAR(r.horizontal_speed_mps, 0.2, 1e-12);
  EXPECT_NEAR(r.footpad_centroid_m.z(), kGround, 1e-5);
  EXPECT_NEAR(r.tilt_rad, 0.0, 1e-12);
  EXPECT_NEAR(r.ground_tilt_rad, 0.0, 1e-9);
  // Once landed the vehicle stays put.
  const Vec3 at = d.state().position_m;
  EXPECT_TRUE(d.advance_to(12.0, td.gap_function()));
  EXPECT_EQ(d.state().position_m, at);
}

TEST(Touchdown, TiltedGroundTouchesTheDownhillPadLastAndReportsTheSlope) {
  const double slope = std::tan(0.2);  // 11.5 degrees, rising to +x
  terrain::FunctionHeightSource plane([slope](double x, double) { return kGround + slope * x; },
                                      0.1, 64, {-8, -8}, {7, 7}, -20.0F, 20.0F);
  FootpadGeometry pads;
  Touchdown td(plane, pads);
  VehicleDynamics d(VehicleParameters{}, dropping(20.0, -1.0));
  ASSERT_TRUE(d.advance_to(30.0, td.gap_function()));
  const TouchdownReport r = td.report(d.state());
  // First contact: the uphill pads (x = 3 + 1.25 cos 45 deg), at ground height there.
  const double uphill_x =
      d.state().position_m.x() + pads.radius_m * std::cos(pads.azimuth_offset_rad);
  const double pad_z = d.state().position_m.z() - pads.height_below_com_m;
  EXPECT_NEAR(pad_z, kGround + slope * uphill_x, 1e-5);
  EXPECT_TRUE(r.first_pad == 0 || r.first_pad == 3);  // pads at 45 and 315 degrees face +x
  EXPECT_NEAR(r.ground_tilt_rad, 0.2, 1e-5);
  EXPECT_NEAR(td.gap_m(d.state()).value(), 0.0, 1e-5);
}

TEST(Touchdown, ABumpUnderOnePadTouchesFirst) {
  // A 0.3 m Gaussian bump under pad 1 (at 135 degrees).
  const FootpadGeometry pads;
  const double bx = 3.0 + pads.radius_m * std::cos(3.0 * pads.azimuth_offset_rad);
  const double by = 4.0 + pads.radius_m * std::sin(3.0 * pads.azimuth_offset_rad);
  terrain::FunctionHeightSource bump(
      [bx, by](double x, double y) {
        const double r2 = (x - bx) * (x - bx) + (y - by) * (y - by);
        return kGround + 0.3 * std::exp(-r2 / 0.05);
      },
      0.05, 64, {-4, -4}, {4, 4}, 0.0F, 3.0F);
  Touchdown td(bump, pads);
  VehicleDynamics d(VehicleParameters{}, dropping(6.0, -1.0));
  ASSERT_TRUE(d.advance_to(10.0, td.gap_function()));
  const TouchdownReport r = td.report(d.state());
  EXPECT_EQ(r.first_pad, 1);
  // Bilinear between nodes 0.05 m apart flattens the peak a little: within 2 cm of 0.3 m.
  EXPECT_NEAR(r.footpad_centroid_m.z() - kGround, 0.3, 0.02);
}

TEST(Touchdown, OffTheMapIsNoContact) {
  const auto ground = terrain::FunctionHeightSource::flat(kGround, 2.0);
  Touchdown td(*ground, FootpadGeometry{});
  VehicleState s = dropping(1.0, 0.0);
  s.position_m.x() = 100.0;
  EXPECT_FALSE(td.gap_m(s).has_value());
  FootpadGeometry bad;
  bad.count = 2;
  EXPECT_THROW(Touchdown(*ground, bad), std::invalid_argument);
}

}  // namespace
}  // namespace lidar_hil::dynamics
