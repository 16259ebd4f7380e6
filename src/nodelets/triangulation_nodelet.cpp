// TriangulationNodelet: 2D blobs -> 3D candidates through mirrored epipolar bands
// (core::CandidateTriangulator).
//   subscribes  blobs (mirror_mocap/Blobs), camera/camera_info (intrinsics);
//               for the depth gate, the graph's own later outputs: markers (mirror_mocap/MarkerArray,
//               head frame) and head_pose (geometry_msgs/PoseStamped, camera frame) of a frame
//               bound the next frames' pairs to the depths of the face, moved on with the head's
//               motion since the head pose before
//   publishes   candidates (mirror_mocap/Candidates; the blobs' stamp, frame_id = camera frame)
//   parameters  ~rig_file (mirrors, face box), ~band_px (1.5), ~three_view (true),
//               ~face_box_margin (0.0 m), ~depth_gate_margin (0.005 m; 0: off),
//               ~depth_gate_face_speed (0.15 m/s), ~depth_gate_cell_px (12),
//               ~depth_gate_max_age (0.2 s), ~queue_size (5)
#include <diagnostic_updater/diagnostic_updater.h>
#include <nodelet/nodelet.h>
#include <pluginlib/class_list_macros.hpp>
#include <ros/ros.h>

#include <geometry_msgs/PoseStamped.h>

#include <boost/thread/mutex.hpp>

#include <cmath>
#include <cstdio>
#include <deque>
#include <memory>
#include <string>

#include "mirror_mocap/ros/startup_failure.h"
#include "mirror_mocap/Blobs.h"
#include "mirror_mocap/Candidates.h"
#include "mirror_mocap/MarkerArray.h"
#include "mirror_mocap/core/depth_gate.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/triangulation.h"
#include "mirror_mocap/ros/conversions.h"
#include "mirror_mocap/ros/package_paths.h"
#include "mirror_mocap/ros/frame_rejection.h"
#include "mirror_mocap/ros/frame_statistics.h"
#include "mirror_mocap/ros/stamp_order.h"

namespace mirror_mocap {

class TriangulationNodelet : public nodelet::Nodelet {
 private:
  void onInit() override;
  void onBlobs(const BlobsConstPtr& blobs);
  void onCameraInfo(const sensor_msgs::CameraInfoConstPtr& info);
  void onHeadPose(const geometry_msgs::PoseStampedConstPtr& pose);
  void onMarkers(const MarkerArrayConstPtr& markers);
  // Turns the pending markers into the triangulator's depth prior once the head pose of their
  // frame is known (mutex_ held).
  void updateDepthPrior();
  void onTimer(const ros::WallTimerEvent&);
  void diagnose(diagnostic_updater::DiagnosticStatusWrapper& status);
  // Why a Blobs message cannot be used, or empty when it can.
  std::string checkBlobs(const Blobs& blobs) const;
  void reject(const std::string& topic, const std::string& reason);
  // A fatal start-up error: logged, and reported on /diagnostics at ERROR.
  void fail(const std::string& why) {
    NODELET_FATAL("%s; not subscribing", why.c_str());
    startup_failure_.report(getNodeHandle(), getPrivateNodeHandle(), getName(), "candidate triangulation", why);
  }

  boost::mutex mutex_;
  core::RigConfig rig_;
  core::TriangulationOptions options_;
  std::unique_ptr<core::CandidateTriangulator> triangulator_;  // built from the first camera_info
  sensor_msgs::CameraInfo last_info_;
  std::string camera_frame_;
  ros::Subscriber blobs_sub_, info_sub_, markers_sub_, head_pose_sub_;
  ros::Publisher candidates_pub_;
  std::unique_ptr<diagnostic_updater::Updater> diagnostics_;
  ros::WallTimer timer_;
  StartupFailure startup_failure_;

  std::uint64_t good_frames_ = 0;
  FrameStatistics stats_;                          // input rate, time per frame, skipped frames by reason
  FrameRejection rejection_{2.0};                  // frames skipped, the last error; a reason logged every 2 s at most
  StampOrderGuard blobs_order_, head_pose_order_;  // strays dropped, restarts let through
  std::size_t last_candidates_ = 0, last_two_view_ = 0, last_three_view_ = 0;
  // Depth gate: the last head poses (camera <- head) by stamp, the markers waiting for theirs.
  std::deque<geometry_msgs::PoseStampedConstPtr> head_poses_;
  MarkerArrayConstPtr pending_markers_;
  core::DepthGateFeedback depth_gate_;
  std::uint64_t gated_frames_ = 0, priors_ = 0, priors_without_pose_ = 0;
  double last_bounded_fraction_ = 0.0;
  double last_gate_half_width_ = 0.0;
  std::string rig_file_;
  std::string info_error_;                  // why there is no calibration to use (empty: none came yet)
  std::uint64_t malformed_infos_ = 0;       // camera_info messages skipped
  std::string last_info_problem_;           // why the last one was
  bool info_skipped_now_ = false;           // the latest camera_info was skipped
  std::vector<std::string> info_warnings_;  // the calibration in use vs the rig's
};

void TriangulationNodelet::onInit() {
  ros::NodeHandle& nh = getNodeHandle();
  ros::NodeHandle& pnh = getPrivateNodeHandle();
  const std::string rig_file = pnh.param<std::string>("rig_file", defaultConfigFile("rig.yaml"));
  rig_file_ = rig_file;
  try {
    rig_ = core::loadRig(rig_file);
  } catch (const std::exception& e) {
    fail(std::string("parameter ~rig_file: ") + e.what());
    return;
  }
  options_.band_px = pnh.param("band_px", options_.band_px);
  options_.three_view = pnh.param("three_view", options_.three_view);
  options_.face_box_margin = pnh.param("face_box_margin", options_.face_box_margin);
  options_.depth_gate_margin = pnh.param("depth_gate_margin", options_.depth_gate_margin);
  options_.depth_gate_face_speed = pnh.param("depth_gate_face_speed", options_.depth_gate_face_speed);
  options_.depth_gate_cell_px = pnh.param("depth_gate_cell_px", options_.depth_gate_cell_px);
  options_.depth_gate_max_age = pnh.param("depth_gate_max_age", options_.depth_gate_max_age);
  const int queue_size = pnh.param("queue_size", 5);
  try {
    core::validateTriangulationOptions(options_);
    // Built once with the rig's own camera, so that bad mirrors are reported now.
    triangulator_ = std::make_unique<core::CandidateTriangulator>(rig_, options_);
    triangulator_.reset();
  } catch (const std::exception& e) {
    fail(std::string("parameter ~") + e.what());
    return;
  }
  if (queue_size < 1) {
    fail("parameter ~queue_size must be >= 1, got " + std::to_string(queue_size));
    return;
  }
  camera_frame_ = rig_.camera_frame;
  char gate[64] = "off";
  if (options_.depth_gate_margin > 0.0) {
    std::snprintf(gate, sizeof gate, "+-(%.3f m + %.3f m/s * dt)", options_.depth_gate_margin, options_.depth_gate_face_speed);
  }
  NODELET_INFO("triangulating with band %.2f px, %s, depth gate %s, rig '%s'", options_.band_px,
               options_.three_view ? "3-view candidates on" : "2-view only", gate, rig_file.c_str());

  diagnostics_ = std::make_unique<diagnostic_updater::Updater>(nh, pnh, getName());
  diagnostics_->setHardwareID("mirror_mocap_triangulation");
  diagnostics_->add("candidate triangulation", this, &TriangulationNodelet::diagnose);

  candidates_pub_ = nh.advertise<Candidates>("candidates", queue_size);
  info_sub_ = nh.subscribe("camera/camera_info", 1, &TriangulationNodelet::onCameraInfo, this);
  blobs_sub_ = nh.subscribe("blobs", queue_size, &TriangulationNodelet::onBlobs, this);
  if (options_.depth_gate_margin > 0.0) {
    head_pose_sub_ = nh.subscribe("head_pose", 10, &TriangulationNodelet::onHeadPose, this);
    markers_sub_ = nh.subscribe("markers", 2, &TriangulationNodelet::onMarkers, this);
  }
  timer_ = nh.createWallTimer(ros::WallDuration(0.5), &TriangulationNodelet::onTimer, this);
}

// Drives the diagnostics (published at ~diagnostic_period); never called with mutex_ held, as
// diagnose() takes it.
void TriangulationNodelet::onTimer(const ros::WallTimerEvent&) { diagnostics_->update(); }

void TriangulationNodelet::onCameraInfo(const sensor_msgs::CameraInfoConstPtr& info) {
  boost::mutex::scoped_lock lock(mutex_);
  // Rebuild only when the calibration changes.
  if (triangulator_ && info->K == last_info_.K && info->D == last_info_.D && info->width == last_info_.width &&
      info->height == last_info_.height && info->distortion_model == last_info_.distortion_model) {
    if (!info->header.frame_id.empty()) camera_frame_ = info->header.frame_id;
    info_skipped_now_ = false;
    return;
  }
  const conversions::CameraInfoCheck check = conversions::checkCameraInfo(*info, rig_.camera, rig_file_);
  const std::string topic = info_sub_.getTopic();
  if (!check.malformed.empty()) {
    // Skipped and counted; the calibration used before (if any) stays.
    ++malformed_infos_;
    last_info_problem_ = check.malformed;
    info_skipped_now_ = true;
    if (!triangulator_) info_error_ = "camera/camera_info: " + check.malformed;
    NODELET_ERROR_THROTTLE(2.0, "topic %s: %s; message skipped (%s)", topic.c_str(), check.malformed.c_str(),
                           triangulator_ ? "keeping the previous calibration" : "no calibration yet: frames skipped");
    return;
  }
  if (!check.size_mismatch.empty()) {
    triangulator_.reset();
    last_info_.width = last_info_.height = 0;
    info_error_ = "camera/camera_info: " + check.size_mismatch;
    NODELET_ERROR_THROTTLE(2.0, "topic %s: %s; frames skipped", topic.c_str(), check.size_mismatch.c_str());
    return;
  }
  try {
    triangulator_ =
        std::make_unique<core::CandidateTriangulator>(check.camera, rig_.left_mirror, rig_.right_mirror, rig_.face_box, options_);
    last_info_ = *info;
    if (!info->header.frame_id.empty()) camera_frame_ = info->header.frame_id;
    info_warnings_ = check.warnings;
    for (const std::string& w : check.warnings) NODELET_WARN("topic %s: %s", topic.c_str(), w.c_str());
    info_error_.clear();
    info_skipped_now_ = false;
  } catch (const std::exception& e) {
    triangulator_.reset();
    info_error_ = std::string("camera/camera_info: ") + e.what();
    NODELET_ERROR_THROTTLE(2.0, "topic camera/camera_info: %s; skipping frames until a valid one arrives", e.what());
  }
}

void TriangulationNodelet::onHeadPose(const geometry_msgs::PoseStampedConstPtr& pose) {
  boost::mutex::scoped_lock lock(mutex_);
  // Time went back (a bag loops): the older poses belong to another pass. A single stray pose is
  // dropped instead.
  const StampOrderGuard::Verdict order = head_pose_order_.check(pose->header.stamp, ros::Time::now());
  if (order == StampOrderGuard::Verdict::Stray) return;
  if (order == StampOrderGuard::Verdict::Restart) head_poses_.clear();
  head_poses_.push_back(pose);
  if (head_poses_.size() > 16) head_poses_.pop_front();
  updateDepthPrior();
}

void TriangulationNodelet::onMarkers(const MarkerArrayConstPtr& markers) {
  boost::mutex::scoped_lock lock(mutex_);
  pending_markers_ = markers;
  updateDepthPrior();
}

void TriangulationNodelet::updateDepthPrior() {
  if (!pending_markers_ || !triangulator_) return;
  const MarkerArray& markers = *pending_markers_;
  Eigen::Isometry3d camera_from_markers = Eigen::Isometry3d::Identity();
  core::DepthGateFeedback::PreviousPose previous_pose;
  bool have_previous = false;
  if (markers.header.frame_id != camera_frame_) {
    // The head pose of the markers' own frame; none yet: wait for it, unless a later one came
    // (the head was lost in that frame, and so is the prior). The pose before it gives the head's
    // motion.
    const geometry_msgs::PoseStamped* match = nullptr;
    const geometry_msgs::PoseStamped* previous = nullptr;
    for (std::size_t i = 0; i < head_poses_.size(); ++i) {
      const geometry_msgs::PoseStamped& p = *head_poses_[i];
      if (p.header.stamp == markers.header.stamp && p.header.frame_id == camera_frame_) {
        match = &p;
        previous = i > 0 && head_poses_[i - 1]->header.frame_id == camera_frame_ ? head_poses_[i - 1].get() : nullptr;
      }
    }
    if (!match) {
      if (!head_poses_.empty() && head_poses_.back()->header.stamp > markers.header.stamp) {
        ++priors_without_pose_;
        pending_markers_.reset();
      }
      return;
    }
    camera_from_markers = conversions::fromPoseMsg(match->pose);
    if (previous) {
      previous_pose.camera_from_head = conversions::fromPoseMsg(previous->pose);
      previous_pose.seconds_before = (match->header.stamp - previous->header.stamp).toSec();
      have_previous = true;
    }
  }
  depth_gate_.feed(conversions::fromMsg(markers), camera_from_markers, markers.header.stamp.toSec(),
                   have_previous ? &previous_pose : nullptr, *triangulator_);
  ++priors_;
  pending_markers_.reset();
}

std::string TriangulationNodelet::checkBlobs(const Blobs& blobs) const {
  const int w = triangulator_->camera().width(), h = triangulator_->camera().height();
  if ((blobs.image_width != 0 || blobs.image_height != 0) &&
      (static_cast<int>(blobs.image_width) != w || static_cast<int>(blobs.image_height) != h)) {
    return "image size " + std::to_string(blobs.image_width) + "x" + std::to_string(blobs.image_height) +
           " differs from camera_info's " + std::to_string(w) + "x" + std::to_string(h);
  }
  for (std::size_t i = 0; i < blobs.blobs.size(); ++i) {
    const Blob2D& b = blobs.blobs[i];
    if (!std::isfinite(b.x) || !std::isfinite(b.y)) return "blob " + std::to_string(i) + " has a non-finite centroid";
    if (b.view > Blob2D::VIEW_RIGHT_MIRROR) {
      return "blob " + std::to_string(i) + " has an unknown view " + std::to_string(b.view);
    }
  }
  return {};
}

void TriangulationNodelet::reject(const std::string& topic, const std::string& reason) {
  // The caller holds mutex_, so the diagnostics show the error at their next update.
  const FrameRejection::Verdict verdict = rejection_.reject(stats_, topic, reason);
  if (verdict.log) NODELET_ERROR("%s", verdict.message.c_str());
}

void TriangulationNodelet::onBlobs(const BlobsConstPtr& msg) {
  boost::mutex::scoped_lock lock(mutex_);
  stats_.received();
  const ros::WallTime work_start = ros::WallTime::now();
  if (!triangulator_) {
    reject(info_sub_.getTopic(),
           info_error_.empty() ? std::string("no camera_info received yet") : "no valid camera_info (" + info_error_ + ")");
    return;
  }
  const std::string problem = checkBlobs(*msg);
  if (!problem.empty()) {
    reject(blobs_sub_.getTopic(), problem);
    return;
  }
  // A single out-of-order Blobs message is dropped (it would clear the depth gate); a restart
  // (bag loop) goes through, and the triangulator drops its prior by itself.
  if (blobs_order_.check(msg->header.stamp, ros::Time::now()) == StampOrderGuard::Verdict::Stray) {
    stats_.skipped(blobs_sub_.getTopic(), "out of order (stamp not after the last)");
    NODELET_WARN_THROTTLE(5.0, "topic %s: stamp %.6f is not after the previous one; message dropped",
                          blobs_sub_.getTopic().c_str(), msg->header.stamp.toSec());
    return;
  }
  const core::BlobFrame frame = conversions::fromMsg(*msg);
  core::CandidateFrame candidates;
  triangulator_->triangulate(frame, candidates);
  boost::shared_ptr<Candidates> out = boost::make_shared<Candidates>();
  conversions::toMsg(candidates, *out);
  out->header.stamp = msg->header.stamp;
  out->header.seq = msg->header.seq;
  out->header.frame_id = camera_frame_;
  out->frame = msg->frame;
  candidates_pub_.publish(out);
  ++good_frames_;
  stats_.processed((ros::WallTime::now() - work_start).toSec());
  rejection_.clear();
  last_candidates_ = candidates.candidates.size();
  const core::TriangulationStats& stats = triangulator_->lastStats();
  last_two_view_ = static_cast<std::size_t>(stats.two_view);
  last_three_view_ = static_cast<std::size_t>(stats.three_view);
  gated_frames_ += stats.depth_gate ? 1 : 0;
  last_bounded_fraction_ = stats.depthBoundedFraction();
  if (stats.depth_gate) last_gate_half_width_ = stats.depth_gate_half_width;
}

void TriangulationNodelet::diagnose(diagnostic_updater::DiagnosticStatusWrapper& status) {
  boost::mutex::scoped_lock lock(mutex_);
  if (!rejection_.lastError().empty()) {
    status.summary(diagnostic_msgs::DiagnosticStatus::ERROR, rejection_.lastError());
  } else if (!triangulator_ && !info_error_.empty()) {
    status.summary(diagnostic_msgs::DiagnosticStatus::ERROR, info_error_);
  } else if (!triangulator_) {
    status.summary(diagnostic_msgs::DiagnosticStatus::WARN, "waiting for camera/camera_info");
  } else if (good_frames_ == 0) {
    status.summary(diagnostic_msgs::DiagnosticStatus::WARN, "no blobs received yet");
  } else {
    status.summary(diagnostic_msgs::DiagnosticStatus::OK, "triangulating");
  }
  if (triangulator_ && info_skipped_now_) {
    status.mergeSummary(diagnostic_msgs::DiagnosticStatus::WARN,
                        "camera/camera_info skipped (" + last_info_problem_ + "); using the previous calibration");
  }
  stats_.addStaleness(status);
  status.add("band_px", options_.band_px);
  status.add("good frames", good_frames_);
  status.add("skipped frames", rejection_.rejected());
  status.add("candidates (last frame)", last_candidates_);
  status.add("2-view candidates (last frame)", last_two_view_);
  status.add("3-view candidates (last frame)", last_three_view_);
  status.add("depth gate margin (m; 0: off)", options_.depth_gate_margin);
  status.add("depth gate face speed (m/s)", options_.depth_gate_face_speed);
  status.add("depth gate half-width (m, last gated frame)", last_gate_half_width_);
  status.add("depth-gated frames", gated_frames_);
  status.add("frontal blobs depth-bounded (last frame)", last_bounded_fraction_);
  status.add("depth priors received", priors_);
  status.add("depth priors without a head pose", priors_without_pose_);
  status.add("camera_info messages skipped (malformed)", malformed_infos_);
  if (!last_info_problem_.empty()) status.add("last skipped camera_info", last_info_problem_);
  for (std::size_t i = 0; i < info_warnings_.size(); ++i)
    status.add("camera_info vs rig " + std::to_string(i + 1), info_warnings_[i]);
  stats_.addTo(status);
  blobs_order_.addTo(status, blobs_sub_.getTopic());
  if (head_pose_sub_) head_pose_order_.addTo(status, head_pose_sub_.getTopic());
}

}  // namespace mirror_mocap

PLUGINLIB_EXPORT_CLASS(mirror_mocap::TriangulationNodelet, nodelet::Nodelet)
