// The simulator's ICT face (SimOptions::face "ict"): weight curves, truth, layout, identity, and
// the Live Link Face CSV in and out (core/blendshape_export.h).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <unistd.h>
#include <vector>

#include "mirror_mocap/core/blendshape_export.h"
#include "mirror_mocap/core/blendshape_solver.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/sim/ict_face.h"
#include "mirror_mocap/sim/simulator.h"
#include "blendshape_test_options.h"

using namespace mirror_mocap;

namespace {

core::RigConfig defaultRig() { return core::loadRig(MIRROR_MOCAP_SOURCE_DIR "/config/rig.yaml"); }

sim::SimOptions ictOptions(const std::string& curves) {
  sim::SimOptions o;
  o.face = "ict";
  o.blendshape_curves = curves;
  o.noise_sigma = 0.0;
  return o;
}

std::string tempPath(const std::string& name) {
  return ::testing::TempDir() + "mirror_mocap_test_" + std::to_string(::getpid()) + "_" + name;
}

// Head-frame marker positions of a truth.
std::vector<Eigen::Vector3d> headFrame(const sim::FrameTruth& t) {
  std::vector<Eigen::Vector3d> out;
  for (const auto& p : t.positions) out.push_back(t.head_pose.inverse() * p);
  return out;
}

}  // namespace

TEST(IctSimulation, DefaultFaceHasNoBlendshapes) {
  sim::SimOptions o;
  o.noise_sigma = 0.0;
  const sim::Simulator s(defaultRig(), o);
  EXPECT_TRUE(s.blendshapeNames().empty());
  EXPECT_TRUE(s.truth(3).blendshape_weights.empty());
}

TEST(IctSimulation, RandomCurvesAreSmoothBoundedAndSparse) {
  const sim::Simulator s(defaultRig(), ictOptions("random"));
  ASSERT_EQ(s.blendshapeNames().size(), 53u);
  EXPECT_EQ(s.layout().markers.size(), 307u);
  EXPECT_EQ(s.layout().headMarkerIndices().size(), 7u);
  std::vector<double> previous;
  int max_active = 0;
  double max_step = 0.0, peak = 0.0;
  for (std::uint32_t f = 0; f < 300; ++f) {
    const sim::FrameTruth t = s.truth(f);
    ASSERT_EQ(t.blendshape_weights.size(), 53u);
    int active = 0;
    for (size_t k = 0; k < 53; ++k) {
      const double w = t.blendshape_weights[k];
      EXPECT_GE(w, 0.0);
      EXPECT_LE(w, 1.0);
      active += w > 0.02 ? 1 : 0;
      peak = std::max(peak, w);
      if (!previous.empty()) max_step = std::max(max_step, std::abs(w - previous[k]));
    }
    if (f == 0) {
      EXPECT_EQ(active, 0);  // the clip starts at the neutral face
    }
    max_active = std::max(max_active, active);
    previous = t.blendshape_weights;
  }
  EXPECT_GT(peak, 0.5);
  EXPECT_LE(max_active, 10);
  EXPECT_LT(max_step, 0.15);  // smooth at the camera rate
  // Seeded: the same seed gives the same curves, another seed others.
  sim::SimOptions other = ictOptions("random");
  other.seed = 2;
  const sim::Simulator s2(defaultRig(), other);
  EXPECT_EQ(sim::Simulator(defaultRig(), ictOptions("random")).truth(100).blendshape_weights, s.truth(100).blendshape_weights);
  EXPECT_NE(s2.truth(100).blendshape_weights, s.truth(100).blendshape_weights);
}

TEST(IctSimulation, MarkersMoveByTheModelsOffsets) {
  const sim::Simulator s(defaultRig(), ictOptions("random"));
  const sim::IctFace ict = sim::loadIctFace(MIRROR_MOCAP_SOURCE_DIR "/data");
  core::BlendshapeSolver solver(ict.basis(), s.layout(), test::unregularisedSolverOptions());
  EXPECT_NEAR(solver.registrationScale(), 1.0, 1e-6);
  for (std::uint32_t f : {40u, 170u, 260u}) {
    const sim::FrameTruth t = s.truth(f);
    const std::vector<Eigen::Vector3d> head = headFrame(t);
    std::vector<Eigen::Vector3d> d(head.size());
    for (size_t i = 0; i < head.size(); ++i) d[i] = head[i] - s.layout().markers[i].neutral_position;
    // The model's prediction is the simulated marker to the micrometre.
    const std::vector<Eigen::Vector3d> predicted = solver.predictMarkers(t.blendshape_weights);
    for (size_t i = 0; i < head.size(); ++i) EXPECT_LT((predicted[i] - head[i]).norm(), 1e-6) << "marker " << i;
    solver.reset();
    const core::BlendshapeFit& fit = solver.solveDisplacements(d);
    for (int k = 0; k < 53; ++k) {
      if (solver.observable(k)) {
        EXPECT_NEAR(fit.weights[k], t.blendshape_weights[k], 1e-3) << solver.names()[k] << " frame " << f;
      }
    }
  }
}

TEST(IctSimulation, VisemesFollowTheKeyframes) {
  const sim::Simulator s(defaultRig(), ictOptions("visemes"));
  const auto& names = s.blendshapeNames();
  auto weight = [&](double t, const std::string& name) {
    const std::uint32_t f = static_cast<std::uint32_t>(std::lround(t * s.rig().fps));
    const sim::FrameTruth truth = s.truth(f);
    for (size_t k = 0; k < names.size(); ++k) {
      if (names[k] == name) return truth.blendshape_weights[k];
    }
    return -1.0;
  };
  const double fps = s.rig().fps;
  const double a = std::round(0.5 * fps) / fps, u = std::round(1.5 * fps) / fps;
  EXPECT_NEAR(weight(a, "jawOpen"), 0.55, 0.02);      // "a": the jaw open
  EXPECT_NEAR(weight(u, "mouthPucker"), 0.75, 0.02);  // "u": the lips pushed forward
  EXPECT_NEAR(weight(0.0, "jawOpen"), 0.0, 1e-12);
  EXPECT_NEAR(weight(3.0, "jawOpen"), 0.0, 0.02);  // the cycle ends at the neutral face
}

TEST(IctSimulation, AnotherIdentityIsAnotherFace) {
  sim::SimOptions o = ictOptions("random");
  o.identity_seed = 5;
  const sim::Simulator other(defaultRig(), o);
  const sim::Simulator generic(defaultRig(), ictOptions("random"));
  double largest = 0.0;
  for (size_t v = 0; v < generic.neutralMeshVertices().size(); ++v) {
    largest = std::max(largest, (other.neutralMeshVertices()[v] - generic.neutralMeshVertices()[v]).norm());
  }
  EXPECT_GT(largest, 0.003);
  EXPECT_LT(largest, 0.05);
}

TEST(IctSimulation, RejectsWhatDoesNotApply) {
  sim::SimOptions o = ictOptions("random");
  o.motion_file = "anything.csv";
  EXPECT_THROW(sim::Simulator(defaultRig(), o), std::invalid_argument);
  sim::SimOptions bad = ictOptions("random");
  bad.face = "muppet";
  EXPECT_THROW(sim::Simulator(defaultRig(), bad), std::invalid_argument);
}

TEST(LiveLinkFaceCsv, ColumnOrderAndTimecode) {
  EXPECT_STREQ(core::kArkitNames.front(), "EyeBlinkLeft");
  EXPECT_STREQ(core::kArkitNames[7], "EyeBlinkRight");
  EXPECT_STREQ(core::kArkitNames[17], "JawOpen");
  EXPECT_STREQ(core::kArkitNames.back(), "TongueOut");
  EXPECT_EQ(core::liveLinkTimecode(0.0, 30.0), "00:00:00:00.000");
  EXPECT_EQ(core::liveLinkTimecode(3661.5, 30.0), "01:01:01:15.000");
  EXPECT_EQ(core::arkitNameOf("mouthSmile_L"), "MouthSmileLeft");
  EXPECT_EQ(core::arkitNameOf("jawOpen"), "JawOpen");

  const std::string path = tempPath("llf.csv");
  std::vector<core::LiveLinkFrame> frames(3);
  for (int f = 0; f < 3; ++f) {
    frames[f].time = f / 30.0;
    frames[f].weights[17] = 0.1 * f;  // JawOpen
    frames[f].weights[23] = 0.5;      // MouthSmileLeft
    frames[f].head_yaw_pitch_roll = Eigen::Vector3d(0.1, -0.2, 0.05 * f);
  }
  core::writeLiveLinkFaceCsv(path, frames, 30.0);
  std::ifstream in(path);
  std::string header;
  std::getline(in, header);
  EXPECT_EQ(header.rfind("Timecode,BlendShapeCount,EyeBlinkLeft,EyeLookDownLeft,EyeLookInLeft,", 0), 0u) << header;
  EXPECT_NE(
      header.find(
          ",TongueOut,HeadYaw,HeadPitch,HeadRoll,LeftEyeYaw,LeftEyePitch,LeftEyeRoll,RightEyeYaw,RightEyePitch,RightEyeRoll"),
      std::string::npos);
  std::string row;
  std::getline(in, row);
  EXPECT_EQ(std::count(row.begin(), row.end(), ','), 2 + 52 + 9 - 1);
  EXPECT_EQ(row.rfind("00:00:00:00.000,61,", 0), 0u) << row;
  const std::vector<core::LiveLinkFrame> back = core::readLiveLinkFaceCsv(path, 30.0);
  ASSERT_EQ(back.size(), 3u);
  EXPECT_NEAR(back[2].time, 2.0 / 30.0, 1e-9);
  EXPECT_NEAR(back[2].weights[17], 0.2, 1e-6);
  EXPECT_NEAR(back[1].weights[23], 0.5, 1e-6);
  EXPECT_NEAR(back[2].head_yaw_pitch_roll.z(), 0.1, 1e-6);
  std::remove(path.c_str());
}

TEST(LiveLinkFaceCsv, DrivesTheSimulatedFace) {
  // A CSV as process --blendshapes writes it moves the ICT face by its weights.
  const core::RigConfig rig = defaultRig();
  const std::string path = tempPath("drive.csv");
  std::vector<core::LiveLinkFrame> frames(31);
  for (int f = 0; f <= 30; ++f) {
    frames[f].time = f / rig.fps;
    frames[f].weights[17] = f / 30.0;  // JawOpen ramps 0..1 over a second
    frames[f].weights[43] = 0.4;       // BrowInnerUp: both of the ICT's sides
  }
  core::writeLiveLinkFaceCsv(path, frames, rig.fps);
  const sim::Simulator s(rig, ictOptions(path));
  EXPECT_EQ(s.motionFrames(), 31u);
  const auto& names = s.blendshapeNames();
  const sim::FrameTruth t = s.truth(15);
  for (size_t k = 0; k < names.size(); ++k) {
    if (names[k] == "jawOpen") {
      EXPECT_NEAR(t.blendshape_weights[k], 0.5, 1e-5);
    } else if (names[k] == "browInnerUp_L" || names[k] == "browInnerUp_R") {
      EXPECT_NEAR(t.blendshape_weights[k], 0.4, 1e-5);
    } else if (names[k] == "mouthSmile_L") {
      EXPECT_EQ(t.blendshape_weights[k], 0.0);
    }
  }
  // And the ICT weights map back to ARKit's: BrowInnerUp is the mean of the two sides.
  const core::ArkitMapping mapping(names);
  const auto arkit = mapping.toArkit(t.blendshape_weights);
  EXPECT_NEAR(arkit[17], 0.5, 1e-5);
  EXPECT_NEAR(arkit[43], 0.4, 1e-5);
  const std::vector<std::string> missing = mapping.missing();
  ASSERT_EQ(missing.size(), 1u);
  EXPECT_EQ(missing[0], "TongueOut");
  std::remove(path.c_str());
}
