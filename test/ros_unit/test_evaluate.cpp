// The evaluate tool on two small bags written here: a truth clip and a result with known errors
// (2 mm tracked offset, 4 mm estimated offset, 1 mm head translation error, one lost marker).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <sstream>

// The tool's bag reading and command line, without its main().
#define MIRROR_MOCAP_EVALUATE_NO_MAIN
#include "../../src/tools/evaluate.cpp"

using namespace mirror_mocap;
namespace ev = core::evaluation;

namespace {

constexpr int kFrames = 30;
constexpr int kMarkers = 6;
constexpr double kRate = 25.0;

Eigen::Isometry3d truePose(int f) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(0.02 * f, Eigen::Vector3d(0.3, 1.0, 0.1).normalized()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(0.005 * f, 0.0, 0.55);
  return T;
}

Eigen::Vector3d headPosition(int i) { return Eigen::Vector3d(0.03 * (i % 3) - 0.03, 0.04 * (i / 3) - 0.02, -0.07); }

ros::Time stampOf(int f) { return ros::Time(1000.0 + f / kRate); }

MarkerArray markerArray(int f, const std::string& frame) {
  MarkerArray msg;
  msg.header.stamp = stampOf(f);
  msg.header.frame_id = frame;
  msg.frame = static_cast<std::uint32_t>(f);
  return msg;
}

Marker marker(int i, const Eigen::Vector3d& p, std::uint8_t status) {
  Marker m;
  m.id = static_cast<std::uint32_t>(i);
  m.name = "m" + std::to_string(i);
  m.position.x = p.x();
  m.position.y = p.y();
  m.position.z = p.z();
  m.status = status;
  return m;
}

geometry_msgs::TransformStamped transform(int f, const Eigen::Isometry3d& pose, const std::string& child) {
  geometry_msgs::TransformStamped t;
  t.header.stamp = stampOf(f);
  t.header.frame_id = "camera_optical_frame";
  t.child_frame_id = child;
  t.transform = conversions::toTransformMsg(pose);
  return t;
}

struct Bags {
  std::string dir, truth, result;
};

Bags writeBags(bool write_pose_topic = true) {
  Bags b;
  b.dir = ::testing::TempDir() + "/mirror_mocap_evaluate_test";
  std::filesystem::create_directories(b.dir);
  b.truth = b.dir + "/truth.bag";
  b.result = b.dir + "/result.bag";
  rosbag::Bag truth(b.truth, rosbag::bagmode::Write);
  rosbag::Bag result(b.result, rosbag::bagmode::Write);
  for (int f = 0; f < kFrames; ++f) {
    const Eigen::Isometry3d T = truePose(f);
    MarkerArray gt = markerArray(f, "camera_optical_frame");
    for (int i = 0; i < kMarkers; ++i) gt.markers.push_back(marker(i, T * headPosition(i), Marker::TRACKED));
    truth.write("/ground_truth/markers", stampOf(f), gt);
    tf2_msgs::TFMessage tf;
    tf.transforms.push_back(transform(f, T, "head_truth"));
    truth.write("/tf", stampOf(f), tf);

    // Result: markers 0..3 tracked 2 mm off in x, marker 4 estimated 4 mm off in y, marker 5 lost.
    MarkerArray res = markerArray(f, "head");
    for (int i = 0; i < 4; ++i) res.markers.push_back(marker(i, headPosition(i) + Eigen::Vector3d(0.002, 0, 0), Marker::TRACKED));
    res.markers.push_back(marker(4, headPosition(4) + Eigen::Vector3d(0, 0.004, 0), Marker::ESTIMATED));
    res.markers.push_back(marker(5, Eigen::Vector3d::Constant(std::nan("")), Marker::LOST));
    res.num_tracked = 4;
    res.num_estimated = 1;
    res.num_lost = 1;
    res.num_false_tracking = f % 2 ? 1 : 0;  // 1 of 6 markers every other frame
    res.num_conflicts = f == 7 ? 3 : 0;
    result.write("/markers", stampOf(f), res);
    Eigen::Isometry3d est = T;
    est.translation().z() += 0.001;
    geometry_msgs::PoseStamped pose;
    pose.header.stamp = stampOf(f);
    pose.header.frame_id = "camera_optical_frame";
    const Eigen::Quaterniond q(est.linear());
    pose.pose.orientation.w = q.w();
    pose.pose.orientation.x = q.x();
    pose.pose.orientation.y = q.y();
    pose.pose.orientation.z = q.z();
    pose.pose.position.x = est.translation().x();
    pose.pose.position.y = est.translation().y();
    pose.pose.position.z = est.translation().z();
    if (write_pose_topic) result.write("/head_pose", stampOf(f), pose);
    tf2_msgs::TFMessage rtf;
    rtf.transforms.push_back(transform(f, est, "head"));
    result.write("/tf", stampOf(f), rtf);
  }
  truth.close();
  result.close();
  return b;
}

void expectKnownFigures(const ev::Report& r) {
  EXPECT_EQ(r.truth_frames, static_cast<std::size_t>(kFrames));
  EXPECT_EQ(r.matched_frames, static_cast<std::size_t>(kFrames));
  EXPECT_EQ(r.markers, static_cast<std::size_t>(kMarkers));
  EXPECT_EQ(r.tracked_head.count, 4u * kFrames);
  EXPECT_NEAR(r.tracked_head.rms, 0.002, 1e-9);
  EXPECT_NEAR(r.tracked_head.max, 0.002, 1e-9);
  EXPECT_NEAR(r.estimated_head.rms, 0.004, 1e-9);
  EXPECT_EQ(r.head_pose_frames, static_cast<std::size_t>(kFrames));
  EXPECT_NEAR(r.translation.rms, 0.001, 1e-9);
  EXPECT_LT(r.rotation.max, 1e-6);
  // Camera frame: the 2 mm x offset rotated into the camera plus the 1 mm z shift of the pose;
  // both orthogonal only at frame 0, so just bound it: |2 - 1| <= e <= 2 + 1 mm.
  EXPECT_GE(r.tracked_camera.max, 0.001 - 1e-9);
  EXPECT_LE(r.tracked_camera.max, 0.003 + 1e-9);
  EXPECT_NEAR(r.output_fraction, 5.0 / 6.0, 1e-12);
  EXPECT_EQ(r.lost_samples, static_cast<std::size_t>(kFrames));
  EXPECT_NEAR(r.false_tracking_rate, 0.5 / 6.0, 1e-12);
  EXPECT_NEAR(r.conflict_rate, 3.0 / 6.0 / kFrames, 1e-12);
  EXPECT_EQ(r.identity_swaps, 0u);
}

std::string slurp(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

int runTool(std::vector<std::string> args, std::string* out_text = nullptr, std::string* err_text = nullptr) {
  args.insert(args.begin(), "evaluate");
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(&a[0]);
  std::ostringstream out, err;
  const int rc = evaluate_tool::run(static_cast<int>(argv.size()), argv.data(), out, err);
  if (out_text) *out_text = out.str();
  if (err_text) *err_text = err.str();
  return rc;
}

}  // namespace

TEST(EvaluateTool, ReadsBagsAndComputesKnownFigures) {
  const Bags b = writeBags();
  evaluate_tool::BagTopics topics;
  const auto truth = evaluate_tool::readTruthBag(b.truth, topics);
  const auto result = evaluate_tool::readResultBag(b.result, topics);
  ASSERT_EQ(truth.size(), static_cast<std::size_t>(kFrames));
  ASSERT_EQ(result.size(), static_cast<std::size_t>(kFrames));
  EXPECT_TRUE(result[3].markers_in_head_frame);
  EXPECT_TRUE(result[3].has_head_pose);
  EXPECT_NEAR((truth[5].camera_from_head.matrix() - truePose(5).matrix()).norm(), 0.0, 1e-9);
  expectKnownFigures(ev::evaluate(truth, result));
  std::filesystem::remove_all(b.dir);
}

TEST(EvaluateTool, FallsBackToTfForTheHeadPose) {
  const Bags b = writeBags(false);
  evaluate_tool::BagTopics topics;
  expectKnownFigures(ev::evaluate(evaluate_tool::readTruthBag(b.truth, topics), evaluate_tool::readResultBag(b.result, topics)));
  std::filesystem::remove_all(b.dir);
}

TEST(EvaluateTool, CommandLineWritesTableJsonAndPlots) {
  const Bags b = writeBags();
  const std::string json = b.dir + "/eval.json", plots = b.dir + "/plots", timings = b.dir + "/times.csv";
  std::ofstream(timings) << "stage,seconds\nextraction,0.3\ntriangulation,0.1\n";
  std::string out, err;
  ASSERT_EQ(
      runTool({"--truth", b.truth, "--result", b.result, "--json", json, "--plots", plots, "--timings", timings}, &out, &err), 0)
      << err;
  EXPECT_NE(out.find("75.00 %"), std::string::npos) << out;  // extraction share
  EXPECT_NE(out.find("2.000"), std::string::npos) << out;    // tracked RMS in mm
  EXPECT_NE(out.find("4.000"), std::string::npos) << out;    // estimated RMS in mm
  EXPECT_NE(out.find("translation RMS 1.000 mm"), std::string::npos) << out;
  const std::string js = slurp(json);
  EXPECT_NE(js.find("\"matched_frames\": 30"), std::string::npos) << js.substr(0, 400);
  EXPECT_NE(js.find("\"rms_m\": 0.002"), std::string::npos);
  EXPECT_NE(js.find("\"cpu_time\""), std::string::npos);
  for (const char* png : {"error_over_time.png", "tracking_errors.png", "head_pose_error.png", "cpu_time.png"})
    EXPECT_GT(std::filesystem::file_size(plots + "/" + png), 1000u) << png;
  std::filesystem::remove_all(b.dir);
}

TEST(EvaluateTool, BadInputExitsWithCodeTwo) {
  const Bags b = writeBags();
  std::string out, err;
  EXPECT_EQ(runTool({"--help"}, &out), 0);
  EXPECT_NE(out.find("--plots DIR"), std::string::npos);
  EXPECT_EQ(runTool({"--truth", b.truth}, nullptr, &err), 2);
  EXPECT_NE(err.find("--result"), std::string::npos) << err;
  EXPECT_EQ(runTool({"--truth", b.dir + "/missing.bag", "--result", b.result}, nullptr, &err), 2);
  EXPECT_NE(err.find("missing.bag"), std::string::npos) << err;
  // A result bag given as truth: no /ground_truth/markers topic.
  EXPECT_EQ(runTool({"--truth", b.result, "--result", b.result}, nullptr, &err), 2);
  EXPECT_NE(err.find("/ground_truth/markers"), std::string::npos) << err;
  // Wrong message type on the topic asked for.
  EXPECT_EQ(runTool({"--truth", b.truth, "--result", b.result, "--markers-topic", "/tf"}, nullptr, &err), 2);
  EXPECT_NE(err.find("tf2_msgs/TFMessage"), std::string::npos) << err;
  // Not a bag at all.
  const std::string junk = b.dir + "/junk.bag";
  std::ofstream(junk) << "not a bag";
  EXPECT_EQ(runTool({"--truth", junk, "--result", b.result}, nullptr, &err), 2);
  EXPECT_EQ(runTool({"--truth", b.truth, "--result", b.result, "--swap-frames", "x"}, nullptr, &err), 2);
  EXPECT_EQ(runTool({"--bogus"}, nullptr, &err), 2);
  EXPECT_EQ(runTool({"--truth", b.truth, "--result", b.result, "--timings", b.dir + "/none.csv"}, nullptr, &err), 2);
  EXPECT_NE(err.find("none.csv"), std::string::npos) << err;
  std::filesystem::remove_all(b.dir);
}

TEST(EvaluateTool, BlendshapesPerShapeAgainstTruth) {
  const Bags b = writeBags();
  const std::string layout = MIRROR_MOCAP_SOURCE_DIR "/config/simulated_layout.yaml";
  std::string out, err;
  // Bags without weights: 2, naming the topic.
  EXPECT_EQ(runTool({"--truth", b.truth, "--result", b.result, "--blendshapes", "--layout", layout}, nullptr, &err), 2);
  EXPECT_NE(err.find("/ground_truth/blendshapes"), std::string::npos) << err;
  const std::vector<std::string> names = sim::loadIctFace().expression_names;
  auto weightsWith = [&](std::map<std::string, float> set) {
    std::vector<float> w(names.size(), 0.0f);
    for (std::size_t k = 0; k < names.size(); ++k)
      if (set.count(names[k])) w[k] = set[names[k]];
    return w;
  };
  {
    rosbag::Bag truth(b.truth, rosbag::bagmode::Append);
    rosbag::Bag result(b.result, rosbag::bagmode::Append);
    for (int f = 0; f < kFrames; ++f) {
      Blendshapes t, r;
      t.header.stamp = r.header.stamp = stampOf(f);
      t.names = r.names = names;
      // jawOpen 0.1 off in every frame; eye look (no marked skin) 0.3 off, reported apart.
      t.weights = weightsWith({{"jawOpen", 0.5f}, {"eyeLookUp_L", 0.3f}});
      r.weights = weightsWith({{"jawOpen", 0.4f}});
      truth.write("/ground_truth/blendshapes", stampOf(f), t);
      result.write("/blendshapes", stampOf(f), r);
    }
  }
  ASSERT_EQ(runTool({"--truth", b.truth, "--result", b.result, "--blendshapes", "--layout", layout}, &out, &err), 0) << err;
  EXPECT_NE(out.find("blendshape weights: 30 frames, 53 shapes"), std::string::npos) << out;
  EXPECT_TRUE(std::regex_search(out, std::regex("\n  jawOpen +0\\.1000 +0\\.1000 +0\\.500  marked skin\n"))) << out;
  EXPECT_TRUE(std::regex_search(out, std::regex("\n  eyeLookUp_L +0\\.3000 +0\\.3000 +0\\.300  eye look"))) << out;
  EXPECT_NE(out.find("shapes that move marked skin"), std::string::npos) << out;
  EXPECT_NE(out.find("tracked"), std::string::npos) << out;  // the marker figures too
  // Above the bound: 3. Blendshape options without --blendshapes: 2.
  EXPECT_EQ(
      runTool({"--truth", b.truth, "--result", b.result, "--blendshapes", "--layout", layout, "--max-blendshape-rms", "0.001"},
              &out, &err),
      3);
  EXPECT_EQ(runTool({"--truth", b.truth, "--result", b.result, "--layout", layout}, nullptr, &err), 2);
  EXPECT_NE(err.find("--blendshapes"), std::string::npos) << err;
  std::filesystem::remove_all(b.dir);
}
