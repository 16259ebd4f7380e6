// Rigs, faces and motion the built-in clip does not have: randomly drawn rigs (sim/random_rig.h),
// another person's MediaPipe face, and the head speed, shutter and expression scale options.
#include <gtest/gtest.h>

#include <opencv2/core.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>
#include <unistd.h>
#include <vector>

#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/sim/random_rig.h"
#include "mirror_mocap/sim/simulator.h"

using namespace mirror_mocap;

namespace {

core::RigConfig defaultRig() { return core::loadRig(MIRROR_MOCAP_SOURCE_DIR "/config/rig.yaml"); }

std::string tempPath(const std::string& name) {
  return ::testing::TempDir() + "mirror_mocap_test_" + std::to_string(::getpid()) + "_" + name;
}

std::string fileText(const std::string& path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

sim::SimOptions quietOptions() {
  sim::SimOptions o;
  o.noise_sigma = 0.0;
  return o;
}

// The simulator on a drawn rig, its head where the draw put it.
sim::Simulator onRig(const sim::RandomRig& drawn, sim::SimOptions o) {
  o.head_distance_m = drawn.head_distance_m;
  return sim::Simulator(drawn.rig, o);
}

// Head-frame marker positions of a truth.
std::vector<Eigen::Vector3d> headFrame(const sim::FrameTruth& t) {
  std::vector<Eigen::Vector3d> out;
  for (const auto& p : t.positions) out.push_back(t.head_pose.inverse() * p);
  return out;
}

// Pixels brighter than `level` in any channel.
int pixelsAbove(const cv::Mat& bgr, int level) {
  int n = 0;
  for (int y = 0; y < bgr.rows; ++y) {
    const cv::Vec3b* row = bgr.ptr<cv::Vec3b>(y);
    for (int x = 0; x < bgr.cols; ++x) n += (row[x][0] > level || row[x][1] > level || row[x][2] > level) ? 1 : 0;
  }
  return n;
}

}  // namespace

TEST(RandomRig, DrawsAreWithinTheirRangesAndValid) {
  const sim::SimOptions o = quietOptions();
  int hd = 0;
  for (std::uint32_t seed = 0; seed < 8; ++seed) {
    const sim::RandomRig r = sim::drawRandomRig(seed, o);
    SCOPED_TRACE("seed " + std::to_string(seed) + ": " + sim::describeRandomRig(r));
    EXPECT_NO_THROW(core::validateRig(r.rig, "drawn"));
    const core::CameraModel& c = r.rig.camera;
    EXPECT_TRUE((c.width() == 720 && c.height() == 480) || (c.width() == 1280 && c.height() == 720));
    hd += c.width() == 1280 ? 1 : 0;
    EXPECT_GE(c.fx(), 500.0);
    EXPECT_LE(c.fx(), 800.0);
    EXPECT_GE(r.head_distance_m, 0.50);
    EXPECT_LE(r.head_distance_m, 0.65);
    const Eigen::Vector3d head(0.0, -0.01, r.head_distance_m);
    for (const core::MirrorPlane* m : {&r.rig.left_mirror, &r.rig.right_mirror}) {
      const double side = m == &r.rig.left_mirror ? -1.0 : 1.0;
      EXPECT_GE(side * m->centre().x(), 0.14);
      EXPECT_LE(side * m->centre().x(), 0.20);
      EXPECT_GE(m->centre().z(), 0.30);
      EXPECT_LE(m->centre().z(), 0.40);
      EXPECT_GE(m->width(), 0.18);
      EXPECT_LE(m->width(), 0.26);
      // Turned towards the face: it faces across to the face's side, the camera and the head centre.
      EXPECT_LT(side * m->normal().x(), -0.9);
      EXPECT_GT(m->signedDistance(Eigen::Vector3d::Zero()), 0.0);
      EXPECT_GT(m->signedDistance(head), 0.0);
    }
    // The face box holds the neutral head centre with room for its motion.
    EXPECT_TRUE(r.rig.face_box.contains(head));
    EXPECT_GT(r.rig.face_box.max.z() - r.rig.face_box.min.z(), 0.15);
  }
  EXPECT_GT(hd, 0);
  EXPECT_LT(hd, 8);
}

TEST(RandomRig, IsDeterministicPerSeed) {
  const sim::SimOptions o = quietOptions();
  const std::string a = tempPath("rig_a.yaml"), b = tempPath("rig_b.yaml"), c = tempPath("rig_c.yaml");
  core::saveRig(sim::drawRandomRig(5, o).rig, a);
  core::saveRig(sim::drawRandomRig(5, o).rig, b);
  core::saveRig(sim::drawRandomRig(6, o).rig, c);
  EXPECT_EQ(fileText(a), fileText(b));
  EXPECT_NE(fileText(a), fileText(c));
  for (const auto& p : {a, b, c}) std::remove(p.c_str());
}

TEST(RandomRig, WrittenFileReadsBack) {
  const sim::RandomRig r = sim::drawRandomRig(11, quietOptions());
  const std::string path = tempPath("random.rig.yaml");
  core::saveRig(r.rig, path);
  const core::RigConfig back = core::loadRig(path);
  std::remove(path.c_str());
  EXPECT_EQ(back.camera.width(), r.rig.camera.width());
  EXPECT_EQ(back.camera.height(), r.rig.camera.height());
  for (int k = 0; k < 9; ++k) EXPECT_NEAR(back.camera.K()[k], r.rig.camera.K()[k], 1e-9);
  for (int k = 0; k < 5; ++k) EXPECT_NEAR(back.camera.D()[k], r.rig.camera.D()[k], 1e-12);
  for (const auto& [m, n] :
       {std::make_pair(&back.left_mirror, &r.rig.left_mirror), std::make_pair(&back.right_mirror, &r.rig.right_mirror)}) {
    EXPECT_LT((m->normal() - n->normal()).norm(), 1e-12);
    EXPECT_NEAR(m->distance(), n->distance(), 1e-12);
    EXPECT_LT((m->centre() - n->centre()).norm(), 1e-12);
    EXPECT_NEAR(m->width(), n->width(), 1e-12);
  }
  for (int v = 0; v < core::kNumViews; ++v) {
    EXPECT_NEAR(back.view_regions[v].x_min, r.rig.view_regions[v].x_min, 1e-9);
    EXPECT_NEAR(back.view_regions[v].x_max, r.rig.view_regions[v].x_max, 1e-9);
  }
  EXPECT_LT((back.face_box.min - r.rig.face_box.min).norm(), 1e-12);
  EXPECT_LT((back.face_box.max - r.rig.face_box.max).norm(), 1e-12);
}

// On the simulated clip itself: both mirrors show a good part of the face (occlusion by the face
// included), and every marker the simulator sees lies in its own view's region and in the face box,
// over the head motion.
TEST(RandomRig, MirrorsShowTheFaceAndViewsKeepApart) {
  for (std::uint32_t seed : {2u, 3u, 4u}) {
    const sim::RandomRig r = sim::drawRandomRig(seed, quietOptions());
    SCOPED_TRACE("seed " + std::to_string(seed) + ": " + sim::describeRandomRig(r));
    const sim::Simulator simulator = onRig(r, quietOptions());
    int outside_region = 0, outside_box = 0, samples = 0;
    std::array<long, 2> mirror_visible{{0, 0}};
    long facial = 0;
    for (std::uint32_t f = 0; f < 300; f += 15) {
      const sim::FrameTruth t = simulator.truth(f);
      for (size_t i = 0; i < t.positions.size(); ++i) {
        if (!r.rig.face_box.contains(t.positions[i])) ++outside_box;
        const bool facial_marker = !simulator.layout().markers[i].head_marker;
        facial += facial_marker ? 1 : 0;
        for (int v = 0; v < core::kNumViews; ++v) {
          if (!t.visible[i][v]) continue;
          ++samples;
          if (v > 0 && facial_marker) ++mirror_visible[v - 1];
          const Eigen::Vector2d& px = t.pixels[i][v];
          core::View in = core::View::Frontal;
          if (!r.rig.viewOf(px.x(), px.y(), &in) || static_cast<int>(in) != v) ++outside_region;
        }
      }
    }
    EXPECT_GT(samples, 0);
    EXPECT_EQ(outside_region, 0);
    EXPECT_EQ(outside_box, 0);
    for (int m = 0; m < 2; ++m) {
      EXPECT_GT(static_cast<double>(mirror_visible[m]) / facial, 0.2) << "mirror " << m;
      EXPECT_GE(r.mirror_coverage[m], sim::kMinMirrorCoverage);
    }
  }
}

TEST(RandomRig, HeadMotionTooLargeForAnyRigIsAnError) {
  sim::SimOptions o = quietOptions();
  o.head_rotation_deg = 60.0;
  o.head_translation_m = 0.1;
  EXPECT_THROW(sim::drawRandomRig(1, o), std::runtime_error);
}

TEST(SimIdentity, MediaPipeFaceTakesAnotherShape) {
  sim::SimOptions o = quietOptions();
  const sim::Simulator generic(defaultRig(), o);
  o.identity_seed = 3;
  const sim::Simulator other(defaultRig(), o);
  const sim::Simulator same(defaultRig(), o);
  o.identity_seed = 4;
  const sim::Simulator third(defaultRig(), o);
  const auto& V0 = generic.neutralMeshVertices();
  const auto& V1 = other.neutralMeshVertices();
  const auto& V2 = third.neutralMeshVertices();
  ASSERT_EQ(V0.size(), V1.size());
  double moved = 0.0, apart = 0.0;
  for (size_t v = 0; v < V0.size(); ++v) {
    moved += (V1[v] - V0[v]).norm() / V0.size();
    apart += (V2[v] - V1[v]).norm() / V0.size();
  }
  // An identity moves the face by millimetres, not by a head's size.
  EXPECT_GT(moved, 0.001);
  EXPECT_LT(moved, 0.03);
  EXPECT_GT(apart, 0.001);
  EXPECT_EQ(other.neutralMeshVertices(), same.neutralMeshVertices());
  // The same markers (head markers included) go on the new face.
  ASSERT_EQ(other.layout().markers.size(), generic.layout().markers.size());
  for (size_t i = 0; i < generic.layout().markers.size(); ++i) {
    EXPECT_EQ(other.layout().markers[i].head_marker, generic.layout().markers[i].head_marker);
  }
  // And it moves with the recorded motion as the generic face does.
  o.motion_file = MIRROR_MOCAP_SOURCE_DIR "/test/data/animface_bournemouth/JawMoCap.csv";
  const sim::Simulator moving(defaultRig(), o);
  EXPECT_GT(moving.truth(60).numVisibleFrontalAndMirror(), 0);
}

TEST(SimHeadSpeed, TwiceTheSpeedHalvesThePeriod) {
  sim::SimOptions o = quietOptions();
  o.expression = "neutral";
  const sim::Simulator normal(defaultRig(), o);
  o.head_speed = 2.0;
  const sim::Simulator fast(defaultRig(), o);
  double largest_turn = 0.0;
  for (std::uint32_t f : {0u, 7u, 30u, 111u, 150u}) {
    const Eigen::Isometry3d a = normal.truth(2 * f).head_pose, b = fast.truth(f).head_pose;
    EXPECT_LT((a.matrix() - b.matrix()).norm(), 1e-9) << "frame " << f;
    largest_turn = std::max(largest_turn, Eigen::AngleAxisd(normal.truth(f).head_pose.linear()).angle());
  }
  EXPECT_GT(largest_turn, 0.05);  // the head does move
  o.head_speed = 0.0;
  const sim::Simulator still(defaultRig(), o);
  EXPECT_LT((still.truth(90).head_pose.matrix() - still.neutralHeadPose().matrix()).norm(), 1e-12);
}

TEST(SimShutter, MotionBlurSpreadsTheMarkersOnlyWhenTheyMove) {
  sim::SimOptions o = quietOptions();
  o.expression = "neutral";
  o.head_speed = 6.0;
  const sim::Simulator sharp(defaultRig(), o);
  o.shutter = 0.5;
  const sim::Simulator blurred(defaultRig(), o);
  const std::uint32_t f = 40;
  cv::Mat a, b;
  sharp.render(sharp.truth(f), a);
  blurred.render(blurred.truth(f), b);
  // The skin stays below 40 grey levels; markers are far brighter. Blur spreads a marker's light
  // over more pixels at a lower peak.
  const int lit_sharp = pixelsAbove(a, 40), lit_blurred = pixelsAbove(b, 40);
  const int bright_sharp = pixelsAbove(a, 200), bright_blurred = pixelsAbove(b, 200);
  EXPECT_GT(lit_blurred, 1.15 * lit_sharp);
  EXPECT_LT(bright_blurred, bright_sharp);
  // Still head and face: the exposure changes nothing but rounding.
  o.head_speed = 0.0;
  const sim::Simulator still_blurred(defaultRig(), o);
  o.shutter = 0.0;
  const sim::Simulator still(defaultRig(), o);
  still.render(still.truth(f), a);
  still_blurred.render(still_blurred.truth(f), b);
  cv::Mat diff;
  cv::absdiff(a, b, diff);
  double max_diff = 0.0;
  cv::minMaxLoc(diff.reshape(1), nullptr, &max_diff);
  EXPECT_LE(max_diff, 1.0);
  EXPECT_EQ(sim::shutterSamples(0.0), 1);
  EXPECT_GE(sim::shutterSamples(0.5), 2);
}

TEST(SimExpressionScale, ScalesTheFacialMotion) {
  for (const std::string& motion : {std::string("smile"), std::string("recorded")}) {
    SCOPED_TRACE(motion);
    sim::SimOptions o = quietOptions();
    if (motion == "recorded") {
      o.motion_file = MIRROR_MOCAP_SOURCE_DIR "/test/data/animface_bournemouth/JawMoCap.csv";
    } else {
      o.expression = motion;
    }
    const sim::Simulator normal(defaultRig(), o);
    o.expression_scale = 2.0;
    const sim::Simulator large(defaultRig(), o);
    o.expression_scale = 0.0;
    const sim::Simulator none(defaultRig(), o);
    const std::uint32_t f = 45;  // the smile's peak; well into the recording
    const auto n0 = headFrame(none.truth(f)), n1 = headFrame(normal.truth(f)), n2 = headFrame(large.truth(f));
    double d1 = 0.0, d2 = 0.0, still = 0.0;
    for (size_t i = 0; i < n1.size(); ++i) {
      const Eigen::Vector3d& neutral = normal.layout().markers[i].neutral_position;
      d1 += (n1[i] - neutral).norm();
      d2 += (n2[i] - neutral).norm();
      still = std::max(still, (n0[i] - neutral).norm());
    }
    EXPECT_GT(d1 / n1.size(), 0.0003);
    EXPECT_NEAR(d2 / d1, 2.0, 0.02);
    EXPECT_LT(still, 1e-9);
  }
}
