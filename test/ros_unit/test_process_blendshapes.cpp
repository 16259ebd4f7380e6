// process --blendshapes end to end: frames of the simulator's ICT face moved by known weights go
// through the whole pipeline (images -> blobs -> candidates -> head pose -> markers -> weights),
// and the Live Link Face CSV it writes is compared with the truth; the face mesh exports (--gltf,
// --face, --obj-sequence) and their bad inputs.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <utility>
#include <vector>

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

namespace {

// 20 frames of the ICT face moved by visemes, rendered once (with their layout) for the face
// mesh exports' tests.
const std::string& ictFrames() {
  static const std::string dir = [] {
    const core::RigConfig rig = core::loadRig(MIRROR_MOCAP_SOURCE_DIR "/config/rig.yaml");
    sim::SimOptions options;
    options.face = "ict";
    options.blendshape_curves = "visemes";
    const sim::Simulator simulator(rig, options);
    const std::string d = ::testing::TempDir() + "/mirror_mocap_process_face_mesh";
    fs::remove_all(d);
    fs::create_directories(d + "/frames");
    for (int f = 0; f < 20; ++f) {
      cv::Mat bgr;
      simulator.render(simulator.truth(static_cast<std::uint32_t>(f)), bgr);
      char name[32];
      std::snprintf(name, sizeof name, "/frames/f%04d.png", f);
      cv::imwrite(d + name, bgr);
    }
    core::saveLayout(simulator.layout(), d + "/frames.layout.yaml");
    return d;
  }();
  return dir;
}

std::string readFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

}  // namespace

TEST(ProcessFaceMesh, GltfOfTheArkitFaceAndOfAnRbfMeshWithAnObjSequence) {
  const std::string& dir = ictFrames();
  const std::string fps = "--fps=30";
  ASSERT_EQ(
      0, run(parseArguments({dir + "/frames", fps, "--out", dir + "/arkit.bag", "--gltf", dir + "/arkit.glb", "--no-progress"})));
  const std::string arkit = readFile(dir + "/arkit.glb");
  ASSERT_GT(arkit.size(), 1000000u);  // 53 morph targets of 9409 vertices
  EXPECT_EQ(arkit.substr(0, 4), "glTF");
  EXPECT_NE(arkit.find("jawOpen"), std::string::npos);
  EXPECT_NE(arkit.find("\"weights\""), std::string::npos);

  // The ICT neutral as the subject's scan (head frame, metres): an RBF-driven mesh.
  const sim::IctFace ict = sim::loadIctFace();
  core::MeshVertices neutral(ict.face.mesh.vertices.size(), 3);
  for (size_t v = 0; v < ict.face.mesh.vertices.size(); ++v) neutral.row(v) = ict.face.mesh.vertices[v].cast<float>().transpose();
  core::writeObj(neutral, ict.face.mesh.triangles, dir + "/scan.obj");
  fs::remove_all(dir + "/objs");
  ASSERT_EQ(0, run(parseArguments({dir + "/frames", fps, "--out", dir + "/rbf.bag", "--face", dir + "/scan.obj", "--gltf",
                                   dir + "/rbf.glb", "--obj-sequence", dir + "/objs", "--no-progress"})));
  const std::string rbf = readFile(dir + "/rbf.glb");
  EXPECT_EQ(rbf.substr(0, 4), "glTF");
  EXPECT_NE(rbf.find("component0"), std::string::npos);
  std::size_t objs = 0;
  for (const auto& e : fs::directory_iterator(dir + "/objs")) objs += e.path().extension() == ".obj";
  EXPECT_EQ(objs, 20u);
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    EXPECT_EQ(name.find(".tmp-"), std::string::npos) << "temporary output left: " << name;
    EXPECT_EQ(name.find(".partial"), std::string::npos) << "temporary output left: " << name;
  }
  // The folder exists now: a second run is refused before anything is written and leaves it as it is.
  fs::remove(dir + "/again.bag");
  EXPECT_THROW(run(parseArguments({dir + "/frames", fps, "--out", dir + "/again.bag", "--face", dir + "/scan.obj",
                                   "--obj-sequence", dir + "/objs", "--no-progress"})),
               core::OutputClash);
  EXPECT_FALSE(fs::exists(dir + "/again.bag"));
  EXPECT_TRUE(fs::exists(dir + "/objs/frame_000000.obj"));
}

TEST(ProcessFaceMesh, BadMeshesAndCorrespondencesStopBeforeAnythingIsWritten) {
  const std::string& dir = ictFrames();
  const sim::IctFace ict = sim::loadIctFace();
  core::MeshVertices in_cm(ict.face.mesh.vertices.size(), 3);
  for (size_t v = 0; v < ict.face.mesh.vertices.size(); ++v)
    in_cm.row(v) = 100.0f * ict.face.mesh.vertices[v].cast<float>().transpose();
  core::writeObj(in_cm, ict.face.mesh.triangles, dir + "/scan_cm.obj");
  {
    std::ofstream pairs(dir + "/few.yaml");
    pairs << "pairs:\n  - {source_vertex: 1, target_vertex: 1}\n  - {source_vertex: 2, target_vertex: 2}\n";
  }
  core::MeshVertices neutral(ict.face.mesh.vertices.size(), 3);
  for (size_t v = 0; v < ict.face.mesh.vertices.size(); ++v) neutral.row(v) = ict.face.mesh.vertices[v].cast<float>().transpose();
  core::writeObj(neutral, ict.face.mesh.triangles, dir + "/target.obj");
  const std::vector<std::pair<std::vector<std::string>, std::string>> cases = {
      {{"--face", dir + "/scan_cm.obj"}, "centimetres"},
      {{"--target", dir + "/target.obj", "--target-landmarks", dir + "/few.yaml"}, "2 correspondences"},
      {{"--face", dir + "/missing.obj"}, "missing.obj"},
  };
  for (const auto& [extra, expected] : cases) {
    fs::remove(dir + "/bad.bag");
    std::vector<std::string> args = {dir + "/frames",  "--fps=30",       "--out",           dir + "/bad.bag", "--gltf",
                                     dir + "/bad.glb", "--obj-sequence", dir + "/bad_objs", "--no-progress"};
    args.insert(args.end(), extra.begin(), extra.end());
    try {
      run(parseArguments(args));
      ADD_FAILURE() << "no error for " << expected;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
    }
    EXPECT_FALSE(fs::exists(dir + "/bad.bag")) << expected;
    EXPECT_FALSE(fs::exists(dir + "/bad.glb")) << expected;
    EXPECT_FALSE(fs::exists(dir + "/bad_objs")) << expected;
    for (const auto& e : fs::directory_iterator(dir)) {
      EXPECT_EQ(e.path().filename().string().find("bad_objs."), std::string::npos) << expected << ": " << e.path();
    }
  }
}
