// Pinhole camera with the OpenCV "plumb_bob" distortion (k1, k2, p1, p2, k3), as in camera_info.
#pragma once

#include <Eigen/Core>
#include <array>

namespace mirror_mocap {
namespace core {

class CameraModel {
 public:
  CameraModel() = default;
  // K row-major 3x3; D = (k1, k2, p1, p2, k3). Throws std::invalid_argument on a non-finite or
  // singular K, non-finite D or a non-positive image size.
  CameraModel(int width, int height, const std::array<double, 9>& K, const std::array<double, 5>& D);

  int width() const { return width_; }
  int height() const { return height_; }
  double fx() const { return fx_; }
  double fy() const { return fy_; }
  double cx() const { return cx_; }
  double cy() const { return cy_; }
  const std::array<double, 9>& K() const { return K_; }
  const std::array<double, 5>& D() const { return D_; }
  bool hasDistortion() const;

  // Camera-frame point (z > 0) -> distorted pixel.
  Eigen::Vector2d project(const Eigen::Vector3d& point) const;
  // Normalised undistorted (x/z, y/z) -> distorted pixel.
  Eigen::Vector2d normalisedToPixel(const Eigen::Vector2d& normalised) const;
  // Distorted pixel -> normalised undistorted coordinates (iterative inverse of the distortion).
  Eigen::Vector2d pixelToNormalised(const Eigen::Vector2d& pixel) const;
  // Distorted pixel -> unit ray direction in the camera frame.
  Eigen::Vector3d pixelToRay(const Eigen::Vector2d& pixel) const;
  // Normalised -> ideal (undistorted) pixel with K only.
  Eigen::Vector2d normalisedToIdealPixel(const Eigen::Vector2d& normalised) const {
    return {fx_ * normalised.x() + skew_ * normalised.y() + cx_, fy_ * normalised.y() + cy_};
  }

 private:
  Eigen::Vector2d distort(const Eigen::Vector2d& n) const;

  int width_ = 0;
  int height_ = 0;
  std::array<double, 9> K_{};
  std::array<double, 5> D_{};
  double fx_ = 1.0, fy_ = 1.0, cx_ = 0.0, cy_ = 0.0, skew_ = 0.0;
};

}  // namespace core
}  // namespace mirror_mocap
