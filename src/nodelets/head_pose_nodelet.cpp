// HeadPoseNodelet: 3D candidates (camera frame) -> head pose on tf2 and as PoseStamped, plus the
// candidates re-expressed in the head frame. The maths is core::HeadPoseEstimator.
//
// Subscribes  candidates        (mirror_mocap/Candidates, camera optical frame)
//             ~layout_topic     (mirror_mocap/MarkerArray, latched: the layout, when no ~layout_file is
//                               given; from the tracking stage's initialisation; candidates are
//                               skipped until it came)
// Publishes   tf2               camera_frame -> head_frame (Measured or Predicted only)
//             head_pose         (geometry_msgs/PoseStamped, camera_frame; Measured or Predicted only)
//             head_pose_status  (mirror_mocap/HeadPose, every frame: status, pose, head markers used,
//                               residual, why a fit was rejected)
//             candidates_head   (mirror_mocap/Candidates, head_frame; empty while the head is lost)
//             /diagnostics      status, valid head markers (WARN below 4, ERROR below 3), fit residual,
//                               filter noise
// All outputs carry the input stamp.
#include <diagnostic_updater/diagnostic_updater.h>
#include <geometry_msgs/PoseStamped.h>
#include <geometry_msgs/TransformStamped.h>
#include <nodelet/nodelet.h>
#include <pluginlib/class_list_macros.hpp>
#include <ros/ros.h>
#include <tf2_ros/transform_broadcaster.h>

#include <cmath>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>

#include "mirror_mocap/ros/startup_failure.h"
#include "mirror_mocap/Candidates.h"
#include "mirror_mocap/HeadPose.h"
#include "mirror_mocap/MarkerArray.h"
#include "mirror_mocap/core/head_pose.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/ros/conversions.h"
#include "mirror_mocap/ros/frame_rejection.h"
#include "mirror_mocap/ros/frame_statistics.h"
#include "mirror_mocap/ros/stamp_order.h"

namespace mirror_mocap {

class HeadPoseNodelet : public nodelet::Nodelet {
 private:
  void onInit() override {
    ros::NodeHandle& nh = getNodeHandle();
    ros::NodeHandle& pnh = getPrivateNodeHandle();

    std::string layout_file;
    pnh.param<std::string>("layout_file", layout_file, "");
    pnh.param<std::string>("layout_topic", layout_topic_, "");
    if (layout_file.empty() && layout_topic_.empty()) {
      fail(
          "parameter ~layout_file is required (a marker layout YAML with head markers) unless ~layout_topic names the "
          "topic the layout comes on");
      return;
    }
    pnh.param<std::string>("camera_frame", camera_frame_, "camera_optical_frame");
    pnh.param<std::string>("head_frame", head_frame_, "head");
    pnh.param("publish_tf", publish_tf_, true);
    if (camera_frame_.empty() || head_frame_.empty() || camera_frame_ == head_frame_) {
      fail("parameters ~camera_frame ('" + camera_frame_ + "') and ~head_frame ('" + head_frame_ +
           "') must be non-empty and differ");
      return;
    }

    core::HeadPoseParams params;
    pnh.param("search_radius", params.search_radius, params.search_radius);
    pnh.param("rigidity_tolerance", params.rigidity_tolerance, params.rigidity_tolerance);
    pnh.param("max_marker_residual", params.max_marker_residual, params.max_marker_residual);
    pnh.param("acquire_tolerance", params.acquire_tolerance, params.acquire_tolerance);
    pnh.param("min_markers", params.min_markers, params.min_markers);
    pnh.param("search_sigma", params.search_sigma, params.search_sigma);
    pnh.param("max_search_radius", params.max_search_radius, params.max_search_radius);
    pnh.param("min_spread", params.min_spread, params.min_spread);
    pnh.param("max_fit_rms", params.max_fit_rms, params.max_fit_rms);
    pnh.param("gate_sigma", params.gate_sigma, params.gate_sigma);
    pnh.param("trusted_markers", params.trusted_markers, params.trusted_markers);
    pnh.param("support_radius", params.support_radius, params.support_radius);
    pnh.param("min_support", params.min_support, params.min_support);
    pnh.param("max_unsupported_frames", params.max_unsupported_frames, params.max_unsupported_frames);
    pnh.param("min_markers_acquire", params.min_markers_acquire, params.min_markers_acquire);
    pnh.param("max_frames_without_fit", params.max_frames_without_fit, params.max_frames_without_fit);
    pnh.param("acquire_after_misses", params.acquire_after_misses, params.acquire_after_misses);
    int max_acquire_tests = static_cast<int>(params.max_acquire_tests);
    pnh.param("max_acquire_tests", max_acquire_tests, max_acquire_tests);
    params.max_acquire_tests = max_acquire_tests;
    bool adaptive = true;
    pnh.param("adaptive_noise", adaptive, adaptive);
    for (auto& f : params.filters) f.adaptive.enabled = adaptive;

    params_ = params;
    try {
      if (!layout_file.empty()) {
        const core::MarkerLayout layout = core::loadLayout(layout_file, 254, true);
        estimator_ = std::make_unique<core::HeadPoseEstimator>(layout, params);
      }  // else: the parameters are checked with the layout when it comes
    } catch (const std::exception& e) {
      // Parameter errors name the HeadPoseParams field, which is the parameter's name.
      fail("parameter ~layout_file '" + layout_file + "' or head pose parameters unusable: " + e.what());
      return;
    }

    updater_ = std::make_unique<diagnostic_updater::Updater>(nh, pnh, getName());
    updater_->setHardwareID(camera_frame_);
    updater_->add("head pose", this, &HeadPoseNodelet::diagnose);

    pose_pub_ = nh.advertise<geometry_msgs::PoseStamped>("head_pose", 10);
    status_pub_ = nh.advertise<HeadPose>("head_pose_status", 10);
    head_candidates_pub_ = nh.advertise<Candidates>("candidates_head", 10);
    if (publish_tf_) broadcaster_ = std::make_unique<tf2_ros::TransformBroadcaster>();
    diag_timer_ = nh.createWallTimer(ros::WallDuration(0.5), [this](const ros::WallTimerEvent&) {
      std::lock_guard<std::mutex> lock(mutex_);
      updater_->update();
    });
    // Subscribed now even while the layout is awaited: a subscription made later, from the layout's
    // callback, can be lost. The tracking stage drops its own subscription to `candidates` when it
    // publishes the layout, and roscpp shares one subscription per topic within a process, so a
    // callback added while the last other one is being removed goes with it.
    sub_ = nh.subscribe("candidates", 10, &HeadPoseNodelet::onCandidates, this);
    if (!estimator_) {
      layout_sub_ = nh.subscribe(layout_topic_, 1, &HeadPoseNodelet::onLayout, this);
      NODELET_INFO("head pose: waiting for the layout on %s, %s -> %s", layout_sub_.getTopic().c_str(), camera_frame_.c_str(),
                   head_frame_.c_str());
      return;
    }
    NODELET_INFO("head pose: %zu head markers from '%s', %s -> %s", estimator_->headMarkerIndices().size(), layout_file.c_str(),
                 camera_frame_.c_str(), head_frame_.c_str());
  }

  // ~layout_topic: the layout, then the candidates. An unusable one is reported and the next is
  // awaited; a new one (the tracking stage started again and initialised another) replaces it.
  void onLayout(const MarkerArray::ConstPtr& msg) {
    std::lock_guard<std::mutex> lock(mutex_);
    const std::string source = "the layout on " + layout_sub_.getTopic();
    try {
      const core::MarkerLayout layout = conversions::layoutFromMsg(*msg);
      core::validateLayout(layout, 254, true, source);
      estimator_ = std::make_unique<core::HeadPoseEstimator>(layout, params_);
    } catch (const std::exception& e) {
      layout_error_ = e.what();
      NODELET_ERROR("%s or the head pose parameters unusable: %s; waiting for another layout", source.c_str(), e.what());
      updater_->force_update();
      return;
    }
    layout_error_.clear();
    has_last_ = false;
    NODELET_INFO("head pose: %zu head markers from %s", estimator_->headMarkerIndices().size(), source.c_str());
    updater_->force_update();
  }

  // A fatal start-up error: logged, and reported on /diagnostics at ERROR.
  void fail(const std::string& why) {
    NODELET_FATAL("%s; not subscribing", why.c_str());
    startup_failure_.report(getNodeHandle(), getPrivateNodeHandle(), getName(), "head pose", why);
  }

  // The input frame skipped (FrameRejection); counted_as: see FrameRejection::reject.
  void reject(const std::string& reason, const std::string& counted_as = std::string()) {
    bad_input_ = reason;
    const FrameRejection::Verdict verdict = rejection_.reject(stats_, sub_.getTopic(), reason, counted_as);
    if (verdict.log) NODELET_ERROR("%s", verdict.message.c_str());
    updater_->force_update();
  }

  void onCandidates(const Candidates::ConstPtr& msg) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!estimator_) return;  // no layout yet: the diagnostics say that it is awaited
    ++frames_;
    stats_.received();
    const ros::WallTime work_start = ros::WallTime::now();
    if (!msg->header.frame_id.empty() && msg->header.frame_id != camera_frame_) {
      return reject("frame_id '" + msg->header.frame_id + "' is not ~camera_frame '" + camera_frame_ + "'",
                    "frame_id is not ~camera_frame");
    }
    for (const Candidate& c : msg->candidates) {
      if (!std::isfinite(c.position.x) || !std::isfinite(c.position.y) || !std::isfinite(c.position.z)) {
        return reject("a candidate position is not finite");
      }
    }
    // A single out-of-order message is dropped; a real restart (bag loop) goes on to reset the
    // filter (the estimator resets on a stamp that is not after the last).
    if (order_.check(msg->header.stamp, ros::Time::now()) == StampOrderGuard::Verdict::Stray) {
      NODELET_WARN_THROTTLE(5.0, "topic %s: stamp %.6f is not after the previous one; message dropped (%llu so far)",
                            sub_.getTopic().c_str(), msg->header.stamp.toSec(),
                            static_cast<unsigned long long>(order_.dropped()));
      stats_.skipped(sub_.getTopic(), "out of order (stamp not after the last)");
      return;
    }
    core::HeadPoseEstimate est;
    try {
      est = estimator_->process(conversions::fromMsg(*msg));
    } catch (const std::exception& e) {
      return reject(e.what());
    }
    bad_input_.clear();
    if (est.was_reset) {
      ++resets_;
      NODELET_WARN("topic %s: stamps went back to %.6f (bag loop or restart): head pose filter reset", sub_.getTopic().c_str(),
                   msg->header.stamp.toSec());
    }
    last_ = est;
    has_last_ = true;
    if (est.acquired) ++acquisitions_;

    if (est.status != core::HeadPoseStatus::Lost) {
      const geometry_msgs::Transform tf = conversions::toTransformMsg(est.pose);
      if (broadcaster_) {
        geometry_msgs::TransformStamped ts;
        ts.header.stamp = msg->header.stamp;
        ts.header.frame_id = camera_frame_;
        ts.child_frame_id = head_frame_;
        ts.transform = tf;
        broadcaster_->sendTransform(ts);
      }
      std_msgs::Header pose_header;
      pose_header.stamp = msg->header.stamp;
      pose_header.frame_id = camera_frame_;
      auto pose = boost::make_shared<geometry_msgs::PoseStamped>(conversions::toPoseStamped(est.pose, pose_header));
      pose_pub_.publish(pose);
    }

    std_msgs::Header status_header;
    status_header.stamp = msg->header.stamp;
    status_header.frame_id = camera_frame_;
    status_pub_.publish(boost::make_shared<HeadPose>(conversions::toHeadPoseMsg(est, status_header, head_frame_)));

    auto head = boost::make_shared<Candidates>();
    if (est.status != core::HeadPoseStatus::Lost) {
      conversions::toMsg(core::toHeadFrame(conversions::fromMsg(*msg), est.pose), *head);
    }
    head->frame = msg->frame;  // lost: no candidates, as none can be placed in the head frame
    head->header.stamp = msg->header.stamp;
    head->header.frame_id = head_frame_;
    head_candidates_pub_.publish(head);
    stats_.processed((ros::WallTime::now() - work_start).toSec());
    updater_->update();
  }

  void diagnose(diagnostic_updater::DiagnosticStatusWrapper& stat) {
    diagnoseFrames(stat);
    stats_.addStaleness(stat);
  }

  void diagnoseFrames(diagnostic_updater::DiagnosticStatusWrapper& stat) {
    if (!estimator_) {
      stat.add("layout topic", layout_sub_.getTopic());
      stat.summary(diagnostic_msgs::DiagnosticStatus::WARN,
                   layout_error_.empty() ? "waiting for the layout on " + layout_sub_.getTopic()
                                         : "the layout on " + layout_sub_.getTopic() + " is unusable: " + layout_error_);
      return;
    }
    stat.add("frames", frames_);
    stat.add("acquisitions (full searches that locked)", acquisitions_);
    stat.add("filter resets (stamp went backwards)", resets_);
    order_.addTo(stat, sub_.getTopic());
    stats_.addTo(stat);
    if (!bad_input_.empty()) {
      stat.summary(diagnostic_msgs::DiagnosticStatus::ERROR, "bad input on " + sub_.getTopic() + ": " + bad_input_);
      return;
    }
    if (!has_last_) {
      stat.summary(diagnostic_msgs::DiagnosticStatus::WARN, "no candidates received yet");
      return;
    }
    const core::HeadPoseEstimate& e = last_;
    stat.add("status", core::headPoseStatusName(e.status));
    stat.add("head markers", e.num_head_markers);
    stat.add("matched head markers", e.num_matched);
    stat.add("valid head markers", e.num_valid);
    std::string used;
    for (std::uint32_t id : e.used_marker_ids) used += (used.empty() ? "" : " ") + std::to_string(id);
    stat.add("head marker ids used", used);
    stat.add("fit rejected", e.fit_rejected ? std::string("yes: ") + core::headFitRejectionName(e.rejection) : "no");
    stat.addf("search radius [mm]", "%.1f", e.search_radius_used * 1e3);
    stat.addf("fit residual RMS [mm]", "%.3f", e.fit_rms * 1e3);
    stat.add("frames without fit", e.frames_without_fit);
    static const char* axes[] = {"rx", "ry", "rz", "tx", "ty", "tz"};
    for (int i = 0; i < core::kNumHeadPoseAxes; ++i) {
      const double r = e.measurement_variance[static_cast<std::size_t>(i)];
      const double q = e.process_noise_density[static_cast<std::size_t>(i)];
      std::ostringstream os;
      os << "R " << r << (i < 3 ? " rad^2" : " m^2") << ", q " << q << (i < 3 ? " rad^2/s^3" : " m^2/s^3");
      stat.add(std::string("filter ") + axes[i], os.str());
    }
    // Fewer than 4 head markers leave no redundancy against a wrong candidate; fewer than 3 no fit.
    const std::string markers = std::to_string(e.num_valid) + " head markers";
    switch (e.status) {
      case core::HeadPoseStatus::Measured:
        if (e.num_valid >= 4) {
          stat.summary(diagnostic_msgs::DiagnosticStatus::OK, "measured from " + markers);
        } else {
          stat.summary(diagnostic_msgs::DiagnosticStatus::WARN, "measured from only " + markers);
        }
        break;
      case core::HeadPoseStatus::Predicted:
        stat.summary(diagnostic_msgs::DiagnosticStatus::ERROR,
                     std::string("predicted (no fit from >= 3 head markers: ") + core::headFitRejectionName(e.rejection) + ")");
        break;
      case core::HeadPoseStatus::Lost:
        stat.summary(diagnostic_msgs::DiagnosticStatus::ERROR,
                     std::string("head lost (") + core::headFitRejectionName(e.rejection) + "): no pose published");
        break;
    }
  }

  std::mutex mutex_;
  std::string camera_frame_, head_frame_;
  bool publish_tf_ = true;
  std::unique_ptr<core::HeadPoseEstimator> estimator_;
  core::HeadPoseParams params_;
  std::string layout_topic_, layout_error_;
  ros::Subscriber layout_sub_;
  std::unique_ptr<diagnostic_updater::Updater> updater_;
  std::unique_ptr<tf2_ros::TransformBroadcaster> broadcaster_;
  ros::Publisher pose_pub_, status_pub_, head_candidates_pub_;
  ros::Subscriber sub_;
  ros::WallTimer diag_timer_;
  core::HeadPoseEstimate last_;
  bool has_last_ = false;
  std::string bad_input_;
  long frames_ = 0, acquisitions_ = 0, resets_ = 0;
  FrameStatistics stats_;     // input rate, time per frame, skipped frames by reason
  FrameRejection rejection_;  // skipped frames logged per reason
  StampOrderGuard order_;     // strays dropped, restarts let through
  StartupFailure startup_failure_;
};

}  // namespace mirror_mocap

PLUGINLIB_EXPORT_CLASS(mirror_mocap::HeadPoseNodelet, nodelet::Nodelet)
