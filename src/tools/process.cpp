// Runs the Mirror MoCap pipeline over a recorded clip, without a ROS master, as fast as the
// machine allows, and writes a results bag plus optional CSV / TRC / C3D exports. The clip is a
// bag, a video file, or a folder / glob / list of image files.
//   rosrun mirror_mocap process clip.bag --out result.bag [--csv F] [--trc F] [--c3d F]
//   rosrun mirror_mocap process clip.mp4 --rig my_rig.yaml --out result.bag
//   rosrun mirror_mocap process 'frames/*.png' --fps 30 --rig my_rig.yaml --out result.bag
#include <cv_bridge/cv_bridge.h>
#include <geometry_msgs/PoseStamped.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <ros/time.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <tf2_msgs/TFMessage.h>

#include <boost/foreach.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "mirror_mocap/Blendshapes.h"
#include "mirror_mocap/core/blendshape_export.h"
#include "mirror_mocap/core/blendshape_solver.h"
#include "mirror_mocap/core/c3d.h"
#include "mirror_mocap/core/pipeline.h"
#include "mirror_mocap/core/trajectory_export.h"
#include "mirror_mocap/ros/conversions.h"
#include "mirror_mocap/ros/package_paths.h"
#include "mirror_mocap/sim/ict_face.h"
#include "mirror_mocap/video/frame_source.h"
#include "command_line.h"

namespace {

using namespace mirror_mocap;

namespace po = boost::program_options;
using tools::UsageError;

core::FrameSourceOptions defaultFrameOptions() {
  core::FrameSourceOptions f;
  f.start_stamp = 1.0;  // ROS reads a zero stamp as "no time"; rosbag refuses it
  return f;
}

struct Options {
  std::vector<std::string> inputs;  // one bag, one video, or image files / a folder / a glob
  std::string output, csv, trc, c3d, timings;
  std::string blendshapes_csv, blendshapes_json;  // ARKit weights (Live Link Face CSV / JSON)
  std::string rig, colours, layout;
  std::string image_topic = "/camera/image_raw";
  std::string info_topic = "/camera/camera_info";
  std::string camera_frame;  // default: the rig's
  std::string head_frame = "head";
  std::string export_frame = "head";
  long max_frames = -1;
  bool progress = true;
  core::FrameSourceOptions frames = defaultFrameOptions();  // videos and images: --fps, --start-stamp
};

bool isBag(const std::string& path) {
  return path.size() > 4 && path.compare(path.size() - 4, 4, ".bag") == 0;
}

const char* kHead =
    "usage: rosrun mirror_mocap process CLIP --out RESULT.bag [options]\n"
    "\n"
    "Runs extraction, triangulation, head pose and tracking over every image of CLIP (no ROS master\n"
    "needed) and writes RESULT.bag with /blobs, /candidates, /candidates_head, /head_pose, /tf (camera ->\n"
    "head), /head_pose_status (every frame: tracking, predicted or lost, the head markers used), /markers\n"
    "(head frame) and /markers_camera (camera frame), stamped like the images.\n"
    "CLIP is a bag (.bag), a video file (AVI/MP4/MKV/..., what OpenCV's VideoCapture reads), a folder of\n"
    "image files, a quoted glob ('frames/*.png') or a list of image files (in name order). Videos and\n"
    "images are 8-bit colour; their camera model is the rig file's. Frames that fail to decode are\n"
    "skipped and counted (their stamps stay free).\n";

const char* kTail =
    "exit codes: 0 success, 1 runtime failure (unreadable or inconsistent input, ...), 2 bad options.\n";

bool fileExists(const std::string& path) { return std::ifstream(path).good(); }

Options parse(int argc, char** argv) {
  Options o;
  bool no_progress = false;
  po::options_description options = tools::optionGroup("options");
  options.add_options()
      ("out", po::value(&o.output)->required()->value_name("FILE"), "results bag (required)")
      ("csv", po::value(&o.csv)->value_name("FILE"), "also export the markers as CSV (one row a frame, metres)")
      ("trc", po::value(&o.trc)->value_name("FILE"), "also export as TRC (mm)")
      ("c3d", po::value(&o.c3d)->value_name("FILE"), "also export as C3D (mm; estimated samples residual 0, lost -1)")
      ("export-frame",
       tools::oneOf(&o.export_frame, {"head", "camera"})->default_value(o.export_frame)->value_name("F"),
       "the frame of the exports: head (facial motion only) or camera")
      ("blendshapes", po::value(&o.blendshapes_csv)->value_name("FILE"),
       "also fit the ICT face's ARKit blendshape weights to the markers (bag topic /blendshapes) and write them "
       "as a Live Link Face CSV: Timecode (HH:MM:SS:FF.mmm at the clip's rate, from its first frame), "
       "BlendShapeCount, the 52 ARKit weights, HeadYaw/HeadPitch/HeadRoll (radians, the head pose's ZYX angles, "
       "0 while the head is lost) and the eye rotations (0, not measured)")
      ("blendshapes-json", po::value(&o.blendshapes_json)->value_name("FILE"), "the same as JSON")
      ("timings", po::value(&o.timings)->value_name("FILE"),
       "write CPU seconds per stage as CSV rows 'stage,seconds' (for evaluate --timings)")
      ("rig", po::value(&o.rig)->value_name("FILE"), "rig file (default: the package's config/rig.yaml)")
      ("colours", po::value(&o.colours)->value_name("FILE"), "colour classes (default: config/colours.yaml)")
      ("layout", po::value(&o.layout)->value_name("FILE"),
       "marker layout (default: CLIP's layout file CLIP.layout.yaml if present, else config/simulated_layout.yaml)")
      ("image-topic", po::value(&o.image_topic)->default_value(o.image_topic)->value_name("T"), "image topic in CLIP")
      ("info-topic", po::value(&o.info_topic)->default_value(o.info_topic)->value_name("T"),
       "camera_info topic in CLIP; without one the rig's camera model is used")
      ("head-frame", po::value(&o.head_frame)->default_value(o.head_frame)->value_name("F"), "name of the head frame")
      ("fps", tools::finite(&o.frames.fps)->value_name("F"),
       "videos and images: frames per second for the stamps, Hz (images need it; a video defaults to its "
       "container's rate)")
      ("start-stamp", tools::withDefault(tools::finite(&o.frames.start_stamp), o.frames.start_stamp)->value_name("S"),
       "videos and images: stamp of the first frame, seconds (ROS reads a zero stamp as 'no time')")
      ("max-frames", tools::atLeast(&o.max_frames, 1L)->value_name("N"), "stop after N images")
      ("no-progress", po::bool_switch(&no_progress), "no progress bar");
  tools::addHelpOption(options);
  po::options_description hidden;
  hidden.add_options()("clip", po::value(&o.inputs), "one bag, one video, or image files / a folder / a glob");
  po::positional_options_description positional;
  positional.add("clip", -1);
  const tools::CommandLine line = tools::parseCommandLine(tools::arguments(argc, argv), options, positional, hidden);
  if (line.help) {
    std::cout << tools::helpText(kHead, options, kTail);
    std::exit(0);
  }
  o.progress = !no_progress;
  if (o.inputs.empty()) throw UsageError("no input clip given");
  for (const std::string& in : o.inputs) {
    if (isBag(in) && o.inputs.size() > 1) throw UsageError("a bag must be the only input, got '" + in + "' and others");
  }
  try {
    core::validate(o.frames);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
  if (o.rig.empty()) o.rig = defaultConfigFile("rig.yaml");
  if (o.colours.empty()) o.colours = defaultConfigFile("colours.yaml");
  if (o.layout.empty()) {
    // A clip's own layout beside it: clip.bag / clip.mp4 -> clip.layout.yaml, frames/ -> frames.layout.yaml.
    std::string stem = o.inputs.front();
    while (stem.size() > 1 && stem.back() == '/') stem.pop_back();
    const std::size_t dot = stem.find_last_of('.'), slash = stem.find_last_of('/');
    if (dot != std::string::npos && (slash == std::string::npos || dot > slash)) stem.resize(dot);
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
    if (total_ == 0) {  // a video that does not say how long it is
      std::fprintf(stderr, "\r%zu frames  %.0f frames/s ", done, rate);
      if (final) std::fprintf(stderr, "\n");
      std::fflush(stderr);
      return;
    }
    const int width = 30;
    const int filled = static_cast<int>(width * std::min(done, total_) / total_);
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

// Blendshape weights of each frame's markers (head frame) on the package's ICT face: the bag's
// /blendshapes and the rows of the CSV / JSON exports.
class BlendshapeWriter {
 public:
  BlendshapeWriter(const core::MarkerLayout& layout, double fps) : fps_(fps) {
    const sim::IctFace ict = sim::loadIctFace();
    solver_ = std::make_unique<core::BlendshapeSolver>(ict.basis(), layout);
    mapping_ = std::make_unique<core::ArkitMapping>(solver_->names());
    if (!solver_->unitsNote().empty()) std::cerr << "process: blendshapes: " << solver_->unitsNote() << "\n";
    if (!solver_->unobservable().empty()) {
      std::cerr << "process: blendshapes: the layout cannot see (fixed at 0):";
      for (const auto& n : solver_->unobservable()) std::cerr << " " << n;
      std::cerr << "\n";
    }
  }

  void write(const core::PipelineFrame& f, const ros::Time& stamp, const std::string& head_frame, rosbag::Bag& bag) {
    const core::BlendshapeFit& fit = solver_->solve(f.markers);
    Blendshapes msg;
    msg.header.stamp = stamp;
    msg.header.frame_id = head_frame;
    msg.names = solver_->names();
    msg.weights.assign(fit.weights.begin(), fit.weights.end());
    bag.write("/blendshapes", stamp, msg);
    if (frames_.empty()) first_stamp_ = stamp.toSec();
    core::LiveLinkFrame row;
    row.time = stamp.toSec() - first_stamp_;
    row.weights = mapping_->toArkit(fit.weights);
    if (f.head.status != core::HeadPoseStatus::Lost) row.head_yaw_pitch_roll = core::headYawPitchRoll(f.head.pose.linear());
    frames_.push_back(row);
    if (fit.ok) {
      residual2_ += fit.residual_rms * fit.residual_rms;
      ++fitted_;
    }
  }

  void exportTo(const Options& o) const {
    if (!o.blendshapes_csv.empty()) core::writeLiveLinkFaceCsv(o.blendshapes_csv, frames_, fps_);
    if (!o.blendshapes_json.empty()) core::writeBlendshapeJson(o.blendshapes_json, frames_, fps_);
    std::printf("process: blendshapes: %zu frames, %zu fitted, fit residual RMS %.3f mm\n", frames_.size(), fitted_,
                fitted_ ? 1e3 * std::sqrt(residual2_ / fitted_) : 0.0);
  }

 private:
  double fps_;
  std::unique_ptr<core::BlendshapeSolver> solver_;
  std::unique_ptr<core::ArkitMapping> mapping_;
  std::vector<core::LiveLinkFrame> frames_;
  double first_stamp_ = 0.0, residual2_ = 0.0;
  std::size_t fitted_ = 0;
};

// Writes each processed frame to the results bag and keeps what the exports need.
class ResultWriter {
 public:
  ResultWriter(const Options& o, std::string camera_frame) : o_(o), camera_frame_(std::move(camera_frame)) {
    out_.open(o.output, rosbag::bagmode::Write);
    out_.setCompression(rosbag::compression::LZ4);
  }
  // Fit blendshapes as well (--blendshapes, --blendshapes-json).
  void addBlendshapes(const core::MarkerLayout& layout, double fps) { blendshapes_ = std::make_unique<BlendshapeWriter>(layout, fps); }
  void exportBlendshapes() const {
    if (blendshapes_) blendshapes_->exportTo(o_);
  }

  void write(const core::PipelineFrame& f, const std_msgs::Header& image_header, std::uint32_t frame_number) {
    const ros::Time stamp = image_header.stamp;
    sum_.extraction += f.times.extraction;
    sum_.triangulation += f.times.triangulation;
    sum_.head_pose += f.times.head_pose;
    sum_.tracking += f.times.tracking;

    Blobs blobs;
    conversions::toMsg(f.blobs, blobs);
    blobs.header = image_header;
    out_.write("/blobs", stamp, blobs);
    Candidates candidates;
    conversions::toMsg(f.candidates, candidates);
    candidates.header.stamp = stamp;
    candidates.header.frame_id = camera_frame_;
    out_.write("/candidates", stamp, candidates);

    const bool head_known = f.head.status != core::HeadPoseStatus::Lost;
    {
      std_msgs::Header status_header;
      status_header.stamp = stamp;
      status_header.frame_id = camera_frame_;
      out_.write("/head_pose_status", stamp, conversions::toHeadPoseMsg(f.head, status_header, o_.head_frame));
    }
    if (f.head.status == core::HeadPoseStatus::Predicted) ++head_predicted_;
    if (head_known) {
      Candidates head_candidates;
      conversions::toMsg(f.head_candidates, head_candidates);
      head_candidates.header.stamp = stamp;
      head_candidates.header.frame_id = o_.head_frame;
      out_.write("/candidates_head", stamp, head_candidates);
      std_msgs::Header pose_header;
      pose_header.stamp = stamp;
      pose_header.frame_id = camera_frame_;
      const geometry_msgs::PoseStamped pose = conversions::toPoseStamped(f.head.pose, pose_header);
      out_.write("/head_pose", stamp, pose);
      tf2_msgs::TFMessage tf;
      geometry_msgs::TransformStamped ts;
      ts.header = pose.header;
      ts.child_frame_id = o_.head_frame;
      ts.transform = conversions::toTransformMsg(f.head.pose);
      tf.transforms.push_back(ts);
      out_.write("/tf", stamp, tf);
    } else {
      ++head_lost_;
    }

    MarkerArray markers;
    conversions::toMsg(f.markers, markers);
    markers.header.stamp = stamp;
    markers.header.frame_id = o_.head_frame;
    markers.frame = frame_number;
    out_.write("/markers", stamp, markers);
    // In the camera frame only while the head pose is known (never a stale pose).
    const core::MarkerFrame in_camera =
        toCameraFrame(f.markers, head_known ? f.head.pose
                                            : Eigen::Isometry3d(Eigen::Matrix4d::Constant(std::nan(""))));
    MarkerArray markers_camera;
    conversions::toMsg(in_camera, markers_camera);
    markers_camera.header.stamp = stamp;
    markers_camera.header.frame_id = camera_frame_;
    markers_camera.frame = frame_number;
    out_.write("/markers_camera", stamp, markers_camera);
    if (blendshapes_) blendshapes_->write(f, stamp, o_.head_frame, out_);

    if (!o_.csv.empty() || !o_.trc.empty() || !o_.c3d.empty()) {
      exported_.push_back(o_.export_frame == "camera" ? in_camera : f.markers);
      exported_.back().stamp = stamp.toSec();
      exported_.back().frame = frame_number;
    }
    ++written_;
  }

  void close() { out_.close(); }
  std::size_t written() const { return written_; }
  std::size_t headLost() const { return head_lost_; }
  std::size_t headPredicted() const { return head_predicted_; }
  const core::StageTimes& times() const { return sum_; }
  const std::vector<core::MarkerFrame>& exported() const { return exported_; }

 private:
  const Options& o_;
  std::string camera_frame_;
  rosbag::Bag out_;
  core::StageTimes sum_;
  std::vector<core::MarkerFrame> exported_;
  std::size_t written_ = 0, head_lost_ = 0, head_predicted_ = 0;
  std::unique_ptr<BlendshapeWriter> blendshapes_;
};

struct RunSummary {
  std::size_t frames = 0, skipped = 0, head_lost = 0, head_predicted = 0;
  double rate = 0.0;  // frames per second of the clip (for TRC)
};

// A bag's images: camera model from its camera_info when there is one.
void processBag(const Options& o, core::PipelineConfig& config, const std::string& camera_frame, RunSummary& summary,
                core::StageTimes& times, std::vector<core::MarkerFrame>& exported) {
  const std::string& path = o.inputs.front();
  rosbag::Bag in;
  try {
    in.open(path, rosbag::bagmode::Read);
  } catch (const rosbag::BagException& e) {
    throw std::runtime_error("cannot read clip '" + path + "': " + e.what());
  }
  rosbag::View images(in, rosbag::TopicQuery(std::vector<std::string>{o.image_topic}));
  if (images.size() == 0) {
    std::ostringstream topics;
    rosbag::View all(in);
    for (const rosbag::ConnectionInfo* c : all.getConnections()) topics << " " << c->topic;
    throw std::runtime_error("clip '" + path + "' has no messages on " + o.image_topic + " (its topics:" +
                             topics.str() + ")");
  }
  // Camera model: the clip's first usable camera_info wins over the rig file's camera (malformed
  // ones are skipped and counted); one for another image size than the rig's is an error, one
  // whose calibration differs from the rig's a warning (conversions::checkCameraInfo).
  {
    rosbag::View infos(in, rosbag::TopicQuery(std::vector<std::string>{o.info_topic}));
    bool found = false;
    std::size_t malformed = 0;
    for (const rosbag::MessageInstance& m : infos) {
      const sensor_msgs::CameraInfo::ConstPtr info = m.instantiate<sensor_msgs::CameraInfo>();
      if (!info) continue;
      const conversions::CameraInfoCheck check = conversions::checkCameraInfo(*info, config.rig.camera, o.rig);
      if (!check.malformed.empty()) {
        ++malformed;
        std::cerr << "process: " << o.info_topic << " message at " << m.getTime() << " skipped: " << check.malformed << "\n";
        continue;
      }
      if (!check.size_mismatch.empty()) throw std::runtime_error(o.info_topic + ": " + check.size_mismatch);
      for (const std::string& w : check.warnings) std::cerr << "process: warning: " << o.info_topic << ": " << w << "\n";
      config.rig.camera = check.camera;
      found = true;
      break;
    }
    if (malformed > 0) std::cerr << "process: " << malformed << " malformed camera_info message(s) skipped\n";
    if (!found) std::cerr << "process: no usable camera_info on " << o.info_topic << "; using the camera of " << o.rig << "\n";
  }
  core::Pipeline pipeline(config);
  ResultWriter writer(o, camera_frame);
  if (!o.blendshapes_csv.empty() || !o.blendshapes_json.empty()) writer.addBlendshapes(config.layout, config.rig.fps);

  std::size_t total = images.size();
  if (o.max_frames > 0 && static_cast<std::size_t>(o.max_frames) < total) total = static_cast<std::size_t>(o.max_frames);
  ProgressBar bar(total, o.progress);
  std::uint32_t frame_number = 0;
  for (const rosbag::MessageInstance& m : images) {
    if (writer.written() >= total) break;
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
      ++summary.skipped;
      std::cerr << "\nprocess: frame " << frame_number << " (stamp " << image->header.stamp << ") skipped: " << e.what()
                << "\n";
      ++frame_number;
      continue;
    }
    writer.write(pipeline.process(cv_image->image, format, image->header.stamp.toSec(), frame_number), image->header,
                 frame_number);
    ++frame_number;
    bar.update(writer.written());
  }
  bar.update(writer.written(), true);
  writer.close();
  writer.exportBlendshapes();
  summary.frames = writer.written();
  summary.head_lost = writer.headLost();
  summary.head_predicted = writer.headPredicted();
  summary.rate = config.rig.fps;
  times = writer.times();
  exported = writer.exported();
}

// A video file or image files: the rig file's camera model, stamps from --fps / --start-stamp.
void processFrames(const Options& o, core::PipelineConfig& config, const std::string& camera_frame,
                   RunSummary& summary, core::StageTimes& times, std::vector<core::MarkerFrame>& exported) {
  const std::unique_ptr<core::FrameSource> source = core::openFrameSource(o.inputs, o.frames);
  core::Pipeline pipeline(config);
  ResultWriter writer(o, camera_frame);
  if (!o.blendshapes_csv.empty() || !o.blendshapes_json.empty()) writer.addBlendshapes(config.layout, source->fps());
  std::size_t total = source->size() > 0 ? static_cast<std::size_t>(source->size()) : 0;  // 0: unknown
  if (o.max_frames > 0 && (total == 0 || static_cast<std::size_t>(o.max_frames) < total)) {
    total = static_cast<std::size_t>(o.max_frames);
  }
  ProgressBar bar(total, o.progress);
  core::SourceFrame frame;
  std_msgs::Header header;
  header.frame_id = camera_frame;
  while ((o.max_frames <= 0 || writer.written() < static_cast<std::size_t>(o.max_frames)) && source->next(frame)) {
    if (frame.image.cols != config.rig.camera.width() || frame.image.rows != config.rig.camera.height()) {
      throw std::runtime_error(frame.name + ": image size " + std::to_string(frame.image.cols) + "x" +
                               std::to_string(frame.image.rows) + " differs from the camera of " + o.rig + " (" +
                               std::to_string(config.rig.camera.width()) + "x" +
                               std::to_string(config.rig.camera.height()) + ")");
    }
    header.stamp = ros::Time(frame.stamp);
    header.seq = frame.index;
    writer.write(pipeline.process(frame.image, core::PixelFormat::Bgr8, frame.stamp, frame.index), header, frame.index);
    bar.update(writer.written());
  }
  bar.update(writer.written(), true);
  writer.close();
  writer.exportBlendshapes();
  for (const std::string& name : source->skippedNames()) std::cerr << "process: " << name << " skipped: does not decode\n";
  summary.frames = writer.written();
  summary.skipped = source->skipped();
  summary.head_lost = writer.headLost();
  summary.head_predicted = writer.headPredicted();
  summary.rate = source->fps();
  times = writer.times();
  exported = writer.exported();
}

int run(const Options& o) {
  core::PipelineConfig config;
  config.rig = core::loadRig(o.rig);
  config.colours = core::loadColourClasses(o.colours);
  config.layout = core::loadLayout(o.layout, static_cast<int>(config.colours.size()), true);
  const std::string camera_frame = o.camera_frame.empty() ? config.rig.camera_frame : o.camera_frame;

  RunSummary summary;
  core::StageTimes sum;
  std::vector<core::MarkerFrame> exported;
  if (isBag(o.inputs.front())) {
    processBag(o, config, camera_frame, summary, sum, exported);
  } else {
    processFrames(o, config, camera_frame, summary, sum, exported);
  }
  const std::size_t done = summary.frames;

  if (!o.csv.empty()) core::writeCsv(exported, o.csv);
  if (!o.trc.empty()) core::writeTrc(exported, o.trc, summary.rate);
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
  std::printf("process: %zu frames -> %s (%zu skipped, head lost in %zu, predicted in %zu)\n", done, o.output.c_str(),
              summary.skipped, summary.head_lost, summary.head_predicted);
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

#ifndef MIRROR_MOCAP_PROCESS_NO_MAIN
int main(int argc, char** argv) {
  ros::Time::init();
  Options options;
  try {
    options = parse(argc, argv);
  } catch (const UsageError& e) {
    return tools::reportUsageError(std::cerr, "process", e.what());
  }
  try {
    return run(options);
  } catch (const std::exception& e) {
    std::cerr << "\nprocess: error: " << e.what() << "\n";
    return 1;
  }
}
#endif
