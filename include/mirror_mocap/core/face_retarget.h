// Retargeting captured motion onto another person's face (paper Fig. 17).
//
// Correspondences between the source (the capture's head frame: the layout's face) and the
// target mesh's frame give an RBF warp x -> x + g(x) (core/rbf.h, Euclidean, affine term) that
// takes the source neutral onto the target. Each layout marker's neutral position is carried onto
// the target; its displacement d in a frame carries over rotated into the target's local frame
// and scaled by the local size ratio, d' = s R d, where J = R S is the polar decomposition of the
// warp's Jacobian at the marker and s = det(J)^(1/3). The carried markers then drive the target
// mesh through a FaceDeformer (the target is not moved or warped: its markers are attached to it).
#pragma once

#include <Eigen/Core>

#include <array>
#include <memory>
#include <string>
#include <vector>

#include "mirror_mocap/core/face_deformer.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/types.h"

namespace mirror_mocap {
namespace core {

// Point pairs: source (head frame, metres) and target (the target mesh's frame, metres).
struct PointPairs {
  std::vector<Eigen::Vector3d> source, target;
};

// Reads a YAML file
//   pairs:
//     - {source: [x, y, z], target: [x, y, z]}            # metres
//     - {source_vertex: 1225, target_vertex: 310}          # or vertices of the two meshes
// Vertex entries need the meshes (source_vertices: the source mesh registered to the layout, head
// frame; target_vertices: the target mesh); empty: vertex entries are an error. Throws
// std::runtime_error naming the file, the entry and the key.
PointPairs loadPointPairs(const std::string& path, const std::vector<Eigen::Vector3d>& source_vertices = {},
                          const std::vector<Eigen::Vector3d>& target_vertices = {});
// Pairs of the same vertices of two meshes (the ICT face's 68 landmarks on two ICT identities).
PointPairs vertexPairs(const std::vector<int>& vertices, const std::vector<Eigen::Vector3d>& source_vertices,
                       const std::vector<Eigen::Vector3d>& target_vertices);

struct FaceRetargetOptions {
  int min_correspondences = 8;
  // The pairs' residual after the best similarity (the part the warp must bend), RMS relative to
  // their spread about the centroid: above this, the pairs do not describe two faces alike.
  double max_relative_residual = 0.25;
  double regularisation = 1e-6;  // m, of the source -> target warp
  FaceDeformerOptions target;    // register_mesh is set to false
};

class FaceRetargeter {
 public:
  // Throws std::invalid_argument: too few or degenerate pairs, a residual above the bound (given
  // in the message), a bad target mesh (validateFaceMesh), too few markers on the target.
  FaceRetargeter(const MarkerLayout& source_layout, const std::vector<Eigen::Vector3d>& target_vertices,
                 const std::vector<std::array<int, 3>>& target_triangles, const PointPairs& pairs,
                 const FaceRetargetOptions& options = FaceRetargetOptions());

  // The source frame's markers carried onto the target (its layout: target().layout()).
  MarkerFrame carry(const MarkerFrame& source_markers) const;
  void deform(const MarkerFrame& source_markers, MeshVertices* target_vertices);

  FaceDeformer& target() { return *target_; }
  const FaceDeformer& target() const { return *target_; }
  double pairResidualRms() const { return residual_rms_; }  // m, after the similarity
  double similarityScale() const { return similarity_scale_; }
  // Per layout marker: the local scale s and rotation R of its displacement.
  const std::vector<double>& markerScales() const { return scale_; }
  const std::vector<Eigen::Matrix3d>& markerRotations() const { return rotation_; }

 private:
  MarkerLayout source_layout_;
  std::unique_ptr<FaceDeformer> target_;
  std::vector<double> scale_;
  std::vector<Eigen::Matrix3d> rotation_;
  double residual_rms_ = 0.0, similarity_scale_ = 1.0;
};

}  // namespace core
}  // namespace mirror_mocap
