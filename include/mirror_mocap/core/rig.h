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
  bool contains(const Eigen::Vector3d& p) const { return (p.array() >= min.array()).all() && (p.array() <= max.array()).all(); }
};

struct RigConfig {
  std::string camera_frame = "camera_optical_frame";
  double fps = 29.97;
  CameraModel camera;
  MirrorPlane left_mirror;                          // on the image's left (-x)
  MirrorPlane right_mirror;                         // on the image's right (+x)
  std::array<ImageRegion, kNumViews> view_regions;  // indexed by View
  Box3 face_box;

  const MirrorPlane& mirror(View v) const { return v == View::LeftMirror ? left_mirror : right_mirror; }
  // The view whose region holds the pixel (validateRig keeps the regions apart). Returns false when
  // none holds it (*view is then Frontal, not to be used).
  bool viewOf(double x, double y, View* view) const;
};

// The ranges loadRig checks a rig file's numbers against (beyond them a value is a typo or a unit
// mistake): image sides in pixels, frame rate in Hz, focal lengths in pixels (the principal point
// lies inside the image), distortion coefficients, and the mirrors' and face box's coordinates in
// metres from the camera.
constexpr int kMaxImageSide = 32768;
constexpr double kMinRigFps = 0.01, kMaxRigFps = 10000.0;
constexpr double kMinFocalLength = 1.0, kMaxFocalLength = 1e6;
constexpr double kMaxRadialDistortion = 1000.0, kMaxTangentialDistortion = 1.0;
constexpr double kMaxRigDistance = 10.0;

// Reads a rig file. Throws std::runtime_error naming the file, the key and the value on any
// missing, non-finite, out-of-range (above) or inconsistent value (and on unknown keys, to catch
// typos), and on geometry that cannot work (validateRig).
RigConfig loadRig(const std::string& path);
void saveRig(const RigConfig& rig, const std::string& path);
// Throws std::runtime_error naming `source` and the key when the rig's geometry cannot work: a view
// region empty, outside the image or overlapping another; the face box not in front of the camera
// (min z <= 0); a mirror whose centre is not in front of the camera (z <= 0), that does not face
// the camera and the face box centre (normal . (X - centre) <= 0), or whose image of the face box
// centre falls outside the image. loadRig calls it; rigs built in code may.
// Also: a mirror whose finite rectangle does not reflect the face box centre to the camera, a mirror
// view region that does not hold the mirror's image of it, a frontal view region that does not hold
// the face box centre.
void validateRig(const RigConfig& rig, const std::string& source = "(built in code)");
// Why the camera's radial distortion cannot be a calibration of it ("" when it can): the distorted
// radius must grow with the undistorted one out to the image's corners (otherwise the image folds
// over itself and cannot be undistorted).
std::string radialDistortionFold(const CameraModel& camera);

}  // namespace core
}  // namespace mirror_mocap
