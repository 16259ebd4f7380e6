// A face mesh that follows the markers (paper Sec. 6: the animation system moves a face model by
// RBF interpolation of the captured markers' displacements).
//
// Set-up (once): the mesh (the subject's scan, or a generic face such as the ICT face) is
// registered to the marker layout (core/mesh_registration.h: similarity by iterated closest
// points, then an RBF warp through the markers) and every layout marker on it becomes an RBF
// centre (core/rbf.h, phi(r) = r with an affine term). The interpolant's weights from the centres
// to every vertex are precomputed, so that a frame is one product
//   vertices = neutral + W D,   W: vertices x centres (float),  D: centres x 3
// of the centres' head-frame displacements from the layout, W's rows scaled by a smooth falloff
// to zero beyond the markers' reach (the skin no marker reaches stays still). With the compactly
// supported kernel (the default) the product runs as C = S D ((centres + 4) x 3, S the kernel's
// inverse) and then a sparse product with the kernel rows of the vertices (each vertex sees only
// the centres within the support), plus the affine part (both scaled by the falloff).
//
// Distances: Euclidean, or geodesic on the mesh (shortest paths along its edges from each
// centre's surface point), which follow the mesh's cuts: the mouth and eye openings lie between
// the lips and between the lids, so that a lower-lip marker does not drag the upper lip and the
// lids do not fuse. Vertices no path reaches (another connected part) use Euclidean distances.
//
// Per frame a marker that is LOST or not finite holds its last displacement (zero before its
// first); head markers are pinned at zero displacement.
#pragma once

#include <Eigen/Core>
#include <Eigen/SparseCore>

#include <array>
#include <cstdint>
#include <string>
#include <unordered_map>
#include <vector>

#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/types.h"

namespace mirror_mocap {
namespace core {

enum class RbfDistance { Euclidean, Geodesic };
// "euclidean" / "geodesic"; throws std::invalid_argument otherwise.
RbfDistance rbfDistanceFromName(const std::string& name);
const char* rbfDistanceName(RbfDistance d);

using MeshVertices = Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>;  // one row a vertex

struct FaceDeformerOptions {
  RbfDistance distance = RbfDistance::Geodesic;
  // true: similarity + warp onto the layout. false: the mesh is already in the layout's frame and
  // shape (a retargeting target): markers are only attached to it.
  bool register_mesh = true;
  int registration_iterations = 30;
  double max_attach_distance = 0.015;   // m: farther markers do not drive the mesh
  double max_registration_rms = 0.005;  // m: markers to the rigidly registered mesh, else an error
  double regularisation = 1e-6;         // added to the kernel matrix's diagonal
  // The kernel's support (core/rbf.h, Wendland's) in median nearest-neighbour spacings of the
  // centres: each marker moves the skin around it and none pulls skin beyond its neighbours' reach;
  // 0: the biharmonic kernel phi(r) = r (global support).
  double support_spacings = 4.0;
  // Skin beyond the markers' reach stays still: a vertex's displacement is scaled by a falloff of
  // its distance d to the nearest centre (the kernel's distance), 1 for d <= r and Wendland's
  // (1 - q)^4 (4 q + 1), q = (d - r) / r, down to 0 at d = 2 r, with r this many median
  // nearest-neighbour spacings of the centres. Without it the interpolant's affine term (and the
  // biharmonic kernel's growth) carries the markers' motion linearly on to the mesh's far edges
  // (the top of the forehead, the neck). 0: no falloff.
  double falloff_spacings = 1.5;
};

// Checks a face mesh: triangles present, indices in range, finite vertices, every edge on at most
// two triangles (manifold), and a size of a face in metres (bounding-box diagonal 0.05..1 m).
// Throws std::invalid_argument naming `what` and the problem (for other units: the likely unit).
void validateFaceMesh(const std::vector<Eigen::Vector3d>& vertices, const std::vector<std::array<int, 3>>& triangles,
                      const std::string& what);

// Shortest-path distances along the mesh's edges from points on its surface (triangle +
// barycentric, as core::MeshPoint) to every vertex: points x vertices, infinity where no path
// reaches.
Eigen::MatrixXd surfaceDistances(const std::vector<Eigen::Vector3d>& vertices, const std::vector<std::array<int, 3>>& triangles,
                                 const std::vector<int>& point_triangles, const std::vector<Eigen::Vector3d>& points);

class FaceDeformer {
 public:
  // Throws std::invalid_argument: a bad mesh (validateFaceMesh), a mesh in other units than the
  // layout, a registration residual above max_registration_rms (the residual is in the message),
  // fewer than 4 markers on the mesh, bad options.
  FaceDeformer(const std::vector<Eigen::Vector3d>& vertices, const std::vector<std::array<int, 3>>& triangles,
               const MarkerLayout& layout, const FaceDeformerOptions& options = FaceDeformerOptions());

  int numVertices() const { return static_cast<int>(neutral_.rows()); }
  int numCentres() const { return static_cast<int>(centre_marker_.size()); }
  const std::vector<std::array<int, 3>>& triangles() const { return triangles_; }
  // The registered (and warped) mesh at rest, layout frame.
  const MeshVertices& neutral() const { return neutral_; }
  // Per centre: its layout marker index; and the centres' rest positions (on the mesh).
  const std::vector<int>& centreMarkers() const { return centre_marker_; }
  const std::vector<Eigen::Vector3d>& centrePositions() const { return centre_position_; }
  // W X: the interpolant at every vertex of values X at the centres (centres x 3); deform() is
  // neutral + W D.
  void interpolate(const MeshVertices& centre_values, MeshVertices* vertex_values) const;
  double support() const { return support_; }               // m, 0: biharmonic
  double falloffRadius() const { return falloff_radius_; }  // m: r of FaceDeformerOptions::falloff_spacings
  // Per vertex: the factor of its displacement (1 within the markers' reach, 0 beyond).
  const Eigen::VectorXf& falloff() const { return falloff_; }
  const FaceDeformerOptions& options() const { return opt_; }

  double registrationScale() const { return scale_; }
  double registrationRms() const { return registration_rms_; }  // m
  const MarkerLayout& layout() const { return layout_; }

  // The centres' displacements in a frame (head frame, matched to the layout by id; LOST or
  // missing markers hold their last value, head markers zero).
  void centreDisplacements(const MarkerFrame& markers, MeshVertices* displacements);
  // neutral + W D.
  void deform(const MeshVertices& centre_displacements, MeshVertices* vertices) const;
  void deform(const MarkerFrame& markers, MeshVertices* vertices);
  void reset();  // forget the held displacements

 private:
  FaceDeformerOptions opt_;
  MarkerLayout layout_;
  std::vector<std::array<int, 3>> triangles_;
  MeshVertices neutral_;
  std::vector<int> centre_marker_;
  std::vector<Eigen::Vector3d> centre_position_;
  std::vector<int> centre_of_marker_;  // per layout marker: centre or -1
  std::unordered_map<std::uint32_t, int> index_of_id_;
  double support_ = 0.0, falloff_radius_ = 0.0;
  Eigen::VectorXf falloff_;
  Eigen::MatrixXf weights_;                                  // biharmonic: vertices x centres
  Eigen::MatrixXf coefficient_map_;                          // compact: (centres + 4) x centres
  Eigen::SparseMatrix<float, Eigen::RowMajor> kernel_rows_;  // compact: vertices x centres
  Eigen::Matrix<float, Eigen::Dynamic, 4> affine_rows_;      // compact: [1 x y z] per vertex
  mutable MeshVertices coefficients_;
  MeshVertices held_;
  double scale_ = 1.0, registration_rms_ = 0.0;
};

}  // namespace core
}  // namespace mirror_mocap
