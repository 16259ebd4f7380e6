// Runs the Mirror MoCap pipeline over a recorded clip, without a ROS master, as fast as the
// machine allows, and writes a results bag plus optional CSV / TRC / C3D exports.
//   rosrun mirror_mocap process clip.bag --out result.bag [--csv F] [--trc F] [--c3d F]
#include <cv_bridge/cv_bridge.h>
#include <geometry_msgs/PoseStamped.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <ros/time.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <tf2_msgs/TFMessage.h>

#include <boost/foreach.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "mirror_mocap/core/c3d.h"
#include "mirror_mocap/core/pipeline.h"
#include "mirror_mocap/core/trajectory_export.h"
#include "mirror_mocap/ros/conversions.h"
#include "mirror_mocap/ros/package_paths.h"

namespace {

using namespace mirror_mocap;

struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct Options {
  std::string input, output, csv, trc, c3d, timings;
  std::string rig, colours, layout;
  std::string image_topic = "/camera/image_raw";
  std::string info_topic = "/camera/camera_info";
  std::string camera_frame;  // default: the rig's
  std::string head_frame = "head";
  std::string export_frame = "head";
  long max_frames = -1;
  bool progress = true;
};

const char* kUsage =
    "usage: rosrun mirror_mocap process CLIP.bag --out RESULT.bag [options]\n"
    "\n"
    "Runs extraction, triangulation, head pose and tracking over every image of CLIP.bag (no ROS master\n"
    "needed) and writes RESULT.bag with /blobs, /candidates, /candidates_head, /head_pose, /tf (camera ->\n"
    "head), /markers (head frame) and /markers_camera (camera frame), stamped like the images.\n"
    "\n"
    "options:\n"
    "  --out FILE            results bag (required)\n"
    "  --csv FILE            also export the markers as CSV (one row a frame, metres)\n"
    "  --trc FILE            also export as TRC (mm)\n"
    "  --c3d FILE            also export as C3D (mm; estimated samples residual 0, lost -1)\n"
    "  --export-frame F      head (facial motion only, default) or camera: the frame of the exports\n"
    "  --timings FILE        write CPU seconds per stage as CSV rows 'stage,seconds' (for evaluate --timings)\n"
    "  --rig FILE            rig file (default: the package's config/rig.yaml)\n"
    "  --colours FILE        colour classes (default: config/colours.yaml)\n"
    "  --layout FILE         marker layout (default: CLIP's layout file CLIP.layout.yaml if present, else\n"
    "                        config/simulated_layout.yaml)\n"
    "  --image-topic T       image topic in CLIP (default /camera/image_raw)\n"
    "  --info-topic T        camera_info topic in CLIP (default /camera/camera_info); without one the rig's\n"
    "                        camera model is used\n"
    "  --head-frame F        name of the head frame (default head)\n"
    "  --max-frames N        stop after N images\n"
    "  --no-progress         no progress bar\n"
    "  -h, --help            this text\n";

bool fileExists(const std::string& path) { return std::ifstream(path).good(); }

Options parse(int argc, char** argv) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) throw UsageError(a + " needs a value");
      return argv[++i];
    };
    if (a == "-h" || a == "--help") {
      std::cout << kUsage;
      std::exit(0);
    } else if (a == "--out") o.output = value();
    else if (a == "--csv") o.csv = value();
    else if (a == "--trc") o.trc = value();
    else if (a == "--c3d") o.c3d = value();
    else if (a == "--timings") o.timings = value();
    else if (a == "--rig") o.rig = value();
    else if (a == "--colours") o.colours = value();
    else if (a == "--layout") o.layout = value();
    else if (a == "--image-topic") o.image_topic = value();
    else if (a == "--info-topic") o.info_topic = value();
    else if (a == "--head-frame") o.head_frame = value();
    else if (a == "--export-frame") {
      o.export_frame = value();
      if (o.export_frame != "head" && o.export_frame != "camera") throw UsageError("--export-frame must be head or camera");
    } else if (a == "--max-frames") {
      const std::string v = value();
      char* end = nullptr;
      o.max_frames = std::strtol(v.c_str(), &end, 10);
      if (*end != '\0' || o.max_frames < 1) throw UsageError("--max-frames must be a whole number >= 1, got '" + v + "'");
    } else if (a == "--no-progress") o.progress = false;
    else if (!a.empty() && a[0] == '-') throw UsageError("unknown option " + a);
    else if (o.input.empty()) o.input = a;
    else throw UsageError("more than one input clip: '" + o.input + "' and '" + a + "'");
  }
  if (o.input.empty()) throw UsageError("no input clip given");
  if (o.output.empty()) throw UsageError("--out is required");
  if (o.rig.empty()) o.rig = defaultConfigFile("rig.yaml");
  if (o.colours.empty()) o.colours = defaultConfigFile("colours.yaml");
  if (o.layout.empty()) {
    std::string stem = o.input;
    if (stem.size() > 4 && stem.compare(stem.size() - 4, 4, ".bag") == 0) stem.resize(stem.size() - 4);
    o.layout = fileExists(stem + ".layout.yaml") ? stem + ".layout.yaml" : defaultConfigFile("simulated_layout.yaml");
  }
  return o;
}

class ProgressBar {
 public:
  ProgressBar(std::size_t total, bool enabled) : total_(total), enabled_(enabled), start_(Clock::now()) {}
  void update(std::size_t done, bool final = false) {
    if (!enabled_) return;
    const auto now = Clock::now();
    if (!final && now - last_ < std::chrono::milliseconds(200)) return;
    last_ = now;
    const double elapsed = std::chrono::duration<double>(now - start_).count();
    const double rate = elapsed > 0 ? done / elapsed : 0.0;
    const double eta = rate > 0 && total_ > done ? (total_ - done) / rate : 0.0;
    const int width = 30;
    const int filled = total_ ? static_cast<int>(width * done / total_) : width;
    std::fprintf(stderr, "\r[%s%s] %zu/%zu frames  %.0f frames/s  ETA %d:%02d ", std::string(filled, '#').c_str(),
                 std::string(width - filled, '.').c_str(), done, total_, rate, static_cast<int>(eta) / 60,
                 static_cast<int>(eta) % 60);
    if (final) std::fprintf(stderr, "\n");
    std::fflush(stderr);
  }

 private:
  using Clock = std::chrono::steady_clock;
  std::size_t total_;
  bool enabled_;
  Clock::time_point start_, last_;
};

core::MarkerFrame toCameraFrame(const core::MarkerFrame& head_frame, const Eigen::Isometry3d& camera_from_head) {
  core::MarkerFrame out = head_frame;
  for (auto& m : out.markers) m.position = camera_from_head * m.position;  // NaN stays NaN
  return out;
}

int run(const Options& o) {
  core::PipelineConfig config;
  config.rig = core::loadRig(o.rig);
  config.colours = core::loadColourClasses(o.colours);
  config.layout = core::loadLayout(o.layout, static_cast<int>(config.colours.size()), true);
  const std::string camera_frame = o.camera_frame.empty() ? config.rig.camera_frame : o.camera_frame;

  rosbag::Bag in;
  try {
    in.open(o.input, rosbag::bagmode::Read);
  } catch (const rosbag::BagException& e) {
    throw std::runtime_error("cannot read clip '" + o.input + "': " + e.what());
  }
  rosbag::View images(in, rosbag::TopicQuery(std::vector<std::string>{o.image_topic}));
  if (images.size() == 0) {
    std::ostringstream topics;
    rosbag::View all(in);
    for (const rosbag::ConnectionInfo* c : all.getConnections()) topics << " " << c->topic;
    throw std::runtime_error("clip '" + o.input + "' has no messages on " + o.image_topic + " (its topics:" +
                             topics.str() + ")");
  }
  // Camera model: the clip's camera_info (first one) wins over the rig file's camera.
  {
    rosbag::View infos(in, rosbag::TopicQuery(std::vector<std::string>{o.info_topic}));
    bool found = false;
    for (const rosbag::MessageInstance& m : infos) {
      if (auto info = m.instantiate<sensor_msgs::CameraInfo>()) {
        config.rig.camera = conversions::fromCameraInfo(*info);
        found = true;
        break;
      }
    }
    if (!found) std::cerr << "process: no camera_info on " << o.info_topic << "; using the camera of " << o.rig << "\n";
  }
  core::Pipeline pipeline(config);

  rosbag::Bag out;
  out.open(o.output, rosbag::bagmode::Write);
  out.setCompression(rosbag::compression::LZ4);

  std::vector<core::MarkerFrame> exported;
  core::StageTimes sum;
  std::size_t total = images.size();
  if (o.max_frames > 0 && static_cast<std::size_t>(o.max_frames) < total) total = static_cast<std::size_t>(o.max_frames);
  ProgressBar bar(total, o.progress);
  std::size_t done = 0, skipped = 0, head_lost = 0;
  std::uint32_t frame_number = 0;
  for (const rosbag::MessageInstance& m : images) {
    if (done >= total) break;
    const sensor_msgs::Image::ConstPtr image = m.instantiate<sensor_msgs::Image>();
    if (!image) throw std::runtime_error(o.image_topic + " does not hold sensor_msgs/Image messages");
    core::PixelFormat format;
    cv_bridge::CvImageConstPtr cv_image;
    try {
      if (!core::pixelFormatFromEncoding(image->encoding, &format)) {
        throw std::runtime_error("unsupported encoding '" + image->encoding + "'");
      }
      if (image->width != static_cast<std::uint32_t>(config.rig.camera.width()) ||
          image->height != static_cast<std::uint32_t>(config.rig.camera.height())) {
        throw std::runtime_error("image size " + std::to_string(image->width) + "x" + std::to_string(image->height) +
                                 " differs from the camera's");
      }
      cv_image = cv_bridge::toCvShare(image);
    } catch (const std::exception& e) {
      ++skipped;
      std::cerr << "\nprocess: frame " << frame_number << " (stamp " << image->header.stamp << ") skipped: " << e.what()
                << "\n";
      ++frame_number;
      continue;
    }
    const core::PipelineFrame& f =
        pipeline.process(cv_image->image, format, image->header.stamp.toSec(), frame_number);
    const ros::Time stamp = image->header.stamp;
    sum.extraction += f.times.extraction;
    sum.triangulation += f.times.triangulation;
    sum.head_pose += f.times.head_pose;
    sum.tracking += f.times.tracking;

    Blobs blobs;
    conversions::toMsg(f.blobs, blobs);
    blobs.header = image->header;
    out.write("/blobs", stamp, blobs);
    Candidates candidates;
    conversions::toMsg(f.candidates, candidates);
    candidates.header.stamp = stamp;
    candidates.header.frame_id = camera_frame;
    out.write("/candidates", stamp, candidates);

    const bool head_known = f.head.status != core::HeadPoseStatus::Lost;
    if (head_known) {
      Candidates head_candidates;
      conversions::toMsg(f.head_candidates, head_candidates);
      head_candidates.header.stamp = stamp;
      head_candidates.header.frame_id = o.head_frame;
      out.write("/candidates_head", stamp, head_candidates);
      std_msgs::Header pose_header;
      pose_header.stamp = stamp;
      pose_header.frame_id = camera_frame;
      const geometry_msgs::PoseStamped pose = conversions::toPoseStamped(f.head.pose, pose_header);
      out.write("/head_pose", stamp, pose);
      tf2_msgs::TFMessage tf;
      geometry_msgs::TransformStamped ts;
      ts.header = pose.header;
      ts.child_frame_id = o.head_frame;
      ts.transform = conversions::toTransformMsg(f.head.pose);
      tf.transforms.push_back(ts);
      out.write("/tf", stamp, tf);
    } else {
      ++head_lost;
    }

    MarkerArray markers;
    conversions::toMsg(f.markers, markers);
    markers.header.stamp = stamp;
    markers.header.frame_id = o.head_frame;
    markers.frame = frame_number;
    out.write("/markers", stamp, markers);
    // In the camera frame only while the head pose is known (never a stale pose).
    const core::MarkerFrame in_camera =
        toCameraFrame(f.markers, head_known ? f.head.pose
                                            : Eigen::Isometry3d(Eigen::Matrix4d::Constant(std::nan(""))));
    MarkerArray markers_camera;
    conversions::toMsg(in_camera, markers_camera);
    markers_camera.header.stamp = stamp;
    markers_camera.header.frame_id = camera_frame;
    markers_camera.frame = frame_number;
    out.write("/markers_camera", stamp, markers_camera);

    if (!o.csv.empty() || !o.trc.empty() || !o.c3d.empty()) {
      exported.push_back(o.export_frame == "camera" ? in_camera : f.markers);
      exported.back().stamp = stamp.toSec();
      exported.back().frame = frame_number;
    }
    ++done;
    ++frame_number;
    bar.update(done);
  }
  bar.update(done, true);
  out.close();

  if (!o.csv.empty()) core::writeCsv(exported, o.csv);
  if (!o.trc.empty()) core::writeTrc(exported, o.trc, config.rig.fps);
  if (!o.c3d.empty()) core::c3d::writeMarkers(exported, o.c3d);
  if (!o.timings.empty()) {
    std::ofstream t(o.timings);
    t << "stage,seconds\n"
      << "extraction," << sum.extraction << "\n"
      << "triangulation," << sum.triangulation << "\n"
      << "head_pose," << sum.head_pose << "\n"
      << "tracking," << sum.tracking << "\n";
    if (!t) throw std::runtime_error("cannot write timings file '" + o.timings + "'");
  }

  const double n = done > 0 ? static_cast<double>(done) : 1.0;
  std::printf("process: %zu frames -> %s (%zu skipped, head lost in %zu)\n", done, o.output.c_str(), skipped, head_lost);
  std::printf("process: CPU per frame: extraction %.3f ms, triangulation %.3f ms, head pose %.3f ms, tracking %.3f ms,"
              " total %.3f ms (%.0f frames/s excluding bag decoding)\n",
              1e3 * sum.extraction / n, 1e3 * sum.triangulation / n, 1e3 * sum.head_pose / n, 1e3 * sum.tracking / n,
              1e3 * sum.total() / n, sum.total() > 0 ? n / sum.total() : 0.0);
  if (!o.csv.empty()) std::printf("process: CSV  %s\n", o.csv.c_str());
  if (!o.trc.empty()) std::printf("process: TRC  %s\n", o.trc.c_str());
  if (!o.c3d.empty()) std::printf("process: C3D  %s\n", o.c3d.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  ros::Time::init();
  Options options;
  try {
    options = parse(argc, argv);
  } catch (const UsageError& e) {
    std::cerr << "process: error: " << e.what() << "\n(see --help)\n";
    return 2;
  }
  try {
    return run(options);
  } catch (const std::exception& e) {
    std::cerr << "\nprocess: error: " << e.what() << "\n";
    return 1;
  }
}
