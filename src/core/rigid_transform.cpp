#include "mirror_mocap/core/rigid_transform.h"

#include <Eigen/SVD>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "mirror_mocap/core/kalman.h"  // wrapAngle

namespace mirror_mocap {
namespace core {

Eigen::Isometry3d RigidFit::isometry() const {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = rotation;
  T.translation() = translation;
  return T;
}

RigidFit fitRigidTransform(const Eigen::Matrix3Xd& from, const Eigen::Matrix3Xd& to, const Eigen::VectorXd& weights) {
  RigidFit fit;
  const Eigen::Index n = from.cols();
  fit.num_points = static_cast<int>(n);
  if (to.cols() != n) throw std::invalid_argument("fitRigidTransform: from and to differ in size");
  if (weights.size() != 0 && weights.size() != n)
    throw std::invalid_argument("fitRigidTransform: weights must be empty or one per point");
  if (n < 3 || !from.allFinite() || !to.allFinite()) return fit;
  const Eigen::VectorXd w = weights.size() == 0 ? Eigen::VectorXd::Ones(n) : weights;
  if (!w.allFinite() || (w.array() < 0.0).any()) return fit;
  const double wsum = w.sum();
  if (!(wsum > 0.0)) return fit;

  const Eigen::Vector3d a = from * w / wsum;
  const Eigen::Vector3d b = to * w / wsum;
  const Eigen::Matrix3Xd A = from.colwise() - a;
  const Eigen::Matrix3Xd B = to.colwise() - b;
  const Eigen::Matrix3d H = A * w.asDiagonal() * B.transpose();

  Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d s = svd.singularValues();
  // Collinear (or coincident) points leave the rotation about their line undetermined.
  const double scale = A.colwise().squaredNorm().maxCoeff();
  if (!(s(0) > 0.0) || s(1) <= 1e-10 * std::max(s(0), scale)) return fit;

  const Eigen::Matrix3d U = svd.matrixU();
  const Eigen::Matrix3d V = svd.matrixV();
  Eigen::Vector3d d(1.0, 1.0, (V * U.transpose()).determinant() < 0.0 ? -1.0 : 1.0);
  fit.rotation = V * d.asDiagonal() * U.transpose();
  fit.translation = b - fit.rotation * a;
  const Eigen::Matrix3Xd residual = (fit.rotation * from).colwise() + fit.translation - to;
  fit.rms = std::sqrt((residual.colwise().squaredNorm().transpose().array() * w.array()).sum() / wsum);
  fit.ok = true;
  return fit;
}

RigidFit fitRigidTransform(const std::vector<Eigen::Vector3d>& from, const std::vector<Eigen::Vector3d>& to,
                           const std::vector<double>& weights) {
  if (from.size() != to.size()) throw std::invalid_argument("fitRigidTransform: from and to differ in size");
  Eigen::Matrix3Xd A(3, static_cast<Eigen::Index>(from.size()));
  Eigen::Matrix3Xd B(3, static_cast<Eigen::Index>(to.size()));
  for (std::size_t i = 0; i < from.size(); ++i) {
    A.col(static_cast<Eigen::Index>(i)) = from[i];
    B.col(static_cast<Eigen::Index>(i)) = to[i];
  }
  Eigen::VectorXd w;
  if (!weights.empty()) w = Eigen::Map<const Eigen::VectorXd>(weights.data(), static_cast<Eigen::Index>(weights.size()));
  return fitRigidTransform(A, B, w);
}

Eigen::Matrix3d rotationFromEulerZYX(const Eigen::Vector3d& rxyz) {
  return (Eigen::AngleAxisd(rxyz(2), Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(rxyz(1), Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(rxyz(0), Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

namespace {
// cos(ry) below this counts as gimbal lock; the two remaining angles are then defined only as a
// sum or difference.
constexpr double kGimbalCos = 1e-9;

Eigen::Vector3d principal(const Eigen::Matrix3d& R, double rz_hint) {
  const double cy = std::hypot(R(0, 0), R(1, 0));
  const double ry = std::atan2(-R(2, 0), cy);
  if (cy > kGimbalCos) return {std::atan2(R(2, 1), R(2, 2)), ry, std::atan2(R(1, 0), R(0, 0))};
  // Gimbal lock. sy = +1: R01 = sin(rx - rz), R02 = cos(rx - rz); sy = -1: R01 = -sin(rx + rz),
  // R02 = -cos(rx + rz).
  const double rz = wrapAngle(rz_hint);
  if (R(2, 0) < 0.0) return {wrapAngle(rz + std::atan2(R(0, 1), R(0, 2))), M_PI / 2.0, rz};
  return {wrapAngle(std::atan2(-R(0, 1), -R(0, 2)) - rz), -M_PI / 2.0, rz};
}

double near(double angle, double hint) { return hint + wrapAngle(angle - hint); }
}  // namespace

Eigen::Vector3d eulerZYXFromRotation(const Eigen::Matrix3d& R) { return principal(R, 0.0); }

Eigen::Vector3d eulerZYXFromRotation(const Eigen::Matrix3d& R, const Eigen::Vector3d& hint) {
  if (!hint.allFinite()) return principal(R, 0.0);
  const Eigen::Vector3d p = principal(R, hint(2));
  const Eigen::Vector3d twin(p(0) + M_PI, M_PI - p(1), p(2) + M_PI);
  Eigen::Vector3d best;
  double best_cost = INFINITY;
  for (const Eigen::Vector3d& c : {p, twin}) {
    const Eigen::Vector3d u(near(c(0), hint(0)), near(c(1), hint(1)), near(c(2), hint(2)));
    const double cost = (u - hint).squaredNorm();
    if (cost < best_cost) {
      best_cost = cost;
      best = u;
    }
  }
  return best;
}

Eigen::Isometry3d poseFromEulerZYX(const Eigen::Vector3d& rxyz, const Eigen::Vector3d& translation) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = rotationFromEulerZYX(rxyz);
  T.translation() = translation;
  return T;
}

double rotationAngleBetween(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return Eigen::AngleAxisd(a.transpose() * b).angle();
}

}  // namespace core
}  // namespace mirror_mocap
