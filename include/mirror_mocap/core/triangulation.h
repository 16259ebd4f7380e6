// Potential 3D candidates from the blobs of one frame (paper §4.2): every frontal blob is paired
// with each same-colour mirror blob inside its mirrored epipolar band, and the frontal ray is
// triangulated with the mirror ray reflected off the mirror plane. A frontal blob with consistent
// partners in both mirrors also yields a 3-ray candidate.
//
// Geometry, in ideal (undistorted) pixel coordinates u = K·(x, y, 1) where mirrored epipolar lines
// are straight:
//  - the frontal ray X(s) = s·(x, y, 1) (s = depth), clipped to the face box and to the part whose
//    mirror image is seen through the finite mirror, is the paper's segment p'a–p'b (bandSegment);
//  - its mirror image X'(s) = M·X(s) lies on a line through the epipole (the image of the virtual
//    camera centre -2d·n);
//  - a mirror blob is in the band when its distance from that line, measured in the distorted
//    image, is at most k pixels (the ideal-pixel distance is converted with the local Jacobian of
//    the lens distortion at the blob). The segment's ends are not needed per blob: a blob seen in
//    the mirror was reflected inside the mirror's extent, and each pair's point must lie in front
//    of both cameras and the mirror and inside the face box.
// Mirror blobs are grouped per colour and per bin of their direction from the epipole (a counting
// sort), so that a band query reads one or two bins instead of scanning every blob.
//
// Depth gate: with many markers, each band holds many same-colour mirror blobs along the whole face
// box, and the false pairs grow with the square of the markers. Where the previous frame's facial
// markers (setDepthPrior) project near a frontal blob, only pairs within depth_gate_margin of their
// depths are kept: the face is a continuous surface that moves little in one frame. Frontal blobs
// without a prior marker nearby, and every blob while there is no recent prior, keep the whole box.
// Mirror blobs in each cell are sorted along the line, so a gated query reads only its part of it.
// Prior points may carry a velocity (the head's rigid motion over the last frame): they are moved
// to the frame's stamp before the gate is built, so the margin need not cover the head's own motion.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <limits>
#include <vector>

#include "mirror_mocap/core/camera_model.h"
#include "mirror_mocap/core/mirror.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/types.h"

namespace mirror_mocap {
namespace core {

struct TriangulationOptions {
  double band_px = 1.5;            // half-width k of the mirrored epipolar band, distorted-image pixels
  bool three_view = true;          // add 3-ray candidates for frontal blobs matched in both mirrors
  double three_view_max_px = 0.0;  // 3-ray consistency: max reprojection residual per view; <= 0: band_px
  double face_box_margin = 0.0;    // metres added on every side of the face box (search and filter)
  // Depth gate (see above): depth allowed beyond the depths of the prior's markers near a frontal
  // blob, depth_gate_margin + depth_gate_face_speed * (time since the prior). The margin covers the
  // prior's own error (an estimated marker, a wrong track), the speed the face's own motion: the
  // head's is predicted. The speed is set a little above the fastest facial motion relative to the
  // head in real facial motion capture (AnimFace, 60 Hz). At 30 fps the defaults allow 10 mm.
  // depth_gate_margin 0: off.
  double depth_gate_margin = 0.005;
  double depth_gate_face_speed = 0.15;  // m/s
  double depth_gate_cell_px = 12.0;     // gate grid cell, ideal px; a blob reads its cell and the 8 around it
  double depth_gate_max_age = 0.2;      // seconds: an older prior is not used
};

// Throws std::invalid_argument naming the option (band_px not positive and finite, etc.).
void validateTriangulationOptions(const TriangulationOptions& options);

// One ray of a triangulation: origin and unit direction.
struct Ray {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();
};

// The camera ray of a normalised image point p seen in `mirror`, reflected off the mirror: it starts
// at the virtual camera centre and passes through the marker.
Ray mirrorRay(const MirrorPlane& mirror, const Eigen::Vector2d& normalised);
Ray frontalRay(const Eigen::Vector2d& normalised);

// Weighted least-squares point of 2 or more rays minimising the sum of squared angular errors
// (distance from each ray divided by the range along it). Returns false when the rays are
// (nearly) parallel. rms_distance: RMS distance of the point from the rays, metres;
// max_angle: the largest angular residual, radians.
bool triangulateRays(const Ray* rays, int count, Eigen::Vector3d* point, double* rms_distance, double* max_angle = nullptr);

// Counters of the last triangulate() call (for tests, benchmarks and diagnostics).
struct TriangulationStats {
  int frontal_blobs = 0;
  int mirror_blobs[2] = {0, 0};        // left, right
  int band_tests = 0;                  // mirror blobs tested exactly against a band
  int in_band_pairs = 0;               // pairs inside the band (before the face-box filter)
  int outside_face_box = 0;            // pairs dropped by the face box
  int two_view = 0;                    // 2-ray candidates output
  int three_view = 0;                  // 3-ray candidates output
  int unbucketed_blobs = 0;            // mirror blobs outside the epipole's half-plane (tested linearly)
  bool depth_gate = false;             // a depth prior was used this frame
  double depth_gate_half_width = 0.0;  // its depth allowance beyond the prior's depths, metres
  int gated_frontal_blobs = 0;         // frontal blobs with a depth interval from the prior
  int outside_depth_gate = 0;          // pairs dropped by the depth gate
  int unused_rays = 0;                 // blobs no candidate uses, output as rays
  // The share of frontal blobs the depth gate bounded (0 without frontal blobs).
  double depthBoundedFraction() const {
    return frontal_blobs > 0 ? static_cast<double>(gated_frontal_blobs) / frontal_blobs : 0.0;
  }
};

// The depth gate's prior from one frame of markers: every marker with a position (tracked or
// estimated, so that a marker whose frontal blob merged with a nearer one's keeps its depth),
// mapped to the camera frame by camera_from_markers; the facial markers first. Returns how many
// are facial: they bound the gate (setDepthPrior's `bounding`). The head markers after them only
// widen it where facial markers bound it: the head pose needs their pairs, but a head marker may
// sit off the skin (a headband), and alone (a layout of head markers only, before automatic
// initialisation) says nothing of the face beside it. Replaces *points.
std::size_t depthPriorPoints(const MarkerFrame& markers, const Eigen::Isometry3d& camera_from_markers,
                             std::vector<Eigen::Vector3d>* points);
// The same points, and each one's velocity (m/s, camera frame) under the head's rigid motion from
// previous_camera_from_markers, `dt` seconds before, to camera_from_markers. The face's own motion
// is left out: differenced tracks are noisy, and a wrong track's velocity would move its point far.
// Replaces *points and *velocities (same length); dt not positive and finite: zero velocities.
std::size_t depthPriorPoints(const MarkerFrame& markers, const Eigen::Isometry3d& camera_from_markers,
                             const Eigen::Isometry3d& previous_camera_from_markers, double dt,
                             std::vector<Eigen::Vector3d>* points, std::vector<Eigen::Vector3d>* velocities);

class CandidateTriangulator {
 public:
  // Throws std::invalid_argument on invalid options.
  CandidateTriangulator(const RigConfig& rig, const TriangulationOptions& options = {});
  CandidateTriangulator(const CameraModel& camera, const MirrorPlane& left, const MirrorPlane& right, const Box3& face_box,
                        const TriangulationOptions& options = {});

  // Replaces `out.candidates` with this frame's candidates (out.stamp/frame copied from blobs),
  // and `out.rays` with the ray of each blob that no candidate uses (camera frame; a mirror blob's
  // reflected off its mirror). Blob indices in the candidates and rays refer to blobs.blobs.
  void triangulate(const BlobFrame& blobs, CandidateFrame& out);

  // The depth gate's prior: camera-frame positions (metres) of the markers of the frame at
  // `stamp` (tracked or estimated; core::Pipeline passes its own). It gates frames stamped after `stamp` by at most
  // depth_gate_max_age; a frame stamped at or before it (a loop, a reset) drops it. Non-finite
  // points and points behind the camera are skipped; no points: no gate.
  void setDepthPrior(const std::vector<Eigen::Vector3d>& points, double stamp);
  // With a velocity per point (m/s; empty: none): a frame at stamp + dt is gated by point + velocity·dt.
  // Non-finite velocities count as zero. Only the first `bounding` points bound the depths near
  // them; the others only widen the bounds the first ones set (see depthPriorPoints). Throws
  // std::invalid_argument when the sizes differ.
  void setDepthPrior(const std::vector<Eigen::Vector3d>& points, const std::vector<Eigen::Vector3d>& velocities, double stamp,
                     std::size_t bounding = std::numeric_limits<std::size_t>::max());
  void clearDepthPrior();
  bool hasDepthPrior() const { return prior_points_ > 0; }

  const TriangulationOptions& options() const { return options_; }
  const TriangulationStats& lastStats() const { return stats_; }
  const CameraModel& camera() const { return camera_; }
  const MirrorPlane& mirror(int side) const { return side == 0 ? left_ : right_; }
  const Box3& faceBox() const { return face_box_; }

  // The band segment of a frontal normalised point in mirror `side` (0 left, 1 right) in ideal
  // pixels; false when no part of the ray inside the face box is seen in the finite mirror.
  bool bandSegment(int side, const Eigen::Vector2d& frontal_normalised, Eigen::Vector2d* a, Eigen::Vector2d* b) const;
  // Distorted pixel -> normalised coordinates, and the Jacobian d(distorted pixel)/d(ideal pixel)
  // at that point (Newton with the analytic Jacobian of the plumb_bob model).
  Eigen::Vector2d undistort(const Eigen::Vector2d& pixel, Eigen::Matrix2d* jacobian = nullptr) const;

 private:
  struct MirrorGeometry {
    Eigen::Vector3d normal, virtual_centre;  // n, -2 d n
    double distance = 0.0;
    Eigen::Vector3d centre, axis_u, axis_v;
    double half_width = 0.0, half_height = 0.0;  // infinite for unbounded mirrors
    // Pencil coordinate t(u) of ideal pixel u: constant along every mirrored epipolar line.
    bool epipole_finite = true;
    Eigen::Vector2d epipole = Eigen::Vector2d::Zero();  // ideal px (finite) or pencil direction (infinite)
    Eigen::Vector2d axis = Eigen::Vector2d::UnitX();    // from the epipole towards the mirror view
    Eigen::Vector2d axis_perp = Eigen::Vector2d::UnitY();
  };
  // A mirror blob as the band test and the pair solve read it; the band test's fields first.
  struct MirrorBlob {
    Eigen::Vector2d ideal;              // ideal pixel
    Eigen::Matrix2d jacobian_inv_t;     // (d distorted / d ideal)^-T
    double key = 0.0;                   // pencil coordinate; -inf: none (tested against every band)
    double along = 0.0;                 // position along the mirror's axis, ideal px (cells sort by it)
    Eigen::Vector3d ray_direction;      // of the reflected ray (unit)
    double direction_dot_centre = 0.0;  // ray_direction · virtual camera centre
    std::int32_t index = -1;            // into BlobFrame::blobs
    std::uint8_t colour = 0;
  };
  struct Partner {
    std::int32_t mirror_blob = -1;  // index into mirror_blobs_[side]
    Eigen::Vector3d point;
  };

  void init();
  bool pencilKey(const MirrorGeometry& g, const Eigen::Vector2d& ideal, double* key) const;
  // The same for a direction from a finite epipole (any positive length).
  static bool pencilKeyOfDirection(const MirrorGeometry& g, const Eigen::Vector2d& direction, double* key);
  // Depth interval of the ray s·p (p.z = 1) inside the search box.
  bool boxInterval(const Eigen::Vector3d& p, double* s_min, double* s_max) const;
  // Clips [s_min, s_max] to the depths whose mirror image is seen through the finite mirror.
  bool clipRay(const MirrorGeometry& g, const Eigen::Vector3d& ray, double* s_min, double* s_max) const;
  bool bandSegment(int side, const Eigen::Vector2d& n, double s0, double s1, Eigen::Vector2d* a, Eigen::Vector2d* b) const;
  Eigen::Vector2d idealOf(const Eigen::Vector3d& point) const;
  // Undistorts, reflects and keys this frame's mirror blobs and groups them into cells, each cell
  // sorted by `along` when the frame is depth-gated (an ungated query reads whole cells).
  void prepareMirrorBlobs(const BlobFrame& frame, int colours, bool sort_along);
  // out.rays from the blobs that none of out.candidates uses.
  void collectUnusedRays(const BlobFrame& frame, CandidateFrame& out);
  // Calls visit(i) for each same-colour blob mirror_blobs_[side][i] within the band of the frontal
  // ray s·p (p.z = 1), in cell order; s_ref: a depth inside the face box. With finite depths
  // [depth_lo, depth_hi] (a depth gate) keyed blobs beyond that part of the line are skipped.
  template <typename Visit>
  void forEachInBand(int side, const Eigen::Vector3d& p, double s_ref, std::uint8_t colour, double depth_lo, double depth_hi,
                     Visit&& visit);
  // Position along the mirror's axis of ideal pixel u (monotone along every mirrored epipolar line).
  static double alongOf(const MirrorGeometry& g, const Eigen::Vector2d& u) {
    return (g.epipole_finite ? u - g.epipole : u).dot(g.axis);
  }

  CameraModel camera_;
  MirrorPlane left_, right_;
  Box3 face_box_;
  Box3 search_box_;
  TriangulationOptions options_;
  std::array<MirrorGeometry, 2> geometry_;
  // Undistortion on a pixel grid, bilinear: the exact normalised point minus K⁻¹·pixel, small
  // enough for float (182 kB for 720x480 stays in cache); a start for one Newton step, or the
  // answer itself where accurate enough.
  static constexpr int kGridStep = 4;
  int grid_cols_ = 0, grid_rows_ = 0;
  double grid_x_end_ = 0.0, grid_y_end_ = 0.0;  // grid coordinates insideGrid() accepts are below these
  std::vector<Eigen::Vector2f> grid_;
  Eigen::Vector2d linearNormalised(const Eigen::Vector2d& pixel) const;  // K⁻¹·pixel
  bool distorted_ = false;
  bool grid_only_ = false;  // the bilinear grid alone is within 1e-3 px of the exact inverse
  bool insideGrid(const Eigen::Vector2d& pixel) const;
  Eigen::Vector2d gridStart(const Eigen::Vector2d& pixel) const;
  // The per-blob undistortion: the grid alone where it is accurate enough, else undistort();
  // optionally (d distorted px / d ideal px)⁻ᵀ.
  Eigen::Vector2d undistortBlob(const Eigen::Vector2d& pixel, Eigen::Matrix2d* jacobian_inv_t) const;
  void distortionJacobian(const Eigen::Vector2d& normalised, double* j00, double* j01, double* j11) const;
  Eigen::Vector2d newtonUndistort(const Eigen::Vector2d& pixel, Eigen::Vector2d start, double tolerance,
                                  Eigen::Matrix2d* jacobian) const;
  double ideal_per_distorted_max_ = 1.0;  // bound on ideal px per distorted px over the image
  double focal_ = 1.0;                    // mean focal length, px (angular residual -> px)
  // K2 = [fx s; 0 fy] and its inverse: d(distorted px)/d(ideal px) = K2 · J · K2⁻¹.
  Eigen::Matrix2d k2_ = Eigen::Matrix2d::Identity(), k2_inv_ = Eigen::Matrix2d::Identity();

  // Per-frame scratch (kept to avoid allocation; the vectors only grow).
  std::array<std::vector<MirrorBlob>, 2> frame_order_;  // this frame's mirror blobs in frame order
  std::array<std::int32_t, 2> mirror_count_ = {0, 0};   // blobs in frame_order_ (finite undistorted position)
  std::array<double, 2> inv_min_along_ = {0.0, 0.0};    // 1 / smallest distance of a keyed blob from the epipole
  // Keyed mirror blobs grouped by (colour, pencil-coordinate bin) cell, cell_start_ indexing
  // mirror_blobs_, followed by the blobs without a key up to loose_end_: a band query reads
  // consecutive blobs of one or two cells, found by arithmetic instead of a search. Each cell is
  // sorted by `along` in a gated frame, so that a query reads only the part of its line in the gate.
  static constexpr int kMinBins = 64, kMaxBins = 4096;
  std::array<int, 2> bins_ = {kMinBins, kMinBins};  // pencil-coordinate bins per colour, per side
  std::size_t cellOf(int side, std::uint8_t colour, double key) const;
  std::array<std::vector<MirrorBlob>, 2> mirror_blobs_;
  std::array<std::vector<std::int32_t>, 2> cell_start_;
  std::array<std::int32_t, 2> loose_begin_ = {0, 0}, loose_end_ = {0, 0};
  std::vector<std::int32_t> cell_fill_;
  std::vector<std::int32_t> blob_cell_;  // cell of each blob in frame_order_[side], -1: no key
  std::array<double, 2> key_min_ = {0.0, 0.0}, bin_scale_ = {0.0, 0.0};
  std::array<std::vector<Partner>, 2> partners_;
  std::vector<Ray> blob_ray_;          // per blob: its ray (frontal, or reflected off its mirror)
  std::vector<std::int8_t> blob_use_;  // per blob: -1 no ray, 0 unused, 1 used by a candidate
  TriangulationStats stats_;

  // Depth gate grid over the image in ideal pixels: per cell, the depth range of the prior's points
  // in it and its 8 neighbours (min > max: none). Only the cells touched are reset.
  int gate_cols_ = 0, gate_rows_ = 0;
  double gate_inv_cell_ = 0.0;
  std::vector<float> gate_min_, gate_max_;
  std::vector<std::int32_t> gate_touched_;
  int prior_points_ = 0;
  double prior_stamp_ = 0.0;
  // The prior's valid points and their velocities (zero without one); the grid is built from them
  // at each gated frame's stamp.
  std::vector<Eigen::Vector3d> prior_position_, prior_velocity_;
  std::size_t prior_bounding_ = 0;  // prior_position_[0, prior_bounding_) bound, the rest widen
  bool prior_moving_ = false;       // some velocity is not zero
  double gate_half_width_ = 0.0;    // this frame's depth allowance (see depth_gate_face_speed)
  void buildGate(double dt);
  void clearGate();
  // The gate grid cell of ideal pixel u; false outside the grid.
  bool gateCell(const Eigen::Vector2d& ideal, int* cx, int* cy) const;
  // The depth interval of ideal pixel u from the prior; false where it has none.
  bool gateInterval(const Eigen::Vector2d& ideal, double* s_min, double* s_max) const;
};

}  // namespace core
}  // namespace mirror_mocap
