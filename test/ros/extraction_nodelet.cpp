// rostest of ExtractionNodelet: publishes good and bad camera frames and checks Blobs, diagnostics
// and the logged errors (see extraction_nodelet.test).
#include <gtest/gtest.h>

#include <cv_bridge/cv_bridge.h>
#include <diagnostic_msgs/DiagnosticArray.h>
#include <dynamic_reconfigure/client.h>
#include <opencv2/imgproc.hpp>
#include <ros/ros.h>
#include <rosgraph_msgs/Log.h>
#include <sensor_msgs/CameraInfo.h>
#include <sensor_msgs/Image.h>

#include <boost/thread/mutex.hpp>

#include <cmath>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include "mirror_mocap/Blobs.h"
#include "mirror_mocap/ExtractionConfig.h"
#include "ros_test_helpers.h"

namespace {

using mirror_mocap_test::waitFor;

constexpr int kWidth = 720, kHeight = 480;
constexpr int kMarkers = 12;

class ExtractionNodeletTest : public ::testing::Test {
 protected:
  void SetUp() override {
    image_pub_ = nh_.advertise<sensor_msgs::Image>("camera/image_raw", 10);
    info_pub_ = nh_.advertise<sensor_msgs::CameraInfo>("camera/camera_info", 10);
    blobs_sub_ = nh_.subscribe("blobs", 50, &ExtractionNodeletTest::onBlobs, this);
    diag_sub_ = nh_.subscribe("/diagnostics", 50, &ExtractionNodeletTest::onDiagnostics, this);
    log_sub_ = nh_.subscribe("/rosout", 100, &ExtractionNodeletTest::onLog, this);
    ASSERT_TRUE(waitFor(
        [&] {
          return image_pub_.getNumSubscribers() > 0 && info_pub_.getNumSubscribers() > 0 && blobs_sub_.getNumPublishers() > 0 &&
                 diag_sub_.getNumPublishers() > 0;
        },
        20.0))
        << "the nodelet did not come up";
    ros::WallDuration(0.5).sleep();
  }

  void onBlobs(const mirror_mocap::Blobs::ConstPtr& msg) {
    boost::mutex::scoped_lock lock(mutex_);
    blobs_.push_back(msg);
  }
  void onDiagnostics(const diagnostic_msgs::DiagnosticArray::ConstPtr& msg) {
    boost::mutex::scoped_lock lock(mutex_);
    for (const auto& s : msg->status)
      if (s.name.find("marker extraction") != std::string::npos) statuses_.push_back(s);
  }
  void onLog(const rosgraph_msgs::Log::ConstPtr& msg) {
    boost::mutex::scoped_lock lock(mutex_);
    if (msg->level == rosgraph_msgs::Log::ERROR) errors_.push_back(msg->msg);
  }

  // A frame with kMarkers bright pink and cyan-green discs in the frontal view.
  static sensor_msgs::ImagePtr goodImage(const ros::Time& stamp) {
    cv::Mat bgr(kHeight, kWidth, CV_8UC3, cv::Scalar(12, 8, 10));
    for (int i = 0; i < kMarkers; ++i) {
      const cv::Scalar colour = i % 2 ? cv::Scalar(190, 255, 75) : cv::Scalar(150, 90, 255);
      cv::circle(bgr, cv::Point(250 + 20 * i, 200 + 7 * i), 2, colour, -1);
    }
    std_msgs::Header header;
    header.stamp = stamp;
    header.frame_id = "camera_optical_frame";
    return cv_bridge::CvImage(header, "bgr8", bgr).toImageMsg();
  }
  static sensor_msgs::CameraInfoPtr goodInfo(const ros::Time& stamp) {
    auto info = boost::make_shared<sensor_msgs::CameraInfo>();
    info->header.stamp = stamp;
    info->header.frame_id = "camera_optical_frame";
    info->width = kWidth;
    info->height = kHeight;
    info->distortion_model = "plumb_bob";
    info->D = {-0.06, 0.02, 0.0005, -0.0003, 0.0};
    info->K = {560.0, 0.0, 359.5, 0.0, 560.0, 239.5, 0.0, 0.0, 1.0};
    info->R = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    info->P = {560.0, 0.0, 359.5, 0.0, 0.0, 560.0, 239.5, 0.0, 0.0, 0.0, 1.0, 0.0};
    return info;
  }

  ros::Time nextStamp() {
    stamp_ += ros::Duration(0.0333667);
    return stamp_;
  }

  void publish(const sensor_msgs::ImagePtr& image, const sensor_msgs::CameraInfoPtr& info) {
    info_pub_.publish(info);
    image_pub_.publish(image);
  }

  mirror_mocap::Blobs::ConstPtr blobsWithStamp(const ros::Time& stamp) {
    boost::mutex::scoped_lock lock(mutex_);
    for (const auto& b : blobs_)
      if (b->header.stamp == stamp) return b;
    return nullptr;
  }

  // Publishes a good frame and waits for its blobs.
  mirror_mocap::Blobs::ConstPtr goodFrame() {
    const ros::Time stamp = nextStamp();
    publish(goodImage(stamp), goodInfo(stamp));
    mirror_mocap::Blobs::ConstPtr out;
    waitFor([&] { return (out = blobsWithStamp(stamp)) != nullptr; }, 5.0);
    return out;
  }

  bool statusSince(size_t mark, std::uint8_t level, const std::string& part) {
    boost::mutex::scoped_lock lock(mutex_);
    for (size_t i = mark; i < statuses_.size(); ++i)
      if (statuses_[i].level == level && statuses_[i].message.find(part) != std::string::npos) return true;
    return false;
  }
  bool errorLoggedSince(size_t mark, const std::string& topic, const std::string& part) {
    boost::mutex::scoped_lock lock(mutex_);
    for (size_t i = mark; i < errors_.size(); ++i)
      if (errors_[i].find(topic) != std::string::npos && errors_[i].find(part) != std::string::npos) return true;
    return false;
  }

  // Publishes one bad frame; expects a diagnostics ERROR and a logged error with `reason`, no
  // blobs for it, and blobs again for the next good frame (and an OK status).
  void expectRejected(const sensor_msgs::ImagePtr& image, const sensor_msgs::CameraInfoPtr& info, const std::string& reason,
                      const std::string& topic = "/camera/image_raw") {
    size_t diag_mark, log_mark;
    {
      boost::mutex::scoped_lock lock(mutex_);
      diag_mark = statuses_.size();
      log_mark = errors_.size();
    }
    publish(image, info);
    EXPECT_TRUE(waitFor([&] { return statusSince(diag_mark, diagnostic_msgs::DiagnosticStatus::ERROR, reason); }, 5.0))
        << "no diagnostics ERROR with '" << reason << "'";
    EXPECT_TRUE(waitFor([&] { return errorLoggedSince(log_mark, topic, reason); }, 5.0))
        << "no logged error naming " << topic << " and '" << reason << "'";
    const size_t ok_mark = statuses_.size();
    const auto good = goodFrame();
    ASSERT_TRUE(good != nullptr) << "no blobs for a good frame after '" << reason << "'";
    EXPECT_EQ(good->blobs.size(), static_cast<size_t>(kMarkers));
    EXPECT_EQ(blobsWithStamp(image->header.stamp), nullptr) << "blobs published for a bad frame";
    EXPECT_TRUE(waitFor([&] { return statusSince(ok_mark, diagnostic_msgs::DiagnosticStatus::OK, ""); }, 5.0));
  }

  ros::NodeHandle nh_;
  ros::Publisher image_pub_, info_pub_;
  ros::Subscriber blobs_sub_, diag_sub_, log_sub_;
  boost::mutex mutex_;
  std::vector<mirror_mocap::Blobs::ConstPtr> blobs_;
  std::vector<diagnostic_msgs::DiagnosticStatus> statuses_;
  std::vector<std::string> errors_;
  ros::Time stamp_{1000, 0};
};

TEST_F(ExtractionNodeletTest, GoodFramesGiveBlobsWithTheImageStampAndFrame) {
  const ros::Time stamp = nextStamp();
  auto image = goodImage(stamp);
  publish(image, goodInfo(stamp));
  mirror_mocap::Blobs::ConstPtr out;
  ASSERT_TRUE(waitFor([&] { return (out = blobsWithStamp(stamp)) != nullptr; }, 5.0));
  EXPECT_EQ(out->header.frame_id, "camera_optical_frame");
  EXPECT_EQ(out->image_width, static_cast<unsigned>(kWidth));
  EXPECT_EQ(out->image_height, static_cast<unsigned>(kHeight));
  ASSERT_EQ(out->blobs.size(), static_cast<size_t>(kMarkers));
  for (const auto& b : out->blobs) {
    const int i = static_cast<int>(std::lround((b.x - 250) / 20.0));
    EXPECT_NEAR(b.x, 250 + 20 * i, 0.05);
    EXPECT_NEAR(b.y, 200 + 7 * i, 0.05);
    EXPECT_EQ(b.colour_class, i % 2 ? 1 : 0);  // cyan_green, pink in config/colours.yaml
    EXPECT_EQ(b.view, mirror_mocap::Blob2D::VIEW_FRONTAL);
    EXPECT_EQ(b.marker_id, -1);
  }
  EXPECT_TRUE(waitFor([&] { return statusSince(0, diagnostic_msgs::DiagnosticStatus::OK, ""); }, 5.0));
}

TEST_F(ExtractionNodeletTest, UnsupportedEncoding) {
  const ros::Time stamp = nextStamp();
  cv::Mat grey(kHeight, kWidth, CV_8UC1, cv::Scalar(200));
  std_msgs::Header header;
  header.stamp = stamp;
  expectRejected(cv_bridge::CvImage(header, "mono8", grey).toImageMsg(), goodInfo(stamp), "unsupported encoding 'mono8'");
}

TEST_F(ExtractionNodeletTest, StepSmallerThanARow) {
  const ros::Time stamp = nextStamp();
  auto image = goodImage(stamp);
  image->step = kWidth * 2;
  image->data.resize(static_cast<size_t>(image->step) * kHeight);
  expectRejected(image, goodInfo(stamp), "step 1440 is smaller than width*channels = 2160");
}

TEST_F(ExtractionNodeletTest, DataSizeDiffersFromHeightTimesStep) {
  const ros::Time stamp = nextStamp();
  auto image = goodImage(stamp);
  image->data.resize(image->data.size() - 100);
  expectRejected(image, goodInfo(stamp), "height*step = 1036800 differs from the data size 1036700");
}

TEST_F(ExtractionNodeletTest, EmptyImage) {
  const ros::Time stamp = nextStamp();
  auto image = goodImage(stamp);
  image->width = 0;
  image->height = 0;
  image->step = 0;
  image->data.clear();
  expectRejected(image, goodInfo(stamp), "empty image");
}

TEST_F(ExtractionNodeletTest, ImageSizeDiffersFromCameraInfo) {
  const ros::Time stamp = nextStamp();
  auto info = goodInfo(stamp);
  info->width = 1280;
  info->height = 720;
  expectRejected(goodImage(stamp), info, "image size 720x480 differs from camera_info size 1280x720");
}

TEST_F(ExtractionNodeletTest, CameraInfoWithZeroK) {
  const ros::Time stamp = nextStamp();
  auto info = goodInfo(stamp);
  info->K.fill(0.0);
  expectRejected(goodImage(stamp), info, "bad camera_info");
}

TEST_F(ExtractionNodeletTest, CameraInfoWithNaN) {
  const ros::Time stamp = nextStamp();
  auto info = goodInfo(stamp);
  info->K[2] = std::numeric_limits<double>::quiet_NaN();
  expectRejected(goodImage(stamp), info, "bad camera_info");
}

// Images without any camera_info are never paired: the watchdog reports it on the info topic.
TEST_F(ExtractionNodeletTest, CameraInfoMissing) {
  size_t diag_mark, log_mark;
  {
    boost::mutex::scoped_lock lock(mutex_);
    diag_mark = statuses_.size();
    log_mark = errors_.size();
  }
  std::vector<ros::Time> stamps;
  const ros::WallTime end = ros::WallTime::now() + ros::WallDuration(4.0);
  while (ros::WallTime::now() < end && !statusSince(diag_mark, diagnostic_msgs::DiagnosticStatus::ERROR, "camera_info missing")) {
    stamps.push_back(nextStamp());
    image_pub_.publish(goodImage(stamps.back()));
    ros::WallDuration(0.05).sleep();
  }
  EXPECT_TRUE(statusSince(diag_mark, diagnostic_msgs::DiagnosticStatus::ERROR, "camera_info missing"));
  EXPECT_TRUE(waitFor([&] { return errorLoggedSince(log_mark, "/camera/camera_info", "camera_info missing"); }, 3.0));
  for (const auto& s : stamps) EXPECT_EQ(blobsWithStamp(s), nullptr);
  const size_t ok_mark = statuses_.size();
  const auto good = goodFrame();
  ASSERT_TRUE(good != nullptr);
  EXPECT_EQ(good->blobs.size(), static_cast<size_t>(kMarkers));
  EXPECT_TRUE(waitFor([&] { return statusSince(ok_mark, diagnostic_msgs::DiagnosticStatus::OK, ""); }, 5.0));
}

TEST_F(ExtractionNodeletTest, DynamicReconfigureChangesMinArea) {
  dynamic_reconfigure::Client<mirror_mocap::ExtractionConfig> client("extraction");
  mirror_mocap::ExtractionConfig config;
  ASSERT_TRUE(client.getCurrentConfiguration(config, ros::Duration(5.0)));
  EXPECT_DOUBLE_EQ(config.brightness_threshold, 0.25);
  EXPECT_EQ(config.min_area, 4);
  config.min_area = 400;  // no disc is that large
  ASSERT_TRUE(client.setConfiguration(config));
  auto none = goodFrame();
  ASSERT_TRUE(none != nullptr);
  EXPECT_EQ(none->blobs.size(), 0u);
  config.min_area = 4;
  ASSERT_TRUE(client.setConfiguration(config));
  auto all = goodFrame();
  ASSERT_TRUE(all != nullptr);
  EXPECT_EQ(all->blobs.size(), static_cast<size_t>(kMarkers));
}

TEST_F(ExtractionNodeletTest, DebugImageDrawsTheBlobs) {
  sensor_msgs::ImageConstPtr debug;
  boost::mutex debug_mutex;
  ros::Subscriber sub = nh_.subscribe<sensor_msgs::Image>("blobs/debug_image", 5, [&](const sensor_msgs::ImageConstPtr& m) {
    boost::mutex::scoped_lock lock(debug_mutex);
    debug = m;
  });
  ASSERT_TRUE(waitFor([&] { return sub.getNumPublishers() > 0; }, 5.0));
  ros::WallDuration(0.3).sleep();
  const auto frame = goodFrame();
  ASSERT_TRUE(frame != nullptr);
  ASSERT_TRUE(waitFor(
      [&] {
        boost::mutex::scoped_lock lock(debug_mutex);
        return debug && debug->header.stamp == frame->header.stamp;
      },
      5.0));
  boost::mutex::scoped_lock lock(debug_mutex);
  EXPECT_EQ(debug->encoding, "bgr8");
  EXPECT_EQ(debug->width, static_cast<unsigned>(kWidth));
  // The drawing differs from the plain image around each blob.
  const auto plain = goodImage(frame->header.stamp);
  size_t differ = 0;
  for (size_t i = 0; i < plain->data.size(); ++i) differ += plain->data[i] != debug->data[i];
  EXPECT_GT(differ, static_cast<size_t>(kMarkers * 20));
}

}  // namespace

int main(int argc, char** argv) { return mirror_mocap_test::runTestsWithSpinner(argc, argv, "extraction_nodelet_test"); }
