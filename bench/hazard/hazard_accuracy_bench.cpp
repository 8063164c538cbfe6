// The paper's Fig. 11 experiment (issue 6): per lidar scan of emulator terrain, the safe-site
// detection probability (fraction of truly safe sites the detector marks safe) and the safe-
// selection probability (the chosen site is truly safe), for each plane-fit variant, at the
// Table 1 nominal and against altitude (100-1000 m), scan resolution (50-400) and range noise
// (0-0.2 m), over many terrains; with the time per scan of each variant (the speed-against-
// error table).
//
//   hazard_accuracy_bench [--json] [--terrains K] [--sweep nominal|altitude|resolution|noise|all]
//                         [--rock-density D] [--first-seed S] [--buffer-m B] [--bundle-rays R]
//
// Each scan is one hazard_eval::run_scan_trial (hil_bridge/hazard_eval/scan_trial.hpp, where the
// trial and its truth are defined): the real lidar model (emulator/lidar/scanning_lidar.hpp:
// 19-ray divergence bundle, pointing and range noise, quantisation, pulse times and poses) over
// one Mars scene of terrain::default_scene() per terrain seed, the samples as the target decodes
// them, and terrain::TruthEvaluator at about 2500 detector cells per scan. The three variants
// see the same scan. --buffer-m sets the keep-out distance around hazards (default 2.5 m = L,
// the paper's l cells); --bundle-rays 1 traces the central ray only (no beam divergence).
// Proportions carry 95% Wilson intervals; selection is counted over scans with a site, and also
// over all scans (a scan without any safe site counts as a failure, as a lander would see it).

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <exception>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "hil_bridge/hazard_eval/scan_trial.hpp"

namespace {

using namespace lidar_hil;

const hazard::PlaneFitVariant kVariants[] = {hazard::PlaneFitVariant::paper_coarse_grid,
                                             hazard::PlaneFitVariant::per_cell_robust,
                                             hazard::PlaneFitVariant::least_squares};

struct Point {
  std::string sweep;  // nominal, altitude, resolution, noise
  double altitude_m = 500.0;
  int samples = 100;
  double noise_m = 0.02;
  [[nodiscard]] std::string name() const {
    char buf[96];
    std::snprintf(buf, sizeof buf, "altitude=%.0f,samples=%d,noise=%.3f", altitude_m, samples,
                  noise_m);
    return buf;
  }
};

struct Tally {
  long truth_safe = 0;     // truly safe sites examined
  long detected_safe = 0;  // ... of which the detector marked safe
  long marked_safe = 0;    // sites the detector marked safe
  long false_safe = 0;     // ... of which truly unsafe
  int scans = 0;
  int with_site = 0;  // scans where the detector found a site
  int site_truly_safe = 0;
  int scene_has_safe = 0;  // scans whose examined truth had a safe site
  double cpu_ms = 0.0;
  double wall_ms = 0.0;
  // Per-scan detection fractions (scans with a truly safe site): sites within one scan are
  // correlated, so the interval over scans is the honest one; the pooled Wilson interval over
  // sites is printed beside it.
  int detection_scans = 0;
  double detection_sum = 0.0;
  double detection_sum_sq = 0.0;
};

// Mean and 95% interval half-width of per-scan values (Student t, t_0.975 ~ 1.96 + 2.5 / df:
// within 0.02 of the table for df >= 5).
void mean_interval(int k, double sum, double sum_sq, double& mean, double& half) {
  mean = k > 0 ? sum / k : 0.0;
  half = 1.0;
  if (k < 2) {
    return;
  }
  const double var = std::max(0.0, (sum_sq - sum * mean) / (k - 1));
  const double t = 1.96 + 2.5 / (k - 1);
  half = t * std::sqrt(var / k);
}

// 95% Wilson score interval of k successes in n.
void wilson(long k, long n, double& lo, double& hi) {
  if (n <= 0) {
    lo = 0.0;
    hi = 1.0;
    return;
  }
  const double z = 1.959964;
  const double p = static_cast<double>(k) / static_cast<double>(n);
  const double nn = static_cast<double>(n);
  const double centre = (p + z * z / (2 * nn)) / (1 + z * z / nn);
  const double half = z * std::sqrt(p * (1 - p) / nn + z * z / (4 * nn * nn)) / (1 + z * z / nn);
  lo = std::max(0.0, centre - half);
  hi = std::min(1.0, centre + half);
}

struct Options {
  double buffer_m = 2.5;  // [m] ScanTrialConfig::hazard_buffer_m (--buffer-m)
  int bundle_rays = 19;   // ScanTrialConfig::bundle_rays (--bundle-rays)
  double rock_density = 0.1;
};

// One terrain at one point: the three variants on the same real-lidar scan (hazard_eval::
// run_scan_trial_variants, the definitions shared with the campaign runner).
void run_scan(const Options& options, const Point& pt, std::uint64_t seed,
              std::vector<Tally>& tallies) {
  hazard_eval::ScanTrialConfig config;
  config.rock_density = options.rock_density;
  config.altitude_m = pt.altitude_m;
  config.resolution = pt.samples;
  config.range_noise_m = pt.noise_m;
  config.seed = seed;
  config.hazard_buffer_m = options.buffer_m;
  config.bundle_rays = options.bundle_rays;
  const std::vector<hazard_eval::ScanTrialResult> results =
      hazard_eval::run_scan_trial_variants(config, kVariants);
  for (std::size_t vi = 0; vi < results.size(); ++vi) {
    const hazard_eval::ScanTrialResult& r = results[vi];
    Tally& t = tallies[vi];
    ++t.scans;
    t.cpu_ms += r.detection_cpu_ms;
    t.wall_ms += r.detection_time_ms;
    t.truth_safe += r.truly_safe;
    t.detected_safe += r.detected_safe;
    t.marked_safe += r.marked_safe;
    t.false_safe += r.false_safe;
    t.scene_has_safe += r.any_truly_safe ? 1 : 0;
    t.with_site += r.site_found ? 1 : 0;
    t.site_truly_safe += r.selected_truly_safe ? 1 : 0;
    if (r.any_truly_safe) {
      ++t.detection_scans;
      t.detection_sum += r.safe_site_detection;
      t.detection_sum_sq += r.safe_site_detection * r.safe_site_detection;
    }
  }
}

void report(bool json, const Point& pt, const std::vector<Tally>& tallies, int terrains) {
  for (std::size_t vi = 0; vi < tallies.size(); ++vi) {
    const Tally& t = tallies[vi];
    const std::string variant(hazard::to_string(kVariants[vi]));
    const std::string kase = pt.sweep + "/" + pt.name() + "/" + variant;
    double dlo = 0;
    double dhi = 0;
    double slo = 0;
    double shi = 0;
    double flo = 0;
    double fhi = 0;
    wilson(t.detected_safe, t.truth_safe, dlo, dhi);
    wilson(t.site_truly_safe, t.with_site, slo, shi);
    wilson(t.false_safe, t.marked_safe, flo, fhi);
    const double detection =
        t.truth_safe > 0 ? static_cast<double>(t.detected_safe) / static_cast<double>(t.truth_safe)
                         : 0.0;
    const double selection =
        t.with_site > 0 ? static_cast<double>(t.site_truly_safe) / t.with_site : 0.0;
    const double false_safe =
        t.marked_safe > 0 ? static_cast<double>(t.false_safe) / static_cast<double>(t.marked_safe)
                          : 0.0;
    const double ms = t.scans > 0 ? t.cpu_ms / t.scans : 0.0;
    const double wall_ms = t.scans > 0 ? t.wall_ms / t.scans : 0.0;
    double alo = 0;
    double ahi = 0;
    wilson(t.site_truly_safe, t.scans, alo, ahi);
    const double selection_all =
        t.scans > 0 ? static_cast<double>(t.site_truly_safe) / t.scans : 0.0;
    double scan_mean = 0;
    double scan_half = 0;
    mean_interval(t.detection_scans, t.detection_sum, t.detection_sum_sq, scan_mean, scan_half);
    if (json) {
      std::printf(
          "{\"bench\": \"hazard_accuracy\", \"case\": \"%s\", \"metric\": "
          "\"safe_detection_per_scan\", \"value\": %.4f, \"unit\": \"1\", \"ci95_lo\": %.4f, "
          "\"ci95_hi\": %.4f, \"scans\": %d}\n",
          kase.c_str(), scan_mean, std::max(0.0, scan_mean - scan_half),
          std::min(1.0, scan_mean + scan_half), t.detection_scans);
      std::printf(
          "{\"bench\": \"hazard_accuracy\", \"case\": \"%s\", \"metric\": "
          "\"safe_detection_probability\", \"value\": %.4f, \"unit\": \"1\", \"ci95_lo\": %.4f, "
          "\"ci95_hi\": %.4f, \"sites\": %ld, \"terrains\": %d}\n",
          kase.c_str(), detection, dlo, dhi, t.truth_safe, terrains);
      std::printf(
          "{\"bench\": \"hazard_accuracy\", \"case\": \"%s\", \"metric\": "
          "\"safe_selection_probability\", \"value\": %.4f, \"unit\": \"1\", \"ci95_lo\": %.4f, "
          "\"ci95_hi\": %.4f, \"scans_with_site\": %d, \"scans\": %d}\n",
          kase.c_str(), selection, slo, shi, t.with_site, t.scans);
      std::printf(
          "{\"bench\": \"hazard_accuracy\", \"case\": \"%s\", \"metric\": "
          "\"safe_selection_probability_all_scans\", \"value\": %.4f, \"unit\": \"1\", "
          "\"ci95_lo\": %.4f, \"ci95_hi\": %.4f, \"scans\": %d, \"scans_with_truly_safe\": %d}\n",
          kase.c_str(), selection_all, alo, ahi, t.scans, t.scene_has_safe);
      std::printf(
          "{\"bench\": \"hazard_accuracy\", \"case\": \"%s\", \"metric\": \"false_safe_fraction\", "
          "\"value\": %.4f, \"unit\": \"1\", \"ci95_lo\": %.4f, \"ci95_hi\": %.4f, "
          "\"marked_safe\": %ld}\n",
          kase.c_str(), false_safe, flo, fhi, t.marked_safe);
      std::printf(
          "{\"bench\": \"hazard_accuracy\", \"case\": \"%s\", \"metric\": \"cpu_time_per_scan\", "
          "\"value\": %.3f, \"unit\": \"ms\", \"wall_ms\": %.3f, \"scans\": %d}\n",
          kase.c_str(), ms, wall_ms, t.scans);
    } else {
      std::printf(
          "%-10s %-44s %-18s detect %.3f +-%.3f (per scan; pooled [%.3f,%.3f])  select %.3f "
          "[%.3f,%.3f] (%d/%d)  all-scans "
          "%.3f  false-safe %.3f  %.2f ms\n",
          pt.sweep.c_str(), pt.name().c_str(), variant.c_str(), scan_mean, scan_half, dlo, dhi,
          selection, slo, shi, t.with_site, t.scans, selection_all, false_safe, ms);
    }
  }
  // Comparison rows: each variant against the paper's in the same run.
  if (json) {
    const Tally& paper = tallies[0];
    for (std::size_t vi = 1; vi < tallies.size(); ++vi) {
      const Tally& t = tallies[vi];
      const double p_sel =
          paper.with_site > 0 ? static_cast<double>(paper.site_truly_safe) / paper.with_site : 0.0;
      const double v_sel =
          t.with_site > 0 ? static_cast<double>(t.site_truly_safe) / t.with_site : 0.0;
      const double p_det = paper.truth_safe > 0 ? static_cast<double>(paper.detected_safe) /
                                                      static_cast<double>(paper.truth_safe)
                                                : 0.0;
      const double v_det = t.truth_safe > 0 ? static_cast<double>(t.detected_safe) /
                                                  static_cast<double>(t.truth_safe)
                                            : 0.0;
      const std::string kase = pt.sweep + "/" + pt.name() + "/" +
                               std::string(hazard::to_string(kVariants[vi])) +
                               "_vs_paper_coarse_grid";
      std::printf(
          "{\"bench\": \"hazard_accuracy\", \"case\": \"%s\", \"metric\": "
          "\"safe_selection_probability_ratio\", \"value\": %.4f, \"unit\": \"1\", \"variant\": "
          "%.4f, \"baseline\": %.4f}\n",
          kase.c_str(), p_sel > 0 ? v_sel / p_sel : 0.0, v_sel, p_sel);
      std::printf(
          "{\"bench\": \"hazard_accuracy\", \"case\": \"%s\", \"metric\": "
          "\"safe_detection_probability_ratio\", \"value\": %.4f, \"unit\": \"1\", \"variant\": "
          "%.4f, \"baseline\": %.4f}\n",
          kase.c_str(), p_det > 0 ? v_det / p_det : 0.0, v_det, p_det);
    }
  }
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  bool json = false;
  int terrains = 20;
  std::string sweep = "all";
  Options options;
  std::uint64_t first_seed = 1;
  try {
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      auto value = [&]() -> std::string {
        if (i + 1 >= argc) {
          throw std::invalid_argument(a + " needs a value");
        }
        return argv[++i];
      };
      if (a == "--json") {
        json = true;
      } else if (a == "--terrains") {
        terrains = std::stoi(value());
        if (terrains < 1 || terrains > 10000) {
          throw std::invalid_argument("--terrains must be in [1, 10000]");
        }
      } else if (a == "--sweep") {
        sweep = value();
        if (sweep != "all" && sweep != "nominal" && sweep != "altitude" && sweep != "resolution" &&
            sweep != "noise") {
          throw std::invalid_argument(
              "--sweep must be nominal, altitude, resolution, noise or all");
        }
      } else if (a == "--rock-density") {
        options.rock_density = std::stod(value());
        if (!(options.rock_density >= 0.0 && options.rock_density <= 0.5)) {
          throw std::invalid_argument("--rock-density must be in [0, 0.5]");
        }
      } else if (a == "--buffer-m") {
        {
          const double b = std::stod(value());
          if (!(b >= 0.0 && b <= 10.0)) {
            throw std::invalid_argument("--buffer-m must be in [0, 10] m");
          }
          options.buffer_m = b;
        }
      } else if (a == "--bundle-rays") {
        options.bundle_rays = std::stoi(value());
        if (options.bundle_rays < 1 || options.bundle_rays > 1000) {
          throw std::invalid_argument("--bundle-rays must be in [1, 1000]");
        }
      } else if (a == "--first-seed") {
        first_seed = std::stoull(value());
      } else {
        throw std::invalid_argument("unknown option " + a);
      }
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr,
                 "hazard_accuracy_bench: %s\nusage: %s [--json] [--terrains K] [--sweep "
                 "nominal|altitude|resolution|noise|all] [--rock-density D] [--first-seed S] "
                 "[--buffer-m B] [--bundle-rays R]\n",
                 e.what(), argv[0]);
    return 2;
  }
  std::vector<Point> points;
  const bool all = sweep == "all";
  if (all || sweep == "nominal") {
    points.push_back({"nominal", 500.0, 100, 0.02});
  }
  if (all || sweep == "altitude") {
    for (const double a : {100.0, 250.0, 500.0, 750.0, 1000.0}) {
      points.push_back({"altitude", a, 100, 0.02});
    }
  }
  if (all || sweep == "resolution") {
    for (const int n : {50, 100, 200, 400}) {
      points.push_back({"resolution", 500.0, n, 0.02});
    }
  }
  if (all || sweep == "noise") {
    for (const double s : {0.0, 0.05, 0.1, 0.2}) {
      points.push_back({"noise", 500.0, 100, s});
    }
  }
  try {
    std::vector<std::vector<Tally>> tallies(points.size(),
                                            std::vector<Tally>(std::size(kVariants)));
    for (int k = 0; k < terrains; ++k) {
      const std::uint64_t seed = first_seed + static_cast<std::uint64_t>(k);
      for (std::size_t p = 0; p < points.size(); ++p) {
        run_scan(options, points[p], seed, tallies[p]);
      }
      if (!json) {
        std::fprintf(stderr, "terrain %d/%d done\n", k + 1, terrains);
      }
    }
    for (std::size_t p = 0; p < points.size(); ++p) {
      report(json, points[p], tallies[p], terrains);
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "hazard_accuracy_bench: %s\n", e.what());
    return 1;
  }
  return 0;
}
