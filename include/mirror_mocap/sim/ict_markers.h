// Markers on the ICT face (sim/ict_face.h) and the distance of a driven mesh from the face's truth:
// for tests and evaluations of the face deformer without a rendered clip.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <vector>

#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/types.h"
#include "mirror_mocap/sim/ict_face.h"
#include "mirror_mocap/sim/marker_placement.h"

namespace mirror_mocap {
namespace sim {

// A marker layout on an ICT face: `count` facial markers spread over the skin (the simulator's
// placement, sim/marker_placement.h), then its head markers, each with its surface point on the
// mesh; ids 0..count-1 are the facial markers.
struct IctMarkers {
  core::MarkerLayout layout;
  std::vector<SurfacePoint> points;  // per layout marker
};
IctMarkers placeIctMarkers(const IctFace& ict, int count, std::uint32_t seed);
// The markers' head-frame positions on the face moved by these expression weights (all TRACKED).
core::MarkerFrame ictMarkerFrame(const IctFace& ict, const IctMarkers& markers, const std::vector<double>& weights);

// The skin between the markers: vertices of the face area's skin triangles no farther from the
// nearest facial marker than the markers' median nearest-neighbour spacing (where a mesh driven by
// the markers is judged; the rim beyond the outermost markers is extrapolated).
std::vector<int> skinBetweenMarkers(const IctFace& ict, const core::MarkerLayout& layout);

// Distances between a mesh and the truth over the given vertices.
struct MeshError {
  double rms = 0.0, p99 = 0.0, max = 0.0;  // m
  long count = 0;
};
// Accumulates per-vertex distances (over frames), then summarises.
class MeshErrorAccumulator {
 public:
  void add(const Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>& mesh, const std::vector<Eigen::Vector3d>& truth,
           const std::vector<int>& vertices);
  MeshError summary() const;

 private:
  std::vector<float> distances_;
};

}  // namespace sim
}  // namespace mirror_mocap
