// Time per scan of hazard detection and safe-site selection (issue 6): samples → site, one core,
// for each plane-fit variant at 100 x 100 and 400 x 400 samples (targets: 2 ms and 30 ms).
// Google Benchmark; with --json it prints one JSON object per line (DESIGN.md):
//   {"bench": "hazard_timing", "case": "per_cell_robust/400", "metric": "cpu_time_per_scan",
//    "value": 12.3, "unit": "ms", "wall_ms": 12.5, "target_ms": 30, ...}

#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>

#include "bench/benchmark_main.hpp"
#include "fsw_under_test/hazard/hazard_detector.hpp"
#include "hil_bridge/hazard_eval/emulated_scan.hpp"
#include "hil_bridge/hazard_eval/scene_setup.hpp"

namespace lidar_hil::hazard_eval {
namespace {

using hazard::HazardConfig;
using hazard::HazardDetector;
using hazard::HazardResult;
using hazard::LidarSample;
using hazard::PlaneFitVariant;
using hazard::PoseHistory;
using hazard::SensorPose;

constexpr double kAltitudeM = 500.0;  // Table 1

struct Scan {
  std::vector<LidarSample> samples;
  std::unique_ptr<PoseHistory> poses;
};

// One raster scan of the Table 1 emulator scene (seed 1, rock density 0.1) from 500 m with the
// Table 1 sensor errors; the sensor descends 20 m during the 1 s scan (the detector interpolates
// the pose at every pulse).
const Scan& scan_of(int n) {
  static std::map<int, Scan> cache;
  auto it = cache.find(n);
  if (it != cache.end()) {
    return it->second;
  }
  static const Scene scene = make_scene("emulator", 1, 0.1);
  const double ground = scene.tracer->height_at(scene.centre_x_m, scene.centre_y_m);
  const SensorPose start =
      nadir_pose(0.0, {scene.centre_x_m, scene.centre_y_m, ground + kAltitudeM});
  SensorPose end = start;
  end.time_s = 1.0;
  end.position_m.z() -= 20.0;
  ScanSpec spec;
  spec.samples_across = n;
  Scan scan;
  scan.samples = emulate_scan(*scene.tracer, start, end, spec);
  scan.poses = std::make_unique<PoseHistory>(2);
  (void)scan.poses->append(start);
  (void)scan.poses->append(end);
  return cache.emplace(n, std::move(scan)).first->second;
}

HazardConfig config_for(int n, PlaneFitVariant variant) {
  HazardConfig c;
  c.samples_across = n;
  c.grid_cells = n + n / 10;  // margin for attitude and descent
  c.max_samples = n * n;
  c.variant = variant;
  return c;
}

void BM_scan_to_site(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const auto variant = static_cast<PlaneFitVariant>(state.range(1));
  const Scan& scan = scan_of(n);
  HazardDetector detector;
  if (!detector.initialise(config_for(n, variant)).ok()) {
    state.SkipWithError("bad configuration");
    return;
  }
  HazardResult result;
  const hazard::SiteXY previous{250.0, 250.0};
  for (auto _ : state) {
    const hazard::ScanStatus status =
        detector.process_scan(scan.samples, *scan.poses, &previous, result);
    benchmark::DoNotOptimize(status);
    benchmark::DoNotOptimize(result.site_m);
  }
  state.counters["safe_cells"] = result.cells_safe;
  state.counters["hazard_cells"] = result.cells_hazard;
  state.counters["footprint_cells"] = result.footprint_cells;
  state.counters["cell_size_m"] = result.cell_size_m;
  state.SetLabel(std::string(hazard::to_string(variant)) + "/" + std::to_string(n));
}

// The executive's candidate sites for a redesignation (Executive::reachable_site): the six of
// least smoothed cost and the two nearest the previous site, a footprint apart, on the map of
// the scan above. Measured against BM_scan_to_site, which every scan pays.
void BM_ranked_sites(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  const Scan& scan = scan_of(n);
  HazardDetector detector;
  if (!detector.initialise(config_for(n, PlaneFitVariant::per_cell_robust)).ok()) {
    state.SkipWithError("bad configuration");
    return;
  }
  HazardResult result;
  const hazard::SiteXY previous{250.0, 250.0};
  if (detector.process_scan(scan.samples, *scan.poses, &previous, result) !=
      hazard::ScanStatus::ok) {
    state.SkipWithError("scan not mapped");
    return;
  }
  std::array<hazard::GridCell, 8> cells{};
  const std::span<hazard::GridCell> all(cells);
  int count = 0;
  for (auto _ : state) {
    count = detector.selector().ranked_sites(hazard::SiteOrder::cost, result.footprint_cells,
                                             all.first(6), 0);
    count = detector.selector().ranked_sites(hazard::SiteOrder::nearness, result.footprint_cells,
                                             all, count);
    benchmark::DoNotOptimize(cells);
  }
  state.counters["sites"] = count;
  state.counters["cell_size_m"] = result.cell_size_m;
  state.counters["footprint_cells"] = result.footprint_cells;
  state.SetLabel("ranked_sites/" + std::to_string(n));
}

BENCHMARK(BM_ranked_sites)
    ->Arg(100)
    ->Arg(200)
    ->Arg(400)
    ->Unit(benchmark::kMillisecond)
    ->MinTime(0.5);

void variants(benchmark::internal::Benchmark* b) {
  for (const int n : {100, 200, 400}) {
    for (const PlaneFitVariant v :
         {PlaneFitVariant::paper_coarse_grid, PlaneFitVariant::per_cell_robust,
          PlaneFitVariant::least_squares}) {
      b->Args({n, static_cast<int>(v)});
    }
  }
}

BENCHMARK(BM_scan_to_site)->Apply(variants)->Unit(benchmark::kMillisecond)->MinTime(0.5);

// One JSON object per line: time per scan (mean of the run) with the target.
class JsonLines : public benchmark::BenchmarkReporter {
 public:
  bool ReportContext(const Context&) override { return true; }
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const Run& run : runs) {
      if (run.error_occurred) {
        std::printf("{\"bench\": \"hazard_timing\", \"case\": \"%s\", \"error\": \"%s\"}\n",
                    run.report_label.c_str(), run.error_message.c_str());
        continue;
      }
      // With --benchmark_repetitions Google Benchmark adds aggregates of the repetitions: keep
      // the median (the figure to quote on a shared machine) and the standard deviation, each
      // named; the coefficient of variation is a ratio, not a time, and is left out.
      std::string aggregate;
      if (run.run_type == Run::RT_Aggregate) {
        if (run.aggregate_name != "median" && run.aggregate_name != "stddev") {
          continue;
        }
        aggregate = run.aggregate_name;
      }
      // Both in the benchmark's unit (ms). CPU time is the figure for "one core": on a shared
      // machine the wall clock also counts the time other processes hold the core.
      const double ms = run.GetAdjustedCPUTime();
      const double wall_ms = run.GetAdjustedRealTime();
      const std::string& label = run.report_label;
      const int n = std::atoi(label.substr(label.find('/') + 1).c_str());
      // The redesignation's candidate sites have no target of their own.
      const bool ranked = label.rfind("ranked_sites", 0) == 0;
      const double target_ms = ranked ? 0.0 : n <= 100 ? 2.0 : (n >= 400 ? 30.0 : 0.0);
      std::printf(
          "{\"bench\": \"hazard_timing\", \"case\": \"%s\", \"metric\": \"%s\", "
          "\"value\": %.4f, \"unit\": \"ms\", \"wall_ms\": %.4f, \"target_ms\": %.1f, "
          "\"samples\": %d, \"iterations\": %lld, \"cell_size_m\": %.4f, \"footprint_cells\": "
          "%.0f%s%s%s}\n",
          label.c_str(), ranked ? "cpu_time_ranked_sites" : "cpu_time_per_scan", ms, wall_ms,
          target_ms, n * n, static_cast<long long>(run.iterations),
          run.counters.at("cell_size_m").value, run.counters.at("footprint_cells").value,
          aggregate.empty() ? "" : ", \"aggregate\": \"", aggregate.c_str(),
          aggregate.empty() ? "" : "\"");
    }
  }
};

}  // namespace
}  // namespace lidar_hil::hazard_eval

int main(int argc, char** argv) {
  lidar_hil::hazard_eval::JsonLines reporter;
  return lidar_hil::bench::run_benchmarks(argc, argv, reporter);
}
