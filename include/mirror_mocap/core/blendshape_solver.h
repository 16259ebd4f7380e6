// Blendshape weights from tracked markers: a linear face model (neutral mesh + per-shape vertex
// offsets, e.g. the ICT face with its 53 ARKit-named shapes) registered once to a marker layout,
// then per frame a bounded least-squares fit of the shape weights to the markers' head-frame
// displacements.
//
// Registration (once, at construction):
//   1. rigid + scale: iterated closest points, each step an Umeyama similarity fit of the model's
//      closest surface points to the layout markers (mesh -> layout: p' = s R p + t), then (when
//      the basis has identity modes) a least-squares fit of the identity weights on the same
//      correspondences;
//   2. every layout marker is attached to its closest point on the registered mesh (triangle +
//      barycentric weights); a biharmonic RBF warp (phi(r) = r, affine term) carries each closest
//      point onto its marker, so that the warped neutral passes through every marker;
//   3. each shape's offset at a marker is the barycentric mix of its vertex offsets, carried into
//      the layout by s R (so a model in cm fits a layout in m: the scale says so, see units_note).
// Markers farther than max_attach_distance from the registered mesh are not attached (the model
// does not cover them). Head markers take part in the registration but not in the weight fit.
//
// Per frame: d_i = p_i - n_i (head-frame position minus layout neutral) for every attached facial
// marker with a finite position that is not LOST; ESTIMATED markers count estimated_weight. The
// weights minimise
//   sum_i c_i |B_i w - d_i|^2 + lambda_t |w - w_prev|^2 + lambda_s sum_k w_k + lambda_r |w|^2,
//   0 <= w_k <= 1,
// each lambda per shape k: (temporal_weight, sparsity, ridge) times (B^T B)_kk with every marker
// (so each shifts every weight alike: sparsity = the weight an isolated shape loses), by projected
// coordinate descent on the normal equations (the full matrix is precomputed; a
// frame's missing markers are rank-3 downdates).
//
// Shapes the layout cannot see: a shape whose largest offset at the markers is below
// min_visible_offset, or whose part not explained by the other shapes (1 / sqrt((B^T B)^-1_kk),
// metres at full weight over all markers) is below min_distinct_offset, is fixed at 0 and named
// in unobservable().
//
// Left/right: the model's "Left" shapes act on the subject's left; in the head frame
// (sim/face_model.h) that is +x (the image's right). The solver does not depend on it: it only
// needs the model and the layout in frames that agree up to a similarity.
#pragma once

#include <Eigen/Core>

#include <array>
#include <string>
#include <vector>

#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/types.h"

namespace mirror_mocap {
namespace core {

// A linear face model: vertices = neutral + sum_k w_k offsets[k]. Any units and frame that agree
// with the layout's up to a similarity (registration finds it).
struct BlendshapeBasis {
  std::vector<Eigen::Vector3d> neutral;
  std::vector<std::array<int, 3>> triangles;
  std::vector<std::string> names;
  std::vector<std::vector<Eigen::Vector3d>> offsets;  // [shape][vertex]
  // Optional shape modes of the neutral (another person: neutral + sum a_k mode_k, a_k ~ N(0, 1)),
  // fitted along with the registration so that the model takes the layout's face shape.
  std::vector<std::vector<Eigen::Vector3d>> identity_modes;
};

struct BlendshapeSolverOptions {
  int registration_iterations = 30;
  double max_attach_distance = 0.015;  // m (layout units): farther markers are not on the model
  double estimated_weight = 0.25;      // weight of ESTIMATED markers (TRACKED: 1, LOST: 0)
  double temporal_weight = 0.02;       // towards the last frame's weights (x (B^T B)_kk)
  double sparsity = 0.002;             // L1 in the box (x (B^T B)_kk)
  double ridge = 1e-6;                 // keeps the normal matrix positive definite (x (B^T B)_kk)
  double min_visible_offset = 0.0005;  // m: a shape moving no marker this far is not seen
  double min_distinct_offset = 0.001;  // m: a shape this close to a mix of the others is not seen
  int max_sweeps = 400;                // coordinate descent sweeps per frame
  double tolerance = 1e-7;             // stop when no weight changes more than this in a sweep
};

struct BlendshapeFit {
  double stamp = 0.0;
  std::uint32_t frame = 0;
  std::vector<double> weights;  // per shape (BlendshapeSolver::names()), 0..1
  int num_markers = 0;          // facial markers used this frame
  double residual_rms = 0.0;    // m: RMS of |B_i w - d_i| over the used markers; NaN when none
  int sweeps = 0;
  bool ok = false;  // false: no usable markers (weights held at the last frame's)
};

class BlendshapeSolver {
 public:
  // Throws std::invalid_argument for an empty or inconsistent basis, bad options, or a layout with
  // fewer than 4 markers on the model.
  BlendshapeSolver(const BlendshapeBasis& basis, const MarkerLayout& layout,
                   const BlendshapeSolverOptions& options = BlendshapeSolverOptions());

  // markers: head frame (the pipeline's MarkerFrame), matched to the layout by id.
  const BlendshapeFit& solve(const MarkerFrame& markers);
  // The weights fitted to head-frame displacements given per layout marker (NaN: missing), all
  // counted as TRACKED; for tests and offline use.
  const BlendshapeFit& solveDisplacements(const std::vector<Eigen::Vector3d>& displacements);
  void reset();  // forget the last frame's weights

  const std::vector<std::string>& names() const { return names_; }
  // Names of the shapes the layout cannot see (fixed at 0).
  const std::vector<std::string>& unobservable() const { return unobservable_names_; }
  bool observable(int shape) const { return observable_[shape]; }
  // Per shape: the length (layout units, all markers at full weight) of its offsets' part that no
  // mix of the other observable shapes explains; a weight error of e moves the markers at least
  // e times this. (Unobservable shapes: the value when they were dropped.)
  const std::vector<double>& distinctOffsets() const { return distinct_; }
  // Registration figures.
  double registrationScale() const { return scale_; }           // layout units per model unit
  double registrationRms() const { return registration_rms_; }  // m, markers to the registered mesh
  int numAttached() const { return num_attached_; }
  // Non-empty when the model's units are not the layout's (scale near 100 or 0.01, ...).
  const std::string& unitsNote() const { return units_note_; }
  // The registered and warped neutral (layout frame), every layout marker on it.
  const std::vector<Eigen::Vector3d>& warpedNeutral() const { return warped_neutral_; }
  // Offsets of a shape at each layout marker (layout frame, per unit weight; zero if unattached).
  Eigen::Vector3d markerOffset(int marker, int shape) const;
  // The model's predicted head-frame position of every layout marker for given weights.
  std::vector<Eigen::Vector3d> predictMarkers(const std::vector<double>& weights) const;

 private:
  const BlendshapeFit& solveRows(const std::vector<int>& rows, const std::vector<double>& row_weight,
                                 const std::vector<Eigen::Vector3d>& displacements);

  BlendshapeSolverOptions opt_;
  MarkerLayout layout_;
  std::vector<std::string> names_;
  int num_shapes_ = 0;
  std::vector<int> facial_;                         // layout indices of attached facial markers
  std::vector<int> row_of_marker_;                  // per layout marker: index into facial_, or -1
  Eigen::MatrixXd B_;                               // (3 * facial) x shapes, per attached facial marker
  Eigen::MatrixXd offsets_all_;                     // (3 * layout markers) x shapes (zero rows: unattached)
  Eigen::MatrixXd normal_full_;                     // B^T B with every facial marker at weight 1
  Eigen::VectorXd lambda_t_, lambda_s_, lambda_r_;  // per shape
  std::vector<bool> observable_;
  std::vector<double> distinct_;
  std::vector<std::string> unobservable_names_;
  double scale_ = 1.0;
  double registration_rms_ = 0.0;
  int num_attached_ = 0;
  std::string units_note_;
  std::vector<Eigen::Vector3d> warped_neutral_;
  std::vector<std::uint32_t> ids_;
  Eigen::VectorXd last_;
  bool has_last_ = false;
  BlendshapeFit fit_;
  // Scratch.
  Eigen::MatrixXd A_;
  Eigen::VectorXd b_;
  std::vector<int> id_lookup_rows_;
  std::vector<double> id_lookup_weight_;
  std::vector<Eigen::Vector3d> id_lookup_disp_;
};

// Closest point on a triangle mesh: triangle index, barycentric weights, the point.
struct MeshPoint {
  int triangle = -1;
  Eigen::Vector3d barycentric = Eigen::Vector3d(1.0, 0.0, 0.0);
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  double distance = 0.0;
};
Eigen::Vector3d closestPointOnTriangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                       const Eigen::Vector3d& c, Eigen::Vector3d* barycentric);

}  // namespace core
}  // namespace mirror_mocap
