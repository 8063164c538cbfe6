#pragma once
// Per-thread scratch memory for tile generation: each process needs a few node-sized arrays of
// doubles while it builds a tile (the smooth sum, the fractal octave sum, the crater layer, the
// rock layer). Allocating them per tile costs a fresh mmap, a page fault per 4 KiB page and an
// munmap for every 257 x 257 tile (glibc serves blocks above 128 KiB by mmap): about a quarter
// of a tile's CPU time when measured (bench/terrain, perf). A ScratchDoubles reuses this
// thread's buffer for its slot instead, so generating a tile allocates only the tile it returns.
//
// Each user takes its own slot (ScratchSlot), so nested users never share memory. Requests above
// kScratchReuseMaxDoubles (8 MiB) get a private allocation, freed with the object, so a one-off
// huge block (a whole-map raster) does not pin its memory to the thread.

#include <cstddef>
#include <vector>

namespace lidar_hil::terrain {

enum class ScratchSlot : std::size_t { smooth = 0, rock = 1, fractal = 2, crater = 3 };
inline constexpr std::size_t kScratchSlots = 4;
inline constexpr std::size_t kScratchReuseMaxDoubles = std::size_t{1} << 20U;  // 8 MiB

class ScratchDoubles {
 public:
  // n doubles, all 0.0.
  ScratchDoubles(ScratchSlot slot, std::size_t n) {
    if (n <= kScratchReuseMaxDoubles) {
      thread_local std::vector<double> buffers[kScratchSlots];
      std::vector<double>& b = buffers[static_cast<std::size_t>(slot)];
      b.assign(n, 0.0);  // keeps the capacity: no allocation once the thread has seen a tile
      data_ = b.data();
    } else {
      own_.assign(n, 0.0);
      data_ = own_.data();
    }
    size_ = n;
  }
  ScratchDoubles(const ScratchDoubles&) = delete;
  ScratchDoubles& operator=(const ScratchDoubles&) = delete;

  [[nodiscard]] double* data() { return data_; }
  [[nodiscard]] std::size_t size() const { return size_; }
  [[nodiscard]] double& operator[](std::size_t k) { return data_[k]; }

 private:
  std::vector<double> own_;
  double* data_ = nullptr;
  std::size_t size_ = 0;
};

}  // namespace lidar_hil::terrain
