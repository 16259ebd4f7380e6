// The head pose's facial lookups (FacialCandidateIndex) give CandidateGrid's answers exactly: the
// same nearest candidate (ties included) and the same support, on faces, with duplicate and
// equidistant candidates, lookups on cell borders, non-finite candidates, and far candidates that
// make the index fall back to the grid.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "mirror_mocap/core/candidate_grid.h"
#include "mirror_mocap/core/head_pose_facial_index.h"

using namespace mirror_mocap::core;

namespace {

constexpr double kRadius = 0.004;
constexpr double kCell = 2.0 * kRadius;

// What the head pose computed through a CandidateGrid: the last visited of the nearest.
int gridNearest(const CandidateGrid& grid, const CandidateFrame& frame, const Eigen::Vector3d& p, double radius,
                std::uint8_t colour) {
  double best = radius * radius;
  int nearest = -1;
  grid.forEachNear(p, radius, colour, [&](std::uint32_t c) {
    const double d2 = (frame.candidates[c].position - p).squaredNorm();
    if (d2 <= best) {
      best = d2;
      nearest = static_cast<int>(c);
    }
  });
  return nearest;
}

bool gridAny(const CandidateGrid& grid, const CandidateFrame& frame, const Eigen::Vector3d& p, double radius,
             std::uint8_t colour) {
  bool found = false;
  grid.forEachNear(p, radius, colour, [&](std::uint32_t c) {
    if ((frame.candidates[c].position - p).squaredNorm() <= radius * radius) found = true;
  });
  return found;
}

Candidate candidate(const Eigen::Vector3d& p, std::uint8_t colour) {
  Candidate c;
  c.position = p;
  c.colour_class = colour;
  return c;
}

// A face-sized cloud of candidates of colours 0..4, with duplicates, candidates at equal distance
// from lookups on cell borders, and a few non-finite ones.
CandidateFrame makeFrame(std::mt19937& rng, int n) {
  std::uniform_real_distribution<double> x(-0.08, 0.08), y(-0.1, 0.1), z(0.5, 0.6);
  std::uniform_int_distribution<int> colour(0, 4);
  CandidateFrame frame;
  for (int i = 0; i < n; ++i) {
    const std::uint8_t c = static_cast<std::uint8_t>(colour(rng));
    const Eigen::Vector3d p(x(rng), y(rng), z(rng));
    frame.candidates.push_back(candidate(p, c));
    if (i % 17 == 0) frame.candidates.push_back(candidate(p, c));  // a duplicate
    if (i % 23 == 0) {
      // Two more at the same distance on either side of a cell border.
      const Eigen::Vector3d border(std::floor(p.x() / kCell) * kCell, p.y(), p.z());
      frame.candidates.push_back(candidate(border + Eigen::Vector3d(0.001, 0, 0), c));
      frame.candidates.push_back(candidate(border - Eigen::Vector3d(0.001, 0, 0), c));
    }
  }
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  frame.candidates.push_back(candidate(Eigen::Vector3d(nan, 0.0, 0.55), 1));
  frame.candidates.push_back(candidate(Eigen::Vector3d(0.0, inf, 0.55), 2));
  return frame;
}

// Lookups near the candidates, on their cell borders and far away, for every colour, at the
// radii the head pose uses.
std::vector<Eigen::Vector3d> lookups(std::mt19937& rng, const CandidateFrame& frame) {
  std::normal_distribution<double> jitter(0.0, 0.002);
  std::vector<Eigen::Vector3d> out;
  for (const Candidate& c : frame.candidates) {
    if (!c.position.allFinite()) continue;
    out.push_back(c.position + Eigen::Vector3d(jitter(rng), jitter(rng), jitter(rng)));
    out.push_back(Eigen::Vector3d(std::floor(c.position.x() / kCell) * kCell, c.position.y(), c.position.z()));
  }
  out.push_back(Eigen::Vector3d(1.0, 1.0, 1.0));
  out.push_back(Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()));
  return out;
}

// Compares every lookup; returns how many found a candidate (so that a test cannot pass empty).
int expectSameAnswers(const CandidateFrame& frame, const std::vector<std::uint8_t>& colours, bool dense, std::mt19937& rng) {
  CandidateGrid grid;
  grid.build(frame, kCell);
  FacialCandidateIndex index(colours);
  index.build(frame, kCell);
  EXPECT_EQ(index.dense(), dense);
  int found = 0;
  for (const Eigen::Vector3d& p : lookups(rng, frame)) {
    for (const std::uint8_t colour : colours) {
      for (const double r : {kRadius, 0.5 * kRadius}) {
        const int expected = gridNearest(grid, frame, p, r, colour);
        EXPECT_EQ(index.nearest(p, r, colour), expected) << p.transpose() << " colour " << int(colour) << " r " << r;
        EXPECT_EQ(index.anyWithin(p, r, colour), gridAny(grid, frame, p, r, colour));
        found += expected >= 0;
      }
    }
  }
  return found;
}

}  // namespace

TEST(HeadPoseFacialIndex, AnswersAsTheCandidateGridDoes) {
  std::mt19937 rng(5);
  for (int trial = 0; trial < 5; ++trial) {
    const CandidateFrame frame = makeFrame(rng, 450);
    EXPECT_GT(expectSameAnswers(frame, {0, 1, 3}, true, rng), 400);
  }
}

TEST(HeadPoseFacialIndex, FarCandidatesFallBackToTheGridWithTheSameAnswers) {
  std::mt19937 rng(6);
  CandidateFrame frame = makeFrame(rng, 300);
  // Far apart in x and y: many more columns than candidates.
  frame.candidates.push_back(candidate(Eigen::Vector3d(-40.0, -30.0, 0.55), 0));
  frame.candidates.push_back(candidate(Eigen::Vector3d(40.0, 30.0, 0.55), 0));
  frame.candidates.push_back(candidate(Eigen::Vector3d(1e300, -1e300, 0.55), 1));
  EXPECT_GT(expectSameAnswers(frame, {0, 1, 2, 3, 4}, false, rng), 400);
}

TEST(HeadPoseFacialIndex, EmptyFramesAndColoursNotIndexedFindNothing) {
  FacialCandidateIndex index({2});
  CandidateFrame frame;
  index.build(frame, kCell);
  EXPECT_EQ(index.nearest(Eigen::Vector3d(0, 0, 0.5), kRadius, 2), -1);
  frame.candidates.push_back(candidate(Eigen::Vector3d(0, 0, 0.5), 1));
  frame.candidates.push_back(candidate(Eigen::Vector3d(0.001, 0, 0.5), 2));
  index.build(frame, kCell);
  EXPECT_EQ(index.nearest(Eigen::Vector3d(0, 0, 0.5), kRadius, 2), 1);
  EXPECT_EQ(index.nearest(Eigen::Vector3d(0, 0, 0.5), kRadius, 1), -1);  // colour 1 is not looked up
  EXPECT_FALSE(index.anyWithin(Eigen::Vector3d(0, 0, 0.5), kRadius, 1));
  EXPECT_TRUE(index.anyWithin(Eigen::Vector3d(0, 0, 0.5), kRadius, 2));
}

TEST(HeadPoseFacialIndex, TiesGoToTheCandidateTheGridVisitsLast) {
  // Exactly equidistant from a lookup on a cell corner, in neighbouring cells: the grid visits
  // cell x = -1 before x = 0, whatever the y cells and the candidate order.
  const double d = std::ldexp(1.0, -9);
  const Eigen::Vector3d p(0.0, 0.0, 0.5);
  CandidateFrame frame;
  frame.candidates.push_back(candidate(p + Eigen::Vector3d(d, -d, 0.0), 3));   // cell (0, -1)
  frame.candidates.push_back(candidate(p + Eigen::Vector3d(-d, d, 0.0), 3));   // cell (-1, 0)
  frame.candidates.push_back(candidate(p + Eigen::Vector3d(-d, -d, 0.0), 3));  // cell (-1, -1)
  CandidateGrid grid;
  grid.build(frame, kCell);
  FacialCandidateIndex index({3});
  index.build(frame, kCell);
  ASSERT_TRUE(index.dense());
  EXPECT_EQ(gridNearest(grid, frame, p, kRadius, 3), 0);
  EXPECT_EQ(index.nearest(p, kRadius, 3), 0);
}
