#pragma once
// Writing a scan for people and tools: a point cloud as PLY (binary little endian, read by
// CloudCompare, MeshLab, Open3D) and a range image as PNG.
//
// Points are reconstructed the way a user of the lidar's output would (docs/conventions.md,
// "Mirror kinematics"): p = p_S + rho q_LS d_S(theta, phi) with the reported (quantised) angles and
// the sensor pose at the pulse time, in landing-frame metres. Samples without a return are left
// out of the cloud. Vertex properties: float x, y, z [m]; float range [m]; float intensity
// (received energy in fJ); float theta, phi [rad]; double time [s]; ushort column, row; ushort
// flags (SampleFlags).

#include <string>
#include <vector>

#include "emulator/lidar/scanning_lidar.hpp"
#include "imaging/image.hpp"

namespace lidar_hil::lidar {

// The measured point of each sample (NaN for samples without a return).
[[nodiscard]] std::vector<Eigen::Vector3d> sample_points(const Scan& scan);

// Writes the cloud; returns the number of points. Throws std::runtime_error naming the path when
// the file cannot be written.
std::size_t write_ply(const std::string& path, const Scan& scan);

// The range image: column i, scan line j at pixel (i, rows - 1 - j) (first line at the bottom);
// a spiral's samples are binned by beam angle (theta across, phi up) over the field of view, the
// empty bins between its arms inside the scanned disc taking the nearest sample's range within
// two bins (a bin where a sample had no return stays black),
// range through the viridis map over [lo, hi] (the valid ranges' 1st..99th percentile when
// lo >= hi), no return in black. Each sample becomes an upscale x upscale block.
[[nodiscard]] imaging::Image range_image(const Scan& scan, int upscale = 1, double lo_m = 0.0,
                                         double hi_m = 0.0);

// The range image with its trend taken out, laid out as range_image: each range minus a
// quadratic in (column, line) fitted to the valid samples (least squares, then twice again
// without the samples more than 3 robust sigmas off it, so that rocks do not bend the ground's
// trend). An oblique view's range runs across the scan by tens of metres, which range_image's
// colours spend on the slope of the view; the residual shows the rocks, craters and relief
// instead. Through the viridis map over [-r, r], r the 99th percentile of |residual| (at least
// 1 mm): nearer than the trend dark, farther bright, no return black. Where the samples do not
// determine a quadratic (two lines or columns) the trend is a plane, and on one line their mean.
[[nodiscard]] imaging::Image relief_image(const Scan& scan, int upscale = 1);

}  // namespace lidar_hil::lidar
