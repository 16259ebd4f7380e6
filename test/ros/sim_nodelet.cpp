// SimulatedRigNodelet live: topics, counts, rate and matching stamps.
#include <gtest/gtest.h>
#include <ros/ros.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>
#include <tf2_msgs/TFMessage.h>

#include <map>
#include <mutex>
#include <set>

#include "mirror_mocap/Blobs.h"
#include "mirror_mocap/MarkerArray.h"

using namespace mirror_mocap;

namespace {
std::mutex mutex;
std::map<std::string, std::vector<double>> stamps;
size_t num_markers = 0;
void record(const std::string& topic, const ros::Time& t) {
  std::lock_guard<std::mutex> lock(mutex);
  stamps[topic].push_back(t.toSec());
}
template <typename M>
ros::Subscriber subscribe(ros::NodeHandle& nh, const std::string& topic,
                          const boost::function<void(const boost::shared_ptr<const M>&)>& callback) {
  return nh.subscribe<M>(topic, 100, callback);
}
}  // namespace

TEST(SimNodelet, PublishesEveryTopicAtTheCameraRate) {
  ros::NodeHandle nh;
  const auto s1 = subscribe<sensor_msgs::Image>(nh, "camera/image_raw", [](const sensor_msgs::ImageConstPtr& m) {
    EXPECT_EQ(m->encoding, "bgr8");
    record("image", m->header.stamp);
  });
  const auto s2 = subscribe<sensor_msgs::CameraInfo>(
      nh, "camera/camera_info", [](const sensor_msgs::CameraInfoConstPtr& m) { record("info", m->header.stamp); });
  const auto s3 = subscribe<MarkerArray>(nh, "ground_truth/markers", [](const MarkerArray::ConstPtr& m) {
    num_markers = m->markers.size();
    record("markers", m->header.stamp);
  });
  const auto s4 = subscribe<Blobs>(nh, "ground_truth/blobs", [](const Blobs::ConstPtr& m) { record("blobs", m->header.stamp); });
  const auto s5 = subscribe<tf2_msgs::TFMessage>(nh, "/tf", [](const tf2_msgs::TFMessage::ConstPtr& m) {
    for (const auto& t : m->transforms) {
      if (t.child_frame_id == "head_truth") record("tf", t.header.stamp);
    }
  });
  ros::AsyncSpinner spinner(1);
  spinner.start();
  const ros::WallTime deadline = ros::WallTime::now() + ros::WallDuration(60.0);
  for (;;) {
    {
      std::lock_guard<std::mutex> lock(mutex);
      if (stamps["image"].size() >= 20 && stamps["tf"].size() >= 20 && stamps["blobs"].size() >= 20) break;
    }
    ASSERT_LT(ros::WallTime::now(), deadline) << "too few messages";
    ros::WallDuration(0.05).sleep();
  }
  spinner.stop();
  std::lock_guard<std::mutex> lock(mutex);
  EXPECT_EQ(num_markers, 157u);
  const auto& img = stamps["image"];
  // The mean period over the received frames is the camera's (29.97 fps) within 15 %.
  const double period = (img.back() - img.front()) / (img.size() - 1);
  EXPECT_NEAR(period, 1.0 / 29.97, 0.15 / 29.97);
  // Every image stamp within a topic's received span appears on it (all messages of a frame
  // share the stamp; subscriptions connect at slightly different times).
  for (const char* topic : {"info", "markers", "blobs", "tf"}) {
    const auto& st = stamps[topic];
    ASSERT_FALSE(st.empty()) << topic;
    const std::set<double> other(st.begin(), st.end());
    int expected = 0, found = 0;
    for (double t : img) {
      if (t < *other.begin() || t > *other.rbegin()) continue;
      ++expected;
      found += other.count(t) ? 1 : 0;
    }
    EXPECT_GE(expected, 15) << topic;
    EXPECT_EQ(found, expected) << topic;
  }
}

int main(int argc, char** argv) {
  testing::InitGoogleTest(&argc, argv);
  ros::init(argc, argv, "sim_nodelet_test");
  return RUN_ALL_TESTS();
}
