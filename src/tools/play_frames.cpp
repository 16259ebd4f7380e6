// Plays a video file or a sequence of image files as a camera: camera/image_raw (bgr8) and
// camera/camera_info (the rig file's camera model) through image_transport, paced at the frame
// rate, stamped like a camera: start time + frame index / fps (a frame that fails to decode leaves
// its stamp free). track.launch uses it for video:=.
//   rosrun mirror_mocap play_frames _input:=clip.mp4 [_rig_file:=my_rig.yaml] [_fps:=30] [_loop:=false]
//   rosrun mirror_mocap play_frames _input:='frames/*.png' _fps:=30
// Parameters  ~input (required: video file, folder, glob or one image), ~rig_file (default: the
//             package's config/rig.yaml), ~fps (images need it; a video defaults to its container's
//             rate), ~loop (start again at the end), ~frame_id (default: the rig's camera frame),
//             ~wait_for_subscribers (wait until the image topic has this many subscribers, as
//             rosbag play --wait-for-subscribers does; 0), ~start_delay (seconds to wait after
//             advertising and after those subscribers connected, so that the rest connect; 0.5).
// Frames that fail to decode are skipped and counted in the log; the node exits at the end of the
// input unless ~loop is set.
#include <cv_bridge/cv_bridge.h>
#include <image_transport/image_transport.h>
#include <ros/ros.h>

#include <cmath>
#include <cstdint>
#include <stdexcept>
#include <memory>
#include <string>

#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/ros/conversions.h"
#include "mirror_mocap/ros/package_paths.h"
#include "mirror_mocap/core/frame_source.h"

int main(int argc, char** argv) {
  using namespace mirror_mocap;
  ros::init(argc, argv, "play_frames");
  ros::NodeHandle nh, pnh("~");
  std::string input;
  if (!pnh.getParam("input", input) || input.empty()) {
    ROS_FATAL("play_frames: parameter ~input is required (a video file, a folder or a glob of images)");
    return 2;
  }
  const std::string rig_file = pnh.param<std::string>("rig_file", defaultConfigFile("rig.yaml"));
  core::FrameSourceOptions options;
  options.fps = pnh.param("fps", 0.0);
  const bool loop = pnh.param("loop", false);
  const double start_delay = pnh.param("start_delay", 0.5);
  const int wait_for_subscribers = pnh.param("wait_for_subscribers", 0);
  core::RigConfig rig;
  try {
    core::validate(options);
    if (!(start_delay >= 0.0 && start_delay < 3600.0)) throw std::invalid_argument("parameter ~start_delay must be in 0..3600 s");
    if (wait_for_subscribers < 0) throw std::invalid_argument("parameter ~wait_for_subscribers must be >= 0");
    rig = core::loadRig(rig_file);
  } catch (const std::exception& e) {
    ROS_FATAL("play_frames: %s", e.what());
    return 2;
  }
  const std::string frame_id = pnh.param<std::string>("frame_id", rig.camera_frame);
  const sensor_msgs::CameraInfo info_template = conversions::toCameraInfo(rig.camera, frame_id);

  image_transport::ImageTransport it(nh);
  image_transport::CameraPublisher pub = it.advertiseCamera("camera/image_raw", 5);
  std::size_t published = 0, skipped = 0;
  if (wait_for_subscribers > 0) {
    ROS_INFO("play_frames: waiting for %d subscribers on %s", wait_for_subscribers, pub.getTopic().c_str());
    while (ros::ok() && pub.getNumSubscribers() < static_cast<std::uint32_t>(wait_for_subscribers)) {
      ros::WallDuration(0.05).sleep();
    }
  }
  ros::WallDuration(start_delay).sleep();
  do {
    std::unique_ptr<core::FrameSource> source;
    try {
      source = core::openFrameSource({input}, options);
    } catch (const std::exception& e) {
      ROS_FATAL("play_frames: parameter ~input: %s", e.what());
      return 1;
    }
    ROS_INFO("play_frames: %s at %.2f frames/s -> %s", source->description().c_str(), source->fps(), pub.getTopic().c_str());
    ros::Rate rate(source->fps());
    const ros::Time start = ros::Time::now();
    core::SourceFrame frame;
    while (ros::ok() && source->next(frame)) {
      if (frame.image.cols != rig.camera.width() || frame.image.rows != rig.camera.height()) {
        ROS_FATAL("play_frames: %s: image size %dx%d differs from the camera of %s (%dx%d)", frame.name.c_str(), frame.image.cols,
                  frame.image.rows, rig_file.c_str(), rig.camera.width(), rig.camera.height());
        return 1;
      }
      std_msgs::Header header;
      header.stamp = start + ros::Duration(frame.stamp);
      header.frame_id = frame_id;
      header.seq = frame.index;
      sensor_msgs::ImagePtr image = cv_bridge::CvImage(header, "bgr8", frame.image).toImageMsg();
      auto info = boost::make_shared<sensor_msgs::CameraInfo>(info_template);
      info->header = header;
      pub.publish(image, info);
      ++published;
      ros::spinOnce();
      rate.sleep();
    }
    skipped += source->skipped();
    for (const std::string& name : source->skippedNames()) ROS_WARN("play_frames: %s does not decode; skipped", name.c_str());
  } while (loop && ros::ok());
  ROS_INFO("play_frames: end of %s: %zu frames published, %zu skipped", input.c_str(), published, skipped);
  return 0;
}
