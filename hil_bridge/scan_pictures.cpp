#include "hil_bridge/scan_pictures.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "emulator/terrain/node_block.hpp"
#include "emulator/terrain/terrain_render.hpp"

namespace lidar_hil::bridge {
namespace {

constexpr imaging::Rgb kSampleColour{40, 200, 255};
constexpr int kGap = 6;

}  // namespace

void ScanPictures::on_scan(std::uint32_t scan_id, const hazard::HazardDetector& detector,
                           const hazard::HazardResult& result, const Eigen::Vector3d& site_before_m,
                           const Eigen::Vector3d& /*site_after_m*/, bool /*retargeted*/) {
  if (detector.elevation().size() < 1) return;  // nothing was mapped
  hazard_eval::RenderedMaps maps = hazard_eval::render_maps(
      detector, result, hazard::SiteXY{site_before_m.x(), site_before_m.y()}, scale_);
  const std::lock_guard lock(mutex_);
  maps_.insert_or_assign(scan_id, std::move(maps));
}

imaging::Image terrain_with_scan(const Simulator& sim, const lidar::Scan& scan, int height_px) {
  double x0 = std::numeric_limits<double>::infinity();
  double y0 = x0;
  double x1 = -x0;
  double y1 = -x0;
  for (const lidar::PulseTruth& t : scan.truth) {
    if (!t.boresight_hit) continue;
    x0 = std::min(x0, t.boresight_point_m.x());
    x1 = std::max(x1, t.boresight_point_m.x());
    y0 = std::min(y0, t.boresight_point_m.y());
    y1 = std::max(y1, t.boresight_point_m.y());
  }
  if (!(x1 > x0 && y1 > y0)) {
    return imaging::Image(height_px, height_px);  // nothing hit: a blank tile
  }
  const double margin = 0.1 * std::max(x1 - x0, y1 - y0);
  x0 -= margin;
  y0 -= margin;
  x1 += margin;
  y1 += margin;
  const double cell = sim.terrain().cell_m();
  const long i0 = static_cast<long>(std::floor(x0 / cell));
  const long j0 = static_cast<long>(std::floor(y0 / cell));
  const int columns = static_cast<int>(std::ceil((x1 - x0) / cell)) + 1;
  const int rows = static_cast<int>(std::ceil((y1 - y0) / cell)) + 1;
  const int stride = std::max(1, rows / height_px);
  const terrain::NodeBlock block = terrain::gather_nodes(sim.terrain(), i0, j0, columns, rows);
  imaging::Image img = terrain::hillshade(block, stride, terrain::HillshadeOptions{});
  const double px_m = cell * stride;
  for (const lidar::PulseTruth& t : scan.truth) {
    if (!t.boresight_hit) continue;
    const int x = static_cast<int>(std::lround((t.boresight_point_m.x() - block.x_m(0)) / px_m));
    const int y = img.height() - 1 -
                  static_cast<int>(std::lround((t.boresight_point_m.y() - block.y_m(0)) / px_m));
    img.plot(x, y, kSampleColour);
  }
  return img;
}

std::map<std::uint32_t, imaging::Image> ScanPictures::compose(
    const Simulator& sim, const std::vector<ScanRecord>& scans) const {
  std::map<std::uint32_t, imaging::Image> out;
  const std::lock_guard lock(mutex_);
  for (const ScanRecord& rec : scans) {
    if (rec.scan.truth.empty()) continue;  // scans were not kept
    const auto it = maps_.find(rec.scan_id);
    const int h = it != maps_.end() ? it->second.elevation.height() : 300;
    const imaging::Image terrain = terrain_with_scan(sim, rec.scan, h);
    std::vector<const imaging::Image*> row{&terrain};
    if (it != maps_.end()) {
      const hazard_eval::RenderedMaps& m = it->second;
      for (const imaging::Image* p :
           {&m.elevation, &m.smooth, &m.incidence, &m.roughness, &m.safe}) {
        row.push_back(p);
      }
    }
    int width = 0;
    int height = 0;
    for (const imaging::Image* p : row) {
      width += p->width() + kGap;
      height = std::max(height, p->height());
    }
    imaging::Image panel(width - kGap, height);
    int x = 0;
    for (const imaging::Image* p : row) {
      imaging::paste(panel, *p, x, 0);
      x += p->width() + kGap;
    }
    out.emplace(rec.scan_id, std::move(panel));
  }
  return out;
}

}  // namespace lidar_hil::bridge
