#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>
#include <string>
#include <vector>

#include "mirror_mocap/core/low_rank_motion.h"

using namespace mirror_mocap::core;

namespace {
constexpr std::size_t kMarkers = 30;

// Two independent motions of a row of markers: a swell peaking at marker 10 and a slope across the
// row, with their own time courses.
std::vector<Eigen::Vector3d> twoModeFrame(int f) {
  const double a = 0.004 * std::sin(2.0 * M_PI * f / 23.0), b = 0.003 * std::cos(2.0 * M_PI * f / 41.0);
  std::vector<Eigen::Vector3d> motions(kMarkers);
  for (std::size_t i = 0; i < kMarkers; ++i) {
    const double x = static_cast<double>(i);
    motions[i] = Eigen::Vector3d(0.0, b * x / kMarkers, a * std::exp(-(x - 10.0) * (x - 10.0) / 20.0));
  }
  return motions;
}
}  // namespace

TEST(LowRankMotionModel, ReadsHiddenMarkersOffTheComponentsOfTheVisibleOnes) {
  LowRankMotionParams params;
  LowRankMotionModel model(kMarkers, params);
  const std::vector<std::uint8_t> all(kMarkers, 1);
  int f = 0;
  for (; f < params.min_frames - 1; ++f) model.addFrame(twoModeFrame(f), all);
  EXPECT_FALSE(model.ready());  // too few frames yet
  for (; f < 120; ++f) model.addFrame(twoModeFrame(f), all);
  ASSERT_TRUE(model.ready());
  // The peak of the swell and its two sides hidden: the rest of the row still shows both motions.
  std::vector<std::uint8_t> observed(kMarkers, 1);
  for (std::size_t i = 8; i <= 12; ++i) observed[i] = 0;
  double worst = 0.0;
  for (int g = 120; g < 160; ++g) {
    const std::vector<Eigen::Vector3d> truth = twoModeFrame(g);
    std::vector<Eigen::Vector3d> motions = truth;
    for (std::size_t i = 0; i < kMarkers; ++i) {
      if (!observed[i]) motions[i].setZero();
    }
    ASSERT_TRUE(model.fill(motions, observed)) << g;
    EXPECT_LT(model.misfit(), 0.0001);
    for (std::size_t i = 0; i < kMarkers; ++i) {
      if (observed[i]) {
        EXPECT_EQ(motions[i], truth[i]);  // observed markers are left as they are
      } else {
        worst = std::max(worst, (motions[i] - truth[i]).norm());
      }
    }
  }
  // The ridge shrinks the weights by about (noise / spread)² of the components: well under 0.1 mm.
  EXPECT_LT(worst, 0.0001);
}

TEST(LowRankMotionModel, GivesNothingWhereTheComponentsDoNotExplainTheVisibleMarkers) {
  LowRankMotionParams params;
  LowRankMotionModel model(kMarkers, params);
  const std::vector<std::uint8_t> all(kMarkers, 1);
  for (int f = 0; f < 100; ++f) model.addFrame(twoModeFrame(f), all);
  ASSERT_TRUE(model.ready());
  std::vector<std::uint8_t> observed(kMarkers, 1);
  observed[10] = 0;
  // A motion the learnt frames never showed: every other marker 5 mm sideways, alternately.
  std::vector<Eigen::Vector3d> motions = twoModeFrame(100);
  for (std::size_t i = 0; i < kMarkers; i += 2) motions[i].x() += 0.005;
  const Eigen::Vector3d before = motions[10];
  EXPECT_FALSE(model.fill(motions, observed));
  EXPECT_GT(model.misfit(), params.max_residual);
  EXPECT_EQ(motions[10], before);
}

TEST(LowRankMotionModel, LearnsOnlyFromFramesWhereMostMarkersWereSeenAndNoneIsMissing) {
  LowRankMotionParams params;
  LowRankMotionModel model(kMarkers, params);
  std::vector<std::uint8_t> few(kMarkers, 0);
  for (std::size_t i = 0; i < kMarkers / 2; ++i) few[i] = 1;
  for (int f = 0; f < 100; ++f) model.addFrame(twoModeFrame(f), few);
  EXPECT_EQ(model.framesLearnt(), 0u);
  const std::vector<std::uint8_t> all(kMarkers, 1);
  std::vector<Eigen::Vector3d> lost = twoModeFrame(0);
  lost[3] = Eigen::Vector3d::Constant(std::nan(""));
  model.addFrame(lost, all);
  EXPECT_EQ(model.framesLearnt(), 0u);
  model.addFrame(twoModeFrame(1), all);
  EXPECT_EQ(model.framesLearnt(), 1u);
}

TEST(LowRankMotionModel, BadParametersNameTheParameter) {
  LowRankMotionParams p;
  p.modes = -1;
  try {
    LowRankMotionModel model(kMarkers, p);
    FAIL() << "modes -1 accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("low_rank_modes"), std::string::npos) << e.what();
  }
  p = LowRankMotionParams();
  p.min_frames = p.frames + 1;
  EXPECT_THROW(LowRankMotionModel(kMarkers, p), std::invalid_argument);
  // 0 components: a model that never fills.
  p = LowRankMotionParams();
  p.modes = 0;
  LowRankMotionModel off(kMarkers, p);
  const std::vector<std::uint8_t> all(kMarkers, 1);
  for (int f = 0; f < 100; ++f) off.addFrame(twoModeFrame(f), all);
  EXPECT_FALSE(off.ready());
}
