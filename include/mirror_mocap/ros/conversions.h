// The one place where core structs and ROS messages meet.
#pragma once

#include <sensor_msgs/CameraInfo.h>
#include <geometry_msgs/Point.h>
#include <geometry_msgs/PoseStamped.h>
#include <geometry_msgs/Transform.h>
#include <std_msgs/Header.h>
#include <Eigen/Geometry>

#include <string>
#include <vector>

#include "mirror_mocap/Blobs.h"
#include "mirror_mocap/Candidates.h"
#include "mirror_mocap/HeadPose.h"
#include "mirror_mocap/MarkerArray.h"
#include "mirror_mocap/core/camera_model.h"
#include "mirror_mocap/core/head_pose.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/types.h"

namespace mirror_mocap {
namespace conversions {

// Blobs
void toMsg(const core::BlobFrame& in, Blobs& out);
core::BlobFrame fromMsg(const Blobs& in);

// Candidates
void toMsg(const core::CandidateFrame& in, Candidates& out);
core::CandidateFrame fromMsg(const Candidates& in);

// Markers
void toMsg(const core::MarkerFrame& in, MarkerArray& out);
core::MarkerFrame fromMsg(const MarkerArray& in);

// A marker layout as the markers of its neutral face: positions are the neutral positions,
// header.frame_id the layout's frame, every status TRACKED (the latched `layout` topic).
void layoutToMsg(const core::MarkerLayout& in, MarkerArray& out);
core::MarkerLayout layoutFromMsg(const MarkerArray& in);

// camera_info <-> camera model. fromCameraInfo throws std::invalid_argument naming the field
// (K all zero or NaN, unsupported distortion model, zero size).
sensor_msgs::CameraInfo toCameraInfo(const core::CameraModel& camera, const std::string& frame_id);
core::CameraModel fromCameraInfo(const sensor_msgs::CameraInfo& info);

// A camera_info compared with the rig's camera, the one rule for every consumer (nodelets and the
// process tool). `malformed`: fromCameraInfo's reason; skip the message (count it) and keep what
// was used before. `size_mismatch`: the image sizes differ, an error naming both (the rig's view
// regions do not describe the images). `warnings`: fx, fy (relative), cx, cy (pixels) or a
// distortion coefficient beyond its tolerance, each naming both values; the camera_info's
// calibration is used. `camera` holds the camera_info's model unless malformed.
constexpr double kCameraInfoFocalTolerance = 0.01;            // of the rig's focal length
constexpr double kCameraInfoPrincipalPointTolerancePx = 2.0;  // pixels
constexpr double kCameraInfoDistortionTolerance = 0.01;       // per coefficient
struct CameraInfoCheck {
  core::CameraModel camera;
  std::string malformed, size_mismatch;
  std::vector<std::string> warnings;
  bool usable() const { return malformed.empty() && size_mismatch.empty(); }
};
CameraInfoCheck checkCameraInfo(const sensor_msgs::CameraInfo& info, const core::CameraModel& rig_camera,
                                const std::string& rig_source);

// Rigid transforms (camera <- head etc.).
geometry_msgs::Transform toTransformMsg(const Eigen::Isometry3d& pose);
Eigen::Isometry3d fromTransformMsg(const geometry_msgs::Transform& msg);
// A pose (e.g. camera <- head) stamped with the given header (stamp, parent frame).
geometry_msgs::PoseStamped toPoseStamped(const Eigen::Isometry3d& pose, const std_msgs::Header& header);
// The pose of a PoseStamped (its quaternion normalised).
Eigen::Isometry3d fromPoseMsg(const geometry_msgs::Pose& msg);

// A head pose estimate, stamped with the given header (stamp, camera frame), head frame named.
HeadPose toHeadPoseMsg(const core::HeadPoseEstimate& estimate, const std_msgs::Header& header, const std::string& head_frame);

// Points (metres).
geometry_msgs::Point toPoint(const Eigen::Vector3d& p);
Eigen::Vector3d fromPoint(const geometry_msgs::Point& p);

}  // namespace conversions
}  // namespace mirror_mocap
