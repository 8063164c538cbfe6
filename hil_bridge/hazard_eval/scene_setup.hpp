#pragma once
// Scenes for the hazard benchmarks and the maps tool: emulator terrain (the Table 1 scene with a
// chosen seed and rock density) or the synthetic scene, each with its tracer and truth.

#include <memory>
#include <string>

#include "emulator/lidar/heightfield_tracer.hpp"
#include "emulator/terrain/height_source.hpp"
#include "emulator/terrain/truth_evaluator.hpp"
#include "hil_bridge/hazard_eval/synthetic_scene.hpp"

namespace lidar_hil::hazard_eval {

struct Scene {
  std::shared_ptr<const terrain::HeightSource> source;
  std::shared_ptr<lidar::HeightfieldTracer> tracer;  // shared with a ScanningLidar
  std::unique_ptr<terrain::TruthEvaluator> truth;
  double centre_x_m = 250.0;  // [m] the sensor's ground point
  double centre_y_m = 250.0;
};

// kind: "emulator" (terrain::default_scene with seed and rock density; cache_mb caps its tiles)
// or "synthetic". Throws std::invalid_argument naming a bad kind or field.
[[nodiscard]] Scene make_scene(const std::string& kind, std::uint64_t seed, double rock_density,
                               double lander_diameter_m = 2.5);

}  // namespace lidar_hil::hazard_eval
