// TriangulationNodelet under ROS: synthetic ground-truth Blobs in, Candidates out, checked against
// the truth; bad input (no camera_info, non-finite blobs, wrong image size) and bad parameters
// (band width, rig file) are reported and never crash.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <diagnostic_msgs/DiagnosticArray.h>
#include <geometry_msgs/PoseStamped.h>
#include <nodelet/loader.h>
#include <ros/ros.h>
#include <rosgraph_msgs/Log.h>

#include <boost/thread/mutex.hpp>

#include <cmath>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <set>
#include <string>
#include <tuple>
#include <vector>

#include "../unit/test_triangulation_synthetic.h"
#include "mirror_mocap/Blobs.h"
#include "mirror_mocap/Candidates.h"
#include "mirror_mocap/MarkerArray.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/triangulation.h"
#include "mirror_mocap/ros/conversions.h"
#include "ros_test_helpers.h"

using namespace mirror_mocap;

namespace {
const std::string kRigFile = std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/rig.yaml";

using mirror_mocap_test::Inbox;
using mirror_mocap_test::waitFor;

Blobs toBlobsMsg(const core::BlobFrame& frame, double stamp) {
  Blobs msg;
  conversions::toMsg(frame, msg);
  msg.header.stamp = ros::Time(stamp);
  msg.header.frame_id = "camera_optical_frame";
  return msg;
}

std::string replaced(std::string text, const std::string& from, const std::string& to) {
  const auto pos = text.find(from);
  if (pos != std::string::npos) text.replace(pos, from.size(), to);
  return text;
}
}  // namespace

// A head pose of the frame before, camera <- head.
Eigen::Isometry3d exampleHeadPose() {
  Eigen::Isometry3d camera_from_head = Eigen::Isometry3d::Identity();
  camera_from_head.translate(Eigen::Vector3d(0.01, -0.02, 0.55));
  camera_from_head.rotate(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitY()));
  return camera_from_head;
}

// The frame's markers, all TRACKED, in the head frame of camera_from_head (frame_id "head").
MarkerArray trackedInHeadFrame(const synthetic::SyntheticFrame& frame, const Eigen::Isometry3d& camera_from_head) {
  MarkerArray markers;
  markers.header.frame_id = "head";
  for (std::size_t i = 0; i < frame.markers.size(); ++i) {
    Marker m;
    m.id = static_cast<std::uint32_t>(i);
    m.status = Marker::TRACKED;
    m.position = conversions::toPoint(camera_from_head.inverse() * frame.markers[i].position);
    markers.markers.push_back(m);
  }
  return markers;
}

// The /rig triangulation node's topics, the depth gate's feedback topics among them; camera_info
// is latched.
struct GateTopics {
  ros::Publisher info, blobs, markers, pose;
  Inbox<Candidates> inbox;
  GateTopics(ros::NodeHandle& nh, const core::RigConfig& rig) : inbox(nh, "/rig/candidates") {
    info = nh.advertise<sensor_msgs::CameraInfo>("/rig/camera/camera_info", 1, true);
    blobs = nh.advertise<Blobs>("/rig/blobs", 50);
    markers = nh.advertise<MarkerArray>("/rig/markers", 5);
    pose = nh.advertise<geometry_msgs::PoseStamped>("/rig/head_pose", 5);
    info.publish(conversions::toCameraInfo(rig.camera, "camera_optical_frame"));
  }
  // Waits until the node subscribes to all and publishes candidates, and camera_info arrived.
  bool connect() {
    const bool connected = waitFor(
        [&] {
          return blobs.getNumSubscribers() > 0 && markers.getNumSubscribers() > 0 && pose.getNumSubscribers() > 0 &&
                 inbox.sub.getNumPublishers() > 0;
        },
        20.0);
    ros::WallDuration(0.3).sleep();
    return connected;
  }
};

class TriangulationRos : public ::testing::Test {
 protected:
  void SetUp() override { rig = core::loadRig(kRigFile); }
  ros::NodeHandle nh;
  core::RigConfig rig;
};

TEST_F(TriangulationRos, CandidatesMatchTheTruth) {
  ros::Publisher info_pub = nh.advertise<sensor_msgs::CameraInfo>("/rig/camera/camera_info", 1, true);
  ros::Publisher blobs_pub = nh.advertise<Blobs>("/rig/blobs", 50);
  Inbox<Candidates> inbox(nh, "/rig/candidates");
  info_pub.publish(conversions::toCameraInfo(rig.camera, "camera_optical_frame"));
  ASSERT_TRUE(waitFor([&] { return blobs_pub.getNumSubscribers() > 0 && inbox.sub.getNumPublishers() > 0; }, 20.0))
      << "triangulation node did not connect";
  ros::WallDuration(0.3).sleep();  // camera_info delivered

  synthetic::SyntheticFace face(rig, 300, 7);
  std::vector<synthetic::SyntheticFrame> frames;
  const int n = 20;
  for (int f = 0; f < n; ++f) {
    frames.push_back(face.frame(f, 0.1));
    blobs_pub.publish(toBlobsMsg(frames.back().blobs, 100.0 + f / 30.0));
    ros::WallDuration(0.02).sleep();
  }
  ASSERT_TRUE(waitFor([&] { return inbox.size() >= static_cast<std::size_t>(n); }, 20.0)) << inbox.size();

  int true_pairs = 0, found = 0, triples = 0, found_triples = 0;
  double sq = 0.0;
  for (const auto& msg : inbox.all()) {
    const int f = static_cast<int>(msg->frame);
    ASSERT_GE(f, 0);
    ASSERT_LT(f, n);
    EXPECT_NEAR(msg->header.stamp.toSec(), 100.0 + f / 30.0, 1e-6);
    EXPECT_EQ(msg->header.frame_id, "camera_optical_frame");
    std::map<std::tuple<int, int, int>, geometry_msgs::Point> by_blobs;
    for (const Candidate& c : msg->candidates) {
      by_blobs[{c.frontal_blob, c.left_blob, c.right_blob}] = c.position;
      EXPECT_TRUE(c.mirrors >= 1 && c.mirrors <= 3);
      EXPECT_GE(c.residual, 0.0f);
    }
    for (const auto& m : frames[f].markers) {
      if (m.blob[0] < 0) continue;
      const std::tuple<int, int, int> keys[3] = {
          {m.blob[0], m.blob[1], -1}, {m.blob[0], -1, m.blob[2]}, {m.blob[0], m.blob[1], m.blob[2]}};
      for (int k = 0; k < 3; ++k) {
        const bool expected = k == 0 ? m.blob[1] >= 0 : k == 1 ? m.blob[2] >= 0 : (m.blob[1] >= 0 && m.blob[2] >= 0);
        if (!expected) continue;
        (k == 2 ? triples : true_pairs)++;
        auto it = by_blobs.find(keys[k]);
        if (it == by_blobs.end()) continue;
        (k == 2 ? found_triples : found)++;
        const Eigen::Vector3d p(it->second.x, it->second.y, it->second.z);
        if (k < 2) sq += (p - m.position).squaredNorm();
      }
    }
  }
  std::printf("[triangulation rostest] %d true pairs, %.3f%% found, 2-view RMS %.4f mm; %d triples, %.3f%% found\n", true_pairs,
              100.0 * found / std::max(1, true_pairs), 1e3 * std::sqrt(sq / std::max(1, found)), triples,
              100.0 * found_triples / std::max(1, triples));
  ASSERT_GT(true_pairs, 2000);
  EXPECT_GE(double(found) / true_pairs, 0.999);
  EXPECT_GE(double(found_triples) / triples, 0.999);
  EXPECT_LT(std::sqrt(sq / found), 0.3e-3);

  // Bad frames are skipped (no output for them), and the node keeps working.
  core::BlobFrame bad = frames[0].blobs;
  bad.frame = 1000;
  bad.blobs[3].x = std::nan("");
  blobs_pub.publish(toBlobsMsg(bad, 200.0));
  Blobs wrong_view = toBlobsMsg(frames[1].blobs, 201.0);
  wrong_view.frame = 1001;
  wrong_view.blobs[0].view = 7;
  blobs_pub.publish(wrong_view);
  Blobs wrong_size = toBlobsMsg(frames[2].blobs, 202.0);
  wrong_size.frame = 1002;
  wrong_size.image_width = 1280;
  blobs_pub.publish(wrong_size);
  core::BlobFrame good = frames[3].blobs;
  good.frame = 1003;
  blobs_pub.publish(toBlobsMsg(good, 203.0));
  ASSERT_TRUE(waitFor([&] { return inbox.size() >= static_cast<std::size_t>(n + 1); }, 10.0));
  ros::WallDuration(0.3).sleep();
  const auto all = inbox.all();
  EXPECT_EQ(all.size(), static_cast<std::size_t>(n + 1));
  EXPECT_EQ(all.back()->frame, 1003u);
  EXPECT_FALSE(all.back()->candidates.empty());
}

TEST_F(TriangulationRos, MissingCameraInfoIsReportedAndFramesSkipped) {
  Inbox<diagnostic_msgs::DiagnosticArray> diagnostics(nh, "/diagnostics");
  ros::param::set("/nocam/triangulation/rig_file", kRigFile);
  nodelet::Loader loader(true);
  ASSERT_TRUE(loader.load("/nocam/triangulation", "mirror_mocap/TriangulationNodelet", nodelet::M_string(), nodelet::V_string()));
  ros::Publisher blobs_pub = nh.advertise<Blobs>("/nocam/blobs", 5);
  Inbox<Candidates> inbox(nh, "/nocam/candidates");
  ASSERT_TRUE(waitFor([&] { return blobs_pub.getNumSubscribers() > 0; }, 10.0));
  synthetic::SyntheticFace face(rig, 100, 3);
  for (int i = 0; i < 5; ++i) {
    blobs_pub.publish(toBlobsMsg(face.frame(i, 0.1).blobs, 10.0 + i));
    ros::WallDuration(0.05).sleep();
  }
  auto reported = [&] {
    for (const auto& array : diagnostics.all()) {
      for (const auto& status : array->status) {
        if (status.name.find("nocam") != std::string::npos && status.level == diagnostic_msgs::DiagnosticStatus::ERROR &&
            status.message.find("camera_info") != std::string::npos) {
          return true;
        }
      }
    }
    return false;
  };
  EXPECT_TRUE(waitFor(reported, 5.0)) << "no diagnostics ERROR naming camera_info";
  EXPECT_EQ(inbox.size(), 0u);
}

// The depth gate through the graph's feedback topics: markers (head frame) and the head pose of a
// frame bound the next frame's pairs. Every true pair stays, the others mostly go; a prior older
// than depth_gate_max_age is not used.
TEST_F(TriangulationRos, DepthGateFromMarkersAndHeadPose) {
  GateTopics topics(nh, rig);
  ASSERT_TRUE(topics.connect()) << "triangulation node did not connect to blobs, markers and head_pose";

  synthetic::SyntheticFace face(rig, 1000, 21);
  const synthetic::SyntheticFrame frame = face.frame(0, 0.1);
  const double t0 = 300.0;
  // The head pose and markers of the frame before (the same face here), in a head frame.
  const Eigen::Isometry3d camera_from_head = exampleHeadPose();
  std_msgs::Header header;
  header.stamp = ros::Time(t0);
  header.frame_id = "camera_optical_frame";
  topics.pose.publish(conversions::toPoseStamped(camera_from_head, header));
  MarkerArray markers = trackedInHeadFrame(frame, camera_from_head);
  markers.header.stamp = ros::Time(t0);
  // A lost marker (NaN) and a head marker far off the face (it widens the gate only around its own
  // image, where facial markers bound it).
  Marker lost;
  lost.status = Marker::LOST;
  lost.position.x = lost.position.y = lost.position.z = std::numeric_limits<double>::quiet_NaN();
  markers.markers.push_back(lost);
  Marker head_marker;
  head_marker.head_marker = true;
  head_marker.position = conversions::toPoint(camera_from_head.inverse() * Eigen::Vector3d(0.0, 0.0, 0.40));
  markers.markers.push_back(head_marker);
  ros::WallDuration(0.2).sleep();
  topics.markers.publish(markers);
  ros::WallDuration(0.3).sleep();
  topics.blobs.publish(toBlobsMsg(frame.blobs, t0 + 1.0 / 30.0));  // gated
  ros::WallDuration(0.1).sleep();
  topics.blobs.publish(toBlobsMsg(frame.blobs, t0 + 1.0));  // the prior is too old by now
  ASSERT_TRUE(waitFor([&] { return topics.inbox.size() >= 2; }, 10.0)) << topics.inbox.size();

  core::TriangulationOptions off;
  off.depth_gate_margin = 0.0;
  core::CandidateTriangulator ungated(rig, off);
  core::CandidateFrame reference;
  ungated.triangulate(frame.blobs, reference);
  const std::set<std::tuple<int, int, int>> true_keys = synthetic::truePairKeys(frame);
  std::size_t gated = 0, stale = 0;
  int true_kept = 0, true_found_ungated = 0;
  for (const auto& msg : topics.inbox.all()) {
    const double t = msg->header.stamp.toSec();
    if (std::abs(t - (t0 + 1.0 / 30.0)) < 1e-6) {
      gated = msg->candidates.size();
      for (const Candidate& c : msg->candidates) true_kept += true_keys.count({c.frontal_blob, c.left_blob, c.right_blob});
    } else if (std::abs(t - (t0 + 1.0)) < 1e-6) {
      stale = msg->candidates.size();
    }
  }
  for (const core::Candidate& c : reference.candidates) {
    true_found_ungated += true_keys.count({c.frontal_blob, c.left_blob, c.right_blob});
  }
  std::printf(
      "[triangulation rostest] depth gate: %zu candidates (ungated %zu, with a stale prior %zu); true pairs "
      "%d of %d\n",
      gated, reference.candidates.size(), stale, true_kept, true_found_ungated);
  ASSERT_GT(true_found_ungated, 1000);
  EXPECT_EQ(true_kept, true_found_ungated);
  EXPECT_LT(gated, 0.85 * reference.candidates.size());
  EXPECT_EQ(stale, reference.candidates.size());
}

// The gate moves the prior on with the head: two head poses 0.05 s apart, the head coming 30 mm
// nearer in that time, and the markers of the second bound a frame 0.05 s later where the face has
// come 30 mm nearer again. Every true pair stays. The same prior without a recent pose before it
// (no motion known) is 30 mm off, beyond the 12.5 mm allowance, and loses most true pairs.
TEST_F(TriangulationRos, DepthGateFollowsTheHeadsMotion) {
  GateTopics topics(nh, rig);
  ASSERT_TRUE(topics.connect()) << "triangulation node did not connect to blobs, markers and head_pose";

  synthetic::SyntheticFace face(rig, 1000, 29);
  const synthetic::SyntheticFrame frame = face.frame(0, 0.1);  // the face at the gated frames
  const Eigen::Vector3d step(0.0, 0.0, 0.03);                  // the head's motion in 0.05 s, metres
  const double gap = 0.05;
  const Eigen::Isometry3d camera_from_head = exampleHeadPose();
  auto publishPose = [&](const Eigen::Isometry3d& pose, double stamp) {
    std_msgs::Header header;
    header.stamp = ros::Time(stamp);
    header.frame_id = "camera_optical_frame";
    topics.pose.publish(conversions::toPoseStamped(pose, header));
  };
  // Head-frame markers; with camera_from_head moved by -step they lie step farther than the frame.
  MarkerArray markers = trackedInHeadFrame(frame, camera_from_head);
  const Eigen::Isometry3d before = Eigen::Translation3d(2.0 * step) * camera_from_head;
  const Eigen::Isometry3d now = Eigen::Translation3d(step) * camera_from_head;
  const double t0 = 400.0, t1 = 401.0;
  publishPose(before, t0 - gap);
  ros::WallDuration(0.1).sleep();
  publishPose(now, t0);
  ros::WallDuration(0.2).sleep();
  markers.header.stamp = ros::Time(t0);
  topics.markers.publish(markers);
  ros::WallDuration(0.3).sleep();
  topics.blobs.publish(toBlobsMsg(frame.blobs, t0 + gap));
  ros::WallDuration(0.2).sleep();
  publishPose(now, t1);  // the pose before it is 1 s old: no motion known
  ros::WallDuration(0.2).sleep();
  markers.header.stamp = ros::Time(t1);
  topics.markers.publish(markers);
  ros::WallDuration(0.3).sleep();
  topics.blobs.publish(toBlobsMsg(frame.blobs, t1 + gap));
  ASSERT_TRUE(waitFor([&] { return topics.inbox.size() >= 2; }, 10.0)) << topics.inbox.size();

  const std::set<std::tuple<int, int, int>> true_keys = synthetic::truePairKeys(frame);
  core::TriangulationOptions off;
  off.depth_gate_margin = 0.0;
  core::CandidateTriangulator ungated(rig, off);
  core::CandidateFrame reference;
  ungated.triangulate(frame.blobs, reference);
  int true_found_ungated = 0, kept_moving = -1, kept_still = -1;
  for (const core::Candidate& c : reference.candidates) {
    true_found_ungated += true_keys.count({c.frontal_blob, c.left_blob, c.right_blob});
  }
  for (const auto& msg : topics.inbox.all()) {
    int kept = 0;
    for (const Candidate& c : msg->candidates) kept += true_keys.count({c.frontal_blob, c.left_blob, c.right_blob});
    const double t = msg->header.stamp.toSec();
    if (std::abs(t - (t0 + gap)) < 1e-6) kept_moving = kept;
    if (std::abs(t - (t1 + gap)) < 1e-6) kept_still = kept;
  }
  std::printf("[triangulation rostest] moving head: true pairs kept %d of %d with the head's motion, %d without\n", kept_moving,
              true_found_ungated, kept_still);
  ASSERT_GT(true_found_ungated, 1000);
  EXPECT_EQ(kept_moving, true_found_ungated);
  EXPECT_GE(kept_still, 0);
  EXPECT_LT(kept_still, true_found_ungated / 2);
}

// Invalid parameters: a clear fatal error naming the parameter, and the nodelet does not subscribe.
TEST_F(TriangulationRos, InvalidParametersAreFatalAndNotSubscribed) {
  Inbox<rosgraph_msgs::Log> log(nh, "/rosout");
  std::ifstream in(kRigFile);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const std::string zero_normal = ::testing::TempDir() + "triangulation_rostest_zero_normal.yaml";
  std::ofstream(zero_normal) << replaced(text, "normal: [0.994427700126074, 0.0, -0.10542081967983043]",
                                         "normal: [0.0, 0.0, 0.0]");
  const std::string behind = ::testing::TempDir() + "triangulation_rostest_behind.yaml";
  std::ofstream(behind) << replaced(text, "distance: 0.19495151071131417", "distance: -0.19495151071131417");
  const std::string nan_normal = ::testing::TempDir() + "triangulation_rostest_nan.yaml";
  std::ofstream(nan_normal) << replaced(text, "normal: [0.994427700126074, 0.0, -0.10542081967983043]",
                                        "normal: [.nan, 0.0, -0.10542081967983043]");

  // The log's node name is the test process's (the nodelets run in it): tell the cases apart by
  // what the message must say besides the parameter name.
  struct Case {
    std::string ns, param, detail;
  };
  const std::vector<Case> cases = {{"badband", "band_px", "-1"},
                                   {"zeroband", "band_px", "got 0"},
                                   {"zeronormal", "rig_file", "zero_normal.yaml"},
                                   {"behind", "rig_file", "behind.yaml"},
                                   {"nannormal", "rig_file", "nan.yaml"},
                                   {"nofile", "rig_file", "/nonexistent/rig.yaml"},
                                   {"nangate", "depth_gate_margin", "non-negative and finite"},
                                   {"zerocell", "depth_gate_cell_px", "at least 1"},
                                   {"zeroage", "depth_gate_max_age", "positive and finite"},
                                   {"nanspeed", "depth_gate_face_speed", "non-negative and finite"}};
  ros::WallDuration(0.3).sleep();  // /rosout subscription connected
  ros::param::set("/badband/triangulation/band_px", -1.0);
  ros::param::set("/zeroband/triangulation/band_px", 0.0);
  ros::param::set("/zeronormal/triangulation/rig_file", zero_normal);
  ros::param::set("/behind/triangulation/rig_file", behind);
  ros::param::set("/nannormal/triangulation/rig_file", nan_normal);
  ros::param::set("/nofile/triangulation/rig_file", std::string("/nonexistent/rig.yaml"));
  ros::param::set("/nangate/triangulation/depth_gate_margin", std::numeric_limits<double>::quiet_NaN());
  ros::param::set("/zerocell/triangulation/depth_gate_cell_px", 0.0);
  ros::param::set("/zeroage/triangulation/depth_gate_max_age", 0.0);
  ros::param::set("/nanspeed/triangulation/depth_gate_face_speed", std::numeric_limits<double>::quiet_NaN());
  for (const Case& c : cases) {
    if (c.param != "rig_file") ros::param::set("/" + c.ns + "/triangulation/rig_file", kRigFile);
  }
  nodelet::Loader loader(true);
  std::vector<ros::Publisher> pubs;
  for (const Case& c : cases) {
    ASSERT_TRUE(loader.load("/" + c.ns + "/triangulation", "mirror_mocap/TriangulationNodelet", nodelet::M_string(),
                            nodelet::V_string()));
    pubs.push_back(nh.advertise<Blobs>("/" + c.ns + "/blobs", 1));
  }
  ros::WallDuration(1.0).sleep();
  for (std::size_t i = 0; i < cases.size(); ++i) {
    EXPECT_EQ(pubs[i].getNumSubscribers(), 0u) << cases[i].ns << " subscribed despite an invalid parameter";
    auto fatal_named = [&] {
      for (const auto& m : log.all()) {
        if (m->level == rosgraph_msgs::Log::FATAL && m->msg.find("~" + cases[i].param) != std::string::npos &&
            m->msg.find(cases[i].detail) != std::string::npos) {
          return true;
        }
      }
      return false;
    };
    EXPECT_TRUE(waitFor(fatal_named, 3.0)) << cases[i].ns << ": no FATAL naming ~" << cases[i].param;
  }
  // The zero-normal case names the mirror key too.
  bool names_key = false;
  for (const auto& m : log.all()) {
    if (m->msg.find("rig_file") != std::string::npos && m->msg.find("normal") != std::string::npos) names_key = true;
  }
  EXPECT_TRUE(names_key);
}

int main(int argc, char** argv) { return mirror_mocap_test::runTestsWithSpinner(argc, argv, "triangulation_test"); }
