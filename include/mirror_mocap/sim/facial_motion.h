// Facial motion sources of the simulator: recorded AnimFace trajectories (rigid head motion
// removed by a Kabsch fit on stable markers, facial displacement carried to the dense face by
// RBF interpolation) and rigid/similarity fitting helpers.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <string>
#include <vector>

namespace mirror_mocap {
namespace sim {

// A recorded trajectory file in the AnimFace CSV format: a '#' comment line, a header
// "frame,time_s,<M>_X,<M>_Y,<M>_Z,...", then one row per sample; centimetres, Y up, 60 Hz.
struct MarkerTrajectories {
  std::vector<std::string> names;
  std::vector<double> times;                         // seconds, strictly increasing
  std::vector<std::vector<Eigen::Vector3d>> frames;  // [sample][marker], metres, file axes
  double duration() const { return times.empty() ? 0.0 : times.back() - times.front(); }
  int indexOf(const std::string& name) const;  // -1 when absent
  // Linear interpolation at time t (seconds from the first sample; clamped to the clip).
  void sample(double t, std::vector<Eigen::Vector3d>* out) const;
};

// Throws std::runtime_error naming the file, line and reason (bad header, wrong column count,
// non-numeric or non-finite value, non-increasing time, fewer than 2 samples).
MarkerTrajectories loadAnimFaceCsv(const std::string& path);

// dst ≈ scale * R * src + t in the least-squares sense (Umeyama 1991; Kabsch when
// with_scale = false). Needs >= 3 non-collinear points.
struct Similarity {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  double scale = 1.0;
  double rms = 0.0;  // residual, same units as dst
  Eigen::Vector3d apply(const Eigen::Vector3d& p) const { return scale * (R * p) + t; }
};
Similarity fitSimilarity(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst, bool with_scale);

// Biharmonic (phi(r) = r) radial basis interpolation with an affine term over fixed centres:
// f(q) = sum_j w_j |q - c_j| + a0 + A q, exact at the centres. The interpolation is linear in
// the centre values, so for fixed query points it is one precomputed matrix.
class RbfInterpolator {
 public:
  RbfInterpolator() = default;
  // Throws std::invalid_argument for fewer than 4 or coincident centres.
  explicit RbfInterpolator(const std::vector<Eigen::Vector3d>& centres);
  int numCentres() const { return static_cast<int>(centres_.size()); }
  // Matrix M (queries x centres) with values(queries) = M * values(centres).
  Eigen::MatrixXd weightsFor(const std::vector<Eigen::Vector3d>& queries) const;

 private:
  std::vector<Eigen::Vector3d> centres_;
  Eigen::MatrixXd inverse_;  // (C+4) x (C+4) inverse of the interpolation system
};

}  // namespace sim
}  // namespace mirror_mocap
