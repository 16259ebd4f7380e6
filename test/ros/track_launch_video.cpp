// track.launch video:= on the path-traced clip: every image the player publishes is matched to its
// frame of truth.json by its stamp (start + index / fps), and the MarkerArrays of the real nodelet
// graph are compared with the clip's truth.
#include <gtest/gtest.h>
#include <geometry_msgs/PoseStamped.h>
#include <ros/ros.h>
#include <sensor_msgs/Image.h>

#include <cmath>
#include <map>
#include <mutex>
#include <string>

#include "../unit/rendered_truth.h"
#include "marker_comparison.h"
#include "mirror_mocap/MarkerArray.h"

TEST(TrackLaunchVideo, RenderedClipMatchesItsTruth) {
  ros::NodeHandle nh, pnh("~");
  const std::string truth_file = pnh.param<std::string>("truth_file", "");
  const double fps = pnh.param("fps", 30.0);
  const double timeout = pnh.param("timeout", 150.0);
  // Without the clip the launch file starts no graph.
  if (!pnh.param("clip_present", false) || !rendered_truth::clipPresent(truth_file)) GTEST_SKIP() << rendered_truth::kClipMissing;
  const rendered_truth::Truth truth = rendered_truth::loadTruth(truth_file);
  const std::size_t frames = truth.frames.size();

  mirror_mocap_test::GraphOutput c;
  std::vector<ros::Time> image_stamps;  // in publishing order
  auto on_image = [&](const sensor_msgs::Image::ConstPtr& m) {
    std::lock_guard<std::mutex> lock(c.mutex);
    image_stamps.push_back(m->header.stamp);
  };
  ros::Subscriber s1 = nh.subscribe<sensor_msgs::Image>("camera/image_raw", 1000, on_image);
  const std::vector<ros::Subscriber> graph = c.subscribe(nh);
  // Settling: the last frame's head pose.
  mirror_mocap_test::spinUntilResults([&] { return c.hasResults(frames); }, timeout, 0.5);

  std::lock_guard<std::mutex> lock(c.mutex);
  ASSERT_EQ(frames, image_stamps.size()) << "the test must see every image the player publishes";
  const ros::Time start = image_stamps.front();
  for (std::size_t k = 0; k < frames; ++k) {
    ASSERT_NEAR(k / fps, (image_stamps[k] - start).toSec(), 1e-6) << "stamp of frame " << k;
  }
  EXPECT_GE(c.result.size(), frames - 2) << "MarkerArrays for (nearly) every image at 30 frames/s";

  mirror_mocap_test::MarkerComparison comparison;
  for (const auto& entry : c.result) {
    const long k = std::lround((entry.first - start).toSec() * fps);
    ASSERT_TRUE(k >= 0 && k < static_cast<long>(frames)) << "a MarkerArray with a stamp of no image";
    const auto pose = c.head_pose.find(entry.first);
    if (pose == c.head_pose.end()) continue;
    std::map<std::uint32_t, Eigen::Vector3d> truth_by_id;
    for (std::size_t i = 0; i < truth.markers.size(); ++i) {
      truth_by_id[static_cast<std::uint32_t>(truth.markers[i].id)] = truth.frames[k].markers[i];
    }
    ASSERT_TRUE(comparison.addFrame(*entry.second, pose->second, truth_by_id));
  }
  comparison.print("track.launch video:= (rendered clip)");
  EXPECT_GE(comparison.frames(), frames - 5) << "head pose known in (nearly) every frame";
  EXPECT_EQ(comparison.lost(), 0u);
  EXPECT_GT(comparison.tracked(), 4 * comparison.estimated());
  // Today's figures on this clip (README "Rendered footage": 0.489 mm tracked, 1.278 mm estimated,
  // 0 swaps, as the core pipeline gives them in RenderedTracking); the limits leave room for the
  // live graph's timing and catch a regression of the live path.
  EXPECT_LT(comparison.trackedRms(), 0.55e-3);
  EXPECT_LT(comparison.estimatedRms(), 2.0e-3);
  EXPECT_LE(comparison.swaps(), 2);
}

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "track_launch_video_test");
  return RUN_ALL_TESTS();
}
