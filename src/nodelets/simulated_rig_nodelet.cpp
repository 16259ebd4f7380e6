// SimulatedRigNodelet: the simulated Mirror MoCap rig, live. Publishes at the camera rate (times
// ~rate_scale, or at ~publish_rate) what the rig's camera sees plus the exact ground truth.
//
// Publishes   camera/image_raw        (sensor_msgs/Image bgr8) + camera/camera_info (image_transport)
//             ground_truth/markers    (mirror_mocap/MarkerArray, camera frame, views = visibility bits)
//             ground_truth/blobs      (mirror_mocap/Blobs, marker_id set)
//             tf2                     camera_frame -> ~head_frame (the true head pose)
//             /diagnostics            frames published, simulation time per frame
// Parameters  ~rig_file (default: the package's config/rig.yaml), ~num_markers (300),
//             ~num_head_markers (7), ~seed (1), ~noise (2.0 grey levels), ~motion_file (""),
//             ~motion_start (0 s), ~expression ("talking"), ~frames (0 = endless), ~rate_scale (1.0),
//             ~publish_rate (0 = camera fps x rate_scale), ~interlaced (false),
//             ~head_rotation_deg (25), ~head_translation (0.03 m), ~neutral_seconds (0),
//             ~head_distance (0.55 m: the neutral head centre's distance, as simulate --head-distance),
//             ~head_frame ("head_truth"), ~layout_out ("" = do not write the layout).
// All messages of a frame carry the same stamp (the time it is published).
#include <cv_bridge/cv_bridge.h>
#include <diagnostic_updater/diagnostic_updater.h>
#include <geometry_msgs/TransformStamped.h>
#include <image_transport/image_transport.h>
#include <nodelet/nodelet.h>
#include <pluginlib/class_list_macros.hpp>
#include <ros/ros.h>
#include <tf2_ros/transform_broadcaster.h>

#include <chrono>
#include <memory>
#include <mutex>
#include <string>

#include "mirror_mocap/ros/startup_failure.h"
#include "mirror_mocap/Blobs.h"
#include "mirror_mocap/MarkerArray.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/ros/conversions.h"
#include "mirror_mocap/ros/package_paths.h"
#include "mirror_mocap/ros/frame_statistics.h"
#include "mirror_mocap/sim/simulator.h"

namespace mirror_mocap {

class SimulatedRigNodelet : public nodelet::Nodelet {
 private:
  void onInit() override {
    ros::NodeHandle& nh = getNodeHandle();
    ros::NodeHandle& pnh = getPrivateNodeHandle();

    std::string rig_file;
    pnh.param<std::string>("rig_file", rig_file, defaultConfigFile("rig.yaml"));
    sim::SimOptions o;
    int seed = static_cast<int>(o.seed);
    pnh.param("num_markers", o.num_markers, o.num_markers);
    pnh.param("num_head_markers", o.num_head_markers, o.num_head_markers);
    pnh.param("seed", seed, seed);
    pnh.param("noise", o.noise_sigma, o.noise_sigma);
    pnh.param<std::string>("motion_file", o.motion_file, "");
    pnh.param("motion_start", o.motion_start_s, o.motion_start_s);
    pnh.param<std::string>("expression", o.expression, o.expression);
    pnh.param("interlaced", o.interlaced, o.interlaced);
    pnh.param("head_rotation_deg", o.head_rotation_deg, o.head_rotation_deg);
    pnh.param("head_translation", o.head_translation_m, o.head_translation_m);
    pnh.param("head_distance", o.head_distance_m, o.head_distance_m);
    pnh.param("neutral_seconds", o.neutral_seconds, o.neutral_seconds);
    int frames = 0;
    pnh.param("frames", frames, 0);
    double rate_scale = 1.0, publish_rate = 0.0;
    pnh.param("rate_scale", rate_scale, 1.0);
    pnh.param("publish_rate", publish_rate, 0.0);
    pnh.param<std::string>("head_frame", head_frame_, "head_truth");
    std::string layout_out;
    pnh.param<std::string>("layout_out", layout_out, "");

    if (seed < 0) return fatal("~seed must be >= 0");
    if (frames < 0) return fatal("~frames must be >= 0 (0 = endless)");
    if (!(rate_scale > 0.0) || rate_scale > 100.0) return fatal("~rate_scale must be in (0, 100]");
    if (!(publish_rate >= 0.0) || publish_rate > 1000.0) return fatal("~publish_rate must be in [0, 1000] (0 = camera rate)");
    if (head_frame_.empty()) return fatal("~head_frame must not be empty");
    o.seed = static_cast<std::uint32_t>(seed);
    frames_ = static_cast<std::uint32_t>(frames);

    try {
      rig_ = core::loadRig(rig_file);
    } catch (const std::exception& e) {
      return fatal("~rig_file '" + rig_file + "' unusable: " + e.what());
    }
    if (head_frame_ == rig_.camera_frame) return fatal("~head_frame must differ from the rig's camera frame");
    usePackageDataDirectory();
    try {
      sim_ = std::make_unique<sim::Simulator>(rig_, o);
    } catch (const std::exception& e) {
      // SimOptions fields carry the parameters' names (num_markers, noise_sigma = ~noise, ...).
      return fatal(std::string("simulator parameters rejected: ") + e.what());
    }
    if (!layout_out.empty()) {
      try {
        core::saveLayout(sim_->layout(), layout_out);
      } catch (const std::exception& e) {
        return fatal("~layout_out '" + layout_out + "' cannot be written: " + e.what());
      }
    }
    info_ = conversions::toCameraInfo(rig_.camera, rig_.camera_frame);

    updater_ = std::make_unique<diagnostic_updater::Updater>(nh, pnh, getName());
    updater_->setHardwareID("simulated_rig");
    updater_->add("simulated rig", this, &SimulatedRigNodelet::diagnose);

    image_transport::ImageTransport it(nh);
    camera_pub_ = it.advertiseCamera("camera/image_raw", 2);
    markers_pub_ = nh.advertise<MarkerArray>("ground_truth/markers", 10);
    blobs_pub_ = nh.advertise<Blobs>("ground_truth/blobs", 10);
    broadcaster_ = std::make_unique<tf2_ros::TransformBroadcaster>();
    const double rate = publish_rate > 0.0 ? publish_rate : rig_.fps * rate_scale;
    timer_ = nh.createTimer(ros::Duration(1.0 / rate), &SimulatedRigNodelet::onTimer, this);
    NODELET_INFO("simulated rig: %zu markers, %dx%d, publishing at %.2f Hz%s", sim_->layout().markers.size(), rig_.camera.width(),
                 rig_.camera.height(), rate, frames_ ? "" : " (endless)");
  }

  void fatal(const std::string& what) {
    NODELET_FATAL("%s; not publishing", what.c_str());
    startup_failure_.report(getNodeHandle(), getPrivateNodeHandle(), getName(), "simulated rig", what);
  }

  void onTimer(const ros::TimerEvent&) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (frames_ > 0 && frame_ >= frames_) {
      if (!finished_) NODELET_INFO("simulated rig: all %u frames published", frames_);
      finished_ = true;
      timer_.stop();
      return;
    }
    const auto t0 = std::chrono::steady_clock::now();
    const sim::FrameTruth truth = sim_->truth(frame_);
    sim_->render(truth, image_);
    last_sim_seconds_ = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    last_visible_ = truth.numVisibleFrontalAndMirror();

    std_msgs::Header header;
    header.seq = frame_;
    header.stamp = ros::Time::now();
    header.frame_id = rig_.camera_frame;
    const sensor_msgs::ImagePtr img = cv_bridge::CvImage(header, "bgr8", image_).toImageMsg();
    const sensor_msgs::CameraInfoPtr info = boost::make_shared<sensor_msgs::CameraInfo>(info_);
    info->header = header;
    camera_pub_.publish(img, info);

    const MarkerArray::Ptr markers = boost::make_shared<MarkerArray>();
    conversions::toMsg(sim_->truthMarkers(truth), *markers);
    markers->header = header;
    markers_pub_.publish(markers);
    const Blobs::Ptr blobs = boost::make_shared<Blobs>();
    conversions::toMsg(sim_->truthBlobs(truth), *blobs);
    blobs->header = header;
    blobs_pub_.publish(blobs);

    geometry_msgs::TransformStamped head;
    head.header = header;
    head.child_frame_id = head_frame_;
    head.transform = conversions::toTransformMsg(truth.head_pose);
    broadcaster_->sendTransform(head);
    ++frame_;
    // A source: its "input" is the timer, so the rate is the publishing rate.
    stats_.received();
    stats_.processed(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    updater_->update();
  }

  void diagnose(diagnostic_updater::DiagnosticStatusWrapper& stat) {
    stat.summary(diagnostic_msgs::DiagnosticStatus::OK, finished_ ? "clip finished" : "publishing");
    stat.add("frames published", frame_);
    stat.add("frames to publish (0 = endless)", frames_);
    stats_.addTo(stat);
    stat.add("simulation time per frame (ms)", 1e3 * last_sim_seconds_);
    stat.add("markers visible frontally and in a mirror", last_visible_);
  }

  core::RigConfig rig_;
  std::unique_ptr<sim::Simulator> sim_;
  sensor_msgs::CameraInfo info_;
  std::string head_frame_;
  std::uint32_t frames_ = 0;
  std::uint32_t frame_ = 0;
  bool finished_ = false;
  double last_sim_seconds_ = 0.0;
  int last_visible_ = 0;
  cv::Mat image_;
  std::mutex mutex_;
  std::unique_ptr<diagnostic_updater::Updater> updater_;
  FrameStatistics stats_;  // publishing rate, time per frame
  image_transport::CameraPublisher camera_pub_;
  ros::Publisher markers_pub_, blobs_pub_;
  std::unique_ptr<tf2_ros::TransformBroadcaster> broadcaster_;
  ros::Timer timer_;
  StartupFailure startup_failure_;
};

}  // namespace mirror_mocap

PLUGINLIB_EXPORT_CLASS(mirror_mocap::SimulatedRigNodelet, nodelet::Nodelet)
