#pragma once
// A HeightSource whose node heights come from a function h(x, y) [m] of landing-frame
// coordinates: analytic scenes (planes, steps, sphere-cap rocks, walls) for tests, demos and
// benchmarks, with the same tile contract as the terrain generator (docs/conventions.md).
// Tiles are computed on first use and cached; thread-safe.

#include <functional>
#include <map>
#include <memory>
#include <mutex>

#include "emulator/terrain/height_source.hpp"

namespace lidar_hil::terrain {

class FunctionHeightSource final : public HeightSource {
 public:
  using HeightFn = std::function<double(double x_m, double y_m)>;

  // The map covers tiles tile_min..tile_max (inclusive). min_height_m/max_height_m must bound the
  // function over the map; tile() throws std::runtime_error naming the tile when a node falls
  // outside them. Throws std::invalid_argument naming the field for cell_m <= 0, tile_cells
  // outside [1, 65536], tile_min > tile_max or min_height_m > max_height_m.
  FunctionHeightSource(HeightFn height, double cell_m, int tile_cells, TileIndex tile_min,
                       TileIndex tile_max, double min_height_m, double max_height_m);

  // Flat ground at height_m covering [-half_extent_m, half_extent_m]^2, rounded out to whole
  // 256-cell tiles.
  [[nodiscard]] static std::unique_ptr<FunctionHeightSource> flat(double height_m,
                                                                  double half_extent_m,
                                                                  double cell_m = 0.1);

  [[nodiscard]] double cell_m() const override { return cell_m_; }
  [[nodiscard]] int tile_cells() const override { return tile_cells_; }
  [[nodiscard]] TileIndex tile_min() const override { return tile_min_; }
  [[nodiscard]] TileIndex tile_max() const override { return tile_max_; }
  [[nodiscard]] float min_height_m() const override { return min_height_m_; }
  [[nodiscard]] float max_height_m() const override { return max_height_m_; }
  [[nodiscard]] std::shared_ptr<const TileHeights> tile(TileIndex index) const override;

  // Tiles generated so far (to check that only the tiles a scan needs are made).
  [[nodiscard]] std::size_t tiles_generated() const;

 private:
  HeightFn height_;
  double cell_m_;
  int tile_cells_;
  TileIndex tile_min_;
  TileIndex tile_max_;
  float min_height_m_;
  float max_height_m_;
  mutable std::mutex mutex_;
  mutable std::map<TileIndex, std::shared_ptr<const TileHeights>> cache_;
};

}  // namespace lidar_hil::terrain
