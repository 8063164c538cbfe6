#include "emulator/terrain/function_height_source.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace lidar_hil::terrain {

FunctionHeightSource::FunctionHeightSource(HeightFn height, double cell_m, int tile_cells,
                                           TileIndex tile_min, TileIndex tile_max,
                                           double min_height_m, double max_height_m)
    : height_(std::move(height)),
      cell_m_(cell_m),
      tile_cells_(tile_cells),
      tile_min_(tile_min),
      tile_max_(tile_max),
      min_height_m_(static_cast<float>(min_height_m)),
      max_height_m_(static_cast<float>(max_height_m)) {
  if (!height_) {
    throw std::invalid_argument("FunctionHeightSource: height function is empty");
  }
  if (!(cell_m > 0.0) || !std::isfinite(cell_m)) {
    throw std::invalid_argument("FunctionHeightSource: cell_m = " + std::to_string(cell_m) +
                                " must be finite and > 0");
  }
  if (tile_cells < 1 || tile_cells > 65536) {
    throw std::invalid_argument("FunctionHeightSource: tile_cells = " + std::to_string(tile_cells) +
                                " must be in [1, 65536]");
  }
  if (tile_min.x > tile_max.x || tile_min.y > tile_max.y) {
    throw std::invalid_argument("FunctionHeightSource: tile_min must be <= tile_max on both axes");
  }
  if (!(min_height_m <= max_height_m)) {
    throw std::invalid_argument("FunctionHeightSource: min_height_m must be <= max_height_m");
  }
}

std::unique_ptr<FunctionHeightSource> FunctionHeightSource::flat(double height_m,
                                                                 double half_extent_m,
                                                                 double cell_m) {
  constexpr int kTileCells = 256;
  const double tile_m = kTileCells * cell_m;
  const auto tiles = static_cast<std::int32_t>(std::ceil(half_extent_m / tile_m));
  return std::make_unique<FunctionHeightSource>(
      [height_m](double, double) { return height_m; }, cell_m, kTileCells,
      TileIndex{-tiles, -tiles}, TileIndex{tiles - 1, tiles - 1}, height_m, height_m);
}

std::shared_ptr<const TileHeights> FunctionHeightSource::tile(TileIndex index) const {
  if (index.x < tile_min_.x || index.x > tile_max_.x || index.y < tile_min_.y ||
      index.y > tile_max_.y) {
    throw std::out_of_range("FunctionHeightSource: tile (" + std::to_string(index.x) + ", " +
                            std::to_string(index.y) + ") is outside the map");
  }
  const std::lock_guard lock(mutex_);
  if (auto it = cache_.find(index); it != cache_.end()) {
    return it->second;
  }
  auto t = std::make_shared<TileHeights>();
  t->index = index;
  t->cells = tile_cells_;
  t->cell_m = cell_m_;
  const int nodes = tile_cells_ + 1;
  t->surface_m.resize(static_cast<std::size_t>(nodes) * static_cast<std::size_t>(nodes));
  float lo = std::numeric_limits<float>::infinity();
  float hi = -std::numeric_limits<float>::infinity();
  for (int j = 0; j < nodes; ++j) {
    for (int i = 0; i < nodes; ++i) {
      // Global node indices so that shared border nodes are bit-identical between tiles.
      const long gi = static_cast<long>(index.x) * tile_cells_ + i;
      const long gj = static_cast<long>(index.y) * tile_cells_ + j;
      const auto h = static_cast<float>(
          height_(static_cast<double>(gi) * cell_m_, static_cast<double>(gj) * cell_m_));
      if (!(h >= min_height_m_ && h <= max_height_m_)) {
        throw std::runtime_error("FunctionHeightSource: tile (" + std::to_string(index.x) + ", " +
                                 std::to_string(index.y) + ") node height " + std::to_string(h) +
                                 " m is outside the declared [min_height_m, max_height_m]");
      }
      t->surface_m[static_cast<std::size_t>(j) * static_cast<std::size_t>(nodes) +
                   static_cast<std::size_t>(i)] = h;
      lo = std::min(lo, h);
      hi = std::max(hi, h);
    }
  }
  t->smooth_m = t->surface_m;
  t->min_m = lo;
  t->max_m = hi;
  cache_.emplace(index, t);
  return t;
}

std::size_t FunctionHeightSource::tiles_generated() const {
  const std::lock_guard lock(mutex_);
  return cache_.size();
}

}  // namespace lidar_hil::terrain
