// Rostest of HeadPoseNodelet: loads the nodelet (through pluginlib, as a nodelet manager would),
// feeds it Candidates of a synthetic head with ground truth and checks tf2, head_pose and
// candidates_head against the truth, the Predicted/Lost behaviour, a bag loop and bad parameters.
#include <gtest/gtest.h>

#include <diagnostic_msgs/DiagnosticArray.h>
#include <geometry_msgs/PoseStamped.h>
#include <nodelet/loader.h>
#include <ros/ros.h>
#include <tf2_ros/buffer.h>
#include <tf2_ros/transform_listener.h>

#include <cmath>
#include <cstdio>
#include <functional>
#include <map>
#include <memory>
#include <random>

#include "../unit/test_head_pose_scene.h"
#include "mirror_mocap/Candidates.h"
#include "mirror_mocap/HeadPose.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/ros/conversions.h"
#include "mirror_mocap/ros/stamp_order.h"
#include "ros_test_helpers.h"

using namespace mirror_mocap;
using namespace head_pose_scene;

namespace {

using mirror_mocap_test::spinUntil;

constexpr double kT0 = 100.0;  // stamp of frame 0

double rotErrDeg(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return core::rotationAngleBetween(a.linear(), b.linear()) / kDeg;
}
double transErrMm(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return (a.translation() - b.translation()).norm() * 1e3;
}

class HeadPoseNodeletTest : public ::testing::Test {
 protected:
  void SetUp() override {
    layout_ = makeLayout();
    layout_path_ = ::testing::TempDir() + "head_pose_rostest_layout.yaml";
    core::saveLayout(layout_, layout_path_);
  }

  MarkerLayout layout_;
  std::string layout_path_;
};

TEST_F(HeadPoseNodeletTest, PublishesPoseTfAndHeadFrameCandidatesAgainstTruth) {
  ros::NodeHandle nh;
  const std::string name = "/head_pose_estimator";
  ros::param::set(name + "/layout_file", layout_path_);
  ros::param::set(name + "/camera_frame", std::string("camera_optical_frame"));
  ros::param::set(name + "/head_frame", std::string("head"));
  ros::param::set(name + "/max_frames_without_fit", 5);
  nodelet::Loader loader(false);
  ASSERT_TRUE(loader.load(name, "mirror_mocap/HeadPoseNodelet", {}, {}));

  std::map<double, geometry_msgs::PoseStamped> poses;
  std::map<double, Candidates> heads;
  std::map<double, HeadPose> statuses;
  ros::Publisher pub = nh.advertise<Candidates>("candidates", 50);
  ros::Subscriber pose_sub = nh.subscribe<geometry_msgs::PoseStamped>(
      "head_pose", 50, [&](const geometry_msgs::PoseStamped::ConstPtr& m) { poses[m->header.stamp.toSec()] = *m; });
  ros::Subscriber head_sub = nh.subscribe<Candidates>(
      "candidates_head", 50, [&](const Candidates::ConstPtr& m) { heads[m->header.stamp.toSec()] = *m; });
  ros::Subscriber status_sub = nh.subscribe<HeadPose>(
      "head_pose_status", 50, [&](const HeadPose::ConstPtr& m) { statuses[m->header.stamp.toSec()] = *m; });
  diagnostic_msgs::DiagnosticStatus last_diag;
  int diag_count = 0;
  ros::Subscriber diag_sub = nh.subscribe<diagnostic_msgs::DiagnosticArray>(
      "/diagnostics", 50, [&](const diagnostic_msgs::DiagnosticArray::ConstPtr& m) {
        for (const auto& st : m->status)
          if (st.name.find("head pose") != std::string::npos) {
            last_diag = st;
            ++diag_count;
          }
      });
  auto diagValue = [&](const std::string& key) {
    for (const auto& kv : last_diag.values)
      if (kv.key == key) return kv.value;
    return std::string("<missing>");
  };
  tf2_ros::Buffer tf_buffer(ros::Duration(60.0));
  tf2_ros::TransformListener tf_listener(tf_buffer);
  ASSERT_TRUE(spinUntil(
      [&] {
        return pub.getNumSubscribers() > 0 && pose_sub.getNumPublishers() > 0 && head_sub.getNumPublishers() > 0 &&
               status_sub.getNumPublishers() > 0;
      },
      5.0));

  std::mt19937 rng(21);
  std::map<double, Eigen::Isometry3d> truth;
  auto send = [&](std::uint32_t f, double stamp, const SceneOptions& opt, bool expect_output = true) {
    const SceneFrame s = makeFrame(layout_, f, stamp - kT0, opt, rng);
    auto msg = boost::make_shared<Candidates>();
    conversions::toMsg(s.candidates, *msg);
    msg->header.stamp = ros::Time(stamp);
    msg->header.frame_id = "camera_optical_frame";
    const double key = msg->header.stamp.toSec();
    truth[key] = s.truth;
    heads.erase(key);
    poses.erase(key);
    statuses.erase(key);
    pub.publish(msg);
    // candidates_head always comes; the pose (published first) gets a moment more.
    if (!expect_output) {  // dropped: nothing comes
      EXPECT_FALSE(spinUntil([&] { return heads.count(key) > 0 || poses.count(key) > 0; }, 0.5)) << "frame " << f;
      return std::make_pair(key, s);
    }
    EXPECT_TRUE(spinUntil([&] { return heads.count(key) > 0; }, 5.0)) << "frame " << f;
    EXPECT_TRUE(spinUntil([&] { return statuses.count(key) > 0; }, 1.0)) << "frame " << f << ": no head_pose_status";
    spinUntil([&] { return poses.count(key) > 0; }, heads.count(key) && heads[key].candidates.empty() ? 0.05 : 1.0);
    return std::make_pair(key, s);
  };

  double rot2 = 0.0, trans2 = 0.0;
  int n = 0;
  for (std::uint32_t f = 0; f < 120; ++f) {
    const auto [key, s] = send(f, kT0 + f / kFps, {});
    ASSERT_EQ(poses.count(key), 1u) << "frame " << f;
    const geometry_msgs::PoseStamped& p = poses[key];
    EXPECT_EQ(p.header.frame_id, "camera_optical_frame");
    // The status message: tracking from all 7 head markers, the same pose.
    const HeadPose& st = statuses[key];
    EXPECT_EQ(st.status, HeadPose::TRACKING) << "frame " << f;
    EXPECT_EQ(st.header.frame_id, "camera_optical_frame");
    EXPECT_EQ(st.child_frame_id, "head");
    EXPECT_EQ(st.head_marker_ids.size(), 7u) << "frame " << f;
    EXPECT_LT(st.residual, 1e-3);
    EXPECT_DOUBLE_EQ(st.pose.position.x, p.pose.position.x);
    const Eigen::Isometry3d est = conversions::fromPoseMsg(p.pose);
    if (f >= 30) {
      rot2 += std::pow(rotErrDeg(est, s.truth), 2);
      trans2 += std::pow(transErrMm(est, s.truth), 2);
      ++n;
    }
    // Head-frame candidates: same stamp and count, blob indices kept, head markers on the layout.
    const Candidates& h = heads[key];
    EXPECT_EQ(h.header.frame_id, "head");
    EXPECT_EQ(h.frame, f);
    ASSERT_EQ(h.candidates.size(), s.candidates.candidates.size());
    for (std::size_t m = 0; m < 7; ++m) {
      const int c = s.candidate_of_marker[m];
      ASSERT_GE(c, 0);
      const mirror_mocap::Candidate& hc = h.candidates[static_cast<std::size_t>(c)];
      EXPECT_EQ(hc.frontal_blob, s.candidates.candidates[static_cast<std::size_t>(c)].frontal_blob);
      const Eigen::Vector3d hp(hc.position.x, hc.position.y, hc.position.z);
      EXPECT_LT((hp - layout_.markers[m].neutral_position).norm(), 1.5e-3) << "frame " << f << " marker " << m;
    }
  }
  const double rot_rms = std::sqrt(rot2 / n), trans_rms = std::sqrt(trans2 / n);
  std::printf("[head pose nodelet] %d frames: rot RMS %.3f deg, trans RMS %.3f mm vs truth\n", n, rot_rms, trans_rms);
  EXPECT_LT(rot_rms, 0.3);
  EXPECT_LT(trans_rms, 0.5);

  // tf2 carries the same pose at the same stamps.
  for (std::uint32_t f : {10u, 60u, 119u}) {
    const double key = ros::Time(kT0 + f / kFps).toSec();
    ASSERT_TRUE(spinUntil([&] { return tf_buffer.canTransform("camera_optical_frame", "head", ros::Time(key)); }, 5.0))
        << "frame " << f;
    const auto ts = tf_buffer.lookupTransform("camera_optical_frame", "head", ros::Time(key));
    const Eigen::Isometry3d tf = conversions::fromTransformMsg(ts.transform);
    EXPECT_LT(rotErrDeg(tf, conversions::fromPoseMsg(poses[key].pose)), 1e-6);
    EXPECT_LT(transErrMm(tf, conversions::fromPoseMsg(poses[key].pose)), 1e-6);
  }

  // Diagnostics: measured, all 7 head markers valid, a sub-millimetre fit residual.
  {
    const int before = diag_count;
    ASSERT_TRUE(spinUntil([&] { return diag_count > before; }, 3.0));
    EXPECT_EQ(last_diag.level, diagnostic_msgs::DiagnosticStatus::OK) << last_diag.message;
    EXPECT_EQ(diagValue("status"), "measured");
    EXPECT_EQ(diagValue("valid head markers"), "7");
    EXPECT_LT(std::stod(diagValue("fit residual RMS [mm]")), 1.0);
    EXPECT_NE(diagValue("filter rx"), "<missing>");
  }

  // Three head markers left: still measured (from ids 4, 5, 6), with a diagnostics warning.
  SceneOptions three;
  three.hidden = {0, 1, 2, 3};
  for (std::uint32_t f = 120; f < 123; ++f) {
    const auto [key, s] = send(f, kT0 + f / kFps, three);
    ASSERT_EQ(poses.count(key), 1u) << "frame " << f;
    EXPECT_EQ(statuses[key].status, HeadPose::TRACKING) << "frame " << f;
    EXPECT_EQ(statuses[key].head_marker_ids, (std::vector<std::uint32_t>{4, 5, 6})) << "frame " << f;
    EXPECT_LT(rotErrDeg(conversions::fromPoseMsg(poses[key].pose), s.truth), 0.6);
  }
  {
    const int before = diag_count;
    ASSERT_TRUE(spinUntil([&] { return diag_count > before; }, 3.0));
    EXPECT_EQ(last_diag.level, diagnostic_msgs::DiagnosticStatus::WARN) << last_diag.message;
    EXPECT_EQ(diagValue("valid head markers"), "3");
    EXPECT_EQ(diagValue("head marker ids used"), "4 5 6");
  }

  // All head markers hidden: 5 frames predicted (pose still published), then lost (nothing).
  SceneOptions hidden;
  hidden.hidden = {0, 1, 2, 3, 4, 5, 6};
  for (std::uint32_t f = 123; f < 138; ++f) {
    const auto [key, s] = send(f, kT0 + f / kFps, hidden);
    if (f < 128) {
      EXPECT_EQ(poses.count(key), 1u) << "frame " << f << " should be predicted";
      EXPECT_FALSE(heads[key].candidates.empty());
      EXPECT_EQ(statuses[key].status, HeadPose::PREDICTED) << "frame " << f;
      EXPECT_TRUE(statuses[key].head_marker_ids.empty());
    } else {
      EXPECT_EQ(statuses[key].status, HeadPose::LOST) << "frame " << f;
      EXPECT_TRUE(std::isnan(statuses[key].pose.position.x));
      EXPECT_EQ(poses.count(key), 0u) << "frame " << f << " is lost: no pose";
      EXPECT_TRUE(heads[key].candidates.empty());
      EXPECT_EQ(heads[key].header.frame_id, "head");
    }
  }
  EXPECT_FALSE(tf_buffer.canTransform("camera_optical_frame", "head", ros::Time(kT0 + 133 / kFps)));
  {
    const int before = diag_count;
    ASSERT_TRUE(spinUntil([&] { return diag_count > before; }, 3.0));
    EXPECT_EQ(last_diag.level, diagnostic_msgs::DiagnosticStatus::ERROR) << last_diag.message;
    EXPECT_EQ(diagValue("status"), "lost");
    EXPECT_EQ(diagValue("valid head markers"), "0");
  }
  // Markers back: re-acquired at once.
  for (std::uint32_t f = 138; f < 140; ++f) {
    const auto [key, s] = send(f, kT0 + f / kFps, {});
    ASSERT_EQ(poses.count(key), 1u) << "frame " << f;
    EXPECT_LT(rotErrDeg(conversions::fromPoseMsg(poses[key].pose), s.truth), 0.6);
  }
  // One stray message stamped long before: dropped (no output); the next frame is tracked.
  send(60, kT0 + 60 / kFps, {}, false);
  {
    const auto [key, s] = send(140, kT0 + 140 / kFps, {});
    ASSERT_EQ(poses.count(key), 1u) << "frame after the stray";
    EXPECT_LT(rotErrDeg(conversions::fromPoseMsg(poses[key].pose), s.truth), 0.6);
  }
  // Bag loop: stamps jump back to the start and carry on from there; the first are held back as
  // strays, then the filter resets and locks on the old frames' pose.
  const std::uint32_t held = mirror_mocap::StampOrderGuard::kConfirmMessages - 1;
  for (std::uint32_t f = 0; f < held; ++f) send(f, kT0 + f / kFps, {}, false);
  for (std::uint32_t f = held; f < held + 5; ++f) {
    const auto [key, s] = send(f, kT0 + f / kFps, {});
    ASSERT_EQ(poses.count(key), 1u) << "loop frame " << f;
    EXPECT_LT(rotErrDeg(conversions::fromPoseMsg(poses[key].pose), s.truth), 0.6);
    EXPECT_LT(transErrMm(conversions::fromPoseMsg(poses[key].pose), s.truth), 1.0);
  }
  // Candidates in another frame are skipped, not processed.
  {
    auto msg = boost::make_shared<Candidates>();
    msg->header.stamp = ros::Time(kT0 + 10.0);
    msg->header.frame_id = "some_other_frame";
    pub.publish(msg);
    EXPECT_FALSE(spinUntil([&] { return heads.count(msg->header.stamp.toSec()) > 0; }, 0.5));
  }
  EXPECT_TRUE(loader.unload(name));
}

TEST_F(HeadPoseNodeletTest, MissingOrUnusableLayoutIsFatalAndNothingIsSubscribed) {
  // A layout without head markers.
  MarkerLayout no_head = layout_;
  for (auto& m : no_head.markers) m.head_marker = false;
  const std::string no_head_path = ::testing::TempDir() + "head_pose_rostest_no_head.yaml";
  core::saveLayout(no_head, no_head_path);

  ros::NodeHandle nh;
  nodelet::Loader loader(false);
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"/missing", ""}, {"/nofile", "/nonexistent/layout.yaml"}, {"/nohead", no_head_path}};
  for (const auto& [ns, file] : cases) {
    const std::string name = ns + "/head_pose_estimator";
    if (!file.empty()) ros::param::set(name + "/layout_file", file);
    ASSERT_TRUE(loader.load(name, "mirror_mocap/HeadPoseNodelet", {}, {})) << ns;
    ros::Publisher pub = nh.advertise<Candidates>(ns + "/candidates", 1);
    ros::WallDuration(0.5).sleep();
    ros::spinOnce();
    EXPECT_EQ(pub.getNumSubscribers(), 0u) << ns << ": a nodelet with a bad layout must not subscribe";
    ros::master::V_TopicInfo topics;
    ros::master::getTopics(topics);
    for (const auto& t : topics) EXPECT_NE(t.name, ns + "/head_pose") << ns;
    EXPECT_TRUE(loader.unload(name));
  }
}

}  // namespace

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "head_pose_test");
  ros::NodeHandle nh;
  return RUN_ALL_TESTS();
}
