// Simulated frames shared by the benchmark programs: the default rig (config/rig.yaml) scaled to
// another image size, and extraction parameters scaled with it.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>

#include "mirror_mocap/core/extraction.h"
#include "mirror_mocap/core/rig.h"

namespace mirror_mocap {
namespace bench {

// The same scene seen with more pixels: K's focal lengths and principal point and the view
// regions scaled from the rig's size to width x height (pixel centres stay integers).
inline core::RigConfig scaledRig(const core::RigConfig& rig, int width, int height) {
  core::RigConfig out = rig;
  const double sx = static_cast<double>(width) / rig.camera.width(), sy = static_cast<double>(height) / rig.camera.height();
  std::array<double, 9> K = rig.camera.K();
  K[0] *= sx;
  K[1] *= sx;
  K[2] = (K[2] + 0.5) * sx - 0.5;
  K[4] *= sy;
  K[5] = (K[5] + 0.5) * sy - 0.5;
  out.camera = core::CameraModel(width, height, K, rig.camera.D());
  for (auto& r : out.view_regions) {
    r.x_min *= sx;
    r.x_max *= sx;
    r.y_min *= sy;
    r.y_max *= sy;
  }
  return out;
}

// Marker diameters in pixels grow with the image width and the markers' size (diameter_scale:
// relative to the default 3.5 mm): the merge and split distances with them, the minimum area with
// their square.
inline core::ExtractionParams extractionParamsFor(int width, double diameter_scale = 1.0) {
  core::ExtractionParams p;
  const double scale = width / 720.0 * diameter_scale;
  p.merge_distance *= scale;
  p.split_distance *= scale;
  p.min_area = std::max(1, static_cast<int>(std::lround(p.min_area * scale * scale)));
  return p;
}

}  // namespace bench
}  // namespace mirror_mocap
