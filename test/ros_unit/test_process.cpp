// The process tool on the inputs users record: a folder of image files, a video file, a list of
// images with one that does not decode; and its errors for missing files and mixed image sizes.
// Frames come from the simulator, so the tracked markers are compared with its ground truth.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include <filesystem>
#include <fstream>
#include <utility>

// The tool's run() and command line, without its main().
#define MIRROR_MOCAP_PROCESS_NO_MAIN
#include "../../src/tools/process.cpp"

#include "mirror_mocap/sim/simulator.h"

using namespace mirror_mocap;
namespace fs = std::filesystem;

namespace {

const std::string kSource = MIRROR_MOCAP_SOURCE_DIR;

struct Clip {
  std::vector<sim::FrameTruth> truth;
  std::vector<cv::Mat> images;
};

// Frames of the built-in simulated rig, the one config/simulated_layout.yaml describes.
const Clip& simulatedClip() {
  static const Clip clip = [] {
    Clip c;
    const sim::Simulator simulator(core::loadRig(kSource + "/config/rig.yaml"), sim::SimOptions());
    for (std::uint32_t f = 0; f < 24; ++f) {
      c.truth.push_back(simulator.truth(f));
      cv::Mat bgr;
      simulator.render(c.truth.back(), bgr);
      c.images.push_back(bgr);
    }
    return c;
  }();
  return clip;
}

std::string freshDir(const std::string& name) {
  const std::string dir = ::testing::TempDir() + "/mirror_mocap_process_test_" + name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::string framePath(const std::string& dir, int i) {
  char name[32];
  std::snprintf(name, sizeof name, "frame_%04d.png", i);
  return dir + "/" + name;
}

Options parseArgs(std::vector<std::string> args) {
  args.insert(args.begin(), "process");
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  return parse(static_cast<int>(argv.size()), argv.data());
}

struct Result {
  std::vector<double> stamps;
  std::vector<std::uint32_t> frames;
  double tracked_rms_m = 0.0;
  std::size_t tracked = 0, samples = 0;
};

// Reads /markers_camera of a result bag; compares TRACKED markers with the clip's truth of the
// same frame number.
// The message of the error `process` stops with on these arguments (a failure, and "", if none).
std::string errorOf(std::vector<std::string> args) {
  try {
    run(parseArgs(std::move(args)));
  } catch (const std::exception& e) {
    return e.what();
  }
  ADD_FAILURE() << "no error";
  return "";
}

Result readResult(const std::string& bag_path, const Clip& clip) {
  Result r;
  rosbag::Bag bag(bag_path, rosbag::bagmode::Read);
  rosbag::View view(bag, rosbag::TopicQuery(std::vector<std::string>{"/markers_camera"}));
  double sum_sq = 0.0;
  for (const rosbag::MessageInstance& m : view) {
    const MarkerArray::ConstPtr msg = m.instantiate<MarkerArray>();
    EXPECT_TRUE(msg);
    if (!msg) continue;
    r.stamps.push_back(msg->header.stamp.toSec());
    r.frames.push_back(msg->frame);
    if (msg->frame >= clip.truth.size()) continue;
    const sim::FrameTruth& truth = clip.truth[msg->frame];
    for (const Marker& marker : msg->markers) {
      ++r.samples;
      if (marker.status != Marker::TRACKED || marker.id >= truth.positions.size()) continue;
      const Eigen::Vector3d p(marker.position.x, marker.position.y, marker.position.z);
      sum_sq += (p - truth.positions[marker.id]).squaredNorm();
      ++r.tracked;
    }
  }
  r.tracked_rms_m = r.tracked ? std::sqrt(sum_sq / r.tracked) : 0.0;
  return r;
}

TEST(ProcessTool, FolderOfImagesIsTrackedAgainstTruth) {
  const Clip& clip = simulatedClip();
  const std::string dir = freshDir("folder");
  const std::string frames = dir + "/frames";
  fs::create_directories(frames);
  for (std::size_t i = 0; i < clip.images.size(); ++i) ASSERT_TRUE(cv::imwrite(framePath(frames, i), clip.images[i]));
  const Options o = parseArgs({frames, "--fps", "30", "--out", dir + "/result.bag", "--csv", dir + "/m.csv", "--no-progress"});
  ASSERT_EQ(0, run(o));
  const Result r = readResult(dir + "/result.bag", clip);
  ASSERT_EQ(clip.images.size(), r.stamps.size());
  for (std::size_t i = 0; i < r.stamps.size(); ++i) {
    EXPECT_EQ(i, r.frames[i]);
    EXPECT_NEAR(1.0 + i / 30.0, r.stamps[i], 1e-6) << "stamp = --start-stamp (1 s) + index / fps";
  }
  std::printf("folder of PNG: %zu of %zu samples tracked, RMS %.3f mm\n", r.tracked, r.samples, 1e3 * r.tracked_rms_m);
  // Lossless frames of the built-in rig: as accurate as the bag workflow (0.15 mm there).
  EXPECT_GT(r.tracked, 0.8 * r.samples);
  EXPECT_LT(r.tracked_rms_m, 0.25e-3);
  std::ifstream csv(dir + "/m.csv");
  std::size_t lines = 0;
  for (std::string line; std::getline(csv, line);) ++lines;
  EXPECT_EQ(clip.images.size() + 2, lines) << "CSV: a comment, a header and one row a frame";
}

TEST(ProcessTool, VideoFileTakesItsContainerRate) {
  const Clip& clip = simulatedClip();
  const std::string dir = freshDir("video");
  const std::string video = dir + "/clip.avi";
  {
    // Motion JPEG at high quality: what many camcorders and webcams record.
    cv::VideoWriter writer(video, cv::VideoWriter::fourcc('M', 'J', 'P', 'G'), 25.0, clip.images[0].size());
    ASSERT_TRUE(writer.isOpened()) << "OpenCV cannot write " << video;
    writer.set(cv::VIDEOWRITER_PROP_QUALITY, 95);
    for (const cv::Mat& image : clip.images) writer.write(image);
  }
  const Options o = parseArgs({video, "--out", dir + "/result.bag", "--no-progress"});
  ASSERT_EQ(0, run(o));
  const Result r = readResult(dir + "/result.bag", clip);
  ASSERT_EQ(clip.images.size(), r.stamps.size());
  EXPECT_NEAR(1.0 + 5 / 25.0, r.stamps[5], 1e-6) << "the video's 25 frames/s, not the rig's 30";
  std::printf("MJPG video: %zu of %zu samples tracked, RMS %.3f mm\n", r.tracked, r.samples, 1e3 * r.tracked_rms_m);
  // JPEG blurs the colours a little; tracking must still hold the marker identities.
  EXPECT_GT(r.tracked, 0.8 * r.samples);
  EXPECT_LT(r.tracked_rms_m, 0.4e-3);
}

TEST(ProcessTool, UndecodableImageIsSkippedAndLeavesAGapInTheStamps) {
  const Clip& clip = simulatedClip();
  const std::string dir = freshDir("corrupt");
  std::vector<std::string> args;
  for (int i = 0; i < 6; ++i) {
    const std::string path = framePath(dir, i);
    if (i == 2) {
      std::ofstream(path) << "not a png";
    } else {
      ASSERT_TRUE(cv::imwrite(path, clip.images[i]));
    }
    args.push_back(path);
  }
  for (const std::string& a :
       {std::string("--fps"), std::string("30"), std::string("--out"), dir + "/result.bag", std::string("--no-progress")}) {
    args.push_back(a);
  }
  const Options o = parseArgs(args);
  ASSERT_EQ(6u, o.inputs.size());
  testing::internal::CaptureStdout();
  testing::internal::CaptureStderr();
  const int rc = run(o);
  const std::string out = testing::internal::GetCapturedStdout();
  const std::string err = testing::internal::GetCapturedStderr();
  ASSERT_EQ(0, rc);
  EXPECT_NE(std::string::npos, out.find("5 frames")) << out;
  EXPECT_NE(std::string::npos, out.find("1 skipped")) << out;
  EXPECT_NE(std::string::npos, err.find("frame_0002.png")) << "the skipped file is named: " << err;
  const Result r = readResult(dir + "/result.bag", clip);
  ASSERT_EQ(5u, r.frames.size());
  EXPECT_EQ((std::vector<std::uint32_t>{0, 1, 3, 4, 5}), r.frames);
  EXPECT_NEAR(1.0 + 3 / 30.0, r.stamps[2], 1e-6);
}

TEST(ProcessTool, ErrorsNameTheFile) {
  const Clip& clip = simulatedClip();
  const std::string dir = freshDir("errors");
  // A missing input.
  std::string error = errorOf({dir + "/no_such_clip.mp4", "--out", dir + "/r.bag", "--no-progress"});
  EXPECT_NE(std::string::npos, error.find("no_such_clip.mp4")) << error;
  // Mixed image sizes in a folder.
  const std::string mixed = dir + "/mixed";
  fs::create_directories(mixed);
  ASSERT_TRUE(cv::imwrite(framePath(mixed, 0), clip.images[0]));
  cv::Mat small;
  cv::resize(clip.images[1], small, cv::Size(), 0.5, 0.5);
  ASSERT_TRUE(cv::imwrite(framePath(mixed, 1), small));
  error = errorOf({mixed, "--fps", "30", "--out", dir + "/r.bag", "--no-progress"});
  EXPECT_NE(std::string::npos, error.find("frame_0001.png")) << "mixed image sizes: " << error;
  // Images of another size than the rig's camera.
  const std::string other = dir + "/other";
  fs::create_directories(other);
  ASSERT_TRUE(cv::imwrite(framePath(other, 0), small));
  error = errorOf({other, "--fps", "30", "--out", dir + "/r.bag", "--no-progress"});
  EXPECT_NE(std::string::npos, error.find("frame_0000.png")) << "another size than the camera: " << error;
  EXPECT_NE(std::string::npos, error.find("rig.yaml")) << error;
}

TEST(ProcessTool, CommandLineRejectsBadNumbersAndMixedInputs) {
  EXPECT_THROW(parseArgs({"frames/", "--fps", "nan", "--out", "r.bag"}), UsageError);
  EXPECT_THROW(parseArgs({"frames/", "--fps", "-30", "--out", "r.bag"}), UsageError);
  EXPECT_THROW(parseArgs({"frames/", "--fps", "thirty", "--out", "r.bag"}), UsageError);
  EXPECT_THROW(parseArgs({"a.bag", "b.png", "--out", "r.bag"}), UsageError);
  EXPECT_THROW(parseArgs({"a.bag"}), UsageError) << "--out is required";
  const Options o = parseArgs({"session/clip.mp4", "--out", "r.bag"});
  EXPECT_EQ(defaultConfigFile("simulated_layout.yaml"), o.layout) << "no session/clip.layout.yaml beside the clip";
}

}  // namespace
