// End to end through the real nodelet graph of track.launch on the built-in simulated rig:
// the tracked markers (head frame, mapped to the camera with the estimated head pose) are compared
// with the simulator's ground truth, frame by frame, marker by marker.
#include <gtest/gtest.h>
#include <diagnostic_msgs/DiagnosticArray.h>
#include <geometry_msgs/PoseStamped.h>
#include <ros/ros.h>

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <map>
#include <mutex>
#include <string>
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
  // The triangulation's last diagnostics: whether the depth gate is fed by the graph's own markers.
  std::map<std::string, std::string> triangulation_status, tracking_status;
  auto on_diagnostics = [&](const diagnostic_msgs::DiagnosticArray::ConstPtr& array) {
    std::lock_guard<std::mutex> lock(c.mutex);
    for (const auto& status : array->status) {
      std::map<std::string, std::string> values;
      for (const auto& kv : status.values) values[kv.key] = kv.value;
      if (status.name.find("candidate triangulation") != std::string::npos) triangulation_status = values;
      // The tracking's: one status message holds one frame's counts.
      if (values.count("re-acquiring (last frame)")) tracking_status = values;
    }
  };
  ros::Subscriber s2 = nh.subscribe<diagnostic_msgs::DiagnosticArray>("/diagnostics", 100, on_diagnostics);
  const std::vector<ros::Subscriber> graph = c.subscribe(nh);

  const std::size_t results = static_cast<std::size_t>(std::max(0, frames_expected));
  mirror_mocap_test::spinUntilResults([&] { return c.hasResults(results); }, timeout);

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
  // The depth gate ran: after the first frames, each frame was gated by the markers of an earlier
  // one, and nearly every frontal blob had prior markers around it.
  ASSERT_TRUE(triangulation_status.count("good frames")) << "no triangulation diagnostics";
  const double good = std::stod(triangulation_status["good frames"]);
  const double gated = std::stod(triangulation_status["depth-gated frames"]);
  const double bounded = std::stod(triangulation_status["frontal blobs depth-bounded (last frame)"]);
  std::printf("track.launch: depth gate on %.0f of %.0f frames, %.1f %% of the last frame's frontal blobs bounded\n", gated, good,
              100.0 * bounded);
  EXPECT_GT(good, 100.0);
  EXPECT_GT(gated, 0.9 * good);
  EXPECT_GT(bounded, 0.9);
  // The tracker's work counters: every facial marker not tracked after association was re-acquired
  // or left estimated; those re-acquired are among them.
  ASSERT_TRUE(tracking_status.count("tracked")) << "no tracking diagnostics";
  const int markers = std::stoi(tracking_status["markers"]), tracked = std::stoi(tracking_status["tracked"]);
  const int reacquiring = std::stoi(tracking_status["re-acquiring (last frame)"]);
  const int reacquired = std::stoi(tracking_status["re-acquired from neighbours (last frame)"]) +
                         std::stoi(tracking_status["re-acquired by seeds (last frame)"]);
  std::printf("track.launch: last frame %d of %d markers tracked, %d re-acquiring, %d re-acquired\n", tracked, markers,
              reacquiring, reacquired);
  EXPECT_LE(reacquired, reacquiring);
  EXPECT_LT(reacquiring, markers / 4);                         // most markers keep their own track from frame to frame
  EXPECT_GE(reacquiring + tracked - reacquired, markers - 7);  // 7 head markers, held rigid when unseen
  EXPECT_LE(reacquiring + tracked - reacquired, markers);
}

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "track_launch_test");
  return RUN_ALL_TESTS();
}
