// Head pose estimation against ground truth on a synthetic scene (test_head_pose_scene.h): accuracy,
// hidden and false head markers, prediction and re-lock, loss, stamps going backwards, the full search of a
// layout with many head markers, and the Kalman-filtered pose compared with the raw per-frame Kabsch fit.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <stdexcept>

#include "mirror_mocap/core/head_pose.h"
#include "test_head_pose_scene.h"

using namespace mirror_mocap::core;
using namespace head_pose_scene;

namespace {
// Issue 5's limits.
constexpr double kMaxRotRmsDeg = 0.3;
constexpr double kMaxTransRmsMm = 0.5;

struct ErrorStats {
  double rot2 = 0.0, trans2 = 0.0;  // squared errors, rad^2 and m^2
  double rot_jitter2 = 0.0, trans_jitter2 = 0.0;
  int n = 0, jn = 0;
  Eigen::Vector3d last_rot_err = Eigen::Vector3d::Constant(NAN), last_trans_err = Eigen::Vector3d::Constant(NAN);

  void add(const Eigen::Isometry3d& est, const Eigen::Isometry3d& truth) {
    // Rotation error as a vector (small angle), to measure jitter as its frame-to-frame change.
    const Eigen::AngleAxisd aa(truth.linear().transpose() * est.linear());
    const Eigen::Vector3d re = aa.angle() * aa.axis();
    const Eigen::Vector3d te = est.translation() - truth.translation();
    rot2 += re.squaredNorm();
    trans2 += te.squaredNorm();
    ++n;
    if (last_rot_err.allFinite()) {
      rot_jitter2 += (re - last_rot_err).squaredNorm();
      trans_jitter2 += (te - last_trans_err).squaredNorm();
      ++jn;
    }
    last_rot_err = re;
    last_trans_err = te;
  }
  void breakJitter() { last_rot_err.setConstant(NAN); }
  double rotRmsDeg() const { return std::sqrt(rot2 / n) / kDeg; }
  double transRmsMm() const { return std::sqrt(trans2 / n) * 1e3; }
  double rotJitterDeg() const { return std::sqrt(rot_jitter2 / jn) / kDeg; }
  double transJitterMm() const { return std::sqrt(trans_jitter2 / jn) * 1e3; }
};

double rotErrDeg(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return rotationAngleBetween(a.linear(), b.linear()) / kDeg;
}
double transErrMm(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b) {
  return (a.translation() - b.translation()).norm() * 1e3;
}
}  // namespace

TEST(HeadPose, TracksASmoothClipWithinTheIssueLimits) {
  const MarkerLayout layout = makeLayout();
  HeadPoseEstimator est(layout);
  std::mt19937 rng(1);
  ErrorStats filtered, raw;
  for (std::uint32_t f = 0; f < 450; ++f) {
    const SceneFrame s = makeFrame(layout, f, f / kFps, {}, rng);
    const HeadPoseEstimate e = est.process(s.candidates);
    ASSERT_EQ(e.status, HeadPoseStatus::Measured) << "frame " << f;
    ASSERT_TRUE(e.has_fit);
    EXPECT_EQ(e.num_valid, 7) << "frame " << f;
    EXPECT_EQ(e.acquired, f == 0) << "frame " << f;
    // Every head marker took its own true candidate.
    for (std::size_t h = 0; h < 7; ++h) EXPECT_EQ(e.marker_candidate[h], s.candidate_of_marker[h]) << "frame " << f;
    EXPECT_LT(e.fit_rms, 0.7e-3);  // ~0.29 mm expected for 0.2 mm noise on 7 markers
    if (f >= 30) {                 // after the filters settle (1 s)
      filtered.add(e.pose, s.truth);
      raw.add(e.measured_pose, s.truth);
    }
  }
  std::printf(
      "[head pose] clean clip, %d frames: filtered rot RMS %.3f deg, trans RMS %.3f mm, jitter %.3f deg, "
      "%.3f mm | raw Kabsch rot RMS %.3f deg, trans RMS %.3f mm, jitter %.3f deg, %.3f mm\n",
      filtered.n, filtered.rotRmsDeg(), filtered.transRmsMm(), filtered.rotJitterDeg(), filtered.transJitterMm(), raw.rotRmsDeg(),
      raw.transRmsMm(), raw.rotJitterDeg(), raw.transJitterMm());
  EXPECT_LT(filtered.rotRmsDeg(), kMaxRotRmsDeg);
  EXPECT_LT(filtered.transRmsMm(), kMaxTransRmsMm);
  // The filter must not be worse than the raw fit it is given.
  EXPECT_LT(filtered.rotRmsDeg(), 1.1 * raw.rotRmsDeg());
  EXPECT_LT(filtered.transRmsMm(), 1.1 * raw.transRmsMm());
  EXPECT_LT(filtered.rotJitterDeg(), raw.rotJitterDeg());
  EXPECT_LT(filtered.transJitterMm(), raw.transJitterMm());
}

TEST(HeadPose, FirstFrameIsFoundByAFullSearchAwayFromIdentity) {
  const MarkerLayout layout = makeLayout();
  std::mt19937 rng(2);
  for (double t0 : {0.0, 1.3, 2.9, 4.4}) {
    HeadPoseEstimator est(layout);
    const SceneFrame s = makeFrame(layout, 0, t0, {}, rng);
    ASSERT_GT(rotationAngleBetween(s.truth.linear(), Eigen::Matrix3d::Identity()) / kDeg, 5.0);
    const HeadPoseEstimate e = est.process(s.candidates);
    ASSERT_EQ(e.status, HeadPoseStatus::Measured) << t0;
    EXPECT_TRUE(e.acquired);
    EXPECT_LT(rotErrDeg(e.pose, s.truth), 0.5);
    EXPECT_LT(transErrMm(e.pose, s.truth), 1.0);
  }
}

TEST(HeadPose, FullSearchFindsTheHeadWithTwoHeadMarkersMissing) {
  const MarkerLayout layout = makeLayout(300);
  std::mt19937 rng(12);
  for (int trial = 0; trial < 10; ++trial) {
    SceneOptions opt;
    opt.hidden = {trial % 7, (trial + 3) % 7};
    opt.ghost_ratio = 1.0;
    const SceneFrame s = makeFrame(layout, 0, 0.7 * trial, opt, rng);
    HeadPoseEstimator est(layout);
    const HeadPoseEstimate e = est.process(s.candidates);
    ASSERT_EQ(e.status, HeadPoseStatus::Measured) << trial;
    EXPECT_EQ(e.num_valid, 5);
    EXPECT_LT(rotErrDeg(e.pose, s.truth), 0.6) << trial;
    EXPECT_LT(transErrMm(e.pose, s.truth), 1.0) << trial;
  }
}

// A rig whose mirrors or image cut off the sides of the head: only three or four head markers are
// in two views. The full search takes a hypothesis of so few head markers only when the facial
// candidates agree with it; a frame without the face gives no head.
TEST(HeadPose, FullSearchFindsTheHeadWithOnlyThreeOrFourHeadMarkersInView) {
  const MarkerLayout layout = makeLayout(300);
  std::mt19937 rng(21);
  for (int trial = 0; trial < 8; ++trial) {
    SceneOptions opt;
    // The left or the right side of the head out of view (ears, above the ears, a forehead edge),
    // and for half the trials the nose column too.
    opt.hidden = trial % 2 == 0 ? std::vector<int>{0, 2, 5} : std::vector<int>{1, 3, 6};
    if (trial >= 4) opt.hidden.push_back(4);
    opt.ghost_ratio = 1.0;
    const SceneFrame s = makeFrame(layout, 0, 0.9 * trial, opt, rng);
    HeadPoseEstimator est(layout);
    const HeadPoseEstimate e = est.process(s.candidates);
    ASSERT_EQ(e.status, HeadPoseStatus::Measured) << trial;
    EXPECT_TRUE(e.acquired);
    EXPECT_GE(e.num_valid, 3) << trial;
    EXPECT_LE(e.num_valid, 7 - static_cast<int>(opt.hidden.size())) << trial;
    // The head, not a chance pattern (those are tens of degrees off); three or four head markers on
    // one side of the head with 0.2 mm of noise leave about a degree of it.
    EXPECT_LT(rotErrDeg(e.pose, s.truth), 1.5) << trial;
    EXPECT_LT(transErrMm(e.pose, s.truth), 2.0) << trial;
  }
  // The same head markers without the face: nothing supports so few of them.
  MarkerLayout head_only;
  for (const MarkerSpec& m : layout.markers)
    if (m.head_marker) head_only.markers.push_back(m);
  for (int i = 0; i < 150; ++i) {  // facial markers in the layout, none in the frame
    MarkerSpec m = layout.markers[7 + static_cast<std::size_t>(i)];
    m.neutral_position.x() += 0.3;
    head_only.markers.push_back(m);
  }
  SceneOptions opt;
  opt.hidden = {0, 2, 5};
  const SceneFrame s = makeFrame(layout, 0, 0.4, opt, rng);
  HeadPoseEstimator est(head_only);
  EXPECT_EQ(est.process(s.candidates).status, HeadPoseStatus::Lost);
}

// The same rig (four head markers in view, so every fit needs the facial candidates' support) and
// an expression that moves every facial marker 8 mm from the neutral layout within two seconds
// (a cheek puff, a smile): the facial markers support the head where they were last seen, not
// where the neutral layout has them, and the head is measured in every frame.
TEST(HeadPose, AFaceFarFromItsNeutralShapeStillSupportsFourHeadMarkers) {
  const MarkerLayout layout = makeLayout(300);
  HeadPoseEstimator est(layout);
  std::mt19937 rng(23);
  ErrorStats stats;
  double max_rot = 0.0;
  SceneOptions opt;
  opt.hidden = std::vector<int>{0, 2, 5};  // the left side of the head out of view
  opt.facial_motion = 0.001;
  // The noise of a rendered clip's candidates: with 0.2 mm, three or four head markers on one side of
  // the head leave about a degree of rotation unmeasured.
  opt.noise_sigma = 0.05e-3;
  for (std::uint32_t f = 0; f < 150; ++f) {
    opt.expression = 0.008 * std::min(1.0, f / 60.0);
    const SceneFrame s = makeFrame(layout, f, f / kFps, opt, rng);
    const HeadPoseEstimate e = est.process(s.candidates);
    ASSERT_EQ(e.status, HeadPoseStatus::Measured) << "frame " << f << ": " << headFitRejectionName(e.rejection);
    EXPECT_GE(e.num_valid, 3) << "frame " << f;
    EXPECT_LE(e.num_valid, 4) << "frame " << f;
    EXPECT_GE(e.facial_support, HeadPoseParams().min_support) << "frame " << f;
    stats.add(e.pose, s.truth);
    max_rot = std::max(max_rot, rotErrDeg(e.pose, s.truth));
  }
  std::printf(
      "[head pose] four head markers, facial markers 8 mm from the neutral face: rot RMS %.3f deg (max %.3f), "
      "trans RMS %.3f mm\n",
      stats.rotRmsDeg(), max_rot, stats.transRmsMm());
  EXPECT_LT(max_rot, 0.6);  // issue 26's limit in every frame
}

TEST(HeadPose, TwoHeadMarkersHiddenOrReplacedForThirtyFrames) {
  const MarkerLayout layout = makeLayout();
  for (const bool replace : {false, true}) {
    HeadPoseEstimator est(layout);
    std::mt19937 rng(replace ? 4 : 3);
    ErrorStats window;
    for (std::uint32_t f = 0; f < 200; ++f) {
      SceneOptions opt;
      const bool in_window = f >= 100 && f < 130;
      if (in_window) (replace ? opt.replaced : opt.hidden) = {1, 4};  // an ear and the nose column
      const SceneFrame s = makeFrame(layout, f, f / kFps, opt, rng);
      const HeadPoseEstimate e = est.process(s.candidates);
      ASSERT_EQ(e.status, HeadPoseStatus::Measured) << "frame " << f << (replace ? " replaced" : " hidden");
      if (in_window) {
        EXPECT_EQ(e.num_valid, 5) << "frame " << f;
        EXPECT_EQ(e.marker_candidate[1], -1);  // the false candidates are never used
        EXPECT_EQ(e.marker_candidate[4], -1);
        window.add(e.pose, s.truth);
      } else {
        EXPECT_EQ(e.num_valid, 7) << "frame " << f;
      }
    }
    std::printf("[head pose] two of seven head markers %s for 30 frames: rot RMS %.3f deg, trans RMS %.3f mm\n",
                replace ? "replaced by false candidates" : "hidden", window.rotRmsDeg(), window.transRmsMm());
    EXPECT_LT(window.rotRmsDeg(), 2.0 * kMaxRotRmsDeg);
    EXPECT_LT(window.transRmsMm(), 2.0 * kMaxTransRmsMm);
  }
}

TEST(HeadPose, AllHiddenForTenFramesIsPredictedAndReLocks) {
  const MarkerLayout layout = makeLayout();
  HeadPoseEstimator est(layout);
  std::mt19937 rng(5);
  const std::vector<int> all_head = {0, 1, 2, 3, 4, 5, 6};
  int relock_frame = -1;
  double max_pred_rot = 0.0, max_pred_trans = 0.0;
  for (std::uint32_t f = 0; f < 220; ++f) {
    SceneOptions opt;
    const bool hidden = f >= 150 && f < 160;
    if (hidden) opt.hidden = all_head;
    const SceneFrame s = makeFrame(layout, f, f / kFps, opt, rng);
    const HeadPoseEstimate e = est.process(s.candidates);
    if (hidden) {
      ASSERT_EQ(e.status, HeadPoseStatus::Predicted) << "frame " << f;
      EXPECT_FALSE(e.has_fit);
      EXPECT_EQ(e.num_valid, 0);
      EXPECT_EQ(e.frames_without_fit, static_cast<int>(f - 149));
      ASSERT_TRUE(e.pose.matrix().allFinite());
      EXPECT_FALSE(e.measured_pose.matrix().allFinite());
      max_pred_rot = std::max(max_pred_rot, rotErrDeg(e.pose, s.truth));
      max_pred_trans = std::max(max_pred_trans, transErrMm(e.pose, s.truth));
    } else if (f >= 160 && relock_frame < 0 && e.status == HeadPoseStatus::Measured) {
      relock_frame = static_cast<int>(f);
    }
    if (f >= 160 && relock_frame >= 0 && static_cast<int>(f) >= relock_frame + 3) {
      EXPECT_EQ(e.status, HeadPoseStatus::Measured);
      EXPECT_LT(rotErrDeg(e.pose, s.truth), 2.0 * kMaxRotRmsDeg * 2.0) << "frame " << f;
      EXPECT_LT(transErrMm(e.pose, s.truth), 2.0 * kMaxTransRmsMm * 2.0) << "frame " << f;
    }
  }
  std::printf(
      "[head pose] all head markers hidden 10 frames: prediction error up to %.2f deg, %.2f mm; "
      "re-locked %d frame(s) after they returned\n",
      max_pred_rot, max_pred_trans, relock_frame - 160 + 1);
  ASSERT_GE(relock_frame, 160);
  EXPECT_LT(relock_frame, 163);  // re-lock within 3 frames
}

// A constant-velocity prediction carries the velocity error of its last fit on while the head
// keeps turning; the facial candidates near the prediction hold it on the head.
TEST(HeadPose, PredictionWithAllHeadMarkersHiddenFollowsTheFacialCandidates) {
  const MarkerLayout layout = makeLayout();
  HeadPoseEstimator est(layout);
  std::mt19937 rng(5);
  double max_pred_rot = 0.0;
  for (std::uint32_t f = 0; f < 160; ++f) {
    SceneOptions opt;
    opt.facial_motion = 0.001;  // a face talking a little
    const bool hidden = f >= 150;
    if (hidden) opt.hidden = {0, 1, 2, 3, 4, 5, 6};
    const SceneFrame s = makeFrame(layout, f, f / kFps, opt, rng);
    const HeadPoseEstimate e = est.process(s.candidates);
    if (!hidden) continue;
    ASSERT_EQ(e.status, HeadPoseStatus::Predicted) << "frame " << f;
    max_pred_rot = std::max(max_pred_rot, rotErrDeg(e.pose, s.truth));
  }
  std::printf("[head pose] all head markers hidden 10 frames, facial markers moving 1 mm: prediction error up to %.2f deg\n",
              max_pred_rot);
  EXPECT_LT(max_pred_rot, 0.6);  // issue 26's limit in every frame
}

TEST(HeadPose, LostAfterTooManyFramesNeverReportsAStalePoseAndReAcquires) {
  const MarkerLayout layout = makeLayout();
  HeadPoseParams params;
  params.max_frames_without_fit = 5;
  HeadPoseEstimator est(layout, params);
  std::mt19937 rng(6);
  for (std::uint32_t f = 0; f < 80; ++f) {
    SceneOptions opt;
    const bool hidden = f >= 30 && f < 60;
    if (hidden) opt.hidden = {0, 1, 2, 3, 4, 5};  // one head marker left: no fit possible
    const SceneFrame s = makeFrame(layout, f, f / kFps, opt, rng);
    const HeadPoseEstimate e = est.process(s.candidates);
    if (f >= 30 && f < 35) {
      EXPECT_EQ(e.status, HeadPoseStatus::Predicted) << f;
    } else if (f >= 35 && f < 60) {
      ASSERT_EQ(e.status, HeadPoseStatus::Lost) << f;
      EXPECT_FALSE(est.tracking());
      EXPECT_TRUE(e.pose.matrix().array().isNaN().all());
      EXPECT_TRUE(e.angles.array().isNaN().all());
    } else {
      ASSERT_EQ(e.status, HeadPoseStatus::Measured) << f;
      EXPECT_LT(rotErrDeg(e.pose, s.truth), 1.0) << f;
      EXPECT_EQ(e.acquired, f == 0 || f == 60) << f;
    }
  }
}

TEST(HeadPose, StampGoingBackwardsResets) {
  const MarkerLayout layout = makeLayout();
  HeadPoseEstimator est(layout);
  std::mt19937 rng(7);
  for (std::uint32_t f = 0; f < 60; ++f) est.process(makeFrame(layout, f, 10.0 + f / kFps, {}, rng).candidates);
  // The bag loops: back to t = 10 s, where the head is somewhere else entirely.
  const SceneFrame s = makeFrame(layout, 0, 10.0, {}, rng);
  const HeadPoseEstimate e = est.process(s.candidates);
  EXPECT_TRUE(e.was_reset);
  EXPECT_TRUE(e.acquired);
  ASSERT_EQ(e.status, HeadPoseStatus::Measured);
  EXPECT_LT(rotErrDeg(e.pose, s.truth), 0.5);
  // Velocity starts again from zero rather than the old clip's.
  EXPECT_EQ(e.linear_velocity.norm(), 0.0);
}

TEST(HeadPose, VariableFrameIntervalsFromStamps) {
  // Frames dropped irregularly (dt of 1, 2 or 3 frame periods): the filters use the stamps.
  const MarkerLayout layout = makeLayout();
  HeadPoseEstimator est(layout);
  std::mt19937 rng(8);
  ErrorStats stats;
  std::uint32_t f = 0;
  for (int k = 0; k < 250; ++k) {
    f += 1 + static_cast<std::uint32_t>(rng() % 3 == 0) + static_cast<std::uint32_t>(rng() % 7 == 0);
    const SceneFrame s = makeFrame(layout, f, f / kFps, {}, rng);
    const HeadPoseEstimate e = est.process(s.candidates);
    ASSERT_EQ(e.status, HeadPoseStatus::Measured);
    if (k >= 30) stats.add(e.pose, s.truth);
  }
  std::printf("[head pose] irregular frame intervals: rot RMS %.3f deg, trans RMS %.3f mm\n", stats.rotRmsDeg(),
              stats.transRmsMm());
  EXPECT_LT(stats.rotRmsDeg(), kMaxRotRmsDeg);
  EXPECT_LT(stats.transRmsMm(), kMaxTransRmsMm);
}

TEST(HeadPose, CandidatesReExpressedInTheHeadFrame) {
  const MarkerLayout layout = makeLayout();
  HeadPoseEstimator est(layout);
  std::mt19937 rng(9);
  SceneFrame s;
  HeadPoseEstimate e;
  for (std::uint32_t f = 0; f < 40; ++f) {
    s = makeFrame(layout, f, f / kFps, {}, rng);
    e = est.process(s.candidates);
  }
  const CandidateFrame head = toHeadFrame(s.candidates, e.pose);
  ASSERT_EQ(head.candidates.size(), s.candidates.candidates.size());
  EXPECT_EQ(head.stamp, s.candidates.stamp);
  for (std::size_t i = 0; i < layout.markers.size(); ++i) {
    const int c = s.candidate_of_marker[i];
    ASSERT_GE(c, 0);
    const Candidate& hc = head.candidates[static_cast<std::size_t>(c)];
    EXPECT_EQ(hc.frontal_blob, s.candidates.candidates[static_cast<std::size_t>(c)].frontal_blob);
    EXPECT_EQ(hc.left_blob, s.candidates.candidates[static_cast<std::size_t>(c)].left_blob);
    // Head markers land on their neutral positions; facial markers within their few mm of expression.
    const double tol = layout.markers[i].head_marker ? 1.0e-3 : 7.0e-3;
    EXPECT_LT((hc.position - layout.markers[i].neutral_position).norm(), tol) << i;
  }
}

TEST(HeadPose, RejectsLayoutsAndParametersItCannotUse) {
  MarkerLayout layout = makeLayout(20);
  for (auto& m : layout.markers) m.head_marker = false;
  layout.markers[0].head_marker = layout.markers[1].head_marker = true;
  try {
    HeadPoseEstimator est(layout);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("head markers"), std::string::npos) << e.what();
  }
  HeadPoseParams p;
  p.search_radius = 0.0;
  try {
    HeadPoseEstimator est(makeLayout(20), p);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("search_radius"), std::string::npos) << e.what();
  }
  p = HeadPoseParams();
  p.min_markers = 2;
  EXPECT_THROW(HeadPoseEstimator(makeLayout(20), p), std::invalid_argument);
  // Table 2 in SI: 0.684 deg^2 and 1 mm^2 of measurement noise, 27 (mm/frame)^2 of velocity change.
  const auto f = defaultHeadPoseFilters();
  EXPECT_NEAR(f[kRx].measurement_variance, 0.684 * kDeg * kDeg, 1e-12);
  EXPECT_NEAR(f[kTz].measurement_variance, 1.56e-6, 1e-15);
  EXPECT_NEAR(f[kTx].process_noise_density, 27.0e-6 * std::pow(29.97, 3), 1e-9);
  EXPECT_TRUE(f[kRz].angular);
  EXPECT_FALSE(f[kTy].angular);
}

TEST(HeadPose, EmptyFramesAndNoHeadMarkersAreLostNotCrashes) {
  const MarkerLayout layout = makeLayout();
  HeadPoseEstimator est(layout);
  CandidateFrame empty;
  empty.stamp = 1.0;
  const HeadPoseEstimate e = est.process(empty);
  EXPECT_EQ(e.status, HeadPoseStatus::Lost);
  EXPECT_TRUE(e.pose.matrix().array().isNaN().all());
  // No head markers, 300 facial markers and as many ghosts: a full search every frame must never
  // lock onto a chance pattern.
  const MarkerLayout dense = makeLayout(300);
  HeadPoseEstimator dense_est(dense);
  std::mt19937 rng(10);
  SceneOptions opt;
  opt.hidden = {0, 1, 2, 3, 4, 5, 6};
  opt.ghost_ratio = 1.0;
  for (int f = 0; f < 30; ++f) {
    const SceneFrame s = makeFrame(dense, static_cast<std::uint32_t>(f), 2.0 + f / kFps, opt, rng);
    dense_est.reset();
    EXPECT_EQ(dense_est.process(s.candidates).status, HeadPoseStatus::Lost) << "frame " << f;
  }
  // Non-finite candidates are ignored, not matched.
  {
    HeadPoseEstimator fresh(layout);
    std::mt19937 r2(13);
    SceneFrame s = makeFrame(layout, 0, 3.0, {}, r2);
    Candidate nan_cand;
    nan_cand.position = Eigen::Vector3d(NAN, 0.0, 0.5);
    for (std::uint8_t col = 0; col < 4; ++col) {
      nan_cand.colour_class = col;
      s.candidates.candidates.push_back(nan_cand);
    }
    const HeadPoseEstimate e = fresh.process(s.candidates);
    ASSERT_EQ(e.status, HeadPoseStatus::Measured);
    EXPECT_EQ(e.num_valid, 7);
    EXPECT_LT(rotErrDeg(e.pose, s.truth), 0.5);
  }
  CandidateFrame bad;
  bad.stamp = NAN;
  EXPECT_THROW(est.process(bad), std::invalid_argument);
}

namespace {
// A same-colour candidate `offset` from where head marker `h` truly is (its own candidate gone):
// the decoy a facial marker or a wrong mirror match makes next to a head marker seen in one view.
void addDecoy(SceneFrame& s, const MarkerLayout& layout, int h, double offset, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Candidate c;
  c.colour_class = layout.markers[static_cast<std::size_t>(h)].colour_class;
  c.frontal_blob = -3;
  c.position = s.truth * layout.markers[static_cast<std::size_t>(h)].neutral_position +
               offset * Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
  s.candidates.candidates.push_back(c);
}
}  // namespace

// The decoy next to a missing head marker is within the search radius of its prediction; with
// seven head markers and with only four (three real ones and the decoy), the fitted head is the
// one fitted without the decoy.
TEST(HeadPose, DecoyNextToAMissingHeadMarkerDoesNotMoveTheHead) {
  const MarkerLayout layout = makeLayout();
  for (const std::vector<int>& hidden : {std::vector<int>{1}, std::vector<int>{1, 2, 3}}) {
    HeadPoseEstimator with_decoy(layout), without_decoy(layout);
    std::mt19937 rng(21), decoy_rng(22);
    double max_moved = 0.0, max_err = 0.0;
    for (std::uint32_t f = 0; f < 150; ++f) {
      SceneOptions opt;
      const bool in_window = f >= 40 && f < 110;
      if (in_window) opt.hidden = hidden;
      const SceneFrame plain = makeFrame(layout, f, f / kFps, opt, rng);
      SceneFrame decoyed = plain;
      // 2..6 mm off: beyond max_marker_residual, inside the search radius.
      if (in_window) addDecoy(decoyed, layout, hidden.front(), 0.002 + 0.004 * (f % 7) / 6.0, decoy_rng);
      const HeadPoseEstimate a = with_decoy.process(decoyed.candidates);
      const HeadPoseEstimate b = without_decoy.process(plain.candidates);
      ASSERT_EQ(a.status, HeadPoseStatus::Measured) << "frame " << f;
      ASSERT_EQ(b.status, HeadPoseStatus::Measured) << "frame " << f;
      if (!in_window) continue;
      EXPECT_EQ(a.marker_candidate[static_cast<std::size_t>(hidden.front())], -1) << "frame " << f;
      EXPECT_EQ(a.num_valid, 7 - static_cast<int>(hidden.size())) << "frame " << f;
      max_moved = std::max(max_moved, rotErrDeg(a.pose, b.pose));
      max_err = std::max(max_err, rotErrDeg(a.pose, plain.truth));
    }
    std::printf(
        "[head pose] decoy beside a missing head marker, %zu of 7 hidden: the head moved by up to %.4f deg "
        "(error up to %.3f deg)\n",
        hidden.size(), max_moved, max_err);
    EXPECT_LT(max_moved, 1e-6);
    EXPECT_LT(max_err, 0.6);
  }
}

// Three head markers left, all three consistent with one another but off by a 4 degree turn (a
// wrong match of the whole set): the wrong fit is never used. Where it is found, it is rejected
// (by the Mahalanobis gate, or else by the facial candidates, which stay where the head is) and
// the filter predicts, saying so: the pose is exactly that of an estimator that saw no head
// marker in those frames (a constant-velocity prediction of a fast turn drifts by itself, so the
// predicted frames are compared with that prediction, not with the truth). When the head
// markers come back it re-locks without a jump.
TEST(HeadPose, WrongFitIsRejectedAndTheFilterPredicts) {
  const MarkerLayout layout = makeLayout();
  HeadPoseEstimator est(layout), predicting(layout);
  std::mt19937 rng(23);
  const Eigen::Isometry3d turn = poseFromEulerZYX(Eigen::Vector3d(0.0, 4.0 * kDeg, 0.0), Eigen::Vector3d::Zero());
  double max_moved = 0.0, max_relock_err = 0.0;
  int gated = 0, rejected = 0;
  for (std::uint32_t f = 0; f < 100; ++f) {
    SceneOptions opt;
    const bool wrong = f >= 50 && f < 56;
    if (wrong) opt.hidden = {0, 1, 2, 3};
    SceneFrame s = makeFrame(layout, f, f / kFps, opt, rng);
    CandidateFrame no_head = s.candidates;
    if (wrong) {
      std::vector<Candidate> kept;
      for (Candidate& c : s.candidates.candidates) {
        if (c.frontal_blob < 4 || c.frontal_blob > 6) {  // head markers 4, 5, 6
          kept.push_back(c);
          continue;
        }
        c.position = s.truth * turn * s.truth.inverse() * c.position;
      }
      no_head.candidates = kept;
    }
    const HeadPoseEstimate e = est.process(s.candidates);
    const HeadPoseEstimate p = predicting.process(no_head);
    if (wrong) {
      ASSERT_EQ(e.status, HeadPoseStatus::Predicted) << "frame " << f;
      ASSERT_EQ(p.status, HeadPoseStatus::Predicted) << "frame " << f;
      // Rejected, or (once the prediction has drifted) no consistent head markers found at all.
      EXPECT_TRUE(e.rejection == HeadFitRejection::Gate || e.rejection == HeadFitRejection::NoFacialSupport ||
                  e.rejection == HeadFitRejection::TooFewMarkers)
          << "frame " << f << ": " << headFitRejectionName(e.rejection);
      EXPECT_EQ(e.fit_rejected, e.rejection != HeadFitRejection::TooFewMarkers) << "frame " << f;
      if (f == 50) {
        EXPECT_TRUE(e.fit_rejected);  // the first wrong fit is found, and rejected
      }
      gated += e.rejection == HeadFitRejection::Gate;
      rejected += e.fit_rejected;
      EXPECT_FALSE(e.has_fit);
      EXPECT_TRUE(e.used_marker_ids.empty());
      max_moved = std::max(max_moved, rotErrDeg(e.pose, p.pose));
    } else {
      ASSERT_EQ(e.status, HeadPoseStatus::Measured) << "frame " << f;
      EXPECT_FALSE(e.fit_rejected);
      EXPECT_EQ(e.used_marker_ids.size(), 7u);
      if (f >= 56 && f < 70) max_relock_err = std::max(max_relock_err, rotErrDeg(e.pose, s.truth));
    }
  }
  std::printf(
      "[head pose] a wrong three-marker fit in 6 frames: %d rejected (%d by the gate), the prediction moved by "
      "up to %.4f deg; error up to %.3f deg after re-locking\n",
      rejected, gated, max_moved, max_relock_err);
  EXPECT_LT(max_moved, 1e-6);
  EXPECT_LT(max_relock_err, 0.6);
}

// The head turns away by 30 degrees between two frames while only two head markers are seen: the
// prediction explains nothing (its facial markers have no candidates), so the head is lost within
// max_unsupported_frames, not after max_frames_without_fit, and found again by the full search.
TEST(HeadPose, LossIsFlaggedWhenThePredictionNoLongerExplainsTheFrame) {
  const MarkerLayout layout = makeLayout();
  HeadPoseParams params;
  HeadPoseEstimator est(layout, params);
  std::mt19937 rng(24);
  const Eigen::Isometry3d away = poseFromEulerZYX(Eigen::Vector3d(0.0, 30.0 * kDeg, 0.0), Eigen::Vector3d::Zero());
  int lost_at = -1, found_at = -1;
  for (std::uint32_t f = 0; f < 60; ++f) {
    SceneOptions opt;
    const bool turned = f >= 30;
    if (turned && f < 45) opt.hidden = {0, 1, 2, 3, 4};
    SceneFrame s = makeFrame(layout, f, f / kFps, opt, rng);
    Eigen::Isometry3d truth = s.truth;
    if (turned) {
      truth = s.truth * away;
      for (Candidate& c : s.candidates.candidates) c.position = truth * s.truth.inverse() * c.position;
    }
    const HeadPoseEstimate e = est.process(s.candidates);
    if (!turned) {
      ASSERT_EQ(e.status, HeadPoseStatus::Measured) << "frame " << f;
      continue;
    }
    if (e.status == HeadPoseStatus::Lost && lost_at < 0) lost_at = static_cast<int>(f);
    if (e.status == HeadPoseStatus::Lost) {
      EXPECT_TRUE(e.pose.matrix().array().isNaN().all());
    }
    if (e.status == HeadPoseStatus::Predicted) {
      EXPECT_LT(e.facial_support, params.min_support) << "frame " << f;
    }
    if (f >= 45 && e.status == HeadPoseStatus::Measured && found_at < 0) {
      found_at = static_cast<int>(f);
      EXPECT_TRUE(e.acquired);
    }
    if (found_at >= 0) {
      EXPECT_LT(rotErrDeg(e.pose, truth), 0.6) << "frame " << f;
    }
  }
  std::printf(
      "[head pose] a 30 degree jump with two head markers seen: lost after %d frame(s), found again %d "
      "frame(s) after the head markers returned\n",
      lost_at - 29, found_at - 44);
  ASSERT_GE(lost_at, 30);
  EXPECT_LT(lost_at, 30 + params.max_unsupported_frames);
  EXPECT_EQ(found_at, 45);
}

TEST(HeadPose, CollinearHeadMarkersAreAClearError) {
  MarkerLayout layout = makeLayout(20);
  int k = 0;
  for (auto& m : layout.markers) {
    if (!m.head_marker) continue;
    m.neutral_position = Eigen::Vector3d(-0.06 + 0.02 * k++, 0.01, 0.0);  // a row along x
  }
  try {
    HeadPoseEstimator est(layout);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("collinear"), std::string::npos) << e.what();
  }
  // Nearly collinear (2 mm off the row): no better.
  layout.markers[0].neutral_position.y() += 0.002;
  EXPECT_THROW(HeadPoseEstimator est(layout), std::invalid_argument);
}

// A layout with many head markers (an automatic one, holding rigid skin): a chance pattern of
// candidates that explains five of them with a wrong pose must not pass for the head, as five
// (min_markers_acquire) would for seven head markers; the head explaining a third of them must.
namespace {
struct ManyHeadMarkers {
  MarkerLayout layout;
  std::vector<int> head;  // layout indices of the head markers
};

ManyHeadMarkers makeManyHeadMarkerLayout(int num_head, int num_facial, unsigned seed) {
  ManyHeadMarkers out;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  // Head markers on the forehead, temples and nose bridge; facial ones below (an ellipsoid of
  // semi-axes 75, 95, 90 mm about the head centre, camera axes: y down, z away).
  auto onHead = [&](double el_low, double el_high) {
    const double az = 1.2 * u(rng);
    const double el = el_low + (el_high - el_low) * 0.5 * (u(rng) + 1.0);
    return Eigen::Vector3d(0.075 * std::sin(az) * std::cos(el), 0.095 * std::sin(el), -0.090 * std::cos(az) * std::cos(el));
  };
  for (int i = 0; i < num_head + num_facial; ++i) {
    MarkerSpec m;
    m.id = static_cast<std::uint32_t>(i);
    m.name = "m" + std::to_string(i);
    m.colour_class = static_cast<std::uint8_t>(rng() % 4);
    m.head_marker = i < num_head;
    m.neutral_position = m.head_marker ? onHead(-1.1, -0.1) : onHead(0.0, 0.9);
    if (m.head_marker) out.head.push_back(i);
    out.layout.markers.push_back(m);
  }
  return out;
}

// A 3-view candidate of the given colour at p.
Candidate threeViewCandidate(std::uint8_t colour, const Eigen::Vector3d& p) {
  Candidate c;
  c.colour_class = colour;
  c.mirrors = kMirrorLeftBit | kMirrorRightBit;
  c.position = p;
  return c;
}
}  // namespace

TEST(HeadPose, FullSearchWithManyHeadMarkersRejectsAChancePatternOfFive) {
  constexpr int kNumHead = 60;
  const ManyHeadMarkers lay = makeManyHeadMarkerLayout(kNumHead, 60, 5);
  HeadPoseParams params;
  // Every triple of head markers is a seed, whichever five the chance pattern explains.
  params.max_acquire_triples = kNumHead * (kNumHead - 1) * (kNumHead - 2) / 6;
  const Eigen::Isometry3d truth = truePose(0.8);
  // The chance pattern: 0.1 m and 30 degrees away from the head.
  const Eigen::Isometry3d wrong =
      poseFromEulerZYX(Eigen::Vector3d(0.3, -0.4, 0.2), truth.translation() + Eigen::Vector3d(0.1, 0.0, 0.0));
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 0.2e-3);
  auto noisy = [&](const Eigen::Vector3d& p) -> Eigen::Vector3d {
    Eigen::Vector3d q = p;
    for (int k = 0; k < 3; ++k) q(k) += noise(rng);
    return q;
  };
  // Candidates: the facial markers at the true pose, `head_in_view` head markers at the true pose,
  // five at the wrong pose.
  auto frameWith = [&](int head_in_view) {
    CandidateFrame f;
    for (std::size_t i = 0; i < lay.layout.markers.size(); ++i) {
      const MarkerSpec& m = lay.layout.markers[i];
      if (!m.head_marker) f.candidates.push_back(threeViewCandidate(m.colour_class, noisy(truth * m.neutral_position)));
    }
    for (int h = 0; h < head_in_view; ++h) {
      const MarkerSpec& m = lay.layout.markers[static_cast<std::size_t>(lay.head[static_cast<std::size_t>(h)])];
      f.candidates.push_back(threeViewCandidate(m.colour_class, noisy(truth * m.neutral_position)));
    }
    for (int h = kNumHead - 5; h < kNumHead; ++h) {
      const MarkerSpec& m = lay.layout.markers[static_cast<std::size_t>(lay.head[static_cast<std::size_t>(h)])];
      f.candidates.push_back(threeViewCandidate(m.colour_class, noisy(wrong * m.neutral_position)));
    }
    return f;
  };
  {
    // No true head marker in view: the five of the chance pattern are all a hypothesis explains.
    HeadPoseEstimator est(lay.layout, params);
    const HeadPoseEstimate e = est.process(frameWith(0));
    EXPECT_FALSE(e.has_fit);
    EXPECT_NE(e.status, HeadPoseStatus::Measured) << headPoseStatusName(e.status);
    if (e.has_fit) {
      EXPECT_GT(transErrMm(e.measured_pose, wrong), 10.0) << "the chance pattern passed for the head";
    }
  }
  for (int head_in_view : {kNumHead / 3, kNumHead / 2}) {
    // A third of the head markers or more explained by the true pose: the head is found.
    HeadPoseEstimator est(lay.layout, params);
    const HeadPoseEstimate e = est.process(frameWith(head_in_view));
    ASSERT_EQ(e.status, HeadPoseStatus::Measured) << head_in_view;
    EXPECT_TRUE(e.acquired);
    EXPECT_GE(e.num_valid, head_in_view) << head_in_view;
    EXPECT_LT(rotErrDeg(e.pose, truth), 0.5) << head_in_view;
    EXPECT_LT(transErrMm(e.pose, truth), 1.0) << head_in_view;
  }
}
