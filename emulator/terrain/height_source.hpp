#pragma once
// The contract between terrain generation and every reader of heights: the lidar's ray tracer,
// the truth evaluator and touchdown detection. Frames and the node grid: docs/conventions.md,
// "Terrain heights".
//
// Node (i, j) sits at x = i * cell_m, y = j * cell_m in the landing frame. A tile (tx, ty) holds
// the (cells + 1)^2 nodes i in [tx*cells, tx*cells + cells], j in [ty*cells, ty*cells + cells],
// row-major with j as the row. Neighbouring tiles repeat their shared border nodes bit for bit.

#include <compare>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

namespace lidar_hil::terrain {

struct TileIndex {
  std::int32_t x = 0;
  std::int32_t y = 0;
  friend auto operator<=>(const TileIndex&, const TileIndex&) = default;
};

// The heights of one tile, immutable once generated.
struct TileHeights {
  TileIndex index;
  int cells = 0;                 // cells per side; nodes per side = cells + 1
  double cell_m = 0.0;           // [m] node spacing
  std::vector<float> surface_m;  // [m] smooth surface plus rocks, node (i, j) at j*(cells+1)+i
  std::vector<float> smooth_m;   // [m] smooth surface only (base + craters), same layout
  float min_m = 0.0F;            // [m] minimum of surface_m
  float max_m = 0.0F;            // [m] maximum of surface_m

  [[nodiscard]] int nodes_per_side() const { return cells + 1; }
  // Height of the full surface at local node (i, j), 0 <= i, j <= cells.
  [[nodiscard]] float surface_at(int i, int j) const {
    return surface_m[static_cast<std::size_t>(j) * static_cast<std::size_t>(cells + 1) +
                     static_cast<std::size_t>(i)];
  }
  [[nodiscard]] float smooth_at(int i, int j) const {
    return smooth_m[static_cast<std::size_t>(j) * static_cast<std::size_t>(cells + 1) +
                    static_cast<std::size_t>(i)];
  }
};

// Anything that can hand out tiles on demand. Implementations are thread-safe.
class HeightSource {
 public:
  virtual ~HeightSource() = default;

  [[nodiscard]] virtual double cell_m() const = 0;  // [m]
  [[nodiscard]] virtual int tile_cells() const = 0;
  // The map's extent in tiles, inclusive on both ends; outside it there is no surface.
  [[nodiscard]] virtual TileIndex tile_min() const = 0;
  [[nodiscard]] virtual TileIndex tile_max() const = 0;
  // Conservative height bounds over the whole map, known without generating any tile: every
  // surface height of every tile is finite and within them (readers rely on it; the lidar's
  // tracer refuses a tile that breaks it).
  [[nodiscard]] virtual float min_height_m() const = 0;  // [m]
  [[nodiscard]] virtual float max_height_m() const = 0;  // [m]
  // The tile, generated on first use and cached; never null for an index inside the extent.
  [[nodiscard]] virtual std::shared_ptr<const TileHeights> tile(TileIndex index) const = 0;
};

}  // namespace lidar_hil::terrain
