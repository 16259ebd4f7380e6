// Time faults and occlusion through head pose estimation, on the rig simulator's truth: a rosbag
// loop (time jumps back), a frame out of order, dropped frames (a gap in the stamps) and the whole
// face hidden for 2 s (hand over face). Candidates are the markers seen frontally and in a mirror,
// with triangulation-sized noise; the tracker gets them in the head frame (the true head pose
// removed), each candidate's frontal_blob naming the marker that made it (to check identities).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "mirror_mocap/core/head_pose.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/tracker.h"
#include "mirror_mocap/sim/simulator.h"

using namespace mirror_mocap;

namespace {

const sim::Simulator& simulator() {
  static const sim::Simulator s(core::loadRig(std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/rig.yaml"), [] {
    sim::SimOptions o;
    o.seed = 11;
    return o;
  }());
  return s;
}

// Candidates of simulator frame f, stamped `stamp`; none when hidden.
core::CandidateFrame candidates(std::uint32_t f, double stamp, bool hidden = false) {
  static std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 0.15e-3);
  const sim::FrameTruth t = simulator().truth(f);
  core::CandidateFrame cf;
  cf.stamp = stamp;
  cf.frame = f;
  if (hidden) return cf;
  const core::MarkerLayout& layout = simulator().layout();
  for (std::size_t i = 0; i < layout.markers.size(); ++i) {
    if (!(t.visible[i][0] && (t.visible[i][1] || t.visible[i][2]))) continue;
    core::Candidate c;
    c.colour_class = layout.markers[i].colour_class;
    c.frontal_blob = static_cast<std::int32_t>(i);
    c.position = t.positions[i] + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    cf.candidates.push_back(c);
  }
  return cf;
}

double stampOf(std::uint32_t f) { return simulator().truth(f).stamp; }

// Position error of the head frame's origin region: the largest error over the head markers (m).
double poseError(const core::HeadPoseEstimate& e, std::uint32_t f) {
  const sim::FrameTruth t = simulator().truth(f);
  double worst = 0.0;
  for (const core::MarkerSpec& m : simulator().layout().markers) {
    if (!m.head_marker) continue;
    worst = std::max(worst, ((e.pose * m.neutral_position) - (t.head_pose * m.neutral_position)).norm());
  }
  return worst;
}

constexpr double kPoseTolerance = 0.0015;  // m, as the head pose tests of the clean clip

}  // namespace

TEST(TimeFaults, RosbagLoopResetsHeadPoseAndReacquires) {
  core::HeadPoseEstimator est(simulator().layout());
  for (std::uint32_t f = 0; f < 90; ++f) est.process(candidates(f, stampOf(f)));
  ASSERT_TRUE(est.tracking());
  // The bag starts again: frame 0's stamp. The filter must not carry frame 89's motion over.
  const core::HeadPoseEstimate first = est.process(candidates(0, stampOf(0)));
  EXPECT_TRUE(first.was_reset);
  EXPECT_EQ(first.status, core::HeadPoseStatus::Measured);
  EXPECT_TRUE(first.acquired);
  EXPECT_LT(poseError(first, 0), kPoseTolerance);
  for (std::uint32_t f = 1; f < 30; ++f) {
    const core::HeadPoseEstimate e = est.process(candidates(f, stampOf(f)));
    EXPECT_FALSE(e.was_reset) << "frame " << f;
    EXPECT_EQ(e.status, core::HeadPoseStatus::Measured) << "frame " << f;
    EXPECT_LT(poseError(e, f), kPoseTolerance) << "frame " << f;
  }
}

TEST(TimeFaults, FrameOutOfOrderResetsAndTrackingContinues) {
  core::HeadPoseEstimator est(simulator().layout());
  for (std::uint32_t f = 0; f < 40; ++f) est.process(candidates(f, stampOf(f)));
  est.process(candidates(41, stampOf(41)));
  const core::HeadPoseEstimate late = est.process(candidates(40, stampOf(40)));  // arrives late
  EXPECT_TRUE(late.was_reset);
  EXPECT_EQ(late.status, core::HeadPoseStatus::Measured);
  EXPECT_LT(poseError(late, 40), kPoseTolerance);
  for (std::uint32_t f = 42; f < 60; ++f) {
    const core::HeadPoseEstimate e = est.process(candidates(f, stampOf(f)));
    EXPECT_EQ(e.status, core::HeadPoseStatus::Measured) << "frame " << f;
    EXPECT_LT(poseError(e, f), kPoseTolerance) << "frame " << f;
  }
}

TEST(TimeFaults, DroppedFramesArePredictedAcrossTheGap) {
  // Frames 60..69 never arrive (a third of a second): the first frame after the gap must be found
  // by the local search around the prediction over the whole gap, without a full search.
  core::HeadPoseEstimator est(simulator().layout());
  for (std::uint32_t f = 0; f < 60; ++f) est.process(candidates(f, stampOf(f)));
  for (std::uint32_t f = 70; f < 100; ++f) {
    const core::HeadPoseEstimate e = est.process(candidates(f, stampOf(f)));
    EXPECT_FALSE(e.was_reset) << "frame " << f;
    EXPECT_FALSE(e.acquired) << "frame " << f << ": the prediction did not span the gap";
    EXPECT_EQ(e.status, core::HeadPoseStatus::Measured) << "frame " << f;
    EXPECT_LT(poseError(e, f), kPoseTolerance) << "frame " << f;
  }
}

TEST(TimeFaults, FaceHiddenForTwoSecondsIsNeverStaleAndReacquiresWithinFiveFrames) {
  core::HeadPoseEstimator est(simulator().layout());
  for (std::uint32_t f = 0; f < 60; ++f) est.process(candidates(f, stampOf(f)));
  ASSERT_TRUE(est.tracking());
  const int max_predicted = est.params().max_frames_without_fit;
  for (std::uint32_t f = 60; f < 120; ++f) {  // 60 frames = 2 s without a candidate
    const core::HeadPoseEstimate e = est.process(candidates(f, stampOf(f), true));
    ASSERT_NE(e.status, core::HeadPoseStatus::Measured) << "frame " << f;
    if (static_cast<int>(f - 60) >= max_predicted) {
      EXPECT_EQ(e.status, core::HeadPoseStatus::Lost) << "frame " << f;
      EXPECT_FALSE(e.pose.matrix().allFinite()) << "frame " << f << ": a lost head has no pose";
    }
  }
  int first_measured = -1;
  for (std::uint32_t f = 120; f < 150; ++f) {
    const core::HeadPoseEstimate e = est.process(candidates(f, stampOf(f)));
    if (e.status == core::HeadPoseStatus::Measured && first_measured < 0) first_measured = static_cast<int>(f);
    if (first_measured >= 0) {
      EXPECT_LT(poseError(e, f), kPoseTolerance) << "frame " << f;
    }
  }
  ASSERT_GE(first_measured, 120);
  EXPECT_LT(first_measured, 125) << "re-acquired only at frame " << first_measured;
}

namespace {

core::CandidateFrame headFrameCandidates(std::uint32_t f, double stamp, bool hidden = false) {
  core::CandidateFrame cf = candidates(f, stamp, hidden);
  return core::toHeadFrame(cf, simulator().truth(f).head_pose);
}

struct IdentityCount {
  int tracked = 0, wrong = 0, with_candidate = 0;
};

IdentityCount identities(const core::MarkerFrame& out, const core::CandidateFrame& in) {
  IdentityCount n;
  std::vector<char> has(out.markers.size(), 0);
  for (const core::Candidate& c : in.candidates) has[static_cast<std::size_t>(c.frontal_blob)] = 1;
  for (std::size_t i = 0; i < out.markers.size(); ++i) {
    const core::MarkerState& m = out.markers[i];
    n.with_candidate += has[i];
    if (m.status != core::MarkerStatus::Tracked) continue;
    ++n.tracked;
    if (in.candidates[static_cast<std::size_t>(m.candidate)].frontal_blob != static_cast<int>(i)) ++n.wrong;
  }
  return n;
}

}  // namespace

// After the 2 s gap every seen marker must take its own candidate, and by the fifth frame nearly
// all of them are tracked again.
TEST(TimeFaults, TrackerFaceHiddenForTwoSecondsNeverStaleTrackedAndReacquiresWithinFiveFrames) {
  core::MarkerTracker tracker(simulator().layout(), core::TrackerParams());
  for (std::uint32_t f = 0; f < 60; ++f) tracker.process(headFrameCandidates(f, stampOf(f)));
  for (std::uint32_t f = 60; f < 120; ++f) {
    const core::MarkerFrame out = tracker.process(headFrameCandidates(f, stampOf(f), true));
    ASSERT_EQ(out.num_tracked, 0u) << "frame " << f << ": a marker without a candidate reported TRACKED";
    for (const core::MarkerState& m : out.markers) ASSERT_NE(m.status, core::MarkerStatus::Tracked);
    EXPECT_EQ(out.num_estimated + out.num_lost, out.markers.size());
  }
  IdentityCount last;
  for (std::uint32_t f = 120; f < 125; ++f) {
    const core::CandidateFrame in = headFrameCandidates(f, stampOf(f));
    last = identities(tracker.process(in), in);
    const core::TrackerStats& stats = tracker.lastStats();
    std::printf(
        "[ occlusion ] frame %u after the face reappears: %d of %d seen markers tracked, %d wrong "
        "(re-acquiring %u: %u seeded, %u from neighbours)\n",
        f - 119, last.tracked, last.with_candidate, last.wrong, stats.reacquiring, stats.seeded, stats.propagated);
    if (f == 120) {
      // No facial marker was tracked a frame ago, so only the head markers (held rigid) have
      // gates of their own: the face is re-acquired by seeds and from them.
      const int head = static_cast<int>(tracker.layout().headMarkerIndices().size());
      EXPECT_LE(stats.gate_pairs, static_cast<std::uint32_t>(head));
      EXPECT_GT(stats.seeded, 0u);
      EXPECT_GE(static_cast<int>(stats.seeded + stats.propagated), last.tracked - head);
    }
    EXPECT_EQ(last.wrong, 0) << "frame " << f << ": markers took another marker's candidate";
  }
  // By the fifth frame with the face back, nearly every marker seen is tracked again.
  EXPECT_GE(last.tracked, 0.95 * last.with_candidate) << last.tracked << " of " << last.with_candidate;
}

TEST(TimeFaults, TrackerRosbagLoopResetsToTheLayoutAndTracks) {
  core::MarkerTracker tracker(simulator().layout(), core::TrackerParams());
  for (std::uint32_t f = 0; f < 90; ++f) tracker.process(headFrameCandidates(f, stampOf(f)));
  EXPECT_EQ(tracker.resets(), 0u);
  IdentityCount n;
  for (std::uint32_t f = 0; f < 5; ++f) {
    const core::CandidateFrame in = headFrameCandidates(f, stampOf(f));
    n = identities(tracker.process(in), in);
    EXPECT_EQ(n.wrong, 0) << "frame " << f << " after the loop";
  }
  EXPECT_EQ(tracker.resets(), 1u);
  EXPECT_GE(n.tracked, 0.95 * n.with_candidate) << n.tracked << " of " << n.with_candidate;
}

// Ten dropped frames: the tracker must find every seen marker again on the first frame after the
// gap, with no reset.
TEST(TimeFaults, TrackerSpansDroppedFramesWithoutReset) {
  core::MarkerTracker tracker(simulator().layout(), core::TrackerParams());
  for (std::uint32_t f = 0; f < 60; ++f) tracker.process(headFrameCandidates(f, stampOf(f)));
  for (std::uint32_t f = 70; f < 80; ++f) {  // frames 60..69 dropped
    const core::CandidateFrame in = headFrameCandidates(f, stampOf(f));
    const IdentityCount n = identities(tracker.process(in), in);
    if (f == 70)
      std::printf("[ dropped frames ] first frame after the gap: %d of %d seen markers tracked, %d wrong\n", n.tracked,
                  n.with_candidate, n.wrong);
    EXPECT_EQ(n.wrong, 0) << "frame " << f;
    EXPECT_GE(n.tracked, 0.95 * n.with_candidate) << "frame " << f << ": " << n.tracked << " of " << n.with_candidate;
  }
  EXPECT_EQ(tracker.resets(), 0u);
}
