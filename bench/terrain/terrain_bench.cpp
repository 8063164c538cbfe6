// Terrain generation on demand (issue 3). Prints one JSON object per line with --json, else a
// table. Cases:
//   footprint  the lidar footprint, 90 m x 90 m at 0.1 m, k = 0.20, craters, from nothing, 1 core
//   full_map   the 500 m x 500 m map at 0.1 m, k = 0.20, on 1 and 2 threads; peak RSS
//   area       time against window side at k = 0.20, 1 core
//   density    time against k for the footprint, 1 core
//   process    time of each process (DEM + fractal, craters, rocks) for the footprint's tiles
//   landing    what terrain costs one closed-loop landing: the scene set-up (a new TiledTerrain
//              per landing, as hil_bridge's Simulator makes), one tile, and the 90 m footprint's
//              tiles at Table 1's 0.1 m and k = 0.20, CPU time against the ~1 s CPU a landing may
//              cost a campaign of thousands; and per tile with rock cycles 1 vs the default
// Every timed run starts from a fresh TiledTerrain (empty cache); the figure is the median of
// the repetitions and the minimum is printed beside it.

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <functional>
#include <string>
#include <time.h>
#include <vector>

#include <sys/resource.h>

#include "emulator/terrain/terrain_generator.hpp"
#include "emulator/terrain/tiled_terrain.hpp"

namespace {

using lidar_hil::terrain::Box;
using lidar_hil::terrain::TerrainConfig;
using lidar_hil::terrain::TiledTerrain;
using Clock = std::chrono::steady_clock;

bool g_json = false;

void emit(const std::string& bench, const std::string& name, const std::string& metric,
          double value, const std::string& unit, const std::string& extra = "") {
  if (g_json) {
    std::printf(
        "{\"bench\": \"%s\", \"case\": \"%s\", \"metric\": \"%s\", \"value\": %.6g, "
        "\"unit\": \"%s\"%s}\n",
        bench.c_str(), name.c_str(), metric.c_str(), value, unit.c_str(), extra.c_str());
  } else {
    std::printf("%-10s %-28s %-18s %12.4g %s %s\n", bench.c_str(), name.c_str(), metric.c_str(),
                value, unit.c_str(), extra.c_str());
  }
  std::fflush(stdout);
}

struct Timing {
  double median_s = 0.0;      // wall
  double min_s = 0.0;         // wall
  double cpu_median_s = 0.0;  // CPU time of the process (all its threads)
  double cpu_min_s = 0.0;
};

double process_cpu_s() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// The machine is shared: wall time includes waiting for a core, so CPU time is reported beside it.
Timing time_runs(int repetitions, const std::function<void()>& run) {
  std::vector<double> t;
  std::vector<double> cpu;
  for (int r = 0; r < repetitions; ++r) {
    const double c0 = process_cpu_s();
    const auto start = Clock::now();
    run();
    t.push_back(std::chrono::duration<double>(Clock::now() - start).count());
    cpu.push_back(process_cpu_s() - c0);
  }
  std::sort(t.begin(), t.end());
  std::sort(cpu.begin(), cpu.end());
  return {t[t.size() / 2], t.front(), cpu[cpu.size() / 2], cpu.front()};
}

double load_average_1min() {
  double load = -1.0;
  if (FILE* f = std::fopen("/proc/loadavg", "r")) {
    if (std::fscanf(f, "%lf", &load) != 1) {
      load = -1.0;
    }
    std::fclose(f);
  }
  return load;
}

std::string load_note() { return ", \"loadavg_1min\": " + std::to_string(load_average_1min()); }

TerrainConfig scene(double k) {
  TerrainConfig c = lidar_hil::terrain::default_scene();
  c.rocks.rock_density = k;
  return c;
}

// A window of the given side centred on the map.
Box centred(double side_m) {
  const double c = 250.0;
  return {c - 0.5 * side_m, c - 0.5 * side_m, c + 0.5 * side_m, c + 0.5 * side_m};
}

std::size_t nodes_of(const TiledTerrain& t, const Box& window) {
  const auto [lo, hi] = t.tile_range(window);
  const auto n = static_cast<std::size_t>(t.tile_cells() + 1);
  return static_cast<std::size_t>(hi.x - lo.x + 1) * static_cast<std::size_t>(hi.y - lo.y + 1) * n *
         n;
}

double peak_rss_mb() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_maxrss) / 1024.0;  // ru_maxrss is in KiB on Linux
}

double g_footprint_s = 0.0;  // the footprint's median, for the on-demand comparison

void footprint(int reps) {
  const TerrainConfig config = scene(0.20);
  const Box window = centred(90.0);
  std::size_t tiles = 0;
  std::size_t nodes = 0;
  const Timing t = time_runs(reps, [&] {
    const TiledTerrain terrain(config);
    tiles = terrain.tiles_covering(window, 1).size();
    nodes = nodes_of(terrain, window);
  });
  const std::string extra = ", \"min_ms\": " + std::to_string(t.min_s * 1e3) +
                            ", \"tiles\": " + std::to_string(tiles) +
                            ", \"nodes\": " + std::to_string(nodes) + ", \"target_ms\": 200";
  emit("terrain", "footprint_90m_k0.20_1core", "wall_time", t.median_s * 1e3, "ms",
       extra + load_note());
  emit("terrain", "footprint_90m_k0.20_1core", "cpu_time", t.cpu_median_s * 1e3, "ms",
       ", \"cpu_min_ms\": " + std::to_string(t.cpu_min_s * 1e3) +
           ", \"note\": \"first runs in a fresh process pay page faults for new heap memory\"");
  g_footprint_s = t.median_s;
  emit("terrain", "footprint_90m_k0.20_1core", "time_per_node",
       t.median_s * 1e9 / static_cast<double>(nodes), "ns");
}

void full_map(int reps) {
  const TerrainConfig config = scene(0.20);
  const Box window{0.0, 0.0, 500.0, 500.0};
  double one = 0.0;
  for (int threads : {1, 2}) {
    std::size_t tiles = 0;
    const Timing t = time_runs(reps, [&] {
      const TiledTerrain terrain(config);
      tiles = terrain.tiles_covering(window, threads).size();
    });
    if (threads == 1) {
      one = t.median_s;
    }
    std::string extra = ", \"min_s\": " + std::to_string(t.min_s) +
                        ", \"tiles\": " + std::to_string(tiles) +
                        ", \"threads\": " + std::to_string(threads);
    if (threads == 2) {
      extra += ", \"one_thread_s\": " + std::to_string(one) +
               ", \"speedup\": " + std::to_string(one / t.median_s) + ", \"target_s\": 10";
    }
    emit("terrain", "full_500m_k0.20_" + std::to_string(threads) + "threads", "wall_time",
         t.median_s, "s", extra + load_note());
    emit("terrain", "full_500m_k0.20_" + std::to_string(threads) + "threads", "cpu_time",
         t.cpu_median_s, "s", ", \"note\": \"sum over threads\"");
  }
  if (g_footprint_s > 0.0) {
    // What generating on demand saves: the footprint's tiles against the whole map, one core each.
    emit("terrain", "on_demand_vs_full_map_1core", "ratio", one / g_footprint_s, "x",
         ", \"footprint_s\": " + std::to_string(g_footprint_s) +
             ", \"full_map_s\": " + std::to_string(one));
  }
  emit("terrain", "full_500m_k0.20", "peak_rss", peak_rss_mb(), "MiB",
       ", \"note\": \"process peak, all 400 tiles cached (2 layers x 257^2 floats each)\"");
}

void area(int reps) {
  const TerrainConfig config = scene(0.20);
  for (double side : {10.0, 30.0, 90.0, 180.0, 300.0}) {
    std::size_t nodes = 0;
    const Timing t = time_runs(side > 100.0 ? 1 : reps, [&] {
      const TiledTerrain terrain(config);
      (void)terrain.tiles_covering(centred(side), 1);
      nodes = nodes_of(terrain, centred(side));
    });
    emit("terrain_area", "side_" + std::to_string(static_cast<int>(side)) + "m_k0.20_1core",
         "wall_time", t.median_s * 1e3, "ms",
         ", \"generated_nodes\": " + std::to_string(nodes) +
             ", \"ns_per_node\": " + std::to_string(t.median_s * 1e9 / static_cast<double>(nodes)) +
             ", \"cpu_ms\": " + std::to_string(t.cpu_median_s * 1e3));
  }
}

void density(int reps) {
  for (double k : {0.0, 0.05, 0.10, 0.20, 0.30, 0.40}) {
    const TerrainConfig config = scene(k);
    const Timing t = time_runs(reps, [&] {
      const TiledTerrain terrain(config);
      (void)terrain.tiles_covering(centred(90.0), 1);
    });
    char name[64];
    std::snprintf(name, sizeof name, "footprint_90m_k%.2f_1core", k);
    emit("terrain_density", name, "wall_time", t.median_s * 1e3, "ms",
         ", \"cpu_ms\": " + std::to_string(t.cpu_median_s * 1e3));
  }
}

void processes(int reps) {
  // The same 16 tiles with processes switched off one at a time; differences give each cost.
  const Box window = centred(90.0);
  struct Variant {
    const char* name;
    bool craters;
    double k;
  };
  for (const Variant& v : {Variant{"base_only", false, 0.0}, Variant{"base_craters", true, 0.0},
                           Variant{"base_craters_rocks", true, 0.20}}) {
    TerrainConfig config = scene(v.k);
    config.craters.enabled = v.craters;
    const Timing t = time_runs(reps, [&] {
      const TiledTerrain terrain(config);
      (void)terrain.tiles_covering(window, 1);
    });
    emit("terrain_process", std::string("footprint_90m_") + v.name, "wall_time", t.median_s * 1e3,
         "ms", ", \"cpu_ms\": " + std::to_string(t.cpu_median_s * 1e3));
  }
}

void landing(int reps) {
  // CPU time on one thread (the campaign runs one landing per core).
  const TerrainConfig config = scene(0.20);
  const Box window = centred(90.0);
  const Timing setup = time_runs(std::max(reps, 9), [&] {
    TerrainConfig c = lidar_hil::terrain::default_scene();  // as the Simulator builds its scene
    c.rocks.rock_density = 0.20;
    const TiledTerrain terrain(c);
  });
  emit("terrain_landing", "scene_setup_k0.20", "cpu_time", setup.cpu_median_s * 1e3, "ms",
       ", \"wall_ms\": " + std::to_string(setup.median_s * 1e3) +
           ", \"note\": \"default_scene() + TiledTerrain construction, once per landing\"");

  // One tile at a time: every tile of the footprint generated alone, median over tiles and runs.
  for (const int cycles : {1, 3}) {
    TerrainConfig c = config;
    c.rocks.cycles = cycles;
    const lidar_hil::terrain::TerrainGenerator generator(c);
    const TiledTerrain probe(c);
    const auto [lo, hi] = probe.tile_range(window);
    std::vector<double> per_tile;
    for (int r = 0; r < reps; ++r) {
      for (std::int32_t ty = lo.y; ty <= hi.y; ++ty) {
        for (std::int32_t tx = lo.x; tx <= hi.x; ++tx) {
          const double c0 = process_cpu_s();
          const auto tile = generator.generate({tx, ty});
          per_tile.push_back(process_cpu_s() - c0);
          if (tile.surface_m.empty()) {
            std::abort();
          }
        }
      }
    }
    std::sort(per_tile.begin(), per_tile.end());
    const double median_ms = per_tile[per_tile.size() / 2] * 1e3;
    const int tile_cells = c.tile_cells;
    emit("terrain_landing",
         "one_tile_" + std::to_string(tile_cells) + "cells_k0.20_cycles" + std::to_string(cycles),
         "cpu_time", median_ms, "ms",
         ", \"min_ms\": " + std::to_string(per_tile.front() * 1e3) +
             ", \"max_ms\": " + std::to_string(per_tile.back() * 1e3) +
             ", \"samples\": " + std::to_string(per_tile.size()));
  }

  std::size_t tiles = 0;
  const Timing fp = time_runs(reps, [&] {
    const TiledTerrain terrain(config);
    tiles = terrain.tiles_covering(window, 1).size();
  });
  const double per_landing_ms = (setup.cpu_median_s + fp.cpu_median_s) * 1e3;
  emit("terrain_landing", "footprint_90m_k0.20", "cpu_time", fp.cpu_median_s * 1e3, "ms",
       ", \"tiles\": " + std::to_string(tiles) +
           ", \"cpu_min_ms\": " + std::to_string(fp.cpu_min_s * 1e3) + ", \"per_tile_ms\": " +
           std::to_string(fp.cpu_median_s * 1e3 / static_cast<double>(tiles)) +
           ", \"wall_ms\": " + std::to_string(fp.median_s * 1e3) + load_note());
  emit("terrain_landing", "per_landing_setup_plus_footprint", "share_of_1s_budget",
       per_landing_ms / 1000.0, "fraction",
       ", \"cpu_ms\": " + std::to_string(per_landing_ms) +
           ", \"note\": \"the cache keeps the footprint's tiles for every later scan of the "
           "landing; a divert to another footprint adds its new tiles at per_tile_ms each\"");
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<std::string> only;
  int reps = 5;
  for (int a = 1; a < argc; ++a) {
    const std::string arg = argv[a];
    if (arg == "--json") {
      g_json = true;
    } else if (arg.rfind("--case=", 0) == 0) {
      only.push_back(arg.substr(7));
    } else if (arg.rfind("--repetitions=", 0) == 0) {
      reps = std::max(1, std::atoi(arg.substr(14).c_str()));
    } else {
      std::fprintf(stderr,
                   "usage: %s [--json] [--repetitions=N] [--case=footprint|full_map|area|density|"
                   "process|landing]...\nunknown argument: %s\n",
                   argv[0], arg.c_str());
      return 2;
    }
  }
  const auto want = [&](const char* name) {
    return only.empty() || std::find(only.begin(), only.end(), name) != only.end();
  };
  if (want("footprint")) footprint(reps);
  if (want("density")) density(reps);
  if (want("process")) processes(reps);
  if (want("landing")) landing(reps);
  if (want("area")) area(reps);
  if (want("full_map")) full_map(std::min(reps, 2));
  return 0;
}
