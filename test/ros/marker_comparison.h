// Compares tracked MarkerArrays (head frame, mapped to the camera with the estimated head pose)
// with ground-truth marker positions (camera frame), frame by frame, marker by marker: RMS error
// of TRACKED and ESTIMATED markers, LOST count and identity swaps (a marker nearer another
// marker's truth than its own for more than 3 frames in a row).
#pragma once

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <geometry_msgs/PoseStamped.h>
#include <ros/ros.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include "mirror_mocap/MarkerArray.h"

namespace mirror_mocap_test {

inline Eigen::Vector3d toEigen(const geometry_msgs::Point& p) { return {p.x, p.y, p.z}; }

class MarkerComparison {
 public:
  // truth_by_id: camera frame, metres. Returns false (and fails the test) when a result marker has
  // no truth or the frame lacks markers.
  bool addFrame(const mirror_mocap::MarkerArray& result, const Eigen::Isometry3d& camera_from_head,
                const std::map<std::uint32_t, Eigen::Vector3d>& truth_by_id) {
    EXPECT_EQ(result.markers.size(), truth_by_id.size()) << "every marker every frame";
    if (result.markers.size() != truth_by_id.size()) return false;
    ++frames_;
    for (const auto& m : result.markers) {
      ++samples_;
      if (m.status == mirror_mocap::Marker::LOST) {
        ++lost_;
        continue;
      }
      const auto t = truth_by_id.find(m.id);
      EXPECT_NE(t, truth_by_id.end()) << "marker id " << m.id << " not in the truth";
      if (t == truth_by_id.end()) return false;
      const Eigen::Vector3d p = camera_from_head * toEigen(m.position);
      const double err = (p - t->second).norm();
      (m.status == mirror_mocap::Marker::TRACKED ? tracked_sq_ : estimated_sq_).push_back(err * err);
      bool nearer_other = false;
      for (const auto& o : truth_by_id) {
        if (o.first != m.id && (p - o.second).norm() < err) {
          nearer_other = true;
          break;
        }
      }
      int& run = nearer_run_[m.id];
      run = nearer_other ? run + 1 : 0;
      if (run == 4) ++swaps_;
    }
    return true;
  }

  std::size_t frames() const { return frames_; }
  std::size_t samples() const { return samples_; }
  std::size_t lost() const { return lost_; }
  std::size_t tracked() const { return tracked_sq_.size(); }
  std::size_t estimated() const { return estimated_sq_.size(); }
  int swaps() const { return swaps_; }
  double trackedRms() const { return rms(tracked_sq_); }
  double estimatedRms() const { return rms(estimated_sq_); }

  void print(const std::string& what) const {
    std::printf("%s: %zu frames compared, %zu marker samples: %zu tracked (RMS %.3f mm), %zu estimated "
                "(RMS %.3f mm), %zu lost, %d identity swaps\n",
                what.c_str(), frames_, samples_, tracked(), 1e3 * trackedRms(), estimated(), 1e3 * estimatedRms(),
                lost_, swaps_);
  }

 private:
  static double rms(const std::vector<double>& sq) {
    double s = 0;
    for (double v : sq) s += v;
    return sq.empty() ? 0.0 : std::sqrt(s / sq.size());
  }
  std::vector<double> tracked_sq_, estimated_sq_;
  std::size_t frames_ = 0, samples_ = 0, lost_ = 0;
  std::map<std::uint32_t, int> nearer_run_;
  int swaps_ = 0;
};

inline Eigen::Isometry3d fromPoseMsg(const geometry_msgs::Pose& p) {
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.translate(toEigen(p.position));
  pose.rotate(Eigen::Quaterniond(p.orientation.w, p.orientation.x, p.orientation.y, p.orientation.z));
  return pose;
}

// The graph's MarkerArrays ("markers") and head poses ("head_pose") by stamp, collected by a
// spinner the test runs; a test's own subscribers lock `mutex` too.
struct GraphOutput {
  std::mutex mutex;
  std::map<ros::Time, mirror_mocap::MarkerArray::ConstPtr> result;
  std::map<ros::Time, Eigen::Isometry3d> head_pose;

  std::vector<ros::Subscriber> subscribe(ros::NodeHandle& nh) {
    std::vector<ros::Subscriber> subscribers;
    subscribers.push_back(nh.subscribe<mirror_mocap::MarkerArray>(
        "markers", 1000, [this](const mirror_mocap::MarkerArray::ConstPtr& m) {
          std::lock_guard<std::mutex> lock(mutex);
          result[m->header.stamp] = m;
        }));
    subscribers.push_back(nh.subscribe<geometry_msgs::PoseStamped>(
        "head_pose", 1000, [this](const geometry_msgs::PoseStamped::ConstPtr& p) {
          std::lock_guard<std::mutex> lock(mutex);
          head_pose[p->header.stamp] = fromPoseMsg(p->pose);
        }));
    return subscribers;
  }

  // Until `count` MarkerArrays arrived or `timeout` seconds of wall time passed.
  void waitForResults(std::size_t count, double timeout) {
    const ros::WallTime deadline = ros::WallTime::now() + ros::WallDuration(timeout);
    while (ros::ok() && ros::WallTime::now() < deadline) {
      {
        std::lock_guard<std::mutex> lock(mutex);
        if (result.size() >= count) return;
      }
      ros::WallDuration(0.2).sleep();
    }
  }
};

}  // namespace mirror_mocap_test
