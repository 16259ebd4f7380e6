// Runs the Mirror MoCap pipeline over a recorded clip, without a ROS master, as fast as the
// machine allows, and writes a results bag plus optional CSV / TRC / C3D exports. The clip is a
// bag, a video file, or a folder / glob / list of image files.
//   rosrun mirror_mocap process clip.bag --out result.bag [--csv F] [--trc F] [--c3d F]
//   rosrun mirror_mocap process clip.mp4 --rig my_rig.yaml --out result.bag
//   rosrun mirror_mocap process 'frames/*.png' --fps 30 --rig my_rig.yaml --out result.bag
#include <geometry_msgs/PoseStamped.h>
#include <opencv2/core.hpp>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <ros/serialization.h>
#include <ros/time.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <std_msgs/Header.h>
#include <tf2_msgs/TFMessage.h>

#include <boost/foreach.hpp>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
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
#include "mirror_mocap/core/output_files.h"
#include "mirror_mocap/core/pipeline.h"
#include "mirror_mocap/core/pipeline_runner.h"
#include "mirror_mocap/core/trajectory_export.h"
#include "mirror_mocap/ros/bag_files.h"
#include "mirror_mocap/ros/conversions.h"
#include "mirror_mocap/ros/package_paths.h"
#include "mirror_mocap/core/gltf_export.h"
#include "mirror_mocap/sim/face_animation.h"
#include "mirror_mocap/sim/ict_face.h"
#include "mirror_mocap/core/frame_source.h"
#include "command_line.h"
#include "tool_main.h"
#include "layout_initialisation.h"
#include "mirror_mocap/core/layout_source.h"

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
  std::string gltf, obj_sequence;                 // face animation exports
  sim::FaceAnimationSetup face;                   // --face, --target, --target-landmarks, --face-distance
  std::string rig, colours, layout;
  bool initialise = false;  // no layout: initialise one from the clip's first frames
  std::string image_topic = "/camera/image_raw";
  std::string info_topic = "/camera/camera_info";
  std::string camera_frame;  // default: the rig's
  std::string head_frame = "head";
  std::string export_frame = "head";
  long max_frames = -1;
  int threads = core::PipelineRunner::machineThreads();
  bool progress = true;
  core::FrameSourceOptions frames = defaultFrameOptions();  // videos and images: --fps, --start-stamp
};

bool isBag(const std::string& path) { return path.size() > 4 && path.compare(path.size() - 4, 4, ".bag") == 0; }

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
    "Outputs are written under temporary names and renamed into place when the run succeeds; an output\n"
    "that is an input or another output (the same file, also through a link) is refused.\n"
    "exit codes: 0 done; 1 error (unreadable or inconsistent input, a file that cannot be written); 2 bad\n"
    "options or an output that is an input; 3 no usable result (no frame processed, or the head lost in\n"
    "every frame; the counts are printed).\n";

bool fileExists(const std::string& path) { return std::ifstream(path).good(); }

// RESULT.bag -> RESULT (where the initialised layout goes: RESULT.layout.yaml).
std::string resultStem(const std::string& output) { return isBag(output) ? output.substr(0, output.size() - 4) : output; }

Options parse(int argc, char** argv) {
  Options o;
  bool no_progress = false;
  po::options_description options = tools::optionGroup("options");
  options.add_options()("out", po::value(&o.output)->required()->value_name("FILE"), "results bag (required)")(
      "csv", po::value(&o.csv)->value_name("FILE"), "also export the markers as CSV (one row a frame, metres)")(
      "trc", po::value(&o.trc)->value_name("FILE"), "also export as TRC (mm)")(
      "c3d", po::value(&o.c3d)->value_name("FILE"), "also export as C3D (mm; estimated samples residual 0, lost -1)")(
      "export-frame", tools::oneOf(&o.export_frame, {"head", "camera"})->default_value(o.export_frame)->value_name("F"),
      "the frame of the exports: head (facial motion only) or camera")(
      "blendshapes", po::value(&o.blendshapes_csv)->value_name("FILE"),
      "also fit the ICT face's ARKit blendshape weights to the markers (bag topic /blendshapes) and write them "
      "as a Live Link Face CSV: Timecode (HH:MM:SS:FF.mmm at the clip's rate, from its first frame), "
      "BlendShapeCount, the 52 ARKit weights, HeadYaw/HeadPitch/HeadRoll (radians, the head pose's ZYX angles, "
      "0 while the head is lost) and the eye rotations (0, not measured)")(
      "blendshapes-json", po::value(&o.blendshapes_json)->value_name("FILE"), "the same as JSON")(
      "gltf", po::value(&o.gltf)->value_name("FILE"),
      "also write the face animation as glTF 2.0 binary (.glb: mesh, morph targets, their weights over time; "
      "y up, metres): without --face / --target the ICT face's 53 ARKit shapes driven by the fitted blendshape "
      "weights, else the mesh the markers drive by RBF with a compact per-clip set of morph targets")(
      "face", po::value(&o.face.face_mesh)->value_name("OBJ"),
      "the face mesh the markers drive (the subject's scan, head frame, metres; default: the ICT face)")(
      "target", po::value(&o.face.target_mesh)->value_name("OBJ"), "retarget the motion onto this face mesh (metres)")(
      "target-landmarks", po::value(&o.face.target_landmarks)->default_value(o.face.target_landmarks)->value_name("F"),
      "correspondences face -> target: 'ict' (the ICT face's 68 landmarks, two meshes of its topology) or a YAML "
      "file of point pairs (pairs: [{source: [x, y, z], target: [x, y, z]} | {source_vertex: i, target_vertex: j}])")(
      "face-distance", po::value<std::string>()->default_value("geodesic")->value_name("D"),
      "RBF distances on the face mesh: geodesic (along the surface: the lips and lids stay apart) or euclidean")(
      "obj-sequence", po::value(&o.obj_sequence)->value_name("DIR"),
      "also write the driven face mesh as one OBJ a frame (head frame, metres) into DIR (created; must not exist)")(
      "timings", po::value(&o.timings)->value_name("FILE"),
      "write CPU seconds per stage as CSV rows 'stage,seconds' (for evaluate --timings)")(
      "rig", po::value(&o.rig)->value_name("FILE"),
      "rig file (default: CLIP's rig file CLIP.rig.yaml if present, else the package's config/rig.yaml)")(
      "colours", po::value(&o.colours)->value_name("FILE"), "colour classes (default: config/colours.yaml)")(
      "layout", po::value(&o.layout)->value_name("FILE"),
      "marker layout (default: CLIP's layout file CLIP.layout.yaml if present; else, with the built-in simulated "
      "rig (no --rig), config/simulated_layout.yaml; else one initialised from CLIP's neutral start as init_layout "
      "does, written beside the results as RESULT.layout.yaml)")(
      "image-topic", po::value(&o.image_topic)->default_value(o.image_topic)->value_name("T"), "image topic in CLIP")(
      "info-topic", po::value(&o.info_topic)->default_value(o.info_topic)->value_name("T"),
      "camera_info topic in CLIP; without one the rig's camera model is used")(
      "head-frame", po::value(&o.head_frame)->default_value(o.head_frame)->value_name("F"), "name of the head frame")(
      "fps", tools::finite(&o.frames.fps)->value_name("F"),
      "videos and images: frames per second for the stamps, Hz (images need it; a video defaults to its "
      "container's rate)")("start-stamp",
                           tools::withDefault(tools::bagStamp(&o.frames.start_stamp), o.frames.start_stamp)->value_name("S"),
                           "videos and images: stamp of the first frame, seconds (ROS reads a zero stamp as 'no time')")(
      "max-frames", tools::atLeast(&o.max_frames, 1L)->value_name("N"), "stop after N images")(
      "threads", tools::withDefault(tools::atLeast(&o.threads, 1), o.threads)->value_name("N"),
      "threads: 1 runs every stage in turn; 2 reads and extracts the next frames while one is tracked (and "
      "writes the last on a thread of its own); 3 or more read and extract on threads of their own (default: "
      "the machine's cores; the output is the same)")("no-progress", po::bool_switch(&no_progress), "no progress bar");
  tools::addHelpOption(options);
  const tools::CommandLine line = tools::parseClipCommandLine(argc, argv, options, &o.inputs, kHead, kTail);
  o.progress = !no_progress;
  try {
    o.face.distance = core::rbfDistanceFromName(line.values["face-distance"].as<std::string>());
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
  if (!o.face.target_mesh.empty() && o.gltf.empty() && o.obj_sequence.empty()) {
    throw UsageError("--target needs --gltf or --obj-sequence");
  }
  if (!o.face.face_mesh.empty() && o.gltf.empty() && o.obj_sequence.empty()) {
    throw UsageError("--face needs --gltf or --obj-sequence");
  }
  for (const std::string& in : o.inputs) {
    if (isBag(in) && o.inputs.size() > 1) throw UsageError("a bag must be the only input, got '" + in + "' and others");
  }
  try {
    core::validate(o.frames);
  } catch (const std::invalid_argument& e) {
    throw UsageError(e.what());
  }
  if (o.colours.empty()) o.colours = defaultConfigFile("colours.yaml");
  // A clip's own rig and layout beside it: clip.bag / clip.mp4 -> clip.rig.yaml, clip.layout.yaml;
  // frames/ and frames/*.png -> frames.rig.yaml, frames.layout.yaml.
  const std::string stem = core::clipStem(o.inputs.front());
  const bool builtin_rig = o.rig.empty() && !fileExists(stem + ".rig.yaml");
  if (o.rig.empty()) o.rig = fileExists(stem + ".rig.yaml") ? stem + ".rig.yaml" : defaultConfigFile("rig.yaml");
  const core::LayoutChoice layout =
      core::chooseLayoutSource(o.layout, o.inputs.front(), builtin_rig, defaultConfigFile("simulated_layout.yaml"));
  o.initialise = layout.source == core::LayoutSource::Initialise;
  // Initialised: the layout is written beside the results.
  o.layout = o.initialise ? resultStem(o.output) + ".layout.yaml" : layout.path;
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
    // ARKit shapes the model lacks (the ICT face has no tongue) are exported as 0, and said so.
    const std::vector<std::string> missing = mapping_->missing();
    if (!missing.empty()) {
      std::cerr << "process: blendshapes: the face model has no shape for (exported as 0):";
      for (const auto& n : missing) std::cerr << " " << n;
      std::cerr << "\n";
    }
  }

  void write(const core::PipelineFrame& f, const ros::Time& stamp, const std::string& head_frame, BagWriter& bag) {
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
    model_weights_.emplace_back(fit.weights.begin(), fit.weights.end());
    times_.push_back(stamp.toSec());
    if (fit.ok) {
      residual2_ += fit.residual_rms * fit.residual_rms;
      ++fitted_;
    }
  }

  void exportTo(const Options& o, const core::OutputFiles& files) const {
    if (!o.blendshapes_csv.empty()) {
      files.write(o.blendshapes_csv, [&](const std::string& path) { core::writeLiveLinkFaceCsv(path, frames_, fps_); });
    }
    if (!o.blendshapes_json.empty()) {
      files.write(o.blendshapes_json, [&](const std::string& path) { core::writeBlendshapeJson(path, frames_, fps_); });
    }
    if (!o.gltf.empty() && o.face.face_mesh.empty() && o.face.target_mesh.empty()) {
      // The ICT face with its ARKit-named shapes as morph targets, driven by the fitted weights.
      const sim::IctFace ict = sim::loadIctFace();
      core::MorphAnimation anim;
      anim.base = toMeshVertices(ict.face.mesh.vertices);
      anim.triangles = ict.face.mesh.triangles;
      anim.target_names = ict.expression_names;
      for (const auto& e : ict.expressions) anim.targets.push_back(toMeshVertices(e));
      anim.times = times_;
      anim.weights = model_weights_;
      files.write(o.gltf, [&](const std::string& path) { core::writeGltfAnimation(anim, path); });
      std::printf("process: glTF %s (the ICT face, %zu ARKit morph targets, %zu frames)\n", o.gltf.c_str(), anim.targets.size(),
                  anim.times.size());
    }
    std::printf("process: blendshapes: %zu frames, %zu fitted, fit residual RMS %.3f mm\n", frames_.size(), fitted_,
                fitted_ ? 1e3 * std::sqrt(residual2_ / fitted_) : 0.0);
  }

 private:
  double fps_;
  std::unique_ptr<core::BlendshapeSolver> solver_;
  std::unique_ptr<core::ArkitMapping> mapping_;
  static core::MeshVertices toMeshVertices(const std::vector<Eigen::Vector3d>& v) {
    core::MeshVertices out(v.size(), 3);
    for (std::size_t i = 0; i < v.size(); ++i) out.row(i) = v[i].cast<float>().transpose();
    return out;
  }

  std::vector<core::LiveLinkFrame> frames_;
  std::vector<std::vector<float>> model_weights_;  // per frame, the model's shapes (names())
  std::vector<double> times_;                      // stamps, s
  double first_stamp_ = 0.0, residual2_ = 0.0;
  std::size_t fitted_ = 0;
};

// The face mesh the markers drive by RBF (--face, --target): one OBJ a frame (--obj-sequence,
// into the temporary folder `files` gives it) and the glTF export's compact morph targets. Set up
// before the clip is read, so that a bad mesh or correspondence file stops the run before anything
// is written.
class FaceMeshWriter {
 public:
  FaceMeshWriter(const Options& o, const core::MarkerLayout& layout, const core::OutputFiles& files)
      : o_(o), animator_(o.face, layout), gltf_(!o.gltf.empty() && (!o.face.face_mesh.empty() || !o.face.target_mesh.empty())),
        obj_dir_(o.obj_sequence.empty() ? std::string() : files.writePath(o.obj_sequence)) {
    std::printf("process: face mesh: %s\n", animator_.description().c_str());
  }

  void write(const core::PipelineFrame& f, const ros::Time& stamp) {
    animator_.deform(f.markers, &vertices_);
    if (!obj_dir_.empty()) core::writeObj(vertices_, animator_.output().triangles(), objPath(obj_dir_, written_));
    if (gltf_) {
      displacements_.push_back(animator_.lastCentreDisplacements());
      times_.push_back(stamp.toSec());
    }
    ++written_;
  }

  void finish(const core::OutputFiles& files) {
    if (gltf_) {
      const core::MorphAnimation anim = core::compactMorphAnimation(animator_.output(), displacements_, times_);
      files.write(o_.gltf, [&](const std::string& path) { core::writeGltfAnimation(anim, path); });
      std::printf("process: glTF %s (%d vertices, %zu morph targets, %zu frames)\n", o_.gltf.c_str(),
                  animator_.output().numVertices(), anim.targets.size(), anim.times.size());
    }
    if (!obj_dir_.empty()) std::printf("process: OBJ  %s (%zu frames)\n", o_.obj_sequence.c_str(), written_);
  }

 private:
  static std::string objPath(const std::string& dir, std::size_t frame) {
    char name[32];
    std::snprintf(name, sizeof name, "/frame_%06zu.obj", frame);
    return dir + name;
  }

  const Options& o_;
  sim::FaceAnimator animator_;
  bool gltf_;  // the RBF mesh's glTF (else the ARKit face's, from the blendshape fit)
  core::MeshVertices vertices_;
  std::vector<core::MeshVertices> displacements_;
  std::vector<double> times_;
  std::string obj_dir_;  // the --obj-sequence folder's temporary folder
  std::size_t written_ = 0;
};

// Writes each processed frame to the results bag (under the temporary name `files` gives it) and
// keeps what the exports need. The bag's chunks are not compressed: the messages are mostly
// doubles, which LZ4 shrinks little for a large share of the run's CPU time.
class ResultWriter {
 public:
  ResultWriter(const Options& o, std::string camera_frame, const core::OutputFiles& files)
      : o_(o), camera_frame_(std::move(camera_frame)), files_(files),
        out_(files.writePath(o.output), o.output, "the results bag (--out)") {}
  // Fit blendshapes as well (--blendshapes, --blendshapes-json).
  void addBlendshapes(const core::MarkerLayout& layout, double fps) {
    blendshapes_ = std::make_unique<BlendshapeWriter>(layout, fps);
  }
  void exportBlendshapes() const {
    if (blendshapes_) blendshapes_->exportTo(o_, files_);
    if (face_mesh_) face_mesh_->finish(files_);
  }
  // Drive a face mesh as well (--face, --target, --obj-sequence, --gltf with either).
  void addFaceMesh(FaceMeshWriter* writer) { face_mesh_ = writer; }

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
        toCameraFrame(f.markers, head_known ? f.head.pose : Eigen::Isometry3d(Eigen::Matrix4d::Constant(std::nan(""))));
    MarkerArray markers_camera;
    conversions::toMsg(in_camera, markers_camera);
    markers_camera.header.stamp = stamp;
    markers_camera.header.frame_id = camera_frame_;
    markers_camera.frame = frame_number;
    out_.write("/markers_camera", stamp, markers_camera);
    if (blendshapes_) blendshapes_->write(f, stamp, o_.head_frame, out_);
    if (face_mesh_) face_mesh_->write(f, stamp);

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
  const core::OutputFiles& files_;
  BagWriter out_;
  core::StageTimes sum_;
  std::vector<core::MarkerFrame> exported_;
  std::size_t written_ = 0, head_lost_ = 0, head_predicted_ = 0;
  std::unique_ptr<BlendshapeWriter> blendshapes_;
  FaceMeshWriter* face_mesh_ = nullptr;
};

struct RunSummary {
  std::size_t frames = 0, skipped = 0, head_lost = 0, head_predicted = 0;
  double rate = 0.0;  // frames per second of the clip (for TRC)
};

// A bag's images: camera model from its camera_info when there is one.
// The blendshape fit runs for its exports and for the ARKit glTF (--gltf without --face / --target).
bool needsBlendshapes(const Options& o) {
  return !o.blendshapes_csv.empty() || !o.blendshapes_json.empty() ||
         (!o.gltf.empty() && o.face.face_mesh.empty() && o.face.target_mesh.empty());
}

// A bag's sensor_msgs/Image with its pixels left in the serialized message: a fresh
// sensor_msgs::Image would allocate and zero a frame's worth of memory every frame, then copy the
// pixels into it.
struct BagImage {
  std::vector<std::uint8_t> bytes;  // the serialized message, when copied out of the bag
  std_msgs::Header header;
  std::uint32_t height = 0, width = 0, step = 0;
  std::string encoding;
  const std::uint8_t* data = nullptr;  // in `bytes`, or in the bag's buffer of its chunk
  std::uint32_t data_size = 0;

  // The pixels as an 8-bit image of `format`'s channels (std::runtime_error when the rows do not fit).
  cv::Mat pixels(core::PixelFormat format) const {
    const int channels = core::channelsOf(format);
    if (step < static_cast<std::uint64_t>(width) * channels || data_size < static_cast<std::uint64_t>(step) * height) {
      throw std::runtime_error("step " + std::to_string(step) + " and " + std::to_string(data_size) + " bytes do not hold " +
                               std::to_string(height) + " rows of " + std::to_string(width) + " pixels of " +
                               std::to_string(channels) + " bytes");
    }
    return cv::Mat(static_cast<int>(height), static_cast<int>(width), CV_8UC(channels), const_cast<std::uint8_t*>(data), step);
  }
};

}  // namespace

// A BagImage is read as a sensor_msgs/Image is, its pixels left where the stream holds them.
namespace ros {
namespace message_traits {
template <>
struct MD5Sum<BagImage> {
  static const char* value() { return MD5Sum<sensor_msgs::Image>::value(); }
  static const char* value(const BagImage&) { return value(); }
};
template <>
struct DataType<BagImage> {
  static const char* value() { return DataType<sensor_msgs::Image>::value(); }
  static const char* value(const BagImage&) { return value(); }
};
}  // namespace message_traits
namespace serialization {
template <>
struct Serializer<BagImage> {
  template <typename Stream>
  static void read(Stream& in, BagImage& image) {
    std::uint8_t is_bigendian = 0;
    deserialize(in, image.header);
    deserialize(in, image.height);
    deserialize(in, image.width);
    deserialize(in, image.encoding);
    deserialize(in, is_bigendian);  // 8-bit pixels only: no byte order
    deserialize(in, image.step);
    deserialize(in, image.data_size);
    image.data = in.advance(image.data_size);
  }
};
}  // namespace serialization
}  // namespace ros

namespace {

// Reads BagImages. In place: the pixels stay in the bag's buffer, which its next read overwrites
// (for a runner that extracts each frame before it reads the next). Else into buffers that are used
// again once the runner is done with their frame (the last holder of a frame's image hands it back,
// on whichever thread).
class BagImageReader {
 public:
  explicit BagImageReader(bool in_place) : in_place_(in_place) {}

  // The message `m` (a sensor_msgs/Image); std::runtime_error when it does not parse as one.
  std::shared_ptr<const BagImage> read(const rosbag::MessageInstance& m) {
    try {
      if (in_place_) {
        const boost::shared_ptr<const BagImage> image = m.instantiate<BagImage>();
        return std::shared_ptr<const BagImage>(image.get(), [image](const BagImage*) {});
      }
      std::unique_ptr<BagImage> image = pool_->take();
      image->bytes.resize(m.size());  // its size rarely changes: then it neither allocates nor zeroes
      ros::serialization::OStream out(image->bytes.data(), static_cast<std::uint32_t>(image->bytes.size()));
      m.write(out);
      ros::serialization::IStream in(image->bytes.data(), static_cast<std::uint32_t>(image->bytes.size()));
      ros::serialization::deserialize(in, *image);
      const std::shared_ptr<Pool> pool = pool_;
      return std::shared_ptr<const BagImage>(
          image.release(), [pool](const BagImage* done) { pool->give(std::unique_ptr<BagImage>(const_cast<BagImage*>(done))); });
    } catch (const ros::serialization::StreamOverrunException& e) {
      throw std::runtime_error("a malformed sensor_msgs/Image at " + std::to_string(m.getTime().toSec()) + " s: " + e.what());
    }
  }

 private:
  using Pool = core::FreeList<BagImage>;
  bool in_place_;
  std::shared_ptr<Pool> pool_ = std::make_shared<Pool>();  // outlives the reader while frames hold images
};

void processBag(const Options& o, core::PipelineConfig& config, const std::string& camera_frame, const core::OutputFiles& files,
                RunSummary& summary, core::StageTimes& times, std::vector<core::MarkerFrame>& exported,
                FaceMeshWriter* face_mesh) {
  const std::string& path = o.inputs.front();
  rosbag::Bag in;
  openBagForReading(in, path, "the clip");
  rosbag::View images(in, rosbag::TopicQuery(std::vector<std::string>{o.image_topic}));
  if (images.size() == 0) {
    std::ostringstream topics;
    rosbag::View all(in);
    for (const rosbag::ConnectionInfo* c : all.getConnections()) topics << " " << c->topic;
    throw std::runtime_error("clip '" + path + "' has no messages on " + o.image_topic + " (its topics:" + topics.str() + ")");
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
  ResultWriter writer(o, camera_frame, files);
  if (needsBlendshapes(o)) writer.addBlendshapes(config.layout, config.rig.fps);
  writer.addFaceMesh(face_mesh);

  std::size_t total = images.size();
  if (o.max_frames > 0 && static_cast<std::size_t>(o.max_frames) < total) total = static_cast<std::size_t>(o.max_frames);
  ProgressBar bar(total, o.progress);
  std::uint32_t frame_number = 0;
  std::size_t read = 0;
  rosbag::View::iterator next = images.begin();
  core::PipelineRunner runner(pipeline, o.threads);
  BagImageReader reader(runner.extractsBeforeNextRead());
  // Reads the next usable image (on the runner's reader thread). The frame holds its message until
  // its blobs are extracted, and a copy of its header until it is written.
  auto readImage = [&](core::RunnerFrame& f) {
    for (; next != images.end() && read < total; ++next) {
      if (!next->isType<sensor_msgs::Image>())
        throw std::runtime_error(o.image_topic + " does not hold sensor_msgs/Image messages");
      const std::shared_ptr<const BagImage> image = reader.read(*next);
      try {
        requireBagTime(image->header.stamp, o.image_topic);
        if (!core::pixelFormatFromEncoding(image->encoding, &f.format)) {
          throw std::runtime_error("unsupported encoding '" + image->encoding + "'");
        }
        if (image->width != static_cast<std::uint32_t>(config.rig.camera.width()) ||
            image->height != static_cast<std::uint32_t>(config.rig.camera.height())) {
          throw std::runtime_error("image size " + std::to_string(image->width) + "x" + std::to_string(image->height) +
                                   " differs from the camera's");
        }
        f.image = image->pixels(f.format);
        f.image_data = image;
        f.source_data = std::make_shared<const std_msgs::Header>(image->header);
      } catch (const std::exception& e) {
        ++summary.skipped;
        std::cerr << "\nprocess: frame " << frame_number << " (stamp " << image->header.stamp << ") skipped: " << e.what()
                  << "\n";
        ++frame_number;
        continue;
      }
      f.stamp = image->header.stamp.toSec();
      f.frame = frame_number++;
      ++read;
      ++next;
      return true;
    }
    return false;
  };
  runner.run(readImage, [&](const core::PipelineFrame& out, const core::RunnerFrame& f) {
    writer.write(out, *static_cast<const std_msgs::Header*>(f.source_data.get()), f.frame);
    bar.update(writer.written());
  });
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
                   const core::OutputFiles& files, RunSummary& summary, core::StageTimes& times,
                   std::vector<core::MarkerFrame>& exported, FaceMeshWriter* face_mesh) {
  core::FrameSourceOptions frame_options = o.frames;
  // With threads of its own the pipeline keeps the processors busy: a video's decoder may split a
  // frame over its threads but not decode frames ahead on them (core::FrameSourceOptions).
  if (o.threads > 1) frame_options.decoder_frame_threads = false;
  const std::unique_ptr<core::FrameSource> source = core::openFrameSource(o.inputs, frame_options);
  core::Pipeline pipeline(config);
  ResultWriter writer(o, camera_frame, files);
  if (needsBlendshapes(o)) writer.addBlendshapes(config.layout, source->fps());
  writer.addFaceMesh(face_mesh);
  std::size_t total = source->size() > 0 ? static_cast<std::size_t>(source->size()) : 0;  // 0: unknown
  if (o.max_frames > 0 && (total == 0 || static_cast<std::size_t>(o.max_frames) < total)) {
    total = static_cast<std::size_t>(o.max_frames);
  }
  ProgressBar bar(total, o.progress);
  std::size_t read = 0;
  // Decodes the next frame (on the runner's reader thread).
  auto decodeFrame = [&](core::RunnerFrame& f) {
    core::SourceFrame frame;
    if ((o.max_frames > 0 && read >= static_cast<std::size_t>(o.max_frames)) || !source->next(frame)) return false;
    if (frame.image.cols != config.rig.camera.width() || frame.image.rows != config.rig.camera.height()) {
      throw std::runtime_error(frame.name + ": image size " + std::to_string(frame.image.cols) + "x" +
                               std::to_string(frame.image.rows) + " differs from the camera of " + o.rig + " (" +
                               std::to_string(config.rig.camera.width()) + "x" + std::to_string(config.rig.camera.height()) +
                               ")");
    }
    f.image = frame.image;
    f.format = core::PixelFormat::Bgr8;
    f.stamp = frame.stamp;
    f.frame = frame.index;
    ++read;
    return true;
  };
  std_msgs::Header header;
  header.frame_id = camera_frame;
  core::PipelineRunner(pipeline, o.threads).run(decodeFrame, [&](const core::PipelineFrame& out, const core::RunnerFrame& f) {
    header.stamp = ros::Time(f.stamp);
    header.seq = f.frame;
    writer.write(out, header, f.frame);
    bar.update(writer.written());
  });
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

// The files the run reads and writes: no output may be an input or another output, and every
// output is written under a temporary name until the run has succeeded.
void stageFiles(const Options& o, core::OutputFiles& files) {
  for (const std::string& in : o.inputs) {
    files.addInput(in, "the clip");
    if (!isBag(in) && !std::ifstream(in).good()) {  // a folder or a glob: its image files
      try {
        for (const std::string& image : core::listImageFiles(in)) files.addInput(image, "the clip's image");
      } catch (const std::runtime_error&) {
        // An input that names no image: opening the clip reports it.
      }
    }
  }
  files.addInput(o.rig, "the rig file (--rig)");
  files.addInput(o.colours, "the colours file (--colours)");
  if (o.initialise) {
    files.addOutput(o.layout, "the initialised layout");
  } else {
    files.addInput(o.layout, "the layout (--layout)");
  }
  files.addInput(o.face.face_mesh, "the face mesh (--face)");
  files.addInput(o.face.target_mesh, "the target mesh (--target)");
  files.addOutput(o.output, "the results bag (--out)");
  const std::pair<const std::string*, const char*> exports[] = {{&o.csv, "the CSV export (--csv)"},
                                                                {&o.trc, "the TRC export (--trc)"},
                                                                {&o.c3d, "the C3D export (--c3d)"},
                                                                {&o.blendshapes_csv, "the blendshape CSV (--blendshapes)"},
                                                                {&o.blendshapes_json, "the blendshape JSON (--blendshapes-json)"},
                                                                {&o.gltf, "the glTF export (--gltf)"},
                                                                {&o.timings, "the timings file (--timings)"}};
  for (const auto& [path, what] : exports) {
    if (!path->empty()) files.addOutput(*path, what);
  }
  if (!o.obj_sequence.empty()) files.addOutputFolder(o.obj_sequence, "the OBJ sequence (--obj-sequence)");
}

int run(const Options& o) {
  core::PipelineConfig config;
  config.rig = core::loadRig(o.rig);
  config.colours = core::loadColourClasses(o.colours);
  core::OutputFiles files;
  stageFiles(o, files);
  if (o.initialise) {
    // No layout for this rig: the clip's neutral start gives one (init_layout's defaults).
    tools::ClipInput clip;
    clip.inputs = o.inputs;
    clip.image_topic = o.image_topic;
    clip.frames = o.frames;
    core::LayoutInitOptions init;
    core::useHeadColourOf(o.colours, init);
    core::LayoutInitReport report;
    try {
      config.layout = tools::initialiseLayoutFromClip(clip, config, init, &report);
    } catch (const core::InitialisationError& e) {
      throw std::runtime_error(std::string("no layout given and none could be initialised from the clip: ") + e.what() +
                               " (or give --layout)");
    }
    tools::printInitReport(std::cout, "process", report, config.layout);
    files.write(o.layout, [&](const std::string& path) { core::saveLayout(config.layout, path); });
    std::printf("process: layout initialised from the clip written to %s\n", o.layout.c_str());
  } else {
    config.layout = core::loadLayout(o.layout, static_cast<int>(config.colours.size()), true);
  }
  const std::string camera_frame = o.camera_frame.empty() ? config.rig.camera_frame : o.camera_frame;

  RunSummary summary;
  core::StageTimes sum;
  std::vector<core::MarkerFrame> exported;
  std::unique_ptr<FaceMeshWriter> face_mesh;
  if (!o.obj_sequence.empty() || !o.face.face_mesh.empty() || !o.face.target_mesh.empty()) {
    face_mesh = std::make_unique<FaceMeshWriter>(o, config.layout, files);
  }
  if (isBag(o.inputs.front())) {
    try {
      processBag(o, config, camera_frame, files, summary, sum, exported, face_mesh.get());
    } catch (const rosbag::BagException& e) {  // reading the clip (writes report core::WriteError)
      throw std::runtime_error(bagReadError("the clip", o.inputs.front(), e));
    }
  } else {
    processFrames(o, config, camera_frame, files, summary, sum, exported, face_mesh.get());
  }
  const std::size_t done = summary.frames;

  if (!o.csv.empty()) files.write(o.csv, [&](const std::string& path) { core::writeCsv(exported, path); });
  if (!o.trc.empty()) {
    files.write(o.trc, [&](const std::string& path) {
      core::writeTrc(exported, path, summary.rate, std::filesystem::path(o.trc).filename().string());
    });
  }
  if (!o.c3d.empty()) files.write(o.c3d, [&](const std::string& path) { core::c3d::writeMarkers(exported, path); });
  if (!o.timings.empty()) {
    files.write(o.timings, [&](const std::string& path) {
      std::ofstream t = core::openForWriting(path, "timings file");
      t << "stage,seconds\n"
        << "extraction," << sum.extraction << "\n"
        << "triangulation," << sum.triangulation << "\n"
        << "head_pose," << sum.head_pose << "\n"
        << "tracking," << sum.tracking << "\n";
      core::closeWritten(t, path, "timings file");
    });
  }
  files.commit();

  const double n = done > 0 ? static_cast<double>(done) : 1.0;
  std::printf("process: %zu frames -> %s (%zu skipped, head lost in %zu, predicted in %zu)\n", done, o.output.c_str(),
              summary.skipped, summary.head_lost, summary.head_predicted);
  std::printf(
      "process: CPU per frame: extraction %.3f ms, triangulation %.3f ms, head pose %.3f ms, tracking %.3f ms,"
      " total %.3f ms (%.0f frames/s excluding bag decoding)\n",
      1e3 * sum.extraction / n, 1e3 * sum.triangulation / n, 1e3 * sum.head_pose / n, 1e3 * sum.tracking / n,
      1e3 * sum.total() / n, sum.total() > 0 ? n / sum.total() : 0.0);
  if (!o.csv.empty()) std::printf("process: CSV  %s\n", o.csv.c_str());
  if (!o.trc.empty()) std::printf("process: TRC  %s\n", o.trc.c_str());
  if (!o.c3d.empty()) std::printf("process: C3D  %s\n", o.c3d.c_str());
  // A run that went through but gave nothing a user can use says so in its exit code, so that a
  // batch script can tell (the outputs are still written: they show what was seen).
  if (done == 0 || summary.head_lost == done) {
    std::fprintf(stderr, "process: no usable result: %zu frames processed, %zu skipped, head lost in %zu%s\n", done,
                 summary.skipped, summary.head_lost,
                 done == 0 ? " (no frame could be processed)" : " (the head was lost in every frame)");
    return tools::kNoResultExitCode;
  }
  return 0;
}

}  // namespace

#ifndef MIRROR_MOCAP_PROCESS_NO_MAIN
int main(int argc, char** argv) {
  ros::Time::init();
  return tools::runReportingErrors(
      "process", [&] { return run(parse(argc, argv)); }, true);
}
#endif
