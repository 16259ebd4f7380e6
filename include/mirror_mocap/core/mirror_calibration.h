// Mirror plane calibration (paper §3.1; DESIGN "Calibration"):
//  (a) a planar chessboard seen directly and in the mirror at the same time. The real board's pose
//      comes from PnP on its model; the mirrored board is a left-handed copy, so its pose is solved
//      with a mirrored model (x -> -x). Every corner and its virtual image then define the mirror
//      as their perpendicular bisector plane; a joint least-squares refinement over all corners of
//      all images (board poses + plane, reprojection error in pixels) follows.
//  (b) point pairs p <-> p' (normalised coordinates of a point seen directly and in the mirror):
//      each gives u·(p x p') = 0, u is the null vector (SVD); one known distance between two of the
//      points fixes d (the reconstruction scales linearly with d).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "mirror_mocap/core/camera_model.h"
#include "mirror_mocap/core/mirror.h"
#include "mirror_mocap/core/rig.h"

namespace mirror_mocap {
namespace core {

// A board pose: camera-frame corner i = rotation · (mirrored ? F : I) · model_i + translation,
// F = diag(-1, 1, 1) (the left-handed copy seen in a mirror). rotation is proper (det +1).
struct BoardPose {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  bool mirrored = false;
  double rms_px = 0.0;  // reprojection RMS over the corners
  double max_px = 0.0;
  // The corners in the camera frame.
  std::vector<Eigen::Vector3d> corners(const std::vector<Eigen::Vector3d>& model) const;
};

// PnP of a planar (or general) board model (metres) from its detected corners (distorted pixels).
// mirrored: solve the virtual board seen in a mirror with the mirrored model. Throws
// std::invalid_argument when fewer than 4 corners or the sizes differ.
BoardPose solveBoardPose(const std::vector<Eigen::Vector3d>& model, const std::vector<Eigen::Vector2d>& pixels,
                         const CameraModel& camera, bool mirrored);

// Least-squares perpendicular bisector plane of point pairs X_i <-> X'_i (X' the mirror image of
// X): the normal faces X (the camera's side). Throws std::invalid_argument on < 1 pair.
struct PlaneFit {
  Eigen::Vector3d normal = Eigen::Vector3d::UnitX();
  double distance = 0.0;
  double rms_m = 0.0;  // RMS of |reflect(X) - X'| over the pairs, metres
};
PlaneFit bisectorPlane(const std::vector<Eigen::Vector3d>& real, const std::vector<Eigen::Vector3d>& virtual_points);

// One calibration image: the board's corners seen directly and in the mirror (distorted pixels).
// The detector's corner order in the mirrored (left-handed) image is ambiguous up to the grid's
// symmetries: when pattern_cols/rows are set, the calibration tries each re-ordering of
// `mirrored` and keeps the one consistent with a mirror.
struct MirrorBoardView {
  std::vector<Eigen::Vector2d> direct;
  std::vector<Eigen::Vector2d> mirrored;
  int pattern_cols = 0, pattern_rows = 0;
};

// The planar chessboard model: cols x rows inner corners, row by row (OpenCV's order), metres.
std::vector<Eigen::Vector3d> chessboardModel(int cols, int rows, double square_m);

// Finds the chessboard (cols x rows inner corners) inside each of two image regions of an 8-bit
// image (grey or BGR): the direct view and the mirror's view. False when either is not found.
bool detectMirrorBoardView(const cv::Mat& image, int cols, int rows, const ImageRegion& direct_region,
                           const ImageRegion& mirror_region, MirrorBoardView* view);

struct MirrorCalibration {
  Eigen::Vector3d normal = Eigen::Vector3d::UnitX();
  double distance = 0.0;
  std::vector<BoardPose> real_poses;  // per view, after refinement
  double initial_rms_px = 0.0;        // reprojection RMS with the bisector plane, before refinement
  double rms_px = 0.0;                // after refinement, over all direct and mirrored corners
  double max_px = 0.0;
  double direct_rms_px = 0.0, mirrored_rms_px = 0.0;
};

// Method (a) over one or more views of a board in front of one fixed mirror. Throws
// std::invalid_argument on no views or mismatched corner counts.
MirrorCalibration calibrateMirrorFromBoard(const std::vector<Eigen::Vector3d>& model, const std::vector<MirrorBoardView>& views,
                                           const CameraModel& camera);

// Method (b): u from pairs of normalised points (>= 2 pairs, not all collinear with the epipole),
// then d from the known distance between points i and j of the pairs. Returns the plane with its
// normal facing the camera (d > 0) and the reconstructed points; rms_px: RMS of the epipolar
// residual u·(p x p') converted to pixels with `focal_px`.
struct PointPairCalibration {
  Eigen::Vector3d normal = Eigen::Vector3d::UnitX();
  double distance = 0.0;
  std::vector<Eigen::Vector3d> points;
  double epipolar_rms = 0.0;  // normalised units: distance of p' from p's mirrored epipolar line
};
PointPairCalibration calibrateMirrorFromPointPairs(const std::vector<Eigen::Vector2d>& direct_normalised,
                                                   const std::vector<Eigen::Vector2d>& mirrored_normalised, int known_i,
                                                   int known_j, double known_length_m);

// A board seen only through mirrors, in >= 3 mirror poses (Takahashi, Nobuhara & Matsuyama 2012):
// from the virtual boards' poses (solveBoardPose with mirrored = true) recovers the real board's
// pose and every mirror. Two mirrors' reflections compose to a rotation about n_i x n_j, so each
// normal is orthogonal to the rotation axes of R_i R_jᵀ (the orthogonality constraint); then the
// real rotation and, linearly, the real translation and the mirror distances follow.
// reprojection_rms_px: per view, the corners re-predicted through the recovered mirror.
struct MirrorsFromVirtualBoards {
  BoardPose real;  // mirrored = false
  std::vector<Eigen::Vector3d> normals;
  std::vector<double> distances;
  std::vector<double> reprojection_rms_px;
};
MirrorsFromVirtualBoards recoverMirrorsFromVirtualBoards(const std::vector<Eigen::Vector3d>& model,
                                                         const std::vector<BoardPose>& virtual_poses,
                                                         const std::vector<std::vector<Eigen::Vector2d>>& pixels,
                                                         const CameraModel& camera);

// The angle between two plane normals, radians.
double normalAngle(const Eigen::Vector3d& a, const Eigen::Vector3d& b);

// The numbers of a calibration text file (calibrate_mirrors' point pairs, camera matrix, board
// model and corners), a row per non-empty line, separated by white space or commas; '#' starts a
// comment. Throws std::runtime_error when the file cannot be opened.
std::vector<std::vector<double>> readNumberRows(const std::string& path);

}  // namespace core
}  // namespace mirror_mocap
