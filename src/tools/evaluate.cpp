// evaluate: accuracy of a tracking result bag against the simulator's ground-truth bag.
//
//   rosrun mirror_mocap evaluate --truth clip.bag --result result.bag [--json F] [--plots DIR]
//                                [--blendshapes [--layout FILE]]
//
// Reads /ground_truth/markers (camera frame) and /tf camera_optical_frame -> head_truth from the
// truth bag, /markers (head frame), /head_pose (or /tf camera_optical_frame -> head) from the
// result bag, and prints the figures of core::evaluation. With --blendshapes, also
// /ground_truth/blendshapes (simulate --face ict) against /blendshapes (process --blendshapes):
// core/blendshape_evaluation.h, the shapes the layout's markers see told by the ICT face's
// blendshape solver on the clip's layout. Exit codes: 0 done, 1 an output that cannot be written
// (or another error), 2 bad arguments, unreadable input (missing file or topic, wrong message type,
// nothing to pair) or an output that is an input, 3 above --max-blendshape-rms.
//
// The bag reading lives in functions of this file (namespace mirror_mocap::evaluate_tool) so that
// the ROS unit test can call them; the test compiles this file with MIRROR_MOCAP_EVALUATE_NO_MAIN.
#include <geometry_msgs/PoseStamped.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <ros/time.h>
#include <tf2_msgs/TFMessage.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "mirror_mocap/Blendshapes.h"
#include "mirror_mocap/MarkerArray.h"
#include "mirror_mocap/core/blendshape_evaluation.h"
#include "mirror_mocap/core/blendshape_solver.h"
#include "mirror_mocap/core/evaluation.h"
#include "mirror_mocap/core/output_files.h"
#include "mirror_mocap/ros/bag_files.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/sim/ict_face.h"
#include "mirror_mocap/ros/conversions.h"
#include "command_line.h"

namespace mirror_mocap {
namespace evaluate_tool {

namespace ev = core::evaluation;
namespace po = boost::program_options;

// Bad input the user can fix: reported as one clear line, exit code 2.
class InputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct BagTopics {
  std::string truth_markers = "/ground_truth/markers";
  std::string truth_tf = "/tf";
  std::string truth_head_frame = "head_truth";
  std::string result_markers = "/markers";
  std::string result_pose = "/head_pose";
  std::string result_tf = "/tf";
  std::string result_head_frame = "head";
};

namespace {

std::string stripSlash(const std::string& frame) { return !frame.empty() && frame[0] == '/' ? frame.substr(1) : frame; }

void openBag(rosbag::Bag& bag, const std::string& path, const char* what) {
  std::ifstream probe(path);
  if (!probe) throw InputError(std::string("cannot open the ") + what + " bag '" + path + "': no such readable file");
  try {
    bag.open(path, rosbag::bagmode::Read);
  } catch (const rosbag::BagException& e) {
    throw InputError(bagReadError(std::string("the ") + what + " bag", path, e));
  }
}

// Topic -> message type of every connection in the bag.
std::map<std::string, std::string> topicTypes(const rosbag::Bag& bag) {
  std::map<std::string, std::string> out;
  rosbag::View view(bag);
  for (const rosbag::ConnectionInfo* c : view.getConnections()) out[c->topic] = c->datatype;
  return out;
}

std::string listTopics(const std::map<std::string, std::string>& types) {
  std::ostringstream o;
  bool first = true;
  for (const auto& kv : types) {
    o << (first ? "" : ", ") << kv.first << " (" << kv.second << ")";
    first = false;
  }
  return types.empty() ? "none" : o.str();
}

// Throws InputError unless the topic is in the bag with the expected type; returns false when it
// is absent and optional.
bool checkTopic(const std::map<std::string, std::string>& types, const std::string& topic, const std::string& type,
                const std::string& bag_path, bool required) {
  const auto it = types.find(topic);
  if (it == types.end()) {
    if (!required) return false;
    throw InputError("bag '" + bag_path + "' has no topic " + topic + " (" + type + "); it has: " + listTopics(types));
  }
  if (it->second != type) throw InputError("bag '" + bag_path + "': topic " + topic + " is " + it->second + ", expected " + type);
  return true;
}

// Poses by stamp (nanoseconds) with nearest-stamp lookup.
class PoseTrack {
 public:
  void add(const ros::Time& stamp, const Eigen::Isometry3d& pose) { poses_[stamp.toNSec()] = pose; }
  bool empty() const { return poses_.empty(); }
  std::size_t size() const { return poses_.size(); }
  // The pose at this stamp, or the nearest one within tolerance (seconds).
  bool find(const ros::Time& stamp, double tolerance, Eigen::Isometry3d& pose) const {
    if (poses_.empty()) return false;
    const std::uint64_t t = stamp.toNSec();
    auto it = poses_.lower_bound(t);
    auto best = poses_.end();
    double best_dt = tolerance * 1e9 + 0.5;
    for (auto c : {it, it == poses_.begin() ? poses_.end() : std::prev(it)}) {
      if (c == poses_.end()) continue;
      const double dt = std::fabs(static_cast<double>(c->first) - static_cast<double>(t));
      if (dt <= best_dt) {
        best_dt = dt;
        best = c;
      }
    }
    if (best == poses_.end()) return false;
    pose = best->second;
    return true;
  }

 private:
  std::map<std::uint64_t, Eigen::Isometry3d> poses_;
};

void readTf(const rosbag::Bag& bag, const std::string& topic, const std::string& child_frame, PoseTrack& track,
            std::set<std::string>& parents) {
  rosbag::View view(bag, rosbag::TopicQuery(topic));
  for (const rosbag::MessageInstance& mi : view) {
    const tf2_msgs::TFMessage::ConstPtr tf = mi.instantiate<tf2_msgs::TFMessage>();
    if (!tf) continue;
    for (const geometry_msgs::TransformStamped& t : tf->transforms) {
      if (stripSlash(t.child_frame_id) != child_frame) continue;
      track.add(t.header.stamp, conversions::fromTransformMsg(t.transform));
      parents.insert(stripSlash(t.header.frame_id));
    }
  }
}

double medianSpacing(std::vector<double> stamps) {
  std::sort(stamps.begin(), stamps.end());
  std::vector<double> d;
  for (std::size_t k = 1; k < stamps.size(); ++k)
    if (stamps[k] > stamps[k - 1]) d.push_back(stamps[k] - stamps[k - 1]);
  if (d.empty()) return 0.0;
  std::nth_element(d.begin(), d.begin() + static_cast<long>(d.size() / 2), d.end());
  return d[d.size() / 2];
}

}  // namespace

// Ground truth: every marker in the camera frame with the true head pose. Frames whose pose is
// missing (no tf within half a frame) are dropped and counted in `frames_without_pose`.
std::vector<ev::TruthFrame> readTruthBag(const std::string& path, const BagTopics& topics,
                                         std::size_t* frames_without_pose = nullptr) {
  rosbag::Bag bag;
  openBag(bag, path, "truth");
  const auto types = topicTypes(bag);
  checkTopic(types, topics.truth_markers, "mirror_mocap/MarkerArray", path, true);
  checkTopic(types, topics.truth_tf, "tf2_msgs/TFMessage", path, true);

  PoseTrack poses;
  std::set<std::string> parents;
  readTf(bag, topics.truth_tf, topics.truth_head_frame, poses, parents);
  if (poses.empty())
    throw InputError("truth bag '" + path + "': " + topics.truth_tf + " has no transform to the frame '" +
                     topics.truth_head_frame + "' (the true head pose)");

  std::vector<core::MarkerFrame> markers;
  std::vector<ros::Time> stamps;
  rosbag::View view(bag, rosbag::TopicQuery(topics.truth_markers));
  for (const rosbag::MessageInstance& mi : view) {
    const MarkerArray::ConstPtr msg = mi.instantiate<MarkerArray>();
    if (!msg) continue;
    if (!msg->header.frame_id.empty() && !parents.count(stripSlash(msg->header.frame_id)))
      throw InputError("truth bag '" + path + "': the markers are in frame '" + msg->header.frame_id +
                       "' but the head pose is given relative to '" + *parents.begin() + "'");
    markers.push_back(conversions::fromMsg(*msg));
    stamps.push_back(msg->header.stamp);
  }
  if (markers.empty()) throw InputError("truth bag '" + path + "': no messages on " + topics.truth_markers);
  std::vector<double> secs;
  for (const ros::Time& t : stamps) secs.push_back(t.toSec());
  const double tolerance = 0.5 * medianSpacing(secs);

  std::vector<ev::TruthFrame> out;
  std::size_t dropped = 0;
  for (std::size_t k = 0; k < markers.size(); ++k) {
    ev::TruthFrame tf;
    if (!poses.find(stamps[k], tolerance, tf.camera_from_head)) {
      ++dropped;
      continue;
    }
    tf.markers = std::move(markers[k]);
    out.push_back(std::move(tf));
  }
  if (frames_without_pose) *frames_without_pose = dropped;
  if (out.empty()) throw InputError("truth bag '" + path + "': no marker frame has a head pose at its stamp");
  return out;
}

// The pipeline's result: markers (head frame, or camera frame when their frame_id says so) and
// the estimated head pose from the PoseStamped topic, else from tf.
std::vector<ev::ResultFrame> readResultBag(const std::string& path, const BagTopics& topics,
                                           const std::string& camera_frame = "camera_optical_frame") {
  rosbag::Bag bag;
  openBag(bag, path, "result");
  const auto types = topicTypes(bag);
  checkTopic(types, topics.result_markers, "mirror_mocap/MarkerArray", path, true);
  const bool have_pose_topic = checkTopic(types, topics.result_pose, "geometry_msgs/PoseStamped", path, false);
  const bool have_tf = checkTopic(types, topics.result_tf, "tf2_msgs/TFMessage", path, false);

  PoseTrack poses;
  if (have_pose_topic) {
    rosbag::View view(bag, rosbag::TopicQuery(topics.result_pose));
    for (const rosbag::MessageInstance& mi : view) {
      const geometry_msgs::PoseStamped::ConstPtr p = mi.instantiate<geometry_msgs::PoseStamped>();
      if (!p) continue;
      Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
      const Eigen::Quaterniond q(p->pose.orientation.w, p->pose.orientation.x, p->pose.orientation.y, p->pose.orientation.z);
      if (!(q.norm() > 0.5)) continue;  // NaN or zero orientation: no pose this frame
      pose.linear() = q.normalized().toRotationMatrix();
      pose.translation() = Eigen::Vector3d(p->pose.position.x, p->pose.position.y, p->pose.position.z);
      if (!pose.matrix().allFinite()) continue;
      poses.add(p->header.stamp, pose);
    }
  }
  if (poses.empty() && have_tf) {
    std::set<std::string> parents;
    readTf(bag, topics.result_tf, topics.result_head_frame, poses, parents);
  }

  std::vector<ev::ResultFrame> out;
  rosbag::View view(bag, rosbag::TopicQuery(topics.result_markers));
  for (const rosbag::MessageInstance& mi : view) {
    const MarkerArray::ConstPtr msg = mi.instantiate<MarkerArray>();
    if (!msg) continue;
    ev::ResultFrame rf;
    rf.markers = conversions::fromMsg(*msg);
    rf.markers_in_head_frame = stripSlash(msg->header.frame_id) != camera_frame;
    // Poses carry the marker's own stamp (same image): exact match only.
    rf.has_head_pose = poses.find(msg->header.stamp, 0.0, rf.camera_from_head);
    out.push_back(std::move(rf));
  }
  if (out.empty()) throw InputError("result bag '" + path + "': no messages on " + topics.result_markers);
  return out;
}

// Blendshape weights of a topic (mirror_mocap/Blendshapes): the names of its first message, which
// every message must keep.
core::BlendshapeSeries readBlendshapes(const std::string& path, const std::string& topic, const char* what) {
  rosbag::Bag bag;
  openBag(bag, path, what);
  checkTopic(topicTypes(bag), topic, "mirror_mocap/Blendshapes", path, true);
  core::BlendshapeSeries s;
  rosbag::View view(bag, rosbag::TopicQuery(topic));
  for (const rosbag::MessageInstance& mi : view) {
    const Blendshapes::ConstPtr msg = mi.instantiate<Blendshapes>();
    if (!msg) continue;
    if (s.samples.empty()) s.names = msg->names;
    if (msg->names != s.names || msg->weights.size() != s.names.size())
      throw InputError("bag '" + path + "': " + topic + " changes its names or has a wrong number of weights");
    s.samples.push_back({msg->header.stamp.toSec(), std::vector<double>(msg->weights.begin(), msg->weights.end())});
  }
  if (s.samples.empty()) throw InputError("bag '" + path + "': no messages on " + topic);
  return s;
}

// The clip's layout beside it: CLIP without .bag, plus .layout.yaml (as simulate writes it).
std::string layoutBeside(const std::string& clip) {
  const bool bag = clip.size() > 4 && clip.compare(clip.size() - 4, 4, ".bag") == 0;
  return (bag ? clip.substr(0, clip.size() - 4) : clip) + ".layout.yaml";
}

// The weights of the result against the truth's, per shape of the ICT face.
core::BlendshapeReport evaluateBlendshapeBags(const std::string& truth_path, const std::string& result_path,
                                              const std::string& layout_path) {
  const core::BlendshapeSeries truth = readBlendshapes(truth_path, "/ground_truth/blendshapes", "truth");
  const core::BlendshapeSeries fitted = readBlendshapes(result_path, "/blendshapes", "result");
  core::MarkerLayout layout;
  try {
    layout = core::loadLayout(layout_path);
  } catch (const std::exception& e) {
    throw InputError("the clip's layout (--layout): " + std::string(e.what()));
  }
  const core::BlendshapeSolver solver(sim::loadIctFace().basis(), layout);
  std::vector<bool> seen;
  for (int k = 0; k < static_cast<int>(solver.names().size()); ++k) seen.push_back(solver.observable(k));
  try {
    return core::evaluateBlendshapes(truth, fitted, solver.names(), seen);
  } catch (const std::invalid_argument& e) {
    throw InputError(e.what());
  }
}

namespace {

const char* kHead =
    "usage: rosrun mirror_mocap evaluate --truth CLIP.bag --result RESULT.bag [options]\n"
    "\n"
    "Compares the tracked markers and head pose of RESULT.bag with the ground truth of CLIP.bag\n"
    "(a bag written by the simulator) and prints a summary table (mm, degrees, %). With --blendshapes,\n"
    "also each ARKit-named shape's weight error (RMS) against the truth of a clip of the ICT face\n"
    "(simulate --face ict); the overall RMS is over the shapes that move marked skin, the others (eye\n"
    "look, tongue, pupils, shapes the layout cannot see) are reported apart.\n";

const char* kTail =
    "Exit status: 0 on success, 1 when an output cannot be written (named, with the reason), 2 for bad\n"
    "arguments, unreadable input or an output that is an input, 3 when the blendshape RMS is above\n"
    "--max-blendshape-rms.\n";

}  // namespace

int run(int argc, char** argv, std::ostream& out = std::cout, std::ostream& err = std::cerr) {
  BagTopics topics;
  std::string truth_path, result_path, json_path, plots_dir, timings_path, camera_frame = "camera_optical_frame";
  std::string layout_path;
  bool blendshapes = false;
  double max_blendshape_rms = -1.0;
  ev::Options options;
  po::options_description cli = tools::optionGroup("options");
  cli.add_options()("truth", po::value(&truth_path)->required()->value_name("FILE"),
                    "ground-truth bag (required): MarkerArray in the camera frame + tf to the true head")(
      "result", po::value(&result_path)->required()->value_name("FILE"),
      "result bag (required): MarkerArray in the head frame + PoseStamped / tf head pose")(
      "json", po::value(&json_path)->value_name("FILE"), "also write every figure (SI units) and the per-frame series as JSON")(
      "plots", po::value(&plots_dir)->value_name("DIR"),
      "write error_over_time.png, tracking_errors.png, head_pose_error.png into DIR")(
      "timings", po::value(&timings_path)->value_name("FILE"),
      "CPU time per stage, CSV rows 'stage,seconds' (rows of a stage add up): adds the distribution to the "
      "table and JSON, and cpu_time.png to --plots")(
      "truth-topic", po::value(&topics.truth_markers)->default_value(topics.truth_markers)->value_name("T"),
      "truth markers topic")("truth-head-frame",
                             po::value(&topics.truth_head_frame)->default_value(topics.truth_head_frame)->value_name("F"),
                             "true head frame in the truth tf")(
      "markers-topic", po::value(&topics.result_markers)->default_value(topics.result_markers)->value_name("T"),
      "result markers topic")("pose-topic", po::value(&topics.result_pose)->default_value(topics.result_pose)->value_name("T"),
                              "result head pose topic (falls back to /tf)")(
      "head-frame", po::value(&topics.result_head_frame)->default_value(topics.result_head_frame)->value_name("F"),
      "estimated head frame in the result tf")(
      "camera-frame", po::value(&camera_frame)->default_value(camera_frame)->value_name("F"), "camera frame name")(
      "swap-frames", tools::atLeast(&options.swap_min_frames, 1)->default_value(options.swap_min_frames)->value_name("N"),
      "frames a marker must sit nearer another's truth to count as a swap")(
      "stamp-tolerance", tools::atLeast(&options.stamp_tolerance, 0.0)->value_name("S"),
      "seconds for pairing stamps (default: half the truth frame spacing)")(
      "blendshapes", po::bool_switch(&blendshapes),
      "also compare /blendshapes of the result with /ground_truth/blendshapes of the truth, per shape")(
      "layout", po::value(&layout_path)->value_name("FILE"),
      "with --blendshapes: the clip's marker layout (default: the truth bag without .bag, plus .layout.yaml)")(
      "max-blendshape-rms", tools::atLeast(&max_blendshape_rms, 0.0)->value_name("X"),
      "with --blendshapes: exit with status 3 when the RMS over the shapes that move marked skin exceeds X");
  tools::addHelpOption(cli);
  try {
    if (tools::parseCommandLine(tools::arguments(argc, argv), cli).help) {
      out << tools::helpText(kHead, cli, kTail);
      return 0;
    }
    if (!blendshapes && (!layout_path.empty() || max_blendshape_rms >= 0.0))
      throw tools::UsageError("--layout and --max-blendshape-rms need --blendshapes");

    std::vector<ev::StageTime> stages;
    if (!timings_path.empty()) {
      try {
        stages = ev::readStageTimes(timings_path);
      } catch (const std::runtime_error& e) {
        throw InputError(e.what());
      }
    }
    std::size_t without_pose = 0;
    std::vector<ev::TruthFrame> truth;
    std::vector<ev::ResultFrame> result;
    try {
      truth = readTruthBag(truth_path, topics, &without_pose);
    } catch (const rosbag::BagException& e) {  // a chunk cut off or damaged
      throw InputError(bagReadError("the truth bag", truth_path, e));
    }
    try {
      result = readResultBag(result_path, topics, camera_frame);
    } catch (const rosbag::BagException& e) {
      throw InputError(bagReadError("the result bag", result_path, e));
    }
    if (without_pose > 0) err << "evaluate: warning: " << without_pose << " truth frames have no head pose; skipped\n";
    const ev::Report report = ev::evaluate(truth, result, options);
    if (report.matched_frames == 0)
      throw InputError("no result frame has a ground-truth frame at its stamp (truth " +
                       std::to_string(truth.front().markers.stamp) + ".." + std::to_string(truth.back().markers.stamp) +
                       " s, result " + std::to_string(result.front().markers.stamp) + ".." +
                       std::to_string(result.back().markers.stamp) + " s)");
    // The outputs: none may be an input; each is written under a temporary name and renamed
    // into place once all are written.
    core::OutputFiles files;
    files.addInput(truth_path, "the truth bag (--truth)");
    files.addInput(result_path, "the result bag (--result)");
    files.addInput(timings_path, "the timings file (--timings)");
    if (!json_path.empty()) files.addOutput(json_path, "the JSON file (--json)");
    std::vector<std::pair<std::string, cv::Mat>> plots;
    if (!plots_dir.empty()) {
      plots = ev::plotImages(report);
      if (!stages.empty()) plots.emplace_back(ev::kStageTimePlotName, ev::stageTimePlotImage(stages));
      ev::createPlotDirectory(plots_dir);
      for (auto& [name, image] : plots) {
        name = (std::filesystem::path(plots_dir) / name).string();
        files.addOutput(name, "the plot (--plots)");
      }
    }
    out << ev::summaryTable(report, stages);
    bool blendshapes_above_limit = false;
    if (blendshapes) {
      const core::BlendshapeReport weights =
          evaluateBlendshapeBags(truth_path, result_path, layout_path.empty() ? layoutBeside(truth_path) : layout_path);
      out << core::blendshapeTable(weights);
      if (max_blendshape_rms >= 0.0 && weights.marked_rms > max_blendshape_rms) {
        out << "  blendshape weight RMS above --max-blendshape-rms " << max_blendshape_rms << "\n";
        blendshapes_above_limit = true;
      }
    }
    if (!json_path.empty()) {
      files.write(json_path, [&](const std::string& path) {
        std::ofstream js = core::openForWriting(path, "JSON file");
        js << ev::toJson(report, true, stages);
        core::closeWritten(js, path, "JSON file");
      });
    }
    for (const auto& [path, image] : plots) {
      files.write(path, [&](const std::string& write_path) { ev::writePng(write_path, image); });
    }
    files.commit();
    if (!json_path.empty()) out << "  JSON: " << json_path << "\n";
    for (const auto& plot : plots) out << "  plot: " << plot.first << "\n";
    if (blendshapes_above_limit) return 3;
  } catch (const tools::UsageError& e) {
    return tools::reportUsageError(err, "evaluate", e.what());
  } catch (const core::OutputClash& e) {
    return tools::reportUsageError(err, "evaluate", e.what());
  } catch (const InputError& e) {
    err << "evaluate: error: " << e.what() << "\n(see --help)\n";
    return 2;
  } catch (const rosbag::BagException& e) {
    err << "evaluate: error reading a bag: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {  // an output that cannot be written, or another failure
    err << "evaluate: error: " << e.what() << "\n";
    return 1;
  }
  return 0;
}

}  // namespace evaluate_tool
}  // namespace mirror_mocap

#ifndef MIRROR_MOCAP_EVALUATE_NO_MAIN
int main(int argc, char** argv) { return mirror_mocap::evaluate_tool::run(argc, argv); }
#endif
