// The rig description shared by the simulator and the pipeline (config/rig.yaml): camera model,
// two finite mirrors, the image region of each view and the face's bounding box.
#pragma once

#include <Eigen/Core>
#include <array>
#include <string>
#include <vector>

#include "mirror_mocap/core/camera_model.h"
#include "mirror_mocap/core/mirror.h"
#include "mirror_mocap/core/types.h"

namespace mirror_mocap {
namespace core {

// Axis-aligned image rectangle [x_min, x_max) x [y_min, y_max), pixels.
struct ImageRegion {
  double x_min = 0.0, y_min = 0.0, x_max = 0.0, y_max = 0.0;
  bool contains(double x, double y) const { return x >= x_min && x < x_max && y >= y_min && y < y_max; }
};

// Axis-aligned box in the camera frame, metres.
struct Box3 {
  Eigen::Vector3d min = Eigen::Vector3d::Zero();
  Eigen::Vector3d max = Eigen::Vector3d::Zero();
  bool contains(const Eigen::Vector3d& p) const {
    return (p.array() >= min.array()).all() && (p.array() <= max.array()).all();
  }
};

struct RigConfig {
  std::string camera_frame = "camera_optical_frame";
  double fps = 29.97;
  CameraModel camera;
  MirrorPlane left_mirror;   // on the image's left (-x)
  MirrorPlane right_mirror;  // on the image's right (+x)
  std::array<ImageRegion, kNumViews> view_regions;  // indexed by View
  Box3 face_box;

  const MirrorPlane& mirror(View v) const { return v == View::LeftMirror ? left_mirror : right_mirror; }
  // The view whose region holds the pixel (validateRig keeps the regions apart; mirror regions are
  // checked first). Returns false when none holds it.
  bool viewOf(double x, double y, View* view) const;
};

// Reads a rig file. Throws std::runtime_error naming the file and the key on any missing,
// non-finite or inconsistent value (and on unknown top-level keys, to catch typos).
RigConfig loadRig(const std::string& path);
void saveRig(const RigConfig& rig, const std::string& path);
// Throws std::runtime_error naming `source` and the key when the rig's geometry cannot work: a view
// region empty, outside the image or overlapping another; the face box not in front of the camera
// (min z <= 0); a mirror whose centre is not in front of the camera (z <= 0), that does not face
// the camera and the face box centre (normal . (X - centre) <= 0), or whose image of the face box
// centre falls outside the image. loadRig calls it; rigs built in code may.
void validateRig(const RigConfig& rig, const std::string& source = "(built in code)");

}  // namespace core
}  // namespace mirror_mocap
