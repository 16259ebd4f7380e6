// The train_colours program end to end: a bag of synthetic frames in, a colours.yaml out that
// keeps the reference's numbering and classifies like it.
#include <gtest/gtest.h>

#include <cv_bridge/cv_bridge.h>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <rosbag/bag.h>
#include <sensor_msgs/Image.h>

#include <unistd.h>

#include <cstdlib>
#include <random>
#include <string>

#include "mirror_mocap/core/colour_classes.h"
#include "mirror_mocap/core/extraction.h"

using namespace mirror_mocap;

namespace {

const std::string kReference = MIRROR_MOCAP_SOURCE_DIR "/config/colours.yaml";

// Discs of every class (in the reference's colours, at random brightness) on a dim bluish face.
cv::Mat syntheticFrame(const std::vector<core::ColourClass>& classes, unsigned seed, std::vector<int>* truth_classes,
                       std::vector<cv::Point2d>* centres) {
  cv::Mat bgr(480, 720, CV_8UC3, cv::Scalar(14, 12, 11));
  cv::ellipse(bgr, cv::Point(360, 240), cv::Size(120, 170), 0, 0, 360, cv::Scalar(40, 36, 34), -1);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> level(170, 250);
  for (int i = 0; i < 120; ++i) {
    const int c = i % static_cast<int>(classes.size());
    const Eigen::Vector3d s = classes[c].samples[0] / classes[c].samples[0].maxCoeff() * level(rng);
    const cv::Point2d p(230 + 26 * (i % 10), 100 + 25 * (i / 10));
    cv::circle(bgr, cv::Point(static_cast<int>(p.x * 16), static_cast<int>(p.y * 16)), 2 * 16, cv::Scalar(s.z(), s.y(), s.x()),
               -1, cv::LINE_AA, 4);
    if (truth_classes) truth_classes->push_back(c);
    if (centres) centres->push_back(p);
  }
  cv::Mat noise(bgr.size(), CV_16SC3), wide;
  cv::theRNG().state = seed;
  cv::randn(noise, 0.0, 2.0);
  bgr.convertTo(wide, CV_16SC3);
  wide += noise;
  wide.convertTo(bgr, CV_8UC3);
  return bgr;
}

// The program is built beside this test binary (devel/lib/mirror_mocap).
std::string programPath() {
  char buffer[4096];
  const ssize_t n = readlink("/proc/self/exe", buffer, sizeof(buffer) - 1);
  std::string self(buffer, n > 0 ? static_cast<size_t>(n) : 0);
  return self.substr(0, self.rfind('/') + 1) + "train_colours";
}

int run(const std::string& args) {
  const int status = std::system((programPath() + " " + args + " > /dev/null 2>&1").c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

}  // namespace

TEST(TrainColours, LearnsFromABagKeepingTheReferenceNumbering) {
  const auto reference = core::loadColourClasses(kReference);
  const std::string dir = ::testing::TempDir();
  const std::string bag_path = dir + "/train_colours_test.bag", out_path = dir + "/train_colours_learned.yaml";
  {
    rosbag::Bag bag(bag_path, rosbag::bagmode::Write);
    for (unsigned f = 0; f < 5; ++f) {
      std_msgs::Header header;
      header.stamp = ros::Time(100 + f);
      // rgb8 in the bag: the tool converts any colour encoding.
      cv::Mat rgb;
      cv::cvtColor(syntheticFrame(reference, f + 1, nullptr, nullptr), rgb, cv::COLOR_BGR2RGB);
      bag.write("/camera/image_raw", header.stamp, cv_bridge::CvImage(header, "rgb8", rgb).toImageMsg());
    }
  }
  std::remove(out_path.c_str());
  ASSERT_EQ(run("--bag " + bag_path + " --reference " + kReference + " --samples 4 --output " + out_path), 0);
  const auto learned = core::loadColourClasses(out_path);
  ASSERT_EQ(learned.size(), reference.size());
  for (size_t c = 0; c < learned.size(); ++c) {
    EXPECT_EQ(learned[c].name, reference[c].name);
    EXPECT_EQ(learned[c].samples.size(), 4u);
  }

  // Another frame: every disc gets its class with the learned file.
  std::vector<int> truth;
  std::vector<cv::Point2d> centres;
  const cv::Mat test = syntheticFrame(reference, 99, &truth, &centres);
  const core::RigConfig rig = core::loadRig(MIRROR_MOCAP_SOURCE_DIR "/config/rig.yaml");
  core::MarkerExtractor extractor(learned, rig, core::ExtractionParams());
  core::BlobFrame out;
  extractor.extract(test, core::PixelFormat::Bgr8, out);
  ASSERT_EQ(out.blobs.size(), truth.size());
  int right = 0;
  for (const auto& b : out.blobs) {
    for (size_t i = 0; i < centres.size(); ++i)
      if (std::hypot(b.x - centres[i].x, b.y - centres[i].y) < 1.0) right += b.colour_class == truth[i];
  }
  EXPECT_EQ(right, static_cast<int>(truth.size()));
}

TEST(TrainColours, LearnsFromImageFilesWithNames) {
  const auto reference = core::loadColourClasses(kReference);
  const std::string dir = ::testing::TempDir();
  const std::string image = dir + "/train_colours_frame.png", out_path = dir + "/train_colours_named.yaml";
  cv::imwrite(image, syntheticFrame(reference, 5, nullptr, nullptr));
  ASSERT_EQ(run("--classes 4 --names a,b,c,d --output " + out_path + " " + image), 0);
  const auto learned = core::loadColourClasses(out_path);
  ASSERT_EQ(learned.size(), 4u);
  EXPECT_EQ(learned[0].name, "a");
  EXPECT_EQ(learned[3].name, "d");
  EXPECT_EQ(learned[0].samples.size(), 6u);
}

TEST(TrainColours, HelpAndUsageErrors) {
  EXPECT_EQ(run("--help"), 0);
  EXPECT_EQ(run("--output /tmp/x.yaml"), 2);                       // no input
  EXPECT_EQ(run("--bogus 1 --output /tmp/x.yaml img.png"), 2);     // unknown option
  EXPECT_EQ(run("--samples 0 --output /tmp/x.yaml img.png"), 2);   // out of range
  EXPECT_EQ(run("--output /tmp/x.yaml /nonexistent/img.png"), 1);  // unreadable input
  EXPECT_EQ(run("--bag /nonexistent.bag --output /tmp/x.yaml"), 1);
}
