// ExtractionNodelet: camera image -> 2D marker blobs per view (core::MarkerExtractor).
//   subscribes  camera/image_raw + camera/camera_info (image_transport, hints from ~)
//   publishes   blobs (mirror_mocap/Blobs), blobs/debug_image (only while subscribed)
//   parameters  ~rig_file, ~colours_file; dynamic_reconfigure cfg/Extraction.cfg
#include <cv_bridge/cv_bridge.h>
#include <diagnostic_updater/diagnostic_updater.h>
#include <dynamic_reconfigure/server.h>
#include <image_transport/image_transport.h>
#include <nodelet/nodelet.h>
#include <pluginlib/class_list_macros.hpp>
#include <ros/ros.h>

#include <opencv2/imgproc.hpp>

#include <boost/thread/mutex.hpp>
#include <boost/thread/recursive_mutex.hpp>

#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "mirror_mocap/ros/startup_failure.h"
#include "mirror_mocap/Blobs.h"
#include "mirror_mocap/ExtractionConfig.h"
#include "mirror_mocap/core/extraction.h"
#include "mirror_mocap/ros/conversions.h"
#include "mirror_mocap/ros/package_paths.h"
#include "mirror_mocap/ros/frame_rejection.h"
#include "mirror_mocap/ros/frame_statistics.h"

namespace mirror_mocap {

class ExtractionNodelet : public nodelet::Nodelet {
 private:
  void onInit() override;
  void onImage(const sensor_msgs::ImageConstPtr& image, const sensor_msgs::CameraInfoConstPtr& info);
  void onCameraInfo(const sensor_msgs::CameraInfoConstPtr& info);
  void onReconfigure(ExtractionConfig& config, std::uint32_t level);
  void diagnose(diagnostic_updater::DiagnosticStatusWrapper& status);
  void onWatchdog(const ros::WallTimerEvent&);
  // Why a frame cannot be used, or empty when it can.
  // The camera_info's calibration warnings against the rig go to *warnings.
  std::string checkInput(const sensor_msgs::Image& image, const sensor_msgs::CameraInfo& info, core::PixelFormat* format,
                         std::vector<std::string>* warnings) const;
  void reject(const std::string& topic, const std::string& reason, bool count_frame = true);
  // A fatal start-up error: logged, and reported on /diagnostics at ERROR.
  void fail(const std::string& why) {
    NODELET_FATAL("%s; not subscribing", why.c_str());
    startup_failure_.report(getNodeHandle(), getPrivateNodeHandle(), getName(), "marker extraction", why);
  }

  boost::mutex mutex_;  // extractor, statistics
  std::unique_ptr<core::MarkerExtractor> extractor_;
  core::CameraModel rig_camera_;  // the rig file's, to compare camera_info with
  std::string rig_file_;
  std::vector<std::string> info_warnings_;  // the last camera_info's calibration vs the rig's
  std::unique_ptr<image_transport::ImageTransport> it_;
  image_transport::CameraSubscriber camera_sub_;
  // See images and camera_info alone (same connection as camera_sub_'s, no extra copy), to tell a
  // missing or unsynchronised camera_info from an idle camera.
  ros::Subscriber image_watch_, info_watch_;
  ros::Publisher blobs_pub_;
  image_transport::Publisher debug_pub_;
  std::unique_ptr<diagnostic_updater::Updater> diagnostics_;
  boost::recursive_mutex reconfigure_mutex_;
  std::unique_ptr<dynamic_reconfigure::Server<ExtractionConfig>> reconfigure_server_;
  ros::WallTimer watchdog_;
  StartupFailure startup_failure_;

  std::uint32_t frame_count_ = 0;
  std::uint64_t good_frames_ = 0;
  FrameStatistics stats_;     // input rate, time per frame, skipped frames by reason
  FrameRejection rejection_;  // frames skipped, the last error
  std::size_t last_blob_count_ = 0;
  ros::WallTime last_paired_time_, last_image_time_, last_info_time_, start_time_;
};

void ExtractionNodelet::onInit() {
  ros::NodeHandle& nh = getNodeHandle();
  ros::NodeHandle& pnh = getPrivateNodeHandle();
  const std::string rig_file = pnh.param<std::string>("rig_file", defaultConfigFile("rig.yaml"));
  const std::string colours_file = pnh.param<std::string>("colours_file", defaultConfigFile("colours.yaml"));
  core::RigConfig rig;
  std::vector<core::ColourClass> classes;
  try {
    rig = core::loadRig(rig_file);
    rig_camera_ = rig.camera;
    rig_file_ = rig_file;
  } catch (const std::exception& e) {
    fail(std::string("parameter ~rig_file: ") + e.what());
    return;
  }
  try {
    classes = core::loadColourClasses(colours_file);
  } catch (const std::exception& e) {
    fail(std::string("parameter ~colours_file: ") + e.what());
    return;
  }
  core::ExtractionParams params;
  params.brightness_threshold = pnh.param("brightness_threshold", params.brightness_threshold);
  params.min_area = pnh.param("min_area", params.min_area);
  params.merge_distance = pnh.param("merge_distance", params.merge_distance);
  params.split_distance = pnh.param("split_distance", params.split_distance);
  try {
    extractor_ = std::make_unique<core::MarkerExtractor>(classes, rig, params);
  } catch (const std::exception& e) {
    fail(std::string("parameter ~") + e.what());
    return;
  }
  NODELET_INFO("extracting %zu colour classes from '%s', rig '%s'", classes.size(), colours_file.c_str(), rig_file.c_str());

  diagnostics_ = std::make_unique<diagnostic_updater::Updater>(nh, pnh, getName());
  diagnostics_->setHardwareID("mirror_mocap_extraction");
  diagnostics_->add("marker extraction", this, &ExtractionNodelet::diagnose);

  reconfigure_server_ = std::make_unique<dynamic_reconfigure::Server<ExtractionConfig>>(reconfigure_mutex_, pnh);
  ExtractionConfig initial;
  initial.brightness_threshold = params.brightness_threshold;
  initial.min_area = params.min_area;
  initial.merge_distance = params.merge_distance;
  initial.split_distance = params.split_distance;
  reconfigure_server_->updateConfig(initial);
  reconfigure_server_->setCallback([this](ExtractionConfig& config, std::uint32_t level) { onReconfigure(config, level); });

  it_ = std::make_unique<image_transport::ImageTransport>(nh);
  blobs_pub_ = nh.advertise<Blobs>("blobs", 5);
  debug_pub_ = it_->advertise("blobs/debug_image", 1);
  start_time_ = ros::WallTime::now();
  info_watch_ = nh.subscribe("camera/camera_info", 1, &ExtractionNodelet::onCameraInfo, this);
  camera_sub_ = it_->subscribeCamera("camera/image_raw", 5, &ExtractionNodelet::onImage, this,
                                     image_transport::TransportHints("raw", ros::TransportHints(), pnh));
  if (camera_sub_.getTransport() == "raw") {
    image_watch_ = nh.subscribe<sensor_msgs::Image>(camera_sub_.getTopic(), 1, [this](const sensor_msgs::ImageConstPtr&) {
      boost::mutex::scoped_lock lock(mutex_);
      last_image_time_ = ros::WallTime::now();
    });
  }
  watchdog_ = nh.createWallTimer(ros::WallDuration(0.25), &ExtractionNodelet::onWatchdog, this);
}

void ExtractionNodelet::onReconfigure(ExtractionConfig& config, std::uint32_t) {
  core::ExtractionParams params;
  params.brightness_threshold = config.brightness_threshold;
  params.min_area = config.min_area;
  params.merge_distance = config.merge_distance;
  params.split_distance = config.split_distance;
  boost::mutex::scoped_lock lock(mutex_);
  try {
    extractor_->setParams(params);
  } catch (const std::exception& e) {
    NODELET_ERROR("dynamic_reconfigure: %s; keeping the previous parameters", e.what());
  }
}

void ExtractionNodelet::onCameraInfo(const sensor_msgs::CameraInfoConstPtr&) {
  boost::mutex::scoped_lock lock(mutex_);
  last_info_time_ = ros::WallTime::now();
}

// Images without a camera_info never reach onImage (subscribeCamera pairs them by stamp): report
// a missing or unsynchronised camera_info here. Also drives the diagnostics updater.
void ExtractionNodelet::onWatchdog(const ros::WallTimerEvent&) {
  diagnostics_->update();
  const ros::WallTime now = ros::WallTime::now();
  std::string reason;
  {
    boost::mutex::scoped_lock lock(mutex_);
    const bool frames_recent = !last_paired_time_.isZero() && (now - last_paired_time_).toSec() < 2.0;
    const bool info_recent = !last_info_time_.isZero() && (now - last_info_time_).toSec() < 2.0;
    const bool images_recent =
        image_watch_ ? !last_image_time_.isZero() && (now - last_image_time_).toSec() < 1.0 : camera_sub_.getNumPublishers() > 0;
    // Images arrive but none is paired with a camera_info (give the pairing a second).
    if (!images_recent || frames_recent || (now - start_time_).toSec() < 2.0) return;
    reason = info_recent ? "images and camera_info are not synchronised (no image has a camera_info with its stamp)"
                         : "camera_info missing: no camera_info for 2 s while images are published";
  }
  reject(camera_sub_.getInfoTopic(), reason, false);
}

std::string ExtractionNodelet::checkInput(const sensor_msgs::Image& image, const sensor_msgs::CameraInfo& info,
                                          core::PixelFormat* format, std::vector<std::string>* warnings) const {
  if (image.width == 0 || image.height == 0 || image.data.empty())
    return "empty image (" + std::to_string(image.width) + "x" + std::to_string(image.height) + ", " +
           std::to_string(image.data.size()) + " bytes)";
  if (!core::pixelFormatFromEncoding(image.encoding, format))
    return "unsupported encoding '" + image.encoding + "' (expected bgr8, rgb8, bgra8 or rgba8)";
  const std::size_t row_bytes = static_cast<std::size_t>(image.width) * core::channelsOf(*format);
  if (image.step < row_bytes)
    return "step " + std::to_string(image.step) + " is smaller than width*channels = " + std::to_string(row_bytes);
  if (static_cast<std::size_t>(image.height) * image.step != image.data.size())
    return "height*step = " + std::to_string(static_cast<std::size_t>(image.height) * image.step) +
           " differs from the data size " + std::to_string(image.data.size());
  const conversions::CameraInfoCheck check = conversions::checkCameraInfo(info, rig_camera_, rig_file_);
  if (!check.malformed.empty()) return "bad camera_info: " + check.malformed;
  if (info.width != image.width || info.height != image.height)
    return "image size " + std::to_string(image.width) + "x" + std::to_string(image.height) + " differs from camera_info size " +
           std::to_string(info.width) + "x" + std::to_string(info.height);
  if (!check.size_mismatch.empty()) return check.size_mismatch;
  *warnings = check.warnings;
  return "";
}

void ExtractionNodelet::reject(const std::string& topic, const std::string& reason, bool count_frame) {
  FrameRejection::Verdict verdict;
  {
    boost::mutex::scoped_lock lock(mutex_);
    verdict = count_frame ? rejection_.reject(stats_, topic, reason) : rejection_.report(topic, reason);
  }
  if (verdict.log) NODELET_ERROR("%s", verdict.message.c_str());
  if (verdict.changed) diagnostics_->force_update();  // outside the lock: diagnose() takes it
}

void ExtractionNodelet::onImage(const sensor_msgs::ImageConstPtr& image, const sensor_msgs::CameraInfoConstPtr& info) {
  {
    boost::mutex::scoped_lock lock(mutex_);
    last_paired_time_ = ros::WallTime::now();
    stats_.received();
  }
  const ros::WallTime work_start = ros::WallTime::now();
  core::PixelFormat format;
  std::vector<std::string> warnings;
  const std::string problem = checkInput(*image, *info, &format, &warnings);
  if (!problem.empty()) {
    reject(camera_sub_.getTopic(), problem);
    return;
  }
  {
    boost::mutex::scoped_lock lock(mutex_);
    if (warnings != info_warnings_) {  // logged when the calibration (or its difference) changes
      for (const std::string& w : warnings) NODELET_WARN("%s: %s", camera_sub_.getInfoTopic().c_str(), w.c_str());
      info_warnings_ = warnings;
    }
  }
  cv_bridge::CvImageConstPtr cv_image;
  try {
    cv_image = cv_bridge::toCvShare(image);
  } catch (const std::exception& e) {
    reject(camera_sub_.getTopic(), std::string("cv_bridge: ") + e.what());
    return;
  }

  boost::shared_ptr<Blobs> msg = boost::make_shared<Blobs>();
  bool recovered;
  core::BlobFrame frame;
  {
    boost::mutex::scoped_lock lock(mutex_);
    frame.stamp = image->header.stamp.toSec();
    frame.frame = frame_count_++;
    try {
      extractor_->extract(cv_image->image, format, frame);
    } catch (const std::exception& e) {
      lock.unlock();
      reject(camera_sub_.getTopic(), e.what());
      return;
    }
    conversions::toMsg(frame, *msg);
    ++good_frames_;
    stats_.processed((ros::WallTime::now() - work_start).toSec());
    last_blob_count_ = frame.blobs.size();
    recovered = rejection_.clear();
  }
  msg->header = image->header;
  blobs_pub_.publish(msg);
  if (recovered) diagnostics_->force_update();

  if (debug_pub_.getNumSubscribers() > 0) {
    cv_bridge::CvImage debug(image->header, "bgr8");
    switch (format) {
      case core::PixelFormat::Bgr8: debug.image = cv_image->image.clone(); break;
      case core::PixelFormat::Rgb8: cv::cvtColor(cv_image->image, debug.image, cv::COLOR_RGB2BGR); break;
      case core::PixelFormat::Bgra8: cv::cvtColor(cv_image->image, debug.image, cv::COLOR_BGRA2BGR); break;
      case core::PixelFormat::Rgba8: cv::cvtColor(cv_image->image, debug.image, cv::COLOR_RGBA2BGR); break;
    }
    core::drawBlobs(debug.image, frame, extractor_->classes());
    debug_pub_.publish(debug.toImageMsg());
  }
}

void ExtractionNodelet::diagnose(diagnostic_updater::DiagnosticStatusWrapper& status) {
  boost::mutex::scoped_lock lock(mutex_);
  if (!rejection_.lastError().empty())
    status.summary(diagnostic_msgs::DiagnosticStatus::ERROR, rejection_.lastError());
  else if (good_frames_ == 0)
    status.summary(diagnostic_msgs::DiagnosticStatus::WARN, "no image yet");
  else
    status.summary(diagnostic_msgs::DiagnosticStatus::OK, "extracting");
  status.add("good frames", good_frames_);
  status.add("bad frames", rejection_.rejected());
  status.add("blobs in last frame", last_blob_count_);
  for (std::size_t i = 0; i < info_warnings_.size(); ++i)
    status.add("camera_info vs rig " + std::to_string(i + 1), info_warnings_[i]);
  stats_.addTo(status);
  stats_.addStaleness(status);
  const auto& p = extractor_->params();
  status.add("brightness_threshold", p.brightness_threshold);
  status.add("min_area", p.min_area);
  status.add("merge_distance", p.merge_distance);
  status.add("split_distance", p.split_distance);
}

}  // namespace mirror_mocap

PLUGINLIB_EXPORT_CLASS(mirror_mocap::ExtractionNodelet, nodelet::Nodelet)
