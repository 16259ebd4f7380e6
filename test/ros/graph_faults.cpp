// track.launch under faults, as a user's graph meets them: `rosnode kill` of the triangulation
// stage, then of the nodelet manager. While triangulation is gone, head pose and tracking go stale
// on /diagnostics ("no input for N s", WARN or ERROR) instead of reporting their last rate; after
// each fault the graph comes back (respawn) and tracked markers flow again with the head pose
// measured.
#include <gtest/gtest.h>
#include <diagnostic_msgs/DiagnosticArray.h>
#include <ros/ros.h>

#include <cstdlib>
#include <cstdio>
#include <functional>
#include <map>
#include <mutex>
#include <string>

#include "mirror_mocap/MarkerArray.h"
#include "ros_test_helpers.h"

namespace {

using mirror_mocap_test::waitFor;

struct Graph {
  std::mutex mutex;
  ros::WallTime last_markers;
  std::size_t markers = 0;
  // Per diagnostic status name: its last level and message.
  std::map<std::string, std::pair<int, std::string>> status;
  std::size_t stale_head_pose = 0, stale_tracking = 0;  // "no input for" seen at WARN or ERROR

  void onMarkers(const mirror_mocap::MarkerArray::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(mutex);
    if (m->num_tracked > 0) {
      ++markers;
      last_markers = ros::WallTime::now();
    }
  }
  void onDiagnostics(const diagnostic_msgs::DiagnosticArray::ConstPtr& array) {
    std::lock_guard<std::mutex> lock(mutex);
    for (const auto& s : array->status) {
      status[s.name] = {s.level, s.message};
      const bool stale =
          s.level >= diagnostic_msgs::DiagnosticStatus::WARN && s.message.find("no input for") != std::string::npos;
      if (stale && s.name.find("head pose") != std::string::npos) ++stale_head_pose;
      if (stale && s.name.find("tracking") != std::string::npos) ++stale_tracking;
    }
  }
  // The head pose status is OK (measured) and markers came in the last second.
  bool healthy() {
    std::lock_guard<std::mutex> lock(mutex);
    bool head_ok = false;
    for (const auto& [name, s] : status)
      if (name.find("head pose") != std::string::npos) head_ok = s.first == diagnostic_msgs::DiagnosticStatus::OK;
    return head_ok && markers > 0 && (ros::WallTime::now() - last_markers).toSec() < 1.0;
  }
  std::string headPoseStatus() {
    std::lock_guard<std::mutex> lock(mutex);
    for (const auto& [name, s] : status)
      if (name.find("head pose") != std::string::npos) return std::to_string(s.first) + " " + s.second;
    return "(none)";
  }
};

// Healthy without a break for `steady` seconds (so that every respawned loader has formed its bond
// with the manager before the next fault), within `seconds`.
bool waitForSteady(Graph& g, double steady, double seconds) {
  const ros::WallTime end = ros::WallTime::now() + ros::WallDuration(seconds);
  ros::WallTime since;
  while (ros::ok() && ros::WallTime::now() < end) {
    if (!g.healthy()) {
      since = ros::WallTime();
    } else if (since.isZero()) {
      since = ros::WallTime::now();
    } else if ((ros::WallTime::now() - since).toSec() >= steady) {
      return true;
    }
    ros::WallDuration(0.05).sleep();
  }
  return false;
}

void kill(const std::string& node) {
  const std::string command = "rosnode kill " + node + " > /dev/null 2>&1";
  ASSERT_EQ(std::system(command.c_str()), 0) << command;
}

}  // namespace

TEST(GraphFaults, StagesGoStaleAndTheGraphComesBack) {
  ros::NodeHandle nh;
  Graph g;
  ros::Subscriber markers = nh.subscribe("markers", 10, &Graph::onMarkers, &g);
  ros::Subscriber diagnostics = nh.subscribe("/diagnostics", 100, &Graph::onDiagnostics, &g);
  ros::AsyncSpinner spinner(2);
  spinner.start();

  ASSERT_TRUE(waitForSteady(g, 5.0, 120.0)) << "the graph never tracked; head pose: " << g.headPoseStatus();

  // The triangulation stage dies: head pose and tracking get no input and say so.
  kill("/triangulation");
  EXPECT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(g.mutex);
        return g.stale_head_pose > 0 && g.stale_tracking > 0;
      },
      20.0))
      << "diagnostics did not go stale; head pose: " << g.headPoseStatus();
  std::printf("[graph faults] triangulation killed: head pose status went stale (%zu stale reports)\n", g.stale_head_pose);
  // It is started again and the graph tracks again.
  ASSERT_TRUE(waitForSteady(g, 5.0, 60.0)) << "no recovery after triangulation died; head pose: " << g.headPoseStatus();

  // The manager dies: every stage with it. All are started again.
  kill("/mirror_mocap_manager");
  EXPECT_TRUE(waitFor(
      [&] {
        std::lock_guard<std::mutex> lock(g.mutex);
        return (ros::WallTime::now() - g.last_markers).toSec() > 2.0;
      },
      20.0))
      << "markers kept coming although the manager was killed";
  const ros::WallTime killed = ros::WallTime::now();
  EXPECT_TRUE(waitForSteady(g, 2.0, 120.0)) << "no recovery after the manager died; head pose: " << g.headPoseStatus();
  std::printf("[graph faults] manager killed: tracking again after %.1f s\n", (ros::WallTime::now() - killed).toSec());
  spinner.stop();
}

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "graph_faults_test");
  return RUN_ALL_TESTS();
}
