#include "mirror_mocap/core/camera_model.h"

#include <Eigen/LU>

#include <cmath>
#include <stdexcept>
#include <string>

namespace mirror_mocap {
namespace core {

CameraModel::CameraModel(int width, int height, const std::array<double, 9>& K, const std::array<double, 5>& D)
    : width_(width), height_(height), K_(K), D_(D) {
  if (width <= 0 || height <= 0) {
    throw std::invalid_argument("camera image size must be positive, got " + std::to_string(width) + "x" +
                                std::to_string(height));
  }
  for (double k : K) {
    if (!std::isfinite(k)) throw std::invalid_argument("camera matrix K has a non-finite element");
  }
  for (double d : D) {
    if (!std::isfinite(d)) throw std::invalid_argument("distortion D has a non-finite element");
  }
  fx_ = K[0];
  skew_ = K[1];
  cx_ = K[2];
  fy_ = K[4];
  cy_ = K[5];
  if (!(fx_ > 0.0) || !(fy_ > 0.0) || K[3] != 0.0 || K[6] != 0.0 || K[7] != 0.0 || K[8] != 1.0) {
    throw std::invalid_argument("camera matrix K must be [fx s cx; 0 fy cy; 0 0 1] with fx, fy > 0");
  }
}

bool CameraModel::hasDistortion() const {
  for (double d : D_) {
    if (d != 0.0) return true;
  }
  return false;
}

Eigen::Vector2d CameraModel::distort(const Eigen::Vector2d& n) const {
  const double x = n.x(), y = n.y();
  const double r2 = x * x + y * y;
  const double radial = 1.0 + r2 * (D_[0] + r2 * (D_[1] + r2 * D_[4]));
  const double xd = x * radial + 2.0 * D_[2] * x * y + D_[3] * (r2 + 2.0 * x * x);
  const double yd = y * radial + D_[2] * (r2 + 2.0 * y * y) + 2.0 * D_[3] * x * y;
  return {xd, yd};
}

Eigen::Vector2d CameraModel::normalisedToPixel(const Eigen::Vector2d& normalised) const {
  return normalisedToIdealPixel(distort(normalised));
}

Eigen::Vector2d CameraModel::project(const Eigen::Vector3d& point) const {
  return normalisedToPixel(point.head<2>() / point.z());
}

Eigen::Vector2d CameraModel::pixelToNormalised(const Eigen::Vector2d& pixel) const {
  // Invert K, then the distortion by Newton's method on distort(n) = nd: converges in a few
  // steps for realistic lenses, and to machine precision (needed for sub-0.01 px round trips).
  const double yd = (pixel.y() - cy_) / fy_;
  const double xd = (pixel.x() - cx_ - skew_ * yd) / fx_;
  const Eigen::Vector2d target(xd, yd);
  if (!hasDistortion()) return target;
  Eigen::Vector2d n = target;
  for (int iter = 0; iter < 20; ++iter) {
    const Eigen::Vector2d f = distort(n) - target;
    if (f.squaredNorm() < 1e-30) break;
    // Numerical Jacobian is robust and cheap enough here (blob counts, not pixels).
    const double h = 1e-7;
    Eigen::Matrix2d J;
    J.col(0) = (distort(n + Eigen::Vector2d(h, 0.0)) - distort(n - Eigen::Vector2d(h, 0.0))) / (2.0 * h);
    J.col(1) = (distort(n + Eigen::Vector2d(0.0, h)) - distort(n - Eigen::Vector2d(0.0, h))) / (2.0 * h);
    n -= J.inverse() * f;
  }
  return n;
}

Eigen::Vector3d CameraModel::pixelToRay(const Eigen::Vector2d& pixel) const {
  const Eigen::Vector2d n = pixelToNormalised(pixel);
  return Eigen::Vector3d(n.x(), n.y(), 1.0).normalized();
}

}  // namespace core
}  // namespace mirror_mocap
