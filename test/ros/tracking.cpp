// Rostest of TrackingNodelet: loads the nodelet through pluginlib, publishes head-frame Candidates
// built from the truth of a synthetic talking face (noise, ghosts from wrong pairings, dropped
// blobs) and checks the MarkerArray against the truth: identity, error, every marker every frame,
// counts, stamps and frames; the rviz view; a jump back in time; automatic initialisation; bad
// parameters.
#include <gtest/gtest.h>

#include <nodelet/loader.h>
#include <ros/ros.h>
#include <tf2_ros/transform_broadcaster.h>
#include <visualization_msgs/MarkerArray.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <map>
#include <set>

#include "../unit/test_tracker_clip.h"
#include "mirror_mocap/Candidates.h"
#include "mirror_mocap/MarkerArray.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/ros/conversions.h"
#include "mirror_mocap/ros/stamp_order.h"
#include "ros_test_helpers.h"

using namespace mirror_mocap;
using namespace tracker_clip;

namespace {

using mirror_mocap_test::spinUntil;
constexpr double kT0 = 50.0;

core::MarkerLayout headOnly(const core::MarkerLayout& layout) {
  core::MarkerLayout out;
  for (const core::MarkerSpec& s : layout.markers) {
    if (s.head_marker) out.markers.push_back(s);
  }
  return out;
}

class TrackingNodeletTest : public ::testing::Test {
 protected:
  TrackingNodeletTest() : rig_(core::loadRig(std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/rig.yaml")), face_(300, 3) {
    for (const core::MarkerSpec& s : face_.layout().markers) colours_.push_back(s.colour_class);
  }
  core::RigConfig rig_;
  SyntheticFace face_;
  std::vector<std::uint8_t> colours_;
};

TEST_F(TrackingNodeletTest, MarkersMatchTheTruthEveryFrame) {
  const std::string layout_path = ::testing::TempDir() + "tracking_rostest_layout.yaml";
  core::saveLayout(face_.layout(), layout_path);
  ros::NodeHandle nh;
  const std::string name = "/tracking";
  ros::param::set(name + "/layout_file", layout_path);
  ros::param::set(name + "/trail_length", 5);
  nodelet::Loader loader(false);
  ASSERT_TRUE(loader.load(name, "mirror_mocap/TrackingNodelet", {}, {}));

  std::map<double, MarkerArray> markers;
  std::size_t visualisations = 0;
  std::set<std::string> namespaces;
  ros::Publisher pub = nh.advertise<Candidates>("candidates_head", 50);
  ros::Subscriber sub =
      nh.subscribe<MarkerArray>("markers", 50, [&](const MarkerArray::ConstPtr& m) { markers[m->header.stamp.toSec()] = *m; });
  ros::Subscriber vis_sub = nh.subscribe<visualization_msgs::MarkerArray>(
      "markers/visualization", 50, [&](const visualization_msgs::MarkerArray::ConstPtr& m) {
        ++visualisations;
        for (const auto& v : m->markers) {
          if (v.action == visualization_msgs::Marker::ADD) namespaces.insert(v.ns);
          // Markers in the frame of the MarkerArray; trails where rviz drew them, in the camera frame.
          EXPECT_EQ(v.header.frame_id, v.ns == "trails" ? "camera_optical_frame" : "head") << v.ns;
        }
      });
  ASSERT_TRUE(spinUntil(
      [&] { return pub.getNumSubscribers() > 0 && sub.getNumPublishers() > 0 && vis_sub.getNumPublishers() > 0; }, 5.0));

  CandidateSynthesiser synth(rig_, CandidateOptions(), face_.layout().markers.size());
  const std::size_t n = face_.layout().markers.size();
  tf2_ros::TransformBroadcaster head_pose_tf;  // camera <- head, as the head-pose nodelet sends it
  auto send = [&](std::uint32_t f, double stamp, double wait = 5.0) -> const MarkerArray* {
    const Truth truth = face_.truth(f);
    geometry_msgs::TransformStamped camera_from_head;
    camera_from_head.header.stamp = ros::Time(stamp);
    camera_from_head.header.frame_id = "camera_optical_frame";
    camera_from_head.child_frame_id = "head";
    camera_from_head.transform = conversions::toTransformMsg(truth.head_pose);
    head_pose_tf.sendTransform(camera_from_head);
    const core::CandidateFrame frame = synth.make(truth, f, colours_);
    auto msg = boost::make_shared<Candidates>();
    conversions::toMsg(frame, *msg);
    msg->header.stamp = ros::Time(stamp);
    msg->header.frame_id = "head";
    const double key = msg->header.stamp.toSec();
    markers.erase(key);
    pub.publish(msg);
    if (!spinUntil([&] { return markers.count(key) > 0; }, wait)) return nullptr;
    return &markers[key];
  };

  const std::uint32_t frames = 600;  // 20 s of talking with expressions and head motion
  std::vector<int> run(n, 0);
  std::size_t swaps = 0, tracked = 0, estimated = 0;
  double tracked_sq = 0.0, estimated_sq = 0.0;
  for (std::uint32_t f = 0; f < frames; ++f) {
    const double stamp = kT0 + f / 29.97;
    const MarkerArray* out = send(f, stamp);
    ASSERT_NE(out, nullptr) << "no markers for frame " << f;
    EXPECT_EQ(out->header.frame_id, "head");
    EXPECT_EQ(out->frame, f);
    ASSERT_EQ(out->markers.size(), n) << "every marker every frame";
    EXPECT_EQ(out->num_tracked + out->num_estimated + out->num_lost, n);
    const Truth truth = face_.truth(f);
    const Eigen::Isometry3d head_from_camera = truth.head_pose.inverse();
    std::vector<Eigen::Vector3d> th(n);
    for (std::size_t i = 0; i < n; ++i) th[i] = head_from_camera * truth.positions[i];
    for (std::size_t i = 0; i < n; ++i) {
      const Marker& m = out->markers[i];
      EXPECT_EQ(m.id, face_.layout().markers[i].id);
      ASSERT_NE(m.status, Marker::LOST) << "frame " << f << " marker " << i;
      const Eigen::Vector3d p(m.position.x, m.position.y, m.position.z);
      const double err = (p - th[i]).norm();
      if (m.status == Marker::TRACKED) {
        tracked_sq += err * err;
        ++tracked;
      } else {
        estimated_sq += err * err;
        ++estimated;
      }
      bool other_closer = false;
      for (std::size_t j = 0; j < n && !other_closer; ++j) other_closer = j != i && (p - th[j]).norm() < err;
      run[i] = other_closer ? run[i] + 1 : 0;
      if (run[i] == 4) ++swaps;
    }
  }
  const double tracked_rms = std::sqrt(tracked_sq / std::max<std::size_t>(1, tracked));
  const double estimated_rms = std::sqrt(estimated_sq / std::max<std::size_t>(1, estimated));
  std::printf("[tracking nodelet] %u frames, %zu markers: swaps %zu, tracked RMS %.3f mm (%zu), estimated RMS %.3f mm (%zu)\n",
              frames, n, swaps, tracked_rms * 1e3, tracked, estimated_rms * 1e3, estimated);
  EXPECT_EQ(swaps, 0u);
  EXPECT_LE(tracked_rms, 0.0005);
  EXPECT_LE(estimated_rms, 0.002);
  EXPECT_GT(estimated, 0u);
  EXPECT_TRUE(spinUntil([&] { return visualisations >= frames / 2; }, 5.0));
  EXPECT_TRUE(namespaces.count("tracked"));
  EXPECT_TRUE(namespaces.count("estimated"));
  EXPECT_TRUE(namespaces.count("trails"));

  // One stray message stamped long before: dropped, nothing reset.
  EXPECT_EQ(send(3, kT0 + 3 / 29.97, 0.5), nullptr) << "a stray old stamp was tracked";
  const MarkerArray* after_stray = send(frames, kT0 + frames / 29.97);
  ASSERT_NE(after_stray, nullptr);
  EXPECT_GT(after_stray->num_tracked, n * 8 / 10);
  // Time goes back to the clip start and the stream carries on from there (a bag looped): the
  // first messages are held back as strays, then the nodelet resets to the layout and tracks.
  for (int f = 0; f + 1 < mirror_mocap::StampOrderGuard::kConfirmMessages; ++f)
    EXPECT_EQ(send(f, kT0 + f / 29.97, 0.5), nullptr) << "loop frame " << f << " was not held back";
  const int restart = mirror_mocap::StampOrderGuard::kConfirmMessages - 1;
  const MarkerArray* again = send(restart, kT0 + restart / 29.97);
  ASSERT_NE(again, nullptr);
  ASSERT_EQ(again->markers.size(), n);
  EXPECT_GT(again->num_tracked, n * 8 / 10);

  // A frame in the wrong frame_id is skipped, not tracked.
  auto wrong = boost::make_shared<Candidates>();
  wrong->header.stamp = ros::Time(kT0 + 1000.0);
  wrong->header.frame_id = "camera_optical_frame";
  pub.publish(wrong);
  EXPECT_FALSE(spinUntil([&] { return markers.count(kT0 + 1000.0) > 0; }, 0.5));
  EXPECT_TRUE(loader.unload(name));
}

TEST_F(TrackingNodeletTest, AutomaticInitialisationWritesALayoutAndTracks) {
  const std::string head_path = ::testing::TempDir() + "tracking_rostest_head.yaml";
  const std::string out_path = ::testing::TempDir() + "tracking_rostest_auto.yaml";
  std::remove(out_path.c_str());
  core::saveLayout(headOnly(face_.layout()), head_path);
  ros::NodeHandle nh;
  const std::string ns = "/auto";
  const std::string name = ns + "/tracking";
  ros::param::set(name + "/auto_init", true);
  ros::param::set(name + "/head_layout_file", head_path);
  ros::param::set(name + "/layout_out", out_path);
  ros::param::set(name + "/auto_init_frames", 60);
  nodelet::Loader loader(false);
  ASSERT_TRUE(loader.load(name, "mirror_mocap/TrackingNodelet", {}, {}));
  std::map<double, MarkerArray> markers;
  ros::Publisher pub = nh.advertise<Candidates>(ns + "/candidates_head", 50);
  ros::Subscriber sub = nh.subscribe<MarkerArray>(ns + "/markers", 50,
                                                  [&](const MarkerArray::ConstPtr& m) { markers[m->header.stamp.toSec()] = *m; });
  ASSERT_TRUE(spinUntil([&] { return pub.getNumSubscribers() > 0; }, 5.0));
  SyntheticFace neutral(300, 3);
  neutral.setNeutral(true);
  CandidateSynthesiser synth(rig_, CandidateOptions(), neutral.layout().markers.size());
  for (std::uint32_t f = 0; f < 70; ++f) {
    auto msg = boost::make_shared<Candidates>();
    conversions::toMsg(synth.make(neutral.truth(90 + f), f, colours_), *msg);
    msg->header.stamp = ros::Time(kT0 + f / 29.97);
    msg->header.frame_id = "head";
    pub.publish(msg);
    ros::WallDuration(0.005).sleep();
    ros::spinOnce();
  }
  ASSERT_TRUE(spinUntil([&] { return markers.size() >= 5; }, 5.0));
  const core::MarkerLayout found = core::loadLayout(out_path);
  std::size_t facial = 0;
  for (const core::MarkerSpec& s : found.markers) facial += s.head_marker ? 0 : 1;
  std::printf("[tracking nodelet auto init] %zu facial + %zu head markers in %s\n", facial, found.headMarkerIndices().size(),
              out_path.c_str());
  EXPECT_GE(facial, 250u);
  EXPECT_LE(facial, 300u);
  EXPECT_EQ(found.headMarkerIndices().size(), 7u);
  EXPECT_EQ(markers.begin()->second.markers.size(), found.markers.size());
  EXPECT_TRUE(loader.unload(name));
}

TEST_F(TrackingNodeletTest, BadParametersAreFatalAndNothingIsSubscribed) {
  const std::string layout_path = ::testing::TempDir() + "tracking_rostest_layout_bad.yaml";
  core::saveLayout(face_.layout(), layout_path);
  ros::NodeHandle nh;
  nodelet::Loader loader(false);
  const std::vector<std::tuple<std::string, std::string, std::string, double>> cases = {
      {"/nolayout", "", "", 0.0},
      {"/nofile", "/nonexistent/layout.yaml", "", 0.0},
      {"/badestimation", layout_path, "spline", 0.0},
      {"/badradius", layout_path, "", -1.0}};
  for (const auto& [ns, file, estimation, radius] : cases) {
    const std::string name = ns + "/tracking";
    if (!file.empty()) ros::param::set(name + "/layout_file", file);
    if (!estimation.empty()) ros::param::set(name + "/estimation", estimation);
    if (radius != 0.0) ros::param::set(name + "/search_radius", radius);
    ASSERT_TRUE(loader.load(name, "mirror_mocap/TrackingNodelet", {}, {})) << ns;
    ros::Publisher pub = nh.advertise<Candidates>(ns + "/candidates_head", 1);
    ros::WallDuration(0.5).sleep();
    ros::spinOnce();
    EXPECT_EQ(pub.getNumSubscribers(), 0u) << ns << ": a nodelet with bad parameters must not subscribe";
    EXPECT_TRUE(loader.unload(name));
  }
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "tracking_test");
  ros::NodeHandle nh;
  return RUN_ALL_TESTS();
}
