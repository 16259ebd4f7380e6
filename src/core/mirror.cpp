#include "mirror_mocap/core/mirror.h"

#include <cmath>
#include <limits>
#include <stdexcept>

namespace mirror_mocap {
namespace core {

namespace {
Eigen::Matrix3d skew(const Eigen::Vector3d& v) {
  Eigen::Matrix3d m;
  m << 0.0, -v.z(), v.y(), v.z(), 0.0, -v.x(), -v.y(), v.x(), 0.0;
  return m;
}
}  // namespace

MirrorPlane::MirrorPlane(const std::string& name, const Eigen::Vector3d& normal, double distance, const Eigen::Vector3d& centre,
                         double width, double height)
    : name_(name), distance_(distance), centre_(centre), width_(width), height_(height) {
  const std::string what = "mirror '" + name + "': ";
  if (!normal.allFinite()) throw std::invalid_argument(what + "normal has a non-finite component");
  if (normal.norm() < 1e-9) throw std::invalid_argument(what + "normal has zero length");
  if (!std::isfinite(distance)) throw std::invalid_argument(what + "distance is not finite");
  if (!centre.allFinite()) throw std::invalid_argument(what + "centre has a non-finite component");
  if (!(width > 0.0) || !(height > 0.0) || !std::isfinite(width) || !std::isfinite(height)) {
    throw std::invalid_argument(what + "width and height must be positive and finite");
  }
  normal_ = normal.normalized();
  distance_ = distance / normal.norm();
  // The camera must be on the reflecting side (the side the normal points to): n·0 + d > 0.
  if (!(distance_ > 1e-6)) {
    throw std::invalid_argument(what +
                                "camera is not in front of the mirror (need n.0 + d > 0 with the normal "
                                "facing the camera)");
  }
  if (std::abs(signedDistance(centre_)) > 1e-3) {
    throw std::invalid_argument(what + "centre is not on the plane n.X + d = 0 (off by " +
                                std::to_string(signedDistance(centre_)) + " m)");
  }
  centre_ -= signedDistance(centre_) * normal_;
  // Height edges as parallel to camera y as possible; width axis completes the frame.
  Eigen::Vector3d v = Eigen::Vector3d::UnitY() - normal_.dot(Eigen::Vector3d::UnitY()) * normal_;
  if (v.norm() < 1e-6) v = Eigen::Vector3d::UnitZ() - normal_.dot(Eigen::Vector3d::UnitZ()) * normal_;
  axis_v_ = v.normalized();
  axis_u_ = axis_v_.cross(normal_).normalized();
}

MirrorPlane MirrorPlane::unbounded(const Eigen::Vector3d& normal, double distance) {
  MirrorPlane m;
  if (!normal.allFinite() || normal.norm() < 1e-9 || !std::isfinite(distance)) {
    throw std::invalid_argument("unbounded mirror: invalid normal or distance");
  }
  m.name_ = "unbounded";
  m.normal_ = normal.normalized();
  m.distance_ = distance / normal.norm();
  m.centre_ = -m.distance_ * m.normal_;
  m.width_ = m.height_ = std::numeric_limits<double>::infinity();
  m.bounded_ = false;
  return m;
}

Eigen::Matrix3d MirrorPlane::reflectionRotation() const {
  return Eigen::Matrix3d::Identity() - 2.0 * normal_ * normal_.transpose();
}

Eigen::Matrix4d MirrorPlane::reflectionMatrix() const {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = reflectionRotation();
  m.topRightCorner<3, 1>() = -2.0 * distance_ * normal_;
  return m;
}

bool MirrorPlane::intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, Eigen::Vector3d* hit,
                            double* s) const {
  const double denom = normal_.dot(direction);
  if (std::abs(denom) < 1e-12) return false;
  const double t = -signedDistance(origin) / denom;
  if (hit) *hit = origin + t * direction;
  if (s) *s = t;
  return true;
}

bool MirrorPlane::contains(const Eigen::Vector3d& point_on_plane) const {
  if (!bounded_) return true;
  const Eigen::Vector3d r = point_on_plane - centre_;
  return std::abs(r.dot(axis_u_)) <= 0.5 * width_ && std::abs(r.dot(axis_v_)) <= 0.5 * height_;
}

Eigen::Vector3d MirrorPlane::reflectionPoint(const Eigen::Vector3d& point) const {
  const Eigen::Vector3d image = reflectPoint(point);
  Eigen::Vector3d hit = image;
  intersect(Eigen::Vector3d::Zero(), image, &hit);
  return hit;
}

bool MirrorPlane::seesInMirror(const Eigen::Vector3d& point) const {
  // The point must be in front of the mirror (same side as the camera) and the camera ray to its
  // virtual image must cross the mirror between camera and image.
  if (signedDistance(point) <= 0.0) return false;
  const Eigen::Vector3d image = reflectPoint(point);
  double s = 0.0;
  Eigen::Vector3d hit;
  if (!intersect(Eigen::Vector3d::Zero(), image, &hit, &s)) return false;
  if (s <= 0.0 || s >= 1.0) return false;
  return contains(hit);
}

Eigen::Matrix3d MirrorPlane::epipolarMatrix() const { return skew(normal_); }

Eigen::Vector3d MirrorPlane::mirroredEpipolarLine(const Eigen::Vector2d& p) const {
  const double a = normal_.x(), b = normal_.y(), c = normal_.z();
  return {-c * p.y() + b, c * p.x() - a, -b * p.x() + a * p.y()};
}

}  // namespace core
}  // namespace mirror_mocap
