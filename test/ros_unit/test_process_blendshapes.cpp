// process --blendshapes end to end: frames of the simulator's ICT face moved by known weights go
// through the whole pipeline (images -> blobs -> candidates -> head pose -> markers -> weights),
// and the Live Link Face CSV it writes is compared with the truth.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <utility>

// The tool's run() and command line, without its main().
#define MIRROR_MOCAP_PROCESS_NO_MAIN
#include "../../src/tools/process.cpp"

#include "mirror_mocap/core/blendshape_export.h"
#include "mirror_mocap/sim/simulator.h"

using namespace mirror_mocap;
namespace fs = std::filesystem;

namespace {

Options parseArguments(std::vector<std::string> args) {
  args.insert(args.begin(), "process");
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  return parse(static_cast<int>(argv.size()), argv.data());
}

}  // namespace

TEST(ProcessBlendshapes, LiveLinkFaceCsvOfTheIctFaceAgainstTruth) {
  const core::RigConfig rig = core::loadRig(MIRROR_MOCAP_SOURCE_DIR "/config/rig.yaml");
  sim::SimOptions options;
  options.face = "ict";
  options.blendshape_curves = "visemes";
  const sim::Simulator simulator(rig, options);
  const std::string dir = ::testing::TempDir() + "/mirror_mocap_process_blendshapes";
  fs::remove_all(dir);
  fs::create_directories(dir + "/frames");
  constexpr int kFrames = 90;  // the a-i-u-e-o cycle
  std::vector<std::vector<double>> truth;
  for (int f = 0; f < kFrames; ++f) {
    const sim::FrameTruth t = simulator.truth(static_cast<std::uint32_t>(f));
    truth.push_back(t.blendshape_weights);
    cv::Mat bgr;
    simulator.render(t, bgr);
    char name[32];
    std::snprintf(name, sizeof name, "/frames/f%04d.png", f);
    ASSERT_TRUE(cv::imwrite(dir + name, bgr));
  }
  core::saveLayout(simulator.layout(), dir + "/frames.layout.yaml");
  const std::string csv = dir + "/weights.csv", json = dir + "/weights.json";
  ASSERT_EQ(0, run(parseArguments({dir + "/frames", "--fps", std::to_string(rig.fps), "--out", dir + "/result.bag",
                                   "--blendshapes", csv, "--blendshapes-json", json, "--no-progress"})));

  const std::vector<core::LiveLinkFrame> rows = core::readLiveLinkFaceCsv(csv, rig.fps);
  ASSERT_EQ(rows.size(), static_cast<size_t>(kFrames));
  EXPECT_NEAR(rows[30].time, 30.0 / rig.fps, 1e-3);
  const core::ArkitMapping mapping(simulator.blendshapeNames());
  double sum2 = 0.0;
  int n = 0;
  for (int f = 0; f < kFrames; ++f) {
    const auto expected = mapping.toArkit(truth[f]);
    for (int a = 0; a < core::kNumArkitShapes; ++a) {
      const std::string name = core::kArkitNames[a];
      if (name.rfind("EyeLook", 0) == 0 || name == "TongueOut") continue;
      sum2 += (rows[f].weights[a] - expected[a]) * (rows[f].weights[a] - expected[a]);
      ++n;
    }
    // Head angles from the head pose: the simulated head turns by up to 25 degrees about each axis.
    EXPECT_LT(rows[f].head_yaw_pitch_roll.norm(), 1.0);
  }
  const double rms = std::sqrt(sum2 / n);
  std::printf("[ figures  ] visemes through the pipeline: ARKit weight RMS %.4f (eye look and tongue left out)\n", rms);
  EXPECT_LT(rms, 0.05);
  // The jaw of "a" is seen open.
  EXPECT_NEAR(rows[15].weights[17], mapping.toArkit(truth[15])[17], 0.05);
  // The bag has one /blendshapes message a frame, and the JSON one frame a row.
  rosbag::Bag bag(dir + "/result.bag", rosbag::bagmode::Read);
  rosbag::View view(bag, rosbag::TopicQuery(std::vector<std::string>{"/blendshapes"}));
  EXPECT_EQ(view.size(), static_cast<std::uint32_t>(kFrames));
  std::ifstream in(json);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::size_t count = 0;
  for (std::size_t p = text.find("\"timecode\""); p != std::string::npos; p = text.find("\"timecode\"", p + 1)) ++count;
  EXPECT_EQ(count, static_cast<std::size_t>(kFrames));
}
