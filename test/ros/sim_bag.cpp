// The simulate tool end to end: run it, read the bag back, check topics, counts, rates, stamps,
// message contents and the bad-option exit code.
#include <gtest/gtest.h>
#include <ros/ros.h>
#include <rosbag/bag.h>
#include <rosbag/view.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <tf2_msgs/TFMessage.h>

#include <cstdlib>
#include <fstream>
#include <map>
#include <string>
#include <sys/wait.h>

#include "mirror_mocap/Blobs.h"
#include "mirror_mocap/MarkerArray.h"
#include "mirror_mocap/core/marker_layout.h"

using namespace mirror_mocap;

namespace {
std::string tool;  // the simulate executable, beside this test's executable (devel/lib/mirror_mocap)
int run(const std::string& command) {
  const int status = std::system((command + " > /dev/null 2>&1").c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}
}  // namespace

TEST(SimBag, ToolWritesEveryTopicAtTheCameraRate) {
  // A folder of its own: test runs of other checkouts may run at the same time.
  char tmpl[] = "/tmp/mirror_mocap_sim_bag_XXXXXX";
  ASSERT_NE(mkdtemp(tmpl), nullptr);
  const std::string dir = tmpl;
  const std::string bag_path = dir + "/sim_bag_test.bag", png = dir + "/sim_bag_test.png";
  std::remove(png.c_str());
  ASSERT_EQ(run(tool + " --out " + bag_path + " --frames 30 --seed 3 --png-frame 5 " + png), 0);
  EXPECT_TRUE(std::ifstream(png).good());
  const core::MarkerLayout layout = core::loadLayout(dir + "/sim_bag_test.layout.yaml", 4, true);
  EXPECT_EQ(layout.markers.size(), 307u);

  rosbag::Bag bag(bag_path, rosbag::bagmode::Read);
  std::map<std::string, std::vector<ros::Time>> stamps;
  std::map<std::string, std::string> types;
  int images_checked = 0, markers_checked = 0, blobs_checked = 0, tf_checked = 0;
  for (const rosbag::MessageInstance& m : rosbag::View(bag)) {
    types[m.getTopic()] = m.getDataType();
    if (auto img = m.instantiate<sensor_msgs::Image>()) {
      EXPECT_EQ(img->encoding, "bgr8");
      EXPECT_EQ(img->width, 720u);
      EXPECT_EQ(img->height, 480u);
      EXPECT_EQ(img->header.frame_id, "camera_optical_frame");
      EXPECT_EQ(img->data.size(), 720u * 480u * 3u);
      stamps[m.getTopic()].push_back(img->header.stamp);
      ++images_checked;
    } else if (auto info = m.instantiate<sensor_msgs::CameraInfo>()) {
      EXPECT_EQ(info->width, 720u);
      EXPECT_DOUBLE_EQ(info->K[0], 560.0);
      stamps[m.getTopic()].push_back(info->header.stamp);
    } else if (auto markers = m.instantiate<MarkerArray>()) {
      ASSERT_EQ(markers->markers.size(), 307u);
      int head = 0, seen = 0;
      for (const auto& mk : markers->markers) {
        head += mk.head_marker ? 1 : 0;
        EXPECT_EQ(mk.status, Marker::TRACKED);
        EXPECT_GT(mk.position.z, 0.35);
        EXPECT_LT(mk.position.z, 0.75);
        seen += (mk.views & 1) && (mk.views & 6) ? 1 : 0;
      }
      EXPECT_EQ(head, 7);
      EXPECT_GT(seen, 200);
      stamps[m.getTopic()].push_back(markers->header.stamp);
      ++markers_checked;
    } else if (auto blobs = m.instantiate<Blobs>()) {
      EXPECT_GT(blobs->blobs.size(), 500u);
      for (const auto& b : blobs->blobs) {
        EXPECT_GE(b.marker_id, 0);
        EXPECT_LT(b.marker_id, 307);
        EXPECT_LE(b.view, 2);
      }
      stamps[m.getTopic()].push_back(blobs->header.stamp);
      ++blobs_checked;
    } else if (auto tf = m.instantiate<tf2_msgs::TFMessage>()) {
      ASSERT_EQ(tf->transforms.size(), 1u);
      EXPECT_EQ(tf->transforms[0].header.frame_id, "camera_optical_frame");
      EXPECT_EQ(tf->transforms[0].child_frame_id, "head_truth");
      EXPECT_NEAR(tf->transforms[0].transform.translation.z, 0.55, 0.05);
      stamps[m.getTopic()].push_back(tf->transforms[0].header.stamp);
      ++tf_checked;
    }
  }
  EXPECT_EQ(types["/camera/image_raw"], "sensor_msgs/Image");
  EXPECT_EQ(types["/camera/camera_info"], "sensor_msgs/CameraInfo");
  EXPECT_EQ(types["/ground_truth/markers"], "mirror_mocap/MarkerArray");
  EXPECT_EQ(types["/ground_truth/blobs"], "mirror_mocap/Blobs");
  EXPECT_EQ(types["/tf"], "tf2_msgs/TFMessage");
  EXPECT_EQ(images_checked, 30);
  EXPECT_EQ(markers_checked, 30);
  EXPECT_EQ(blobs_checked, 30);
  EXPECT_EQ(tf_checked, 30);
  // Same stamps on every topic, starting at 1 s, spaced by the camera period (29.97 fps).
  const auto& ref = stamps["/camera/image_raw"];
  ASSERT_EQ(ref.size(), 30u);
  EXPECT_NEAR(ref.front().toSec(), 1.0, 1e-9);
  for (size_t k = 1; k < ref.size(); ++k) EXPECT_NEAR((ref[k] - ref[k - 1]).toSec(), 1.0 / 29.97, 1e-6);
  for (const auto& [topic, s] : stamps) EXPECT_EQ(s, ref) << topic;
  bag.close();
  std::remove(bag_path.c_str());
}

TEST(SimBag, BadOptionsExitWithCode2) {
  const std::string out = testing::TempDir() + "/sim_bad.bag";
  EXPECT_EQ(run(tool), 2);  // --out missing
  EXPECT_EQ(run(tool + " --out " + out + " --markers 20"), 2);
  EXPECT_EQ(run(tool + " --out " + out + " --frames abc"), 2);
  EXPECT_EQ(run(tool + " --out " + out + " --bogus"), 2);
  EXPECT_EQ(run(tool + " --out " + out + " --expression frown"), 2);
  EXPECT_EQ(run(tool + " --help"), 0);
  EXPECT_EQ(run(tool + " --out " + out + " --frames 2 --rig /nonexistent.yaml"), 1);
}

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "sim_bag_test", ros::init_options::AnonymousName);
  const std::string self = argv[0];
  tool = self.substr(0, self.find_last_of('/') + 1) + "simulate";
  return RUN_ALL_TESTS();
}
