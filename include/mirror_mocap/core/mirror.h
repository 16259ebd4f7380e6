// A finite planar mirror in the camera frame: points X with n·X + d = 0, unit normal n facing the
// camera and the face; a rectangle of width x height metres about `centre`, its height edges
// parallel to the camera's y axis as far as the normal allows.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>

namespace mirror_mocap {
namespace core {

class MirrorPlane {
 public:
  MirrorPlane() = default;
  // Throws std::invalid_argument on a zero-length or non-finite normal, a non-finite distance, a
  // plane through or behind the camera, or a non-positive extent.
  MirrorPlane(const std::string& name, const Eigen::Vector3d& normal, double distance, const Eigen::Vector3d& centre,
              double width, double height);
  // Unbounded plane (extent infinite), e.g. during calibration.
  static MirrorPlane unbounded(const Eigen::Vector3d& normal, double distance);

  const std::string& name() const { return name_; }
  const Eigen::Vector3d& normal() const { return normal_; }
  double distance() const { return distance_; }
  const Eigen::Vector3d& centre() const { return centre_; }
  double width() const { return width_; }
  double height() const { return height_; }
  // In-plane unit axes of the rectangle (u along width, v along height).
  const Eigen::Vector3d& axisU() const { return axis_u_; }
  const Eigen::Vector3d& axisV() const { return axis_v_; }

  double signedDistance(const Eigen::Vector3d& point) const { return normal_.dot(point) + distance_; }
  Eigen::Vector3d reflectPoint(const Eigen::Vector3d& point) const { return point - 2.0 * signedDistance(point) * normal_; }
  Eigen::Vector3d reflectDirection(const Eigen::Vector3d& direction) const {
    return direction - 2.0 * normal_.dot(direction) * normal_;
  }
  // The 4x4 homogeneous reflection (an improper isometry, determinant -1).
  Eigen::Matrix4d reflectionMatrix() const;
  // Householder part I - 2 n nᵀ.
  Eigen::Matrix3d reflectionRotation() const;

  // Where the line origin + s·direction meets the plane; false if parallel.
  bool intersect(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, Eigen::Vector3d* hit,
                 double* s = nullptr) const;
  // Whether a point on the plane lies inside the finite rectangle.
  bool contains(const Eigen::Vector3d& point_on_plane) const;
  // Whether the camera (at the origin) sees `point` in this mirror: the segment from the camera
  // to the point's virtual image crosses the finite mirror.
  bool seesInMirror(const Eigen::Vector3d& point) const;
  // The point on the mirror where the camera ray towards `point`'s image is reflected.
  Eigen::Vector3d reflectionPoint(const Eigen::Vector3d& point) const;

  // The paper's eq. 1 matrix U = [n]ₓ: a frontal normalised point p and its mirror image p' satisfy
  // p'ᵀ U p = 0 (independent of d).
  Eigen::Matrix3d epipolarMatrix() const;
  // Mirrored epipolar line (a, b, c) in normalised coordinates of the frontal normalised point p
  // (paper eq. 3): a x' + b y' + c = 0.
  Eigen::Vector3d mirroredEpipolarLine(const Eigen::Vector2d& frontal_normalised) const;

 private:
  std::string name_;
  Eigen::Vector3d normal_ = Eigen::Vector3d::UnitX();
  double distance_ = 0.0;
  Eigen::Vector3d centre_ = Eigen::Vector3d::Zero();
  double width_ = 0.0;
  double height_ = 0.0;
  Eigen::Vector3d axis_u_ = Eigen::Vector3d::UnitZ();
  Eigen::Vector3d axis_v_ = Eigen::Vector3d::UnitY();
  bool bounded_ = true;
};

}  // namespace core
}  // namespace mirror_mocap
