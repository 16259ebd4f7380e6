// `process --threads N`: the stages of successive frames overlapped on N threads write the same
// results bag, message for message and byte for byte, as every stage in turn on one thread, for a
// bag (with a frame to skip), for a folder of image files and for a video; an error while reading or writing
// stops every thread.
#include <cv_bridge/cv_bridge.h>
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>
#include <topic_tools/shape_shifter.h>

#include <filesystem>
#include <tuple>

// The tool's run() and command line, without its main().
#define MIRROR_MOCAP_PROCESS_NO_MAIN
#include "../../src/tools/process.cpp"

#include "mirror_mocap/sim/simulator.h"

using namespace mirror_mocap;
namespace fs = std::filesystem;

namespace {

const std::string kSource = MIRROR_MOCAP_SOURCE_DIR;

std::string freshDir(const std::string& name) {
  const std::string dir = ::testing::TempDir() + "/mirror_mocap_process_threads_" + name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::vector<cv::Mat> simulatedImages(int frames) {
  const sim::Simulator simulator(core::loadRig(kSource + "/config/rig.yaml"), sim::SimOptions());
  std::vector<cv::Mat> images;
  for (int f = 0; f < frames; ++f) {
    images.emplace_back();
    simulator.render(simulator.truth(static_cast<std::uint32_t>(f)), images.back());
  }
  return images;
}

// The simulated rig's pipeline configuration (the package's rig, colours and layout).
core::PipelineConfig simulatedRigConfig() {
  core::PipelineConfig config;
  config.rig = core::loadRig(kSource + "/config/rig.yaml");
  config.colours = core::loadColourClasses(kSource + "/config/colours.yaml");
  config.layout = core::loadLayout(kSource + "/config/simulated_layout.yaml", static_cast<int>(config.colours.size()), true);
  return config;
}

void runProcess(std::vector<std::string> args) {
  args.insert(args.begin(), "process");
  args.push_back("--no-progress");
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  ASSERT_EQ(run(parse(static_cast<int>(argv.size()), argv.data())), 0);
}

struct Message {
  std::string topic;
  ros::Time time;
  std::vector<std::uint8_t> bytes;
  bool operator==(const Message& o) const { return std::tie(topic, time, bytes) == std::tie(o.topic, o.time, o.bytes); }
};

// Every message of a bag in its order, serialized.
std::vector<Message> messagesOf(const std::string& path) {
  rosbag::Bag bag(path, rosbag::bagmode::Read);
  rosbag::View view(bag);
  std::vector<Message> out;
  for (const rosbag::MessageInstance& m : view) {
    const topic_tools::ShapeShifter::ConstPtr shape = m.instantiate<topic_tools::ShapeShifter>();
    Message msg{m.getTopic(), m.getTime(), std::vector<std::uint8_t>(shape->size())};
    ros::serialization::OStream stream(msg.bytes.data(), static_cast<std::uint32_t>(msg.bytes.size()));
    shape->write(stream);
    out.push_back(std::move(msg));
  }
  return out;
}

void expectSameBags(const std::string& expected_path, const std::string& path) {
  const std::vector<Message> expected = messagesOf(expected_path), got = messagesOf(path);
  ASSERT_EQ(got.size(), expected.size()) << path;
  for (std::size_t i = 0; i < got.size(); ++i) {
    EXPECT_TRUE(got[i] == expected[i]) << path << ": message " << i << " on " << got[i].topic << " differs";
  }
}

}  // namespace

TEST(ProcessThreads, BagOnSeveralThreadsWritesTheSameBagAsOne) {
  const std::string dir = freshDir("bag");
  const std::vector<cv::Mat> images = simulatedImages(40);
  {
    rosbag::Bag clip(dir + "/clip.bag", rosbag::bagmode::Write);
    for (std::size_t k = 0; k < images.size(); ++k) {
      std_msgs::Header header;
      header.stamp = ros::Time(1.0 + k / 30.0);
      header.seq = static_cast<std::uint32_t>(k);
      header.frame_id = "camera";
      sensor_msgs::ImagePtr msg = cv_bridge::CvImage(header, k == 7 ? "mono8" : "bgr8",
                                                     k == 7 ? cv::Mat(images[k].size(), CV_8U, cv::Scalar(0)) : images[k])
                                      .toImageMsg();
      clip.write("/camera/image_raw", header.stamp, *msg);  // frame 7: an encoding process skips
    }
  }
  runProcess({dir + "/clip.bag", "--out", dir + "/one.bag", "--threads", "1"});
  ASSERT_GT(messagesOf(dir + "/one.bag").size(), 39u * 4u);
  for (const char* threads : {"2", "3", "5"}) {
    const std::string out = dir + "/threads" + threads + ".bag";
    runProcess({dir + "/clip.bag", "--out", out, "--threads", threads});
    expectSameBags(dir + "/one.bag", out);
  }
  // --max-frames stops at the same frame.
  runProcess({dir + "/clip.bag", "--out", dir + "/one_max.bag", "--threads", "1", "--max-frames", "12"});
  runProcess({dir + "/clip.bag", "--out", dir + "/two_max.bag", "--threads", "2", "--max-frames", "12"});
  expectSameBags(dir + "/one_max.bag", dir + "/two_max.bag");
}

TEST(ProcessThreads, ImageFilesOnSeveralThreadsWriteTheSameBagAsOne) {
  const std::string dir = freshDir("images");
  const std::vector<cv::Mat> images = simulatedImages(30);
  fs::create_directories(dir + "/frames");
  for (std::size_t k = 0; k < images.size(); ++k) {
    char name[64];  // room for any std::size_t
    std::snprintf(name, sizeof name, "/frames/frame_%04zu.png", k);
    ASSERT_TRUE(cv::imwrite(dir + name, images[k]));
  }
  runProcess({dir + "/frames", "--fps", "30", "--out", dir + "/one.bag", "--threads", "1"});
  ASSERT_GT(messagesOf(dir + "/one.bag").size(), 30u * 4u);
  runProcess({dir + "/frames", "--fps", "30", "--out", dir + "/two.bag", "--threads", "2"});
  expectSameBags(dir + "/one.bag", dir + "/two.bag");
  runProcess({dir + "/frames", "--fps", "30", "--out", dir + "/three.bag", "--threads", "3"});
  expectSameBags(dir + "/one.bag", dir + "/three.bag");
}

// With threads of its own, process decodes a video without frame threading: the frames are the same.
TEST(ProcessThreads, VideoOnSeveralThreadsWritesTheSameBagAsOne) {
  const std::string dir = freshDir("video");
  const std::vector<cv::Mat> images = simulatedImages(30);
  const std::string clip = dir + "/clip.mp4";
  {
    // H.264, whose decoder threads decode frames ahead (frame threading).
    cv::VideoWriter writer(clip, cv::VideoWriter::fourcc('a', 'v', 'c', '1'), 30.0, images.front().size());
    ASSERT_TRUE(writer.isOpened()) << "no H.264 encoder";
    for (const cv::Mat& image : images) writer.write(image);
  }
  runProcess({clip, "--out", dir + "/one.bag", "--threads", "1"});
  ASSERT_GT(messagesOf(dir + "/one.bag").size(), 30u * 4u);
  runProcess({clip, "--out", dir + "/two.bag", "--threads", "2"});
  expectSameBags(dir + "/one.bag", dir + "/two.bag");
}

TEST(ProcessThreads, AnErrorWhileReadingStopsEveryThread) {
  // A bag whose image topic holds another type: the reader thread's error reaches run().
  const std::string dir = freshDir("error");
  {
    rosbag::Bag clip(dir + "/clip.bag", rosbag::bagmode::Write);
    std_msgs::Header header;
    header.stamp = ros::Time(1.0);
    clip.write("/camera/image_raw", header.stamp, header);
  }
  for (const char* threads : {"1", "2", "3"}) {
    std::vector<std::string> args = {"process",   dir + "/clip.bag", "--out",        dir + "/out.bag",
                                     "--threads", threads,           "--no-progress"};
    std::vector<char*> argv;
    for (std::string& a : args) argv.push_back(a.data());
    try {
      run(parse(static_cast<int>(argv.size()), argv.data()));
      ADD_FAILURE() << "no error with --threads " << threads;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("does not hold sensor_msgs/Image"), std::string::npos) << e.what();
    }
  }
}

TEST(ProcessThreads, AnErrorWhileWritingStopsEveryThread) {
  // The sink (the results bag's writer, on a thread of its own with 2 or more) fails at frame 5:
  // run() throws its error, the frames before were written in order, and reading stops soon after.
  const core::PipelineConfig config = simulatedRigConfig();
  const std::vector<cv::Mat> images = simulatedImages(2);
  constexpr std::uint32_t kFrames = 200, kFailing = 5;
  for (const int threads : {1, 2, 3}) {
    core::Pipeline pipeline(config);
    std::uint32_t read = 0;
    std::vector<std::uint32_t> written;
    const auto source = [&](core::RunnerFrame& f) {
      if (read == kFrames) return false;
      f.image = images[read % images.size()];
      f.stamp = 1.0 + read / 30.0;
      f.frame = read++;
      return true;
    };
    const auto sink = [&](const core::PipelineFrame& out, const core::RunnerFrame& f) {
      EXPECT_EQ(out.markers.frame, f.frame);
      if (f.frame == kFailing) throw std::runtime_error("cannot write frame 5");
      written.push_back(f.frame);
    };
    try {
      core::PipelineRunner(pipeline, threads).run(source, sink);
      ADD_FAILURE() << "no error with " << threads << " threads";
    } catch (const std::runtime_error& e) {
      EXPECT_STREQ(e.what(), "cannot write frame 5");
    }
    EXPECT_EQ(written, std::vector<std::uint32_t>({0, 1, 2, 3, 4})) << threads << " threads";
    EXPECT_LT(read, kFrames / 2) << threads << " threads: reading went on after the error";
  }
}

TEST(ProcessThreads, AFrameLetsItsImageGoOnceItsBlobsAreExtracted) {
  // The image's owner (a bag message, a decoder's buffer) is free for the next frames while the
  // frame waits to be tracked and written: the sink sees neither the image nor its owner.
  const core::PipelineConfig config = simulatedRigConfig();
  const std::vector<cv::Mat> images = simulatedImages(2);
  constexpr std::uint32_t kFrames = 40;
  for (const int threads : {2, 3}) {
    core::Pipeline pipeline(config);
    std::vector<std::weak_ptr<const void>> owners;
    std::uint32_t read = 0, written = 0;
    const auto source = [&](core::RunnerFrame& f) {
      if (read == kFrames) return false;
      auto owner = std::make_shared<const cv::Mat>(images[read % images.size()].clone());
      owners.push_back(owner);
      f.image = *owner;
      f.image_data = owner;
      f.source_data = std::make_shared<const std::uint32_t>(read);
      f.stamp = 1.0 + read / 30.0;
      f.frame = read++;
      return true;
    };
    const auto sink = [&](const core::PipelineFrame& out, const core::RunnerFrame& f) {
      EXPECT_EQ(out.markers.frame, f.frame);
      EXPECT_TRUE(f.image.empty()) << "frame " << f.frame;
      EXPECT_FALSE(f.image_data) << "frame " << f.frame;
      ASSERT_TRUE(f.source_data) << "frame " << f.frame;  // what the sink needs stays
      EXPECT_EQ(*static_cast<const std::uint32_t*>(f.source_data.get()), f.frame);
      ++written;
    };
    core::PipelineRunner(pipeline, threads).run(source, sink);
    EXPECT_EQ(written, kFrames) << threads << " threads";
    for (std::size_t k = 0; k < owners.size(); ++k) EXPECT_TRUE(owners[k].expired()) << "frame " << k;
  }
}
