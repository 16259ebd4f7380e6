// End to end through the real nodelet graph of track.launch on the built-in simulated rig:
// the tracked markers (head frame, mapped to the camera with the estimated head pose) are compared
// with the simulator's ground truth, frame by frame, marker by marker.
#include <gtest/gtest.h>
#include <geometry_msgs/PoseStamped.h>
#include <ros/ros.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <map>
#include <mutex>
#include <vector>

#include "marker_comparison.h"
#include "mirror_mocap/MarkerArray.h"

namespace {

using mirror_mocap_test::toEigen;

}  // namespace

TEST(TrackLaunch, MarkersMatchGroundTruth) {
  ros::NodeHandle nh, pnh("~");
  int frames_expected = 0;
  pnh.param("frames", frames_expected, 240);
  double timeout = 0;
  pnh.param("timeout", timeout, 200.0);

  mirror_mocap_test::GraphOutput c;
  std::map<ros::Time, mirror_mocap::MarkerArray::ConstPtr> truth;
  auto on_truth = [&](const mirror_mocap::MarkerArray::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(c.mutex);
    truth[m->header.stamp] = m;
  };
  ros::Subscriber s1 = nh.subscribe<mirror_mocap::MarkerArray>("ground_truth/markers", 1000, on_truth);
  const std::vector<ros::Subscriber> graph = c.subscribe(nh);

  ros::AsyncSpinner spinner(2);
  spinner.start();
  c.waitForResults(static_cast<std::size_t>(std::max(0, frames_expected)), timeout);
  spinner.stop();

  std::lock_guard<std::mutex> lock(c.mutex);
  // The subscriber connects a moment after the rig starts: allow a few frames missed at the start.
  ASSERT_GE(static_cast<int>(c.result.size()), frames_expected - 10) << "markers published";

  mirror_mocap_test::MarkerComparison comparison;
  for (const auto& entry : c.result) {
    const auto truth_it = truth.find(entry.first);
    const auto pose_it = c.head_pose.find(entry.first);
    if (truth_it == truth.end() || pose_it == c.head_pose.end()) continue;
    std::map<std::uint32_t, Eigen::Vector3d> truth_by_id;
    for (const auto& t : truth_it->second->markers) truth_by_id[t.id] = toEigen(t.position);
    ASSERT_TRUE(comparison.addFrame(*entry.second, pose_it->second, truth_by_id));
  }
  comparison.print("track.launch");
  ASSERT_GE(comparison.frames(), static_cast<std::size_t>(frames_expected) * 8 / 10);
  EXPECT_EQ(comparison.swaps(), 0);
  EXPECT_EQ(comparison.lost(), 0u);
  // Most markers are measured: at most a fifth of the samples estimated (hidden in the views).
  EXPECT_GT(comparison.tracked(), 4 * comparison.estimated());
  // The tracking issue's limits, here in the camera frame (so including the head-pose error).
  EXPECT_LT(comparison.trackedRms(), 0.0005);
  EXPECT_LT(comparison.estimatedRms(), 0.002);
}

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "track_launch_test");
  return RUN_ALL_TESTS();
}
