// Compares tracked MarkerArrays (head frame, mapped to the camera with the estimated head pose)
// with ground-truth marker positions (camera frame), frame by frame, marker by marker, through
// core::evaluation: RMS error of TRACKED and ESTIMATED markers, LOST count and identity swaps (a
// marker nearer another marker's truth than its own for more than 3 frames in a row).
#pragma once

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <geometry_msgs/PoseStamped.h>
#include <ros/ros.h>

#include <cstdio>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include "mirror_mocap/MarkerArray.h"
#include "mirror_mocap/core/evaluation.h"
#include "mirror_mocap/ros/conversions.h"
#include "ros_test_helpers.h"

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
    for (const auto& m : result.markers) {
      EXPECT_TRUE(truth_by_id.count(m.id)) << "marker id " << m.id << " not in the truth";
      if (!truth_by_id.count(m.id)) return false;
    }
    // Frames are paired by their index. The truth has no head pose of its own here: its head frame
    // is the estimated one, so that the head-frame swap test measures the camera frame's distances.
    const double stamp = static_cast<double>(truth_.size());
    mirror_mocap::core::evaluation::TruthFrame truth;
    truth.markers.stamp = stamp;
    truth.markers.frame = static_cast<std::uint32_t>(truth_.size());
    for (const auto& t : truth_by_id) {
      mirror_mocap::core::MarkerState m;
      m.id = t.first;
      m.position = t.second;
      truth.markers.markers.push_back(m);
    }
    truth.camera_from_head = camera_from_head;
    mirror_mocap::core::evaluation::ResultFrame out;
    out.markers = mirror_mocap::conversions::fromMsg(result);
    out.markers.stamp = stamp;
    out.has_head_pose = true;
    out.camera_from_head = camera_from_head;
    truth_.push_back(std::move(truth));
    result_.push_back(std::move(out));
    evaluated_ = false;
    return true;
  }

  std::size_t frames() const { return report().matched_frames; }
  std::size_t samples() const { return tracked() + estimated() + lost(); }
  std::size_t lost() const { return report().lost_samples; }
  std::size_t tracked() const { return report().tracked_camera.count; }
  std::size_t estimated() const { return report().estimated_camera.count; }
  int swaps() const { return static_cast<int>(report().identity_swaps); }
  double trackedRms() const { return report().tracked_camera.rms; }
  double estimatedRms() const { return report().estimated_camera.rms; }

  void print(const std::string& what) const {
    std::printf(
        "%s: %zu frames compared, %zu marker samples: %zu tracked (RMS %.3f mm), %zu estimated "
        "(RMS %.3f mm), %zu lost, %d identity swaps\n",
        what.c_str(), frames(), samples(), tracked(), 1e3 * trackedRms(), estimated(), 1e3 * estimatedRms(), lost(), swaps());
  }

 private:
  const mirror_mocap::core::evaluation::Report& report() const {
    if (!evaluated_) {
      report_ =
          truth_.empty() ? mirror_mocap::core::evaluation::Report{} : mirror_mocap::core::evaluation::evaluate(truth_, result_);
      evaluated_ = true;
    }
    return report_;
  }

  std::vector<mirror_mocap::core::evaluation::TruthFrame> truth_;
  std::vector<mirror_mocap::core::evaluation::ResultFrame> result_;
  mutable mirror_mocap::core::evaluation::Report report_;
  mutable bool evaluated_ = false;
};

// The graph's MarkerArrays ("markers") and head poses ("head_pose") by stamp, collected while the
// test spins (spinUntilResults); a test's own subscribers lock `mutex` too.
struct GraphOutput {
  std::mutex mutex;
  std::map<ros::Time, mirror_mocap::MarkerArray::ConstPtr> result;
  std::map<ros::Time, Eigen::Isometry3d> head_pose;

  std::vector<ros::Subscriber> subscribe(ros::NodeHandle& nh) {
    std::vector<ros::Subscriber> subscribers;
    subscribers.push_back(
        nh.subscribe<mirror_mocap::MarkerArray>("markers", 1000, [this](const mirror_mocap::MarkerArray::ConstPtr& m) {
          std::lock_guard<std::mutex> lock(mutex);
          result[m->header.stamp] = m;
        }));
    subscribers.push_back(
        nh.subscribe<geometry_msgs::PoseStamped>("head_pose", 1000, [this](const geometry_msgs::PoseStamped::ConstPtr& p) {
          std::lock_guard<std::mutex> lock(mutex);
          head_pose[p->header.stamp] = mirror_mocap::conversions::fromPoseMsg(p->pose);
        }));
    return subscribers;
  }

  // Whether `count` MarkerArrays arrived (for spinUntilResults).
  bool hasResults(std::size_t count) {
    std::lock_guard<std::mutex> lock(mutex);
    return result.size() >= count;
  }
};

}  // namespace mirror_mocap_test
