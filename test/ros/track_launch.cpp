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

#include "mirror_mocap/MarkerArray.h"

namespace {

struct Collected {
  std::mutex mutex;
  std::map<ros::Time, mirror_mocap::MarkerArray::ConstPtr> truth, result;
  std::map<ros::Time, Eigen::Isometry3d> head_pose;
};

Eigen::Vector3d toEigen(const geometry_msgs::Point& p) { return {p.x, p.y, p.z}; }

}  // namespace

TEST(TrackLaunch, MarkersMatchGroundTruth) {
  ros::NodeHandle nh, pnh("~");
  int frames_expected = 0;
  pnh.param("frames", frames_expected, 240);
  double timeout = 0;
  pnh.param("timeout", timeout, 200.0);

  Collected c;
  auto on_truth = [&](const mirror_mocap::MarkerArray::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(c.mutex);
    c.truth[m->header.stamp] = m;
  };
  auto on_result = [&](const mirror_mocap::MarkerArray::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(c.mutex);
    c.result[m->header.stamp] = m;
  };
  auto on_pose = [&](const geometry_msgs::PoseStamped::ConstPtr& p) {
    Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
    pose.translate(toEigen(p->pose.position));
    pose.rotate(Eigen::Quaterniond(p->pose.orientation.w, p->pose.orientation.x, p->pose.orientation.y,
                                   p->pose.orientation.z));
    std::lock_guard<std::mutex> lock(c.mutex);
    c.head_pose[p->header.stamp] = pose;
  };
  ros::Subscriber s1 = nh.subscribe<mirror_mocap::MarkerArray>("ground_truth/markers", 1000, on_truth);
  ros::Subscriber s2 = nh.subscribe<mirror_mocap::MarkerArray>("markers", 1000, on_result);
  ros::Subscriber s3 = nh.subscribe<geometry_msgs::PoseStamped>("head_pose", 1000, on_pose);

  ros::AsyncSpinner spinner(2);
  spinner.start();
  const ros::WallTime deadline = ros::WallTime::now() + ros::WallDuration(timeout);
  while (ros::ok() && ros::WallTime::now() < deadline) {
    {
      std::lock_guard<std::mutex> lock(c.mutex);
      if (static_cast<int>(c.result.size()) >= frames_expected) break;
    }
    ros::WallDuration(0.2).sleep();
  }
  spinner.stop();

  std::lock_guard<std::mutex> lock(c.mutex);
  // The subscriber connects a moment after the rig starts: allow a few frames missed at the start.
  ASSERT_GE(static_cast<int>(c.result.size()), frames_expected - 10) << "markers published";

  std::vector<double> tracked_sq, estimated_sq;
  std::size_t compared_frames = 0, marker_samples = 0, lost = 0;
  // Per marker: consecutive frames it sat nearer another marker's truth than its own.
  std::map<std::uint32_t, int> nearer_run;
  int swaps = 0;
  for (const auto& entry : c.result) {
    const auto truth_it = c.truth.find(entry.first);
    const auto pose_it = c.head_pose.find(entry.first);
    if (truth_it == c.truth.end() || pose_it == c.head_pose.end()) continue;
    const auto& result = *entry.second;
    const auto& truth = *truth_it->second;
    ASSERT_EQ(result.markers.size(), truth.markers.size()) << "every marker every frame";
    std::map<std::uint32_t, Eigen::Vector3d> truth_by_id;
    for (const auto& t : truth.markers) truth_by_id[t.id] = toEigen(t.position);
    ++compared_frames;
    for (const auto& m : result.markers) {
      ++marker_samples;
      if (m.status == mirror_mocap::Marker::LOST) {
        ++lost;
        continue;
      }
      const auto t = truth_by_id.find(m.id);
      ASSERT_NE(t, truth_by_id.end()) << "marker id " << m.id << " not in the truth";
      const Eigen::Vector3d p = pose_it->second * toEigen(m.position);
      const double err = (p - t->second).norm();
      (m.status == mirror_mocap::Marker::TRACKED ? tracked_sq : estimated_sq).push_back(err * err);
      bool nearer_other = false;
      for (const auto& o : truth_by_id) {
        if (o.first != m.id && (p - o.second).norm() < err) {
          nearer_other = true;
          break;
        }
      }
      int& run = nearer_run[m.id];
      run = nearer_other ? run + 1 : 0;
      if (run == 4) ++swaps;  // more than 3 frames in a row
    }
  }
  auto rms = [](const std::vector<double>& sq) {
    double s = 0;
    for (double v : sq) s += v;
    return sq.empty() ? 0.0 : std::sqrt(s / sq.size());
  };
  const double tracked_rms = rms(tracked_sq), estimated_rms = rms(estimated_sq);
  std::printf("track.launch: %zu frames compared, %zu marker samples: %zu tracked (RMS %.3f mm), %zu estimated "
              "(RMS %.3f mm), %zu lost, %d identity swaps\n",
              compared_frames, marker_samples, tracked_sq.size(), 1e3 * tracked_rms, estimated_sq.size(),
              1e3 * estimated_rms, lost, swaps);
  ASSERT_GE(compared_frames, static_cast<std::size_t>(frames_expected) * 8 / 10);
  EXPECT_EQ(swaps, 0);
  EXPECT_EQ(lost, 0u);
  // Most markers are measured: at most a fifth of the samples estimated (hidden in the views).
  EXPECT_GT(tracked_sq.size(), 4 * estimated_sq.size());
  // The tracking issue's limits, here in the camera frame (so including the head-pose error).
  EXPECT_LT(tracked_rms, 0.0005);
  EXPECT_LT(estimated_rms, 0.002);
}

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "track_launch_test");
  return RUN_ALL_TESTS();
}
