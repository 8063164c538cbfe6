#pragma once
// The simulator side of the loop: the truth the target is tested against. It owns the terrain
// (tiles on demand), the lidar, the truth vehicle dynamics with touchdown, and the truth
// evaluator, and keeps the flown trajectory so that the sensor pose at any pulse time can be
// read back (the lidar scans a moving lander).
//
// Nothing here knows the protocol: the session (session.hpp) turns its outputs into messages.

#include <memory>
#include <optional>
#include <vector>

#include <Eigen/Geometry>

#include "emulator/dynamics/touchdown.hpp"
#include "emulator/dynamics/vehicle_dynamics.hpp"
#include "emulator/lidar/heightfield_tracer.hpp"
#include "emulator/lidar/scanning_lidar.hpp"
#include "emulator/terrain/tiled_terrain.hpp"
#include "emulator/terrain/truth_evaluator.hpp"
#include "hil_bridge/landing_config.hpp"

namespace lidar_hil::bridge {

using Vec3 = Eigen::Vector3d;

struct TrajectoryPoint {
  double time_s = 0.0;
  Vec3 position_m = Vec3::Zero();
  Vec3 velocity_mps = Vec3::Zero();
  Eigen::Quaterniond attitude = Eigen::Quaterniond::Identity();  // q_LB
  double mass_kg = 0.0;
  Vec3 thrust_n = Vec3::Zero();
  bool engine_on = false;
};

// The lidar's mounting (docs/conventions.md): at the centre of mass, boresight along -z_B.
inline const Eigen::Quaterniond kSensorMount{0.0, 1.0, 0.0, 0.0};  // q_BS, 180 deg about x_B

class Simulator {
 public:
  // Builds the scene; throws std::invalid_argument naming a bad field.
  explicit Simulator(const LandingConfig& config);

  // The pre-planned landing site: the map centre, on the surface [m].
  [[nodiscard]] const Vec3& planned_site_m() const { return planned_site_m_; }
  [[nodiscard]] const dynamics::VehicleState& state() const { return vehicle_->state(); }
  [[nodiscard]] double propellant_used_kg() const { return vehicle_->propellant_used_kg(); }
  [[nodiscard]] const std::vector<TrajectoryPoint>& trajectory() const { return trajectory_; }
  [[nodiscard]] bool landed() const { return vehicle_->state().landed; }

  // Holds a thrust command [N in L] from now on.
  void command(bool engine_on, const Vec3& thrust_n);
  // Integrates the truth to time_s, recording every integrator step; true at touchdown.
  bool advance_to(double time_s);
  // The touchdown state (valid once landed()).
  [[nodiscard]] dynamics::TouchdownReport touchdown() const;

  // The sensor pose at a recorded time (cubic Hermite in position, slerp in attitude).
  [[nodiscard]] lidar::SensorPose sensor_pose(double time_s) const;

  // A scan of the given raster starting at start_time_s, traced along the recorded trajectory
  // a piece at a time as it is flown: begin_scan() sets the lidar up (rebuilt only when the
  // raster changes) and returns the empty scan; trace_flown() appends every pulse whose time has
  // been flown and returns how many it added.
  [[nodiscard]] lidar::Scan begin_scan(std::uint64_t scan_id, double start_time_s,
                                       int samples_per_line, int lines, double fov_rad);
  std::size_t trace_flown(lidar::Scan& scan);
  [[nodiscard]] double scan_duration_s(int samples_per_line, int lines) const;

  [[nodiscard]] const terrain::TiledTerrain& terrain() const { return *terrain_; }
  [[nodiscard]] const terrain::TruthEvaluator& truth() const { return *truth_; }
  [[nodiscard]] const lidar::HeightfieldTracer& tracer() const { return *tracer_; }
  [[nodiscard]] const LandingConfig& config() const { return config_; }

 private:
  [[nodiscard]] lidar::LidarConfig lidar_config(int samples_per_line, int lines,
                                                double fov_rad) const;
  void record();

  LandingConfig config_;
  std::shared_ptr<terrain::TiledTerrain> terrain_;
  std::shared_ptr<lidar::HeightfieldTracer> tracer_;
  std::unique_ptr<terrain::TruthEvaluator> truth_;
  std::unique_ptr<dynamics::Touchdown> touchdown_;
  std::unique_ptr<dynamics::VehicleDynamics> vehicle_;
  std::unique_ptr<lidar::ScanningLidar> lidar_;
  lidar::LidarConfig lidar_config_{};
  Vec3 planned_site_m_ = Vec3::Zero();
  std::vector<TrajectoryPoint> trajectory_;
};

}  // namespace lidar_hil::bridge
