// Frame sources: image folders, globs, file lists and video files written here; missing,
// unreadable and undecodable files; mixed sizes; stamps.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

#include <filesystem>
#include <fstream>
#include <vector>

#include "mirror_mocap/video/frame_source.h"

using namespace mirror_mocap::core;
namespace fs = std::filesystem;

namespace {

class FrameSourceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("mirror_mocap_frame_source_" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  // An image whose pixel (0, 0) holds its number, so that order can be checked.
  std::string writeImage(const std::string& name, int number, int width = 32, int height = 24) {
    cv::Mat img(height, width, CV_8UC3, cv::Scalar(10, 20, 30));
    img.at<cv::Vec3b>(0, 0) = cv::Vec3b(static_cast<uchar>(number), 0, 0);
    const std::string path = (dir_ / name).string();
    EXPECT_TRUE(cv::imwrite(path, img));
    return path;
  }
  std::string writeText(const std::string& name, const std::string& text) {
    const std::string path = (dir_ / name).string();
    std::ofstream(path) << text;
    return path;
  }
  fs::path dir_;
};

FrameSourceOptions at(double fps, double start = 0.0) {
  FrameSourceOptions o;
  o.fps = fps;
  o.start_stamp = start;
  return o;
}

TEST_F(FrameSourceTest, FolderGivesImagesInNameOrderWithStamps) {
  writeImage("frame_002.png", 2);
  writeImage("frame_000.png", 0);
  writeImage("frame_001.jpg", 1);
  writeText("notes.txt", "not an image");
  auto source = openFrameSource({dir_.string()}, at(25.0, 100.0));
  EXPECT_EQ(source->size(), 3);
  SourceFrame f;
  for (int k = 0; k < 3; ++k) {
    ASSERT_TRUE(source->next(f));
    EXPECT_EQ(f.index, unsigned(k));
    EXPECT_NEAR(f.stamp, 100.0 + k / 25.0, 1e-12);
    EXPECT_EQ(f.image.type(), CV_8UC3);
    EXPECT_NEAR(f.image.at<cv::Vec3b>(0, 0)[0], k, k == 1 ? 8 : 0);  // jpg: lossy
  }
  EXPECT_FALSE(source->next(f));
  EXPECT_EQ(source->skipped(), 0u);
  EXPECT_EQ(source->width(), 32);
  EXPECT_EQ(source->height(), 24);
}

TEST_F(FrameSourceTest, GlobSelectsMatchingFiles) {
  writeImage("a_1.png", 1);
  writeImage("a_0.png", 0);
  writeImage("b_0.png", 9);
  auto source = openFrameSource({(dir_ / "a_*.png").string()}, at(30.0));
  EXPECT_EQ(source->size(), 2);
  SourceFrame f;
  ASSERT_TRUE(source->next(f));
  EXPECT_EQ(f.image.at<cv::Vec3b>(0, 0)[0], 0);
  ASSERT_TRUE(source->next(f));
  EXPECT_EQ(f.image.at<cv::Vec3b>(0, 0)[0], 1);
  EXPECT_FALSE(source->next(f));
  EXPECT_THROW(openFrameSource({(dir_ / "c_*.png").string()}, at(30.0)), std::runtime_error);
}

TEST_F(FrameSourceTest, FileListKeepsItsOrder) {
  const auto b = writeImage("b.png", 1), a = writeImage("a.png", 0);
  auto source = openFrameSource({b, a}, at(10.0));
  SourceFrame f;
  ASSERT_TRUE(source->next(f));
  EXPECT_EQ(f.name, b);
  ASSERT_TRUE(source->next(f));
  EXPECT_EQ(f.name, a);
}

TEST_F(FrameSourceTest, UndecodableFramesAreSkippedAndCountedKeepingTime) {
  writeImage("f0.png", 0);
  const auto broken = writeText("f1.png", "this is not a PNG");
  writeImage("f2.png", 2);
  auto source = openFrameSource({dir_.string()}, at(10.0));
  SourceFrame f;
  ASSERT_TRUE(source->next(f));
  ASSERT_TRUE(source->next(f));
  EXPECT_EQ(f.index, 2u);
  EXPECT_NEAR(f.stamp, 0.2, 1e-12);  // the gap stays a gap
  EXPECT_FALSE(source->next(f));
  ASSERT_EQ(source->skipped(), 1u);
  EXPECT_EQ(source->skippedNames()[0], broken);
}

TEST_F(FrameSourceTest, ErrorsNameTheFile) {
  const auto a = writeImage("a.png", 0);
  const auto missing = (dir_ / "missing.png").string();
  try {
    openFrameSource({a, missing}, at(10.0));
    FAIL() << "missing file accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(missing), std::string::npos) << e.what();
  }
  EXPECT_THROW(openFrameSource({missing}, at(10.0)), std::runtime_error);
  EXPECT_THROW(openFrameSource({(dir_ / "nofolder" / "*.png").string()}, at(10.0)), std::runtime_error);
  // Mixed sizes: the second image is named.
  const auto big = writeImage("b.png", 1, 40, 24);
  auto source = openFrameSource({dir_.string()}, at(10.0));
  SourceFrame f;
  ASSERT_TRUE(source->next(f));
  try {
    source->next(f);
    FAIL() << "mixed sizes accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(big), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("40x24"), std::string::npos) << e.what();
  }
  // Images need a frame rate; bad options are named.
  EXPECT_THROW(openFrameSource({a}, at(0.0)), std::invalid_argument);
  EXPECT_THROW(openFrameSource({a}, at(-1.0)), std::invalid_argument);
  // An empty folder and a non-video file.
  fs::create_directories(dir_ / "empty");
  EXPECT_THROW(openFrameSource({(dir_ / "empty").string()}, at(10.0)), std::runtime_error);
  const auto text = writeText("clip.avi", "not a video");
  try {
    openFrameSource({text}, at(10.0));
    FAIL() << "text file opened as video";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(text), std::string::npos) << e.what();
  }
}

TEST_F(FrameSourceTest, VideoFileFramesAndStamps) {
  const std::string path = (dir_ / "clip.avi").string();
  {
    cv::VideoWriter writer(path, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 29.97, cv::Size(64, 48));
    ASSERT_TRUE(writer.isOpened());
    for (int k = 0; k < 5; ++k) writer.write(cv::Mat(48, 64, CV_8UC3, cv::Scalar(40 * k, 100, 200)));
  }
  auto source = openFrameSource({path}, FrameSourceOptions{});
  EXPECT_NEAR(source->fps(), 29.97, 0.01);
  SourceFrame f;
  int n = 0;
  while (source->next(f)) {
    EXPECT_EQ(f.index, unsigned(n));
    EXPECT_NEAR(f.stamp, n / source->fps(), 1e-9);
    EXPECT_NEAR(f.image.at<cv::Vec3b>(24, 32)[0], 40 * n, 6);
    EXPECT_EQ(f.image.cols, 64);
    ++n;
  }
  EXPECT_EQ(n, 5);
  EXPECT_EQ(source->skipped(), 0u);
  // --fps overrides the container's rate.
  auto slow = openFrameSource({path}, at(10.0, 5.0));
  ASSERT_TRUE(slow->next(f));
  ASSERT_TRUE(slow->next(f));
  EXPECT_NEAR(f.stamp, 5.1, 1e-12);
}

// The frames, their number and rate are those OpenCV's VideoCapture gives for the same file, bit
// for bit, with frame threading or without.
TEST_F(FrameSourceTest, VideoFramesAreVideoCapturesWithOrWithoutFrameThreads) {
  const std::string path = (dir_ / "noise.avi").string();
  const int frames = 12;
  {
    cv::VideoWriter writer(path, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 25.0, cv::Size(96, 64));
    ASSERT_TRUE(writer.isOpened());
    cv::RNG rng(7);
    for (int k = 0; k < frames; ++k) {
      cv::Mat noise(64, 96, CV_8UC3);
      rng.fill(noise, cv::RNG::UNIFORM, 0, 256);  // every pixel's colour differs: chroma conversion shows
      writer.write(noise);
    }
  }
  std::vector<cv::Mat> expected;
  cv::VideoCapture capture(path);
  ASSERT_TRUE(capture.isOpened());
  const double fps = capture.get(cv::CAP_PROP_FPS);
  for (cv::Mat image; capture.read(image);) expected.push_back(image.clone());
  ASSERT_EQ(expected.size(), std::size_t(frames));
  for (const bool frame_threads : {true, false}) {
    FrameSourceOptions options;
    options.decoder_frame_threads = frame_threads;
    auto source = openFrameSource({path}, options);
    EXPECT_EQ(source->size(), frames);
    EXPECT_EQ(source->fps(), fps);
    SourceFrame f;
    std::size_t n = 0;
    while (source->next(f)) {
      ASSERT_LT(n, expected.size());
      ASSERT_EQ(f.image.size(), expected[n].size());
      EXPECT_EQ(cv::norm(f.image, expected[n], cv::NORM_INF), 0.0) << "frame " << n << ", frame threads " << frame_threads;
      ++n;
    }
    EXPECT_EQ(n, expected.size()) << "frame threads " << frame_threads;
  }
}

// The source decodes into images again once no frame holds them: frames still held (here every
// other one, more of them than the source keeps for reuse) keep their own pixels.
TEST_F(FrameSourceTest, VideoFramesStillHeldAreNotDecodedInto) {
  const std::string path = (dir_ / "clip.avi").string();
  const int frames = 60;
  {
    cv::VideoWriter writer(path, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 30.0, cv::Size(64, 48));
    ASSERT_TRUE(writer.isOpened());
    for (int k = 0; k < frames; ++k) writer.write(cv::Mat(48, 64, CV_8UC3, cv::Scalar(4 * k, 100, 200)));
  }
  auto source = openFrameSource({path}, FrameSourceOptions{});
  std::vector<SourceFrame> held;
  SourceFrame f;
  while (source->next(f)) {
    EXPECT_NEAR(f.image.at<cv::Vec3b>(24, 32)[0], 4 * int(f.index), 6) << "frame " << f.index;
    if (f.index % 2 == 0) held.push_back(f);
    f = SourceFrame();
  }
  ASSERT_EQ(held.size(), std::size_t(frames / 2));
  for (const SourceFrame& h : held) EXPECT_NEAR(h.image.at<cv::Vec3b>(24, 32)[0], 4 * int(h.index), 6) << "frame " << h.index;
}

}  // namespace
