#include "emulator/terrain/terrain_generator.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

#include "emulator/terrain/scratch_buffer.hpp"

namespace lidar_hil::terrain {
namespace {

const TerrainConfig& validated(const TerrainConfig& config) {
  validate(config);
  return config;
}

}  // namespace

TerrainGenerator::TerrainGenerator(TerrainConfig config)
    : config_(validated(config)),
      fractal_(config_.fractal, config_.seed),
      craters_(config_.craters, config_.seed),
      rocks_(config_.rocks, config_.seed, &craters_) {
  if (config_.dem) {
    dem_.emplace(*config_.dem);
  }
  const double tile_m = config_.cell_m * config_.tile_cells;
  tile_max_ = {static_cast<std::int32_t>(std::ceil(config_.size_x_m / tile_m)) - 1,
               static_cast<std::int32_t>(std::ceil(config_.size_y_m / tile_m)) - 1};
  const double dem_lo = dem_ ? dem_->min_m() : 0.0;
  const double dem_hi = dem_ ? dem_->max_m() : 0.0;
  const double lo = dem_lo - fractal_.bound_m() - craters_.max_depth_m();
  const double hi = dem_hi + fractal_.bound_m() + craters_.max_rim_m() + rocks_.max_height_m();
  // Round outwards so the float bounds stay conservative.
  min_height_m_ = std::nextafter(static_cast<float>(lo), -std::numeric_limits<float>::infinity());
  max_height_m_ = std::nextafter(static_cast<float>(hi), std::numeric_limits<float>::infinity());
}

void TerrainGenerator::generate_block(long i0, long j0, int nx, int ny,
                                      std::vector<float>* smooth_m,
                                      std::vector<float>* surface_m) const {
  const auto n = static_cast<std::size_t>(nx) * static_cast<std::size_t>(ny);
  ScratchDoubles smooth(ScratchSlot::smooth, n);
  if (dem_) {
    dem_->add_to(i0, j0, nx, ny, config_.cell_m, smooth.data());
  }
  fractal_.add_to(i0, j0, nx, ny, config_.cell_m, smooth.data());
  craters_.add_to(i0, j0, nx, ny, config_.cell_m, smooth.data());
  if (smooth_m != nullptr) {
    smooth_m->resize(n);
    for (std::size_t k = 0; k < n; ++k) {
      (*smooth_m)[k] = static_cast<float>(smooth[k]);
    }
  }
  if (surface_m != nullptr) {
    ScratchDoubles rock(ScratchSlot::rock, n);
    rocks_.max_into(i0, j0, nx, ny, config_.cell_m, rock.data());
    surface_m->resize(n);
    for (std::size_t k = 0; k < n; ++k) {
      (*surface_m)[k] = static_cast<float>(smooth[k] + rock[k]);
    }
  }
}

TileHeights TerrainGenerator::generate(TileIndex index) const {
  if (index.x < 0 || index.y < 0 || index.x > tile_max_.x || index.y > tile_max_.y) {
    throw std::out_of_range("terrain tile (" + std::to_string(index.x) + ", " +
                            std::to_string(index.y) + ") is outside [0, 0] .. [" +
                            std::to_string(tile_max_.x) + ", " + std::to_string(tile_max_.y) + "]");
  }
  TileHeights tile;
  tile.index = index;
  tile.cells = config_.tile_cells;
  tile.cell_m = config_.cell_m;
  const int nodes = tile.cells + 1;
  generate_block(static_cast<long>(index.x) * tile.cells, static_cast<long>(index.y) * tile.cells,
                 nodes, nodes, &tile.smooth_m, &tile.surface_m);
  const auto [lo, hi] = std::minmax_element(tile.surface_m.begin(), tile.surface_m.end());
  tile.min_m = *lo;
  tile.max_m = *hi;
  return tile;
}

}  // namespace lidar_hil::terrain
