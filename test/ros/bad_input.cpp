// Bad input to every nodelet (README, Reliability), the cases the per-stage rostests do not cover:
//  - configuration files with NaN, a zero-length mirror normal, unknown keys, no colour classes or
//    a class without samples, layouts with duplicate ids, no head markers or NaN: every nodelet
//    that reads the file logs a FATAL naming the parameter, subscribes to nothing (publishes
//    nothing) and reports the reason on /diagnostics at ERROR, without crashing the process;
//  - camera_info with K = 0 or NaN, a camera_info size different from the blobs' image size, no
//    camera_info at all (TriangulationNodelet), non-finite candidates (HeadPoseNodelet,
//    TrackingNodelet): diagnostics ERROR naming the topic, the frame skipped, and output again
//    for the next good frame.
// The image cases of ExtractionNodelet (encoding, size, step, data, camera_info) are in
// extraction_nodelet.cpp. All nodelets run in this process (nodelet::Loader), as in a manager.
#include <gtest/gtest.h>

#include <diagnostic_msgs/DiagnosticArray.h>
#include <geometry_msgs/PoseStamped.h>
#include <nodelet/loader.h>
#include <ros/ros.h>
#include <rosgraph_msgs/Log.h>
#include <sensor_msgs/Image.h>

#include <boost/thread/mutex.hpp>

#include <unistd.h>

#include <cmath>
#include <fstream>
#include <functional>
#include <iterator>
#include <limits>
#include <string>
#include <vector>

#include "../unit/test_triangulation_synthetic.h"
#include "mirror_mocap/Blobs.h"
#include "mirror_mocap/Candidates.h"
#include "mirror_mocap/MarkerArray.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/ros/conversions.h"
#include "ros_test_helpers.h"

using namespace mirror_mocap;

namespace {

const std::string kConfig = std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/";
const std::string kRigFile = kConfig + "rig.yaml";
const std::string kColoursFile = kConfig + "colours.yaml";
const std::string kLayoutFile = kConfig + "simulated_layout.yaml";

using mirror_mocap_test::Inbox;
using mirror_mocap_test::waitFor;

std::string slurp(const std::string& path) {
  std::ifstream in(path);
  EXPECT_TRUE(in.good()) << path;
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// `text` with the first `from` replaced (all of them when `all`); fails the test when absent, so a
// changed config file cannot silently turn a case into a good file.
std::string replaced(std::string text, const std::string& from, const std::string& to, bool all = false) {
  std::size_t pos = text.find(from);
  EXPECT_NE(pos, std::string::npos) << "'" << from << "' not in the file";
  while (pos != std::string::npos) {
    text.replace(pos, from.size(), to);
    if (!all) break;
    pos = text.find(from, pos + to.size());
  }
  return text;
}

std::string writeTemp(const std::string& name, const std::string& text) {
  const std::string path = ::testing::TempDir() + "/mirror_mocap_bad_input_" + std::to_string(getpid()) + "_" + name + ".yaml";
  std::ofstream(path) << text;
  return path;
}

// Every /diagnostics status and /rosout message seen.
class Monitor {
 public:
  explicit Monitor(ros::NodeHandle& nh) : diagnostics_(nh, "/diagnostics"), log_(nh, "/rosout") {}

  // An ERROR status of a node whose name contains `node`, with a message containing every part.
  // (diagnostic_updater names a status "<node name without the leading slash>: <task>".)
  bool errorStatus(std::string node, const std::vector<std::string>& parts, std::size_t since = 0) {
    if (!node.empty() && node[0] == '/') node.erase(0, 1);
    const auto arrays = diagnostics_.all();
    for (std::size_t i = since; i < arrays.size(); ++i) {
      for (const auto& s : arrays[i]->status) {
        if (s.level != diagnostic_msgs::DiagnosticStatus::ERROR || s.name.find(node) == std::string::npos) continue;
        bool all = true;
        for (const std::string& p : parts) all = all && s.message.find(p) != std::string::npos;
        if (all) return true;
      }
    }
    return false;
  }
  // A WARN status of a node whose name contains `node`, with a message containing every part.
  bool warnStatus(std::string node, const std::vector<std::string>& parts, std::size_t since = 0) {
    if (!node.empty() && node[0] == '/') node.erase(0, 1);
    const auto arrays = diagnostics_.all();
    for (std::size_t i = since; i < arrays.size(); ++i) {
      for (const auto& s : arrays[i]->status) {
        if (s.level != diagnostic_msgs::DiagnosticStatus::WARN || s.name.find(node) == std::string::npos) continue;
        bool all = true;
        for (const std::string& p : parts) all = all && s.message.find(p) != std::string::npos;
        if (all) return true;
      }
    }
    return false;
  }
  bool okStatus(std::string node, std::size_t since) {
    if (!node.empty() && node[0] == '/') node.erase(0, 1);
    const auto arrays = diagnostics_.all();
    for (std::size_t i = since; i < arrays.size(); ++i)
      for (const auto& s : arrays[i]->status)
        if (s.level == diagnostic_msgs::DiagnosticStatus::OK && s.name.find(node) != std::string::npos) return true;
    return false;
  }
  std::size_t diagnosticsMark() { return diagnostics_.size(); }
  // A log message at `level` containing every part.
  bool logged(std::uint8_t level, const std::vector<std::string>& parts) {
    for (const auto& m : log_.all()) {
      if (m->level != level) continue;
      bool all = true;
      for (const std::string& p : parts) all = all && m->msg.find(p) != std::string::npos;
      if (all) return true;
    }
    return false;
  }

 private:
  Inbox<diagnostic_msgs::DiagnosticArray> diagnostics_;
  Inbox<rosgraph_msgs::Log> log_;
};

// Whether any node subscribes `topic` (from the master, so the type does not matter).
bool subscribed(const std::string& topic) {
  XmlRpc::XmlRpcValue args, result, payload;
  args[0] = ros::this_node::getName();
  if (!ros::master::execute("getSystemState", args, result, payload, true)) return true;
  XmlRpc::XmlRpcValue& subscribers = payload[1];
  for (int i = 0; i < subscribers.size(); ++i)
    if (static_cast<std::string>(subscribers[i][0]) == topic) return true;
  return false;
}

bool advertised(const std::string& topic) {
  ros::master::V_TopicInfo topics;
  ros::master::getTopics(topics);
  for (const auto& t : topics)
    if (t.name == topic) return true;
  return false;
}

class BadInput : public ::testing::Test {
 protected:
  ros::NodeHandle nh;
};

// ---- configuration files --------------------------------------------------------------------------

struct ConfigCase {
  std::string ns;         // the nodelet runs as /<ns>/stage
  std::string type;       // mirror_mocap/...Nodelet
  std::string param;      // the file parameter
  std::string file;       // the bad file
  std::string detail;     // what the message must say besides the parameter (a key or a reason)
  std::string in_topic;   // a topic the nodelet would subscribe (empty: a publisher)
  std::string out_topic;  // a topic it would advertise
};

TEST_F(BadInput, BadConfigurationFilesAreFatalNamedAndOnDiagnostics) {
  Monitor monitor(nh);
  const std::string rig = slurp(kRigFile), colours = slurp(kColoursFile), layout = slurp(kLayoutFile);
  const std::string left_normal = "normal: [0.994427700126074, 0.0, -0.10542081967983043]";
  const std::string rig_nan = writeTemp("rig_nan", replaced(rig, "K: [560.0,", "K: [.nan,"));
  const std::string rig_zero = writeTemp("rig_zero_normal", replaced(rig, left_normal, "normal: [0.0, 0.0, 0.0]"));
  const std::string rig_unknown = writeTemp("rig_unknown_key", replaced(rig, "camera:\n", "lens_colour: blue\ncamera:\n"));
  const std::string colours_empty = writeTemp("colours_empty", "classes: []\n");
  const std::string colours_no_samples = writeTemp("colours_no_samples", "classes:\n  - name: \"pink\"\n    samples: []\n");
  const std::string colours_unknown =
      writeTemp("colours_unknown_key", replaced(colours, "classes:\n", "brightness: 3\nclasses:\n"));
  const std::string layout_dup = writeTemp("layout_duplicate_id", replaced(layout, "id: 1,", "id: 0,"));
  const std::string layout_no_head = writeTemp("layout_no_head", replaced(layout, "head: 1", "head: 0", true));
  const std::string layout_nan = writeTemp("layout_nan", replaced(layout, "-0.044946438824250236", ".nan"));
  const std::string layout_unknown = writeTemp("layout_unknown_key", replaced(layout, "name: m000,", "name: m000, size: 3,"));

  const std::string ex = "mirror_mocap/ExtractionNodelet", tri = "mirror_mocap/TriangulationNodelet",
                    head = "mirror_mocap/HeadPoseNodelet", track = "mirror_mocap/TrackingNodelet",
                    sim = "mirror_mocap/SimulatedRigNodelet";
  const std::vector<ConfigCase> cases = {
      {"ex_rig_nan", ex, "rig_file", rig_nan, "camera.K[0]", "camera/image_raw", "blobs"},
      {"ex_rig_zero", ex, "rig_file", rig_zero, "normal", "camera/image_raw", "blobs"},
      {"ex_rig_unknown", ex, "rig_file", rig_unknown, "lens_colour: unknown key", "camera/image_raw", "blobs"},
      {"ex_col_empty", ex, "colours_file", colours_empty, "classes", "camera/image_raw", "blobs"},
      {"ex_col_nosamples", ex, "colours_file", colours_no_samples, "samples", "camera/image_raw", "blobs"},
      {"ex_col_unknown", ex, "colours_file", colours_unknown, "brightness: unknown key", "camera/image_raw", "blobs"},
      {"tri_rig_nan", tri, "rig_file", rig_nan, "camera.K[0]", "blobs", "candidates"},
      {"tri_rig_zero", tri, "rig_file", rig_zero, "normal", "blobs", "candidates"},
      {"tri_rig_unknown", tri, "rig_file", rig_unknown, "lens_colour: unknown key", "blobs", "candidates"},
      {"head_dup", head, "layout_file", layout_dup, "duplicate id", "candidates", "head_pose"},
      {"head_nohead", head, "layout_file", layout_no_head, "head markers", "candidates", "head_pose"},
      {"head_nan", head, "layout_file", layout_nan, "not finite", "candidates", "head_pose"},
      {"head_unknown", head, "layout_file", layout_unknown, "unknown key 'size'", "candidates", "head_pose"},
      {"track_dup", track, "layout_file", layout_dup, "duplicate id", "candidates_head", "markers"},
      {"track_nan", track, "layout_file", layout_nan, "not finite", "candidates_head", "markers"},
      {"track_unknown", track, "layout_file", layout_unknown, "unknown key 'size'", "candidates_head", "markers"},
      {"sim_rig_nan", sim, "rig_file", rig_nan, "camera.K[0]", "", "camera/image_raw"},
      {"sim_rig_zero", sim, "rig_file", rig_zero, "normal", "", "camera/image_raw"},
      {"sim_rig_unknown", sim, "rig_file", rig_unknown, "lens_colour: unknown key", "", "camera/image_raw"},
  };
  nodelet::Loader loader(false);
  for (const ConfigCase& c : cases) {
    const std::string name = "/" + c.ns + "/stage";
    ros::param::set(name + "/" + c.param, c.file);
    if (c.type == head || c.type == track) ros::param::set(name + "/layout_file", c.file);
    ASSERT_TRUE(loader.load(name, c.type, {}, {})) << c.ns;
  }
  ros::WallDuration(1.0).sleep();
  for (const ConfigCase& c : cases) {
    SCOPED_TRACE(c.ns + " (" + c.type + ", ~" + c.param + ")");
    EXPECT_TRUE(waitFor(
        [&] {
          return monitor.logged(rosgraph_msgs::Log::FATAL, {"~" + c.param, c.file, c.detail});
        },
        5.0))
        << "no FATAL naming ~" << c.param << ", the file and '" << c.detail << "'";
    EXPECT_TRUE(waitFor(
        [&] {
          return monitor.errorStatus("/" + c.ns + "/", {"~" + c.param, c.detail});
        },
        5.0))
        << "no diagnostics ERROR naming ~" << c.param << " and '" << c.detail << "'";
    if (!c.in_topic.empty()) {
      EXPECT_FALSE(subscribed("/" + c.ns + "/" + c.in_topic)) << "subscribed despite the bad file";
    }
    EXPECT_FALSE(advertised("/" + c.ns + "/" + c.out_topic)) << "advertised " << c.out_topic << " despite the bad file";
  }
}

// ---- TriangulationNodelet: camera_info faults and recovery -----------------------------------------

class TriangulationInput : public BadInput {
 protected:
  void SetUp() override {
    rig = core::loadRig(kRigFile);
    ros::param::set("/tri_in/triangulation/rig_file", kRigFile);
    ASSERT_TRUE(loader.load("/tri_in/triangulation", "mirror_mocap/TriangulationNodelet", {}, {}));
    blobs_pub = nh.advertise<Blobs>("/tri_in/blobs", 10);
    info_pub = nh.advertise<sensor_msgs::CameraInfo>("/tri_in/camera/camera_info", 10, true);
    ASSERT_TRUE(waitFor([&] { return blobs_pub.getNumSubscribers() > 0 && info_pub.getNumSubscribers() > 0; }, 10.0));
  }

  sensor_msgs::CameraInfo goodInfo() { return conversions::toCameraInfo(rig.camera, rig.camera_frame); }

  // Publishes one Blobs message of the synthetic face with a fresh stamp; returns the stamp.
  ros::Time publishBlobs() {
    Blobs msg;
    conversions::toMsg(face.frame(frame, 0.1).blobs, msg);
    stamp += ros::Duration(1.0 / 30.0);
    msg.header.stamp = stamp;
    msg.header.frame_id = rig.camera_frame;
    msg.frame = frame++;
    blobs_pub.publish(msg);
    return stamp;
  }

  bool candidatesFor(const ros::Time& t) {
    for (const auto& c : candidates.all())
      if (c->header.stamp == t) return true;
    return false;
  }

  // A bad camera_info (or none, when `info` is null) makes the next blobs an ERROR naming `topic`
  // and `reason`, without candidates; a good camera_info then gives candidates again.
  void expectSkippedThenResumed(const sensor_msgs::CameraInfo* info, const std::string& topic, const std::string& reason) {
    const std::size_t mark = monitor.diagnosticsMark();
    if (info) info_pub.publish(*info);
    ros::WallDuration(0.2).sleep();
    const ros::Time bad = publishBlobs();
    EXPECT_TRUE(waitFor(
        [&] {
          return monitor.errorStatus("/tri_in/", {topic, reason}, mark);
        },
        5.0))
        << "no diagnostics ERROR naming " << topic << " and '" << reason << "'";
    EXPECT_TRUE(monitor.logged(rosgraph_msgs::Log::ERROR, {topic, reason}) ||
                waitFor(
                    [&] {
                      return monitor.logged(rosgraph_msgs::Log::ERROR, {topic, reason});
                    },
                    3.0))
        << "no logged error naming " << topic;
    info_pub.publish(goodInfo());
    ros::WallDuration(0.2).sleep();
    const ros::Time good = publishBlobs();
    EXPECT_TRUE(waitFor([&] { return candidatesFor(good); }, 5.0)) << "no candidates after good input returned";
    EXPECT_FALSE(candidatesFor(bad)) << "candidates published for a skipped frame";
  }

  nodelet::Loader loader{false};
  Monitor monitor{nh};
  core::RigConfig rig;
  synthetic::SyntheticFace face{core::loadRig(kRigFile), 100, 5};
  ros::Publisher blobs_pub, info_pub;
  Inbox<Candidates> candidates{nh, "/tri_in/candidates"};
  ros::Time stamp{100, 0};
  std::uint32_t frame = 0;
};

TEST_F(TriangulationInput, CameraInfoFaultsAreSkippedAndRecovered) {
  // A malformed first camera_info: nothing to triangulate with yet.
  sensor_msgs::CameraInfo zero_k = goodInfo();
  zero_k.K.fill(0.0);
  expectSkippedThenResumed(&zero_k, "camera/camera_info", "K");
  // Malformed ones after a good one are skipped and counted: the good calibration stays in use.
  sensor_msgs::CameraInfo nan_k = goodInfo();
  nan_k.K[2] = std::numeric_limits<double>::quiet_NaN();
  {
    const std::size_t mark = monitor.diagnosticsMark();
    info_pub.publish(nan_k);
    ros::WallDuration(0.2).sleep();
    const ros::Time t = publishBlobs();
    EXPECT_TRUE(waitFor([&] { return candidatesFor(t); }, 5.0)) << "a malformed camera_info stopped the triangulation";
    EXPECT_TRUE(waitFor(
        [&] {
          return monitor.warnStatus("/tri_in/", {"camera_info skipped", "K"}, mark);
        },
        5.0))
        << "no diagnostics WARN naming the skipped camera_info";
    info_pub.publish(goodInfo());
    ros::WallDuration(0.2).sleep();
  }
  // A camera_info for another image size than the rig's: an error naming both, no candidates.
  sensor_msgs::CameraInfo other_size = goodInfo();
  other_size.width = 1280;
  other_size.height = 720;
  expectSkippedThenResumed(&other_size, "camera_info", "1280x720 differs from the rig's 720x480");
}

TEST_F(TriangulationInput, NoCameraInfoYetSkipsFrames) {
  expectSkippedThenResumed(nullptr, "camera_info", "no camera_info received yet");
}

// ---- HeadPoseNodelet and TrackingNodelet: non-finite candidates ------------------------------------

// The layout's markers as candidates: in the camera frame with the head 0.55 m ahead (head pose),
// or in the head frame as they are (tracking).
Candidates layoutCandidates(const core::MarkerLayout& layout, const Eigen::Vector3d& offset, const std::string& frame_id,
                            const ros::Time& stamp, std::uint32_t frame) {
  Candidates msg;
  msg.header.stamp = stamp;
  msg.header.frame_id = frame_id;
  msg.frame = frame;
  for (const core::MarkerSpec& m : layout.markers) {
    Candidate c;
    const Eigen::Vector3d p = m.neutral_position + offset;
    c.position.x = p.x();
    c.position.y = p.y();
    c.position.z = p.z();
    c.colour_class = m.colour_class;
    c.mirrors = 1;
    msg.candidates.push_back(c);
  }
  return msg;
}

template <class Out>
void expectNonFiniteCandidatesSkipped(ros::NodeHandle& nh, const std::string& type, const std::string& ns,
                                      const std::string& in_topic, const std::string& out_topic, const Eigen::Vector3d& offset,
                                      const std::string& frame_id) {
  const core::MarkerLayout layout = core::loadLayout(kLayoutFile);
  Monitor monitor(nh);
  nodelet::Loader loader(false);
  ros::param::set(ns + "/stage/layout_file", kLayoutFile);
  ASSERT_TRUE(loader.load(ns + "/stage", type, {}, {}));
  ros::Publisher pub = nh.advertise<Candidates>(ns + "/" + in_topic, 10);
  Inbox<Out> out(nh, ns + "/" + out_topic);
  ASSERT_TRUE(waitFor([&] { return pub.getNumSubscribers() > 0 && out.sub.getNumPublishers() > 0; }, 10.0));
  auto outFor = [&](const ros::Time& t) {
    for (const auto& m : out.all())
      if (m->header.stamp == t) return true;
    return false;
  };
  ros::Time stamp(200, 0);
  std::uint32_t frame = 0;
  // A few good frames first (the head pose locks on).
  for (int k = 0; k < 3; ++k) {
    stamp += ros::Duration(1.0 / 30.0);
    pub.publish(layoutCandidates(layout, offset, frame_id, stamp, frame++));
    ros::WallDuration(0.05).sleep();
  }
  ASSERT_TRUE(waitFor([&] { return outFor(stamp); }, 5.0)) << "no output for good candidates";
  for (const double bad_value : {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity()}) {
    const std::size_t mark = monitor.diagnosticsMark();
    stamp += ros::Duration(1.0 / 30.0);
    Candidates bad = layoutCandidates(layout, offset, frame_id, stamp, frame++);
    bad.candidates[5].position.y = bad_value;
    pub.publish(bad);
    const ros::Time bad_stamp = stamp;
    EXPECT_TRUE(waitFor(
        [&] {
          return monitor.errorStatus(ns + "/", {in_topic, "not finite"}, mark);
        },
        5.0))
        << "no diagnostics ERROR naming " << in_topic;
    EXPECT_TRUE(waitFor([&] { return monitor.logged(rosgraph_msgs::Log::ERROR, {in_topic, "not finite"}); }, 3.0));
    const std::size_t ok_mark = monitor.diagnosticsMark();
    stamp += ros::Duration(1.0 / 30.0);
    pub.publish(layoutCandidates(layout, offset, frame_id, stamp, frame++));
    EXPECT_TRUE(waitFor([&] { return outFor(stamp); }, 5.0)) << "no output after good input returned";
    EXPECT_FALSE(outFor(bad_stamp)) << "output published for a skipped frame";
    EXPECT_TRUE(waitFor([&] { return monitor.okStatus(ns + "/", ok_mark); }, 5.0)) << "diagnostics not back to OK";
  }
  EXPECT_TRUE(loader.unload(ns + "/stage"));
}

TEST_F(BadInput, HeadPoseSkipsNonFiniteCandidatesAndResumes) {
  expectNonFiniteCandidatesSkipped<geometry_msgs::PoseStamped>(nh, "mirror_mocap/HeadPoseNodelet", "/head_in", "candidates",
                                                               "head_pose", Eigen::Vector3d(0.0, 0.0, 0.55),
                                                               "camera_optical_frame");
}

TEST_F(BadInput, TrackingSkipsNonFiniteCandidatesAndResumes) {
  expectNonFiniteCandidatesSkipped<MarkerArray>(nh, "mirror_mocap/TrackingNodelet", "/track_in", "candidates_head", "markers",
                                                Eigen::Vector3d::Zero(), "head");
}

}  // namespace

int main(int argc, char** argv) { return mirror_mocap_test::runTestsWithSpinner(argc, argv, "bad_input_test"); }
