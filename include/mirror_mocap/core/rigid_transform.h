// Rigid fits and Euler angles for head pose.
//
// fitRigidTransform: least-squares R, t with to_i ~ R from_i + t (Arun, Huang & Blostein 1987;
// Kabsch), optionally weighted:
//   centroids  a = sum w_i from_i / sum w_i,  b = sum w_i to_i / sum w_i
//   H = sum w_i (from_i - a)(to_i - b)^T = U S V^T
//   R = V diag(1, 1, det(V U^T)) U^T   (the sign fix keeps R a rotation when the best orthogonal
//                                       map would be a reflection: noisy or planar data)
//   t = b - R a
// Fewer than 3 points, non-finite input, zero total weight or (nearly) collinear points give
// ok = false.
//
// Euler angles ZYX as in the paper (Lin & Ouhyoung 2005, Eq. 5): R = Rz(rz) Ry(ry) Rx(rx), angles
// stored as (rx, ry, rz), radians:
//   R = [cz cy   cz sy sx - sz cx   cz sy cx + sz sx]
//       [sz cy   sz sy sx + cz cx   sz sy cx - cz sx]
//       [-sy     cy sx              cy cx           ]
// The principal solution has ry in [-pi/2, pi/2]. At ry = +-pi/2 (gimbal lock) only rx - rz
// (ry = +pi/2) or rx + rz (ry = -pi/2) is defined: rz is then taken from the hint (0 without one).
// With a hint, the solution (principal or its twin (rx + pi, pi - ry, rz + pi)) nearest to the
// hint is returned, each angle unwrapped to within pi of the hint, so that filtered angle
// sequences stay continuous.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <vector>

namespace mirror_mocap {
namespace core {

struct RigidFit {
  bool ok = false;
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  double rms = 0.0;  // sqrt(sum w_i |R from_i + t - to_i|^2 / sum w_i), metres
  int num_points = 0;

  Eigen::Isometry3d isometry() const;
};

// from/to: 3 x N. weights: empty (all 1) or N non-negative values.
RigidFit fitRigidTransform(const Eigen::Matrix3Xd& from, const Eigen::Matrix3Xd& to,
                           const Eigen::VectorXd& weights = Eigen::VectorXd());
RigidFit fitRigidTransform(const std::vector<Eigen::Vector3d>& from, const std::vector<Eigen::Vector3d>& to,
                           const std::vector<double>& weights = {});

// R = Rz(rz) Ry(ry) Rx(rx) from (rx, ry, rz).
Eigen::Matrix3d rotationFromEulerZYX(const Eigen::Vector3d& rxyz);
// (rx, ry, rz) with ry in [-pi/2, pi/2], rx, rz in (-pi, pi].
Eigen::Vector3d eulerZYXFromRotation(const Eigen::Matrix3d& R);
// The solution nearest to `hint` (continuity for filtering), see above.
Eigen::Vector3d eulerZYXFromRotation(const Eigen::Matrix3d& R, const Eigen::Vector3d& hint);

// Pose from (rx, ry, rz) and translation, and back.
Eigen::Isometry3d poseFromEulerZYX(const Eigen::Vector3d& rxyz, const Eigen::Vector3d& translation);

// Angle of the rotation R_a^T R_b (radians, 0..pi).
double rotationAngleBetween(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b);

}  // namespace core
}  // namespace mirror_mocap
