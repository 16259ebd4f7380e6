#include "mirror_mocap/ros/conversions.h"

#include <cmath>
#include <cstdio>
#include <limits>
#include <stdexcept>

namespace mirror_mocap {
namespace conversions {

geometry_msgs::Point toPoint(const Eigen::Vector3d& p) {
  geometry_msgs::Point out;
  out.x = p.x();
  out.y = p.y();
  out.z = p.z();
  return out;
}
Eigen::Vector3d fromPoint(const geometry_msgs::Point& p) { return {p.x, p.y, p.z}; }

void toMsg(const core::BlobFrame& in, Blobs& out) {
  out.frame = in.frame;
  out.image_width = static_cast<std::uint32_t>(in.image_width);
  out.image_height = static_cast<std::uint32_t>(in.image_height);
  out.blobs.resize(in.blobs.size());
  for (size_t i = 0; i < in.blobs.size(); ++i) {
    const core::Blob& b = in.blobs[i];
    Blob2D& m = out.blobs[i];
    m.x = b.x;
    m.y = b.y;
    m.area = b.area;
    m.intensity = b.intensity;
    m.colour_class = b.colour_class;
    m.view = static_cast<std::uint8_t>(b.view);
    m.marker_id = b.marker_id;
  }
}

core::BlobFrame fromMsg(const Blobs& in) {
  core::BlobFrame out;
  out.stamp = in.header.stamp.toSec();
  out.frame = in.frame;
  out.image_width = static_cast<int>(in.image_width);
  out.image_height = static_cast<int>(in.image_height);
  out.blobs.resize(in.blobs.size());
  for (size_t i = 0; i < in.blobs.size(); ++i) {
    const Blob2D& m = in.blobs[i];
    core::Blob& b = out.blobs[i];
    b.x = m.x;
    b.y = m.y;
    b.area = m.area;
    b.intensity = m.intensity;
    b.colour_class = m.colour_class;
    b.view = m.view <= 2 ? static_cast<core::View>(m.view) : core::View::Frontal;
    b.marker_id = m.marker_id;
  }
  return out;
}

void toMsg(const core::CandidateFrame& in, Candidates& out) {
  out.frame = in.frame;
  out.candidates.resize(in.candidates.size());
  for (size_t i = 0; i < in.candidates.size(); ++i) {
    const core::Candidate& c = in.candidates[i];
    Candidate& m = out.candidates[i];
    m.position = toPoint(c.position);
    m.colour_class = c.colour_class;
    m.mirrors = c.mirrors;
    m.frontal_blob = c.frontal_blob;
    m.left_blob = c.left_blob;
    m.right_blob = c.right_blob;
    m.residual = static_cast<float>(c.residual);
  }
  out.rays.resize(in.rays.size());
  for (size_t i = 0; i < in.rays.size(); ++i) {
    const core::BlobRay& r = in.rays[i];
    Ray& m = out.rays[i];
    m.origin = toPoint(r.origin);
    m.direction.x = r.direction.x();
    m.direction.y = r.direction.y();
    m.direction.z = r.direction.z();
    m.colour_class = r.colour_class;
    m.view = static_cast<std::uint8_t>(r.view);
    m.blob = r.blob;
  }
}

core::CandidateFrame fromMsg(const Candidates& in) {
  core::CandidateFrame out;
  out.stamp = in.header.stamp.toSec();
  out.frame = in.frame;
  out.candidates.resize(in.candidates.size());
  for (size_t i = 0; i < in.candidates.size(); ++i) {
    const Candidate& m = in.candidates[i];
    core::Candidate& c = out.candidates[i];
    c.position = fromPoint(m.position);
    c.colour_class = m.colour_class;
    c.mirrors = m.mirrors;
    c.frontal_blob = m.frontal_blob;
    c.left_blob = m.left_blob;
    c.right_blob = m.right_blob;
    c.residual = m.residual;
  }
  out.rays.resize(in.rays.size());
  for (size_t i = 0; i < in.rays.size(); ++i) {
    const Ray& m = in.rays[i];
    core::BlobRay& r = out.rays[i];
    r.origin = fromPoint(m.origin);
    r.direction = Eigen::Vector3d(m.direction.x, m.direction.y, m.direction.z);
    r.colour_class = m.colour_class;
    r.view = m.view <= 2 ? static_cast<core::View>(m.view) : core::View::Frontal;
    r.blob = m.blob;
  }
  return out;
}

void toMsg(const core::MarkerFrame& in, MarkerArray& out) {
  out.frame = in.frame;
  out.markers.resize(in.markers.size());
  for (size_t i = 0; i < in.markers.size(); ++i) {
    const core::MarkerState& s = in.markers[i];
    Marker& m = out.markers[i];
    m.id = s.id;
    m.name = s.name;
    m.colour_class = s.colour_class;
    m.head_marker = s.head_marker;
    m.position = toPoint(s.position);
    m.status = static_cast<std::uint8_t>(s.status);
    m.quality = s.quality;
    m.views = s.views;
    m.candidate = s.candidate;
  }
  out.num_tracked = in.num_tracked;
  out.num_estimated = in.num_estimated;
  out.num_lost = in.num_lost;
  out.num_false_tracking = in.num_false_tracking;
  out.num_conflicts = in.num_conflicts;
}

core::MarkerFrame fromMsg(const MarkerArray& in) {
  core::MarkerFrame out;
  out.stamp = in.header.stamp.toSec();
  out.frame = in.frame;
  out.markers.resize(in.markers.size());
  for (size_t i = 0; i < in.markers.size(); ++i) {
    const Marker& m = in.markers[i];
    core::MarkerState& s = out.markers[i];
    s.id = m.id;
    s.name = m.name;
    s.colour_class = m.colour_class;
    s.head_marker = m.head_marker;
    s.position = fromPoint(m.position);
    s.status = m.status <= 2 ? static_cast<core::MarkerStatus>(m.status) : core::MarkerStatus::Lost;
    s.quality = m.quality;
    s.views = m.views;
    s.candidate = m.candidate;
  }
  out.num_tracked = in.num_tracked;
  out.num_estimated = in.num_estimated;
  out.num_lost = in.num_lost;
  out.num_false_tracking = in.num_false_tracking;
  out.num_conflicts = in.num_conflicts;
  return out;
}

void layoutToMsg(const core::MarkerLayout& in, MarkerArray& out) {
  out.header.frame_id = in.frame_id;
  out.markers.resize(in.markers.size());
  for (size_t i = 0; i < in.markers.size(); ++i) {
    const core::MarkerSpec& s = in.markers[i];
    Marker& m = out.markers[i];
    m.id = s.id;
    m.name = s.name;
    m.colour_class = s.colour_class;
    m.head_marker = s.head_marker;
    m.position = toPoint(s.neutral_position);
    m.status = Marker::TRACKED;
    m.quality = 1.0f;
    m.views = 0;
    m.candidate = -1;
  }
  out.num_tracked = static_cast<std::uint32_t>(in.markers.size());
  out.num_estimated = out.num_lost = out.num_false_tracking = out.num_conflicts = 0;
}

core::MarkerLayout layoutFromMsg(const MarkerArray& in) {
  core::MarkerLayout out;
  out.frame_id = in.header.frame_id;
  out.markers.resize(in.markers.size());
  for (size_t i = 0; i < in.markers.size(); ++i) {
    const Marker& m = in.markers[i];
    core::MarkerSpec& s = out.markers[i];
    s.id = m.id;
    s.name = m.name;
    s.colour_class = m.colour_class;
    s.head_marker = m.head_marker;
    s.neutral_position = fromPoint(m.position);
  }
  return out;
}

sensor_msgs::CameraInfo toCameraInfo(const core::CameraModel& camera, const std::string& frame_id) {
  sensor_msgs::CameraInfo info;
  info.header.frame_id = frame_id;
  info.width = static_cast<std::uint32_t>(camera.width());
  info.height = static_cast<std::uint32_t>(camera.height());
  info.distortion_model = "plumb_bob";
  info.D.assign(camera.D().begin(), camera.D().end());
  for (int i = 0; i < 9; ++i) info.K[i] = camera.K()[i];
  info.R = {1, 0, 0, 0, 1, 0, 0, 0, 1};
  info.P = {camera.fx(), camera.K()[1], camera.cx(), 0.0, 0.0, camera.fy(), camera.cy(), 0.0, 0.0, 0.0, 1.0, 0.0};
  return info;
}

core::CameraModel fromCameraInfo(const sensor_msgs::CameraInfo& info) {
  if (info.width == 0 || info.height == 0) {
    throw std::invalid_argument("camera_info has zero image size (" + std::to_string(info.width) + "x" +
                                std::to_string(info.height) + ")");
  }
  // Checked before the sizes become ints (4e9 would wrap to a negative width).
  if (info.width > static_cast<std::uint32_t>(core::kMaxImageSide) ||
      info.height > static_cast<std::uint32_t>(core::kMaxImageSide)) {
    throw std::invalid_argument("camera_info image size " + std::to_string(info.width) + "x" + std::to_string(info.height) +
                                " is out of range (sides 1.." + std::to_string(core::kMaxImageSide) + ")");
  }
  std::array<double, 9> K{};
  bool all_zero = true;
  for (int i = 0; i < 9; ++i) {
    K[i] = info.K[i];
    if (!std::isfinite(K[i])) throw std::invalid_argument("camera_info K has a non-finite element");
    all_zero = all_zero && K[i] == 0.0;
  }
  if (all_zero) throw std::invalid_argument("camera_info K is all zero (camera not calibrated)");
  std::array<double, 5> D{};
  if (!info.D.empty()) {
    if (info.distortion_model != "plumb_bob" && info.distortion_model != "rational_polynomial") {
      throw std::invalid_argument("camera_info distortion_model '" + info.distortion_model + "' is not supported");
    }
    if (info.D.size() < 5 && info.D.size() != 4) {
      throw std::invalid_argument("camera_info D has " + std::to_string(info.D.size()) + " coefficients, need 5");
    }
    for (size_t i = 0; i < 5 && i < info.D.size(); ++i) D[i] = info.D[i];
    if (info.distortion_model == "rational_polynomial") {
      for (size_t i = 5; i < info.D.size(); ++i) {
        if (info.D[i] != 0.0) throw std::invalid_argument("camera_info rational_polynomial k4..k6 must be zero");
      }
    }
  }
  try {
    return core::CameraModel(static_cast<int>(info.width), static_cast<int>(info.height), K, D);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(std::string("camera_info: ") + e.what());
  }
}

CameraInfoCheck checkCameraInfo(const sensor_msgs::CameraInfo& info, const core::CameraModel& rig_camera,
                                const std::string& rig_source) {
  CameraInfoCheck check;
  try {
    check.camera = fromCameraInfo(info);
  } catch (const std::invalid_argument& e) {
    check.malformed = e.what();
    return check;
  }
  const core::CameraModel& c = check.camera;
  auto size = [](int w, int h) { return std::to_string(w) + "x" + std::to_string(h); };
  if (c.width() != rig_camera.width() || c.height() != rig_camera.height()) {
    check.size_mismatch = "camera_info image size " + size(c.width(), c.height()) + " differs from the rig's " +
                          size(rig_camera.width(), rig_camera.height()) + " (camera.width, camera.height of '" + rig_source +
                          "'): the rig's views do not describe these images";
    return check;
  }
  auto differs = [&](const char* name, double info_value, double rig_value, double tolerance) {
    if (std::abs(info_value - rig_value) <= tolerance) return;
    char text[256];
    std::snprintf(text, sizeof text, "camera_info %s %.6g differs from the rig's %.6g ('%s')", name, info_value, rig_value,
                  rig_source.c_str());
    check.warnings.push_back(text);
  };
  differs("fx", c.fx(), rig_camera.fx(), kCameraInfoFocalTolerance * rig_camera.fx());
  differs("fy", c.fy(), rig_camera.fy(), kCameraInfoFocalTolerance * rig_camera.fy());
  differs("cx", c.cx(), rig_camera.cx(), kCameraInfoPrincipalPointTolerancePx);
  differs("cy", c.cy(), rig_camera.cy(), kCameraInfoPrincipalPointTolerancePx);
  static const char* const kD[5] = {"D[0] (k1)", "D[1] (k2)", "D[2] (p1)", "D[3] (p2)", "D[4] (k3)"};
  for (int i = 0; i < 5; ++i) differs(kD[i], c.D()[i], rig_camera.D()[i], kCameraInfoDistortionTolerance);
  return check;
}

geometry_msgs::Transform toTransformMsg(const Eigen::Isometry3d& pose) {
  geometry_msgs::Transform t;
  t.translation.x = pose.translation().x();
  t.translation.y = pose.translation().y();
  t.translation.z = pose.translation().z();
  const Eigen::Quaterniond q(pose.rotation());
  t.rotation.x = q.x();
  t.rotation.y = q.y();
  t.rotation.z = q.z();
  t.rotation.w = q.w();
  return t;
}

Eigen::Isometry3d fromTransformMsg(const geometry_msgs::Transform& msg) {
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.translate(Eigen::Vector3d(msg.translation.x, msg.translation.y, msg.translation.z));
  pose.rotate(Eigen::Quaterniond(msg.rotation.w, msg.rotation.x, msg.rotation.y, msg.rotation.z).normalized());
  return pose;
}

geometry_msgs::PoseStamped toPoseStamped(const Eigen::Isometry3d& pose, const std_msgs::Header& header) {
  const geometry_msgs::Transform t = toTransformMsg(pose);
  geometry_msgs::PoseStamped out;
  out.header = header;
  out.pose.position.x = t.translation.x;
  out.pose.position.y = t.translation.y;
  out.pose.position.z = t.translation.z;
  out.pose.orientation = t.rotation;
  return out;
}

HeadPose toHeadPoseMsg(const core::HeadPoseEstimate& estimate, const std_msgs::Header& header, const std::string& head_frame) {
  HeadPose out;
  out.header = header;
  out.frame = estimate.frame;
  out.child_frame_id = head_frame;
  switch (estimate.status) {
    case core::HeadPoseStatus::Measured: out.status = HeadPose::TRACKING; break;
    case core::HeadPoseStatus::Predicted: out.status = HeadPose::PREDICTED; break;
    case core::HeadPoseStatus::Lost: out.status = HeadPose::LOST; break;
  }
  out.pose = toPoseStamped(estimate.pose, header).pose;  // NaN while lost
  if (estimate.status == core::HeadPoseStatus::Measured) out.head_marker_ids = estimate.used_marker_ids;
  out.num_head_markers = static_cast<std::uint32_t>(estimate.num_head_markers);
  out.residual = estimate.has_fit ? estimate.fit_rms : std::numeric_limits<double>::quiet_NaN();
  out.fit_rejected = estimate.fit_rejected;
  out.rejection = core::headFitRejectionName(estimate.rejection);
  out.facial_support = estimate.facial_support;
  return out;
}

Eigen::Isometry3d fromPoseMsg(const geometry_msgs::Pose& msg) {
  geometry_msgs::Transform t;
  t.translation.x = msg.position.x;
  t.translation.y = msg.position.y;
  t.translation.z = msg.position.z;
  t.rotation = msg.orientation;
  return fromTransformMsg(t);
}

}  // namespace conversions
}  // namespace mirror_mocap
