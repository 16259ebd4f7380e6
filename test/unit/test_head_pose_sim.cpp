// Head pose against the rig simulator's ground truth: its face, its 7 head markers (sharing colour
// classes with 300 facial markers), its head motion (+-25 deg, +-30 mm) and talking expressions.
// Candidates are the markers seen in the frontal view and a mirror, with triangulation-sized noise,
// plus ghost candidates (wrong mirror correspondences) around the face.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>

#include "mirror_mocap/core/colour_classes.h"
#include "mirror_mocap/core/extraction.h"
#include "mirror_mocap/core/head_pose.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/triangulation.h"
#include "../../bench/bench_frames.h"  // the default rig scaled to another image size
#include "mirror_mocap/sim/simulator.h"

using namespace mirror_mocap;

namespace {
constexpr double kDeg = M_PI / 180.0;

const sim::Simulator& simulator() {
  static const sim::Simulator s(core::loadRig(std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/rig.yaml"), [] {
    sim::SimOptions o;
    o.seed = 5;
    return o;
  }());
  return s;
}

struct Clip {
  std::vector<core::CandidateFrame> frames;
  std::vector<Eigen::Isometry3d> truth;
  std::vector<int> head_candidates;  // true head marker candidates per frame
};

// hide(frame, layout index) -> the marker has no candidate; replace(...) -> a false one 3-8 mm off.
template <class Hide, class Replace>
Clip makeClip(int frames, Hide hide, Replace replace, unsigned seed = 1) {
  const sim::Simulator& s = simulator();
  const core::MarkerLayout& layout = s.layout();
  std::mt19937 rng(seed);
  std::normal_distribution<double> noise(0.0, 0.15e-3);  // ~0.25 mm 3D, as triangulated
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Clip clip;
  for (int f = 0; f < frames; ++f) {
    const sim::FrameTruth t = s.truth(static_cast<std::uint32_t>(f));
    core::CandidateFrame cf;
    int head_candidates = 0;
    cf.stamp = t.stamp;
    cf.frame = t.frame;
    for (std::size_t i = 0; i < layout.markers.size(); ++i) {
      const auto& v = t.visible[i];
      if (!(v[0] && (v[1] || v[2])) || hide(f, static_cast<int>(i))) continue;
      core::Candidate c;
      c.colour_class = layout.markers[i].colour_class;
      c.frontal_blob = static_cast<std::int32_t>(i);
      c.position = t.positions[i] + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
      if (replace(f, static_cast<int>(i))) {
        c.position += Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized() * (0.003 + 0.0025 * (u(rng) + 1.0));
      } else if (layout.markers[i].head_marker) {
        ++head_candidates;
      }
      cf.candidates.push_back(c);
    }
    const int ghosts = static_cast<int>(0.8 * static_cast<double>(cf.candidates.size()));
    for (int g = 0; g < ghosts; ++g) {
      core::Candidate c;
      c.colour_class = static_cast<std::uint8_t>(rng() % sim::kNumColourClasses);
      c.position = t.head_pose * Eigen::Vector3d(0.09 * u(rng), -0.01 + 0.11 * u(rng), -0.06 + 0.06 * u(rng));
      cf.candidates.push_back(c);
    }
    std::shuffle(cf.candidates.begin(), cf.candidates.end(), rng);
    clip.frames.push_back(cf);
    clip.truth.push_back(t.head_pose);
    clip.head_candidates.push_back(head_candidates);
  }
  return clip;
}

struct Rms {
  double r2 = 0, t2 = 0;
  int n = 0;
  void add(const Eigen::Isometry3d& e, const Eigen::Isometry3d& t) {
    r2 += std::pow(core::rotationAngleBetween(e.linear(), t.linear()), 2);
    t2 += (e.translation() - t.translation()).squaredNorm();
    ++n;
  }
  double rotDeg() const { return std::sqrt(r2 / n) / kDeg; }
  double transMm() const { return std::sqrt(t2 / n) * 1e3; }
};

auto none = [](int, int) { return false; };
}  // namespace

TEST(HeadPoseSim, TalkingClipWithHeadMotionWithinTheIssueLimits) {
  const Clip clip = makeClip(300, none, none);
  core::HeadPoseEstimator est(simulator().layout());
  Rms filtered, raw;
  int all_used = 0, min_visible = 7;
  for (std::size_t f = 0; f < clip.frames.size(); ++f) {
    const core::HeadPoseEstimate e = est.process(clip.frames[f]);
    ASSERT_EQ(e.status, core::HeadPoseStatus::Measured) << "frame " << f;
    // Every head marker the cameras see is used (the face hides one or two now and then).
    EXPECT_LE(e.num_valid, clip.head_candidates[f]);
    EXPECT_GE(e.num_valid, clip.head_candidates[f] - 1) << "frame " << f;
    all_used += e.num_valid == clip.head_candidates[f];
    min_visible = std::min(min_visible, clip.head_candidates[f]);
    if (f >= 30) {
      filtered.add(e.pose, clip.truth[f]);
      raw.add(e.measured_pose, clip.truth[f]);
    }
  }
  std::printf(
      "[head pose sim] talking clip, %d frames: filtered rot RMS %.3f deg, trans RMS %.3f mm | raw Kabsch "
      "%.3f deg, %.3f mm\n",
      filtered.n, filtered.rotDeg(), filtered.transMm(), raw.rotDeg(), raw.transMm());
  std::printf("[head pose sim] every visible head marker used in %d of %zu frames (at least %d visible)\n", all_used,
              clip.frames.size(), min_visible);
  EXPECT_GT(all_used, static_cast<int>(0.97 * static_cast<double>(clip.frames.size())));
  EXPECT_LT(filtered.rotDeg(), 0.3);
  EXPECT_LT(filtered.transMm(), 0.5);
}

TEST(HeadPoseSim, TwoHeadMarkersHiddenOrReplacedForThirtyFrames) {
  const auto head = simulator().layout().headMarkerIndices();
  for (const bool replace : {false, true}) {
    auto in_window = [&](int f, int i) { return f >= 100 && f < 130 && (i == head[1] || i == head[5]); };
    const Clip clip = replace ? makeClip(160, none, in_window, 2) : makeClip(160, in_window, none, 2);
    core::HeadPoseEstimator est(simulator().layout());
    Rms window;
    for (std::size_t f = 0; f < clip.frames.size(); ++f) {
      const core::HeadPoseEstimate e = est.process(clip.frames[f]);
      ASSERT_EQ(e.status, core::HeadPoseStatus::Measured) << "frame " << f;
      if (f >= 100 && f < 130) {
        EXPECT_EQ(e.marker_candidate[1], -1);
        EXPECT_EQ(e.marker_candidate[5], -1);
        window.add(e.pose, clip.truth[f]);
      }
    }
    std::printf("[head pose sim] two head markers %s for 30 frames: rot RMS %.3f deg, trans RMS %.3f mm\n",
                replace ? "replaced by false candidates" : "hidden", window.rotDeg(), window.transMm());
    EXPECT_LT(window.rotDeg(), 0.6);
    EXPECT_LT(window.transMm(), 1.0);
  }
}

TEST(HeadPoseSim, AllHeadMarkersHiddenForTenFramesThenReLock) {
  const auto head = simulator().layout().headMarkerIndices();
  auto hidden = [&](int f, int i) { return f >= 150 && f < 160 && std::find(head.begin(), head.end(), i) != head.end(); };
  const Clip clip = makeClip(200, hidden, none, 3);
  core::HeadPoseEstimator est(simulator().layout());
  int relock = -1;
  for (std::size_t f = 0; f < clip.frames.size(); ++f) {
    const core::HeadPoseEstimate e = est.process(clip.frames[f]);
    const int fi = static_cast<int>(f);
    if (fi >= 150 && fi < 160) {
      ASSERT_EQ(e.status, core::HeadPoseStatus::Predicted) << "frame " << f;
      ASSERT_TRUE(e.pose.matrix().allFinite());
    } else if (fi >= 160 && relock < 0 && e.status == core::HeadPoseStatus::Measured) {
      relock = fi;
    } else if (fi < 150) {
      ASSERT_EQ(e.status, core::HeadPoseStatus::Measured) << "frame " << f;
    }
    if (relock >= 0 && fi >= relock) {
      EXPECT_EQ(e.status, core::HeadPoseStatus::Measured) << "frame " << f;
      EXPECT_LT(core::rotationAngleBetween(e.pose.linear(), clip.truth[f].linear()) / kDeg, 1.0) << "frame " << f;
    }
  }
  std::printf("[head pose sim] all head markers hidden 10 frames: re-locked on frame %d (%d after their return)\n", relock,
              relock - 159);
  ASSERT_GE(relock, 160);
  EXPECT_LE(relock, 162);
}

// Acquisition among the candidates of a dense layout: 3000 facial markers in 4 colours, 2 mm
// across, rendered at 1920x1080 (the default rig scaled), extracted and triangulated, so that the
// false pairs of crowded epipolar bands (about 23 k candidates for 7000 blobs) come with the true
// ones. The full search finds the head from the 3-view seeds: an exhaustive one over every
// candidate spent about 10^9 distance tests (80 s) on such a frame.
TEST(HeadPoseSim, DenseLayoutIsAcquiredFromThreeViewSeeds) {
  const core::RigConfig rig =
      bench::scaledRig(core::loadRig(std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/rig.yaml"), 1920, 1080);
  sim::SimOptions o;
  o.num_markers = 3000;
  o.marker_diameter_m = 0.002;
  const sim::Simulator s(rig, o);
  core::MarkerExtractor extractor(core::loadColourClasses(std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/colours.yaml"), rig,
                                  bench::extractionParamsFor(1920, o.marker_diameter_m / sim::SimOptions{}.marker_diameter_m));
  core::CandidateTriangulator triangulator(rig);
  core::HeadPoseEstimator estimator(s.layout());
  cv::Mat image;
  for (std::uint32_t frame : {0u, 40u}) {
    const sim::FrameTruth truth = s.truth(frame);
    s.render(truth, image);
    core::BlobFrame blobs;
    extractor.extract(image, core::PixelFormat::Bgr8, blobs);
    blobs.stamp = truth.stamp;
    core::CandidateFrame candidates;
    triangulator.triangulate(blobs, candidates);
    std::size_t three_view = 0;
    for (const auto& c : candidates.candidates) three_view += c.mirrors == (core::kMirrorLeftBit | core::kMirrorRightBit);
    estimator.reset();
    const core::HeadPoseEstimate est = estimator.process(candidates);
    const Eigen::Isometry3d error = truth.head_pose.inverse() * est.pose;
    std::printf(
        "[head pose sim] 3000 markers, frame %u: %zu candidates (%zu 3-view), full search %ld distance tests, "
        "%d of 7 head markers, error %.3f deg, %.3f mm\n",
        frame, candidates.candidates.size(), three_view, est.acquire_tests, est.num_valid,
        Eigen::AngleAxisd(error.linear()).angle() / kDeg, 1e3 * error.translation().norm());
    EXPECT_GT(candidates.candidates.size(), 3u * 3000u);
    ASSERT_EQ(est.status, core::HeadPoseStatus::Measured);
    EXPECT_TRUE(est.acquired);
    EXPECT_GE(est.num_valid, 6);
    EXPECT_LT(Eigen::AngleAxisd(error.linear()).angle(), 0.5 * kDeg);
    EXPECT_LT(error.translation().norm(), 0.001);
    EXPECT_LT(est.acquire_tests, 20000000L);
  }
}
