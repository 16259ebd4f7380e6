// MarkerTracker::placeOnRays: an estimated marker whose blob is in the image but in no candidate is
// moved onto that blob's ray when the pairing is unambiguous, and left alone otherwise.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <functional>
#include <vector>

#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/tracker.h"

using namespace mirror_mocap::core;

namespace {
constexpr double kStep = 1.0 / 30.0;
constexpr int kSide = 5;
constexpr std::size_t kHidden = 2 * kSide + 2;  // the middle of the grid
constexpr int kHiddenFrom = 40;
constexpr int kFrames = 60;
// The camera and the two virtual (mirrored) camera centres in the head frame.
const Eigen::Vector3d kCamera(0.0, 0.01, -0.6), kLeftEye(-0.3, 0.0, -0.5), kRightEye(0.3, 0.0, -0.5);

// A flat 5x5 grid of one colour, 8 mm apart (the tracker's gates are not scaled down for it).
MarkerLayout grid() {
  MarkerLayout layout;
  for (int r = 0; r < kSide; ++r) {
    for (int c = 0; c < kSide; ++c) {
      MarkerSpec s;
      s.id = static_cast<std::uint32_t>(r * kSide + c);
      s.name = "m" + std::to_string(s.id);
      s.neutral_position = Eigen::Vector3d(0.008 * (c - 2), 0.008 * (r - 2), -0.05);
      layout.markers.push_back(s);
    }
  }
  return layout;
}

// The hidden marker's truth in frame f: its neighbours stay still, it moves away from them by
// `offset` over 10 frames once hidden, so its neighbours' estimate stays at its neutral position.
Eigen::Vector3d hiddenTruth(const MarkerLayout& layout, int f, const Eigen::Vector3d& offset) {
  const double share = f < kHiddenFrom ? 0.0 : std::min(1.0, (f - kHiddenFrom + 1) / 10.0);
  return layout.markers[kHidden].neutral_position + share * offset;
}

BlobRay rayThrough(const Eigen::Vector3d& origin, const Eigen::Vector3d& point, View view, int blob) {
  BlobRay r;
  r.origin = origin;
  r.direction = (point - origin).normalized();
  r.view = view;
  r.blob = blob;
  return r;
}

// Every marker a candidate at its truth, except the hidden one from kHiddenFrom on; `rays` adds the
// frame's rays (given the hidden marker's truth) from frame rays_from on. Returns the last frame's
// output.
MarkerFrame run(const TrackerParams& params, const Eigen::Vector3d& offset,
                const std::function<std::vector<BlobRay>(const Eigen::Vector3d&)>& rays, int rays_from = kHiddenFrom) {
  const MarkerLayout layout = grid();
  MarkerTracker tracker(layout, params);
  MarkerFrame out;
  for (int f = 0; f < kFrames; ++f) {
    CandidateFrame frame;
    frame.stamp = f * kStep;
    for (std::size_t i = 0; i < layout.markers.size(); ++i) {
      if (i == kHidden && f >= kHiddenFrom) continue;
      Candidate c;
      c.position = layout.markers[i].neutral_position;
      c.frontal_blob = static_cast<int>(i);
      c.left_blob = static_cast<int>(layout.markers.size() + i);
      c.mirrors = kMirrorLeftBit;
      frame.candidates.push_back(c);
    }
    if (f >= std::max(kHiddenFrom, rays_from)) frame.rays = rays(hiddenTruth(layout, f, offset));
    out = tracker.process(frame);
  }
  return out;
}

std::vector<BlobRay> none(const Eigen::Vector3d&) { return {}; }

const Eigen::Vector3d kOffset(0.002, 0.0015, 0.001);
}  // namespace

TEST(TrackerRays, AMarkerHiddenFromTheMirrorsIsPlacedOnItsFrontalRay) {
  const MarkerLayout layout = grid();
  const Eigen::Vector3d truth = hiddenTruth(layout, kFrames - 1, kOffset);
  const MarkerFrame before = run(TrackerParams(), kOffset, none);
  const MarkerFrame after = run(TrackerParams(), kOffset, [](const Eigen::Vector3d& p) {
    return std::vector<BlobRay>{rayThrough(kCamera, p, View::Frontal, 60)};
  });
  const MarkerState& old_state = before.markers[kHidden];
  const MarkerState& s = after.markers[kHidden];
  ASSERT_EQ(old_state.status, MarkerStatus::Estimated);
  ASSERT_EQ(s.status, MarkerStatus::Estimated);
  EXPECT_EQ(old_state.views, 0);
  EXPECT_EQ(s.views, viewBit(View::Frontal));
  // Its neighbours' estimate is off by the whole offset; on the ray only the depth along it is.
  const Eigen::Vector3d direction = (truth - kCamera).normalized();
  const Eigen::Vector3d error = s.position - truth;
  const Eigen::Vector3d across = error - error.dot(direction) * direction;
  std::printf("[ rays ] hidden marker: %.3f mm off from its neighbours, %.3f mm on its frontal ray (%.4f mm across it)\n",
              1e3 * (old_state.position - truth).norm(), 1e3 * error.norm(), 1e3 * across.norm());
  EXPECT_GT((old_state.position - truth).norm(), 0.9 * kOffset.norm());
  EXPECT_LT(across.norm(), 1e-9);
  EXPECT_LT(error.norm(), 0.5 * (old_state.position - truth).norm());
  // The other markers are as they were.
  for (std::size_t i = 0; i < layout.markers.size(); ++i) {
    if (i == kHidden) continue;
    EXPECT_EQ(after.markers[i].position, before.markers[i].position) << i;
    EXPECT_EQ(after.markers[i].status, MarkerStatus::Tracked) << i;
  }
}

TEST(TrackerRays, RaysOfBothMirrorsPlaceAMarkerSeenInNoFrontalBlobWhereTheyMeet) {
  const MarkerLayout layout = grid();
  const Eigen::Vector3d truth = hiddenTruth(layout, kFrames - 1, kOffset);
  const MarkerFrame after = run(TrackerParams(), kOffset, [](const Eigen::Vector3d& p) {
    return std::vector<BlobRay>{rayThrough(kLeftEye, p, View::LeftMirror, 60), rayThrough(kRightEye, p, View::RightMirror, 61)};
  });
  const MarkerState& s = after.markers[kHidden];
  EXPECT_EQ(s.status, MarkerStatus::Estimated);
  EXPECT_EQ(s.views, viewBit(View::LeftMirror) | viewBit(View::RightMirror));
  EXPECT_LT((s.position - truth).norm(), 1e-9);
}

TEST(TrackerRays, AnAmbiguousRayIsLeftAlone) {
  // The rays come in the last frame only: placed on a ray earlier, the marker would look for it
  // around its last position there, where the pairing is no longer ambiguous.
  constexpr int kLast = kFrames - 1;
  const MarkerFrame before = run(TrackerParams(), kOffset, none);
  // A second same-colour ray of the view within 1.6 times the distance of the first.
  const MarkerFrame two_rays = run(
      TrackerParams(), kOffset,
      [](const Eigen::Vector3d& p) {
        return std::vector<BlobRay>{rayThrough(kCamera, p, View::Frontal, 60),
                                    rayThrough(kCamera, p + Eigen::Vector3d(0.0015, -0.001, 0.0), View::Frontal, 61)};
      },
      kLast);
  EXPECT_EQ(two_rays.markers[kHidden].position, before.markers[kHidden].position);
  EXPECT_EQ(two_rays.markers[kHidden].views, 0);
  // A ray passing as near a tracked neighbour as the hidden marker's estimate: it may be that
  // neighbour's blob in a view its candidate does not use.
  const Eigen::Vector3d towards_neighbour(0.004, 0.0, 0.0);
  const MarkerFrame alone = run(TrackerParams(), towards_neighbour, none);
  const MarkerFrame rival = run(
      TrackerParams(), towards_neighbour,
      [](const Eigen::Vector3d& p) { return std::vector<BlobRay>{rayThrough(kCamera, p, View::Frontal, 60)}; }, kLast);
  EXPECT_EQ(rival.markers[kHidden].position, alone.markers[kHidden].position);
  EXPECT_EQ(rival.markers[kHidden].views, 0);
  // Another colour's ray is no ray of this marker.
  const MarkerFrame other_colour = run(TrackerParams(), kOffset, [](const Eigen::Vector3d& p) {
    std::vector<BlobRay> rays{rayThrough(kCamera, p, View::Frontal, 60)};
    rays[0].colour_class = 1;
    return rays;
  });
  EXPECT_EQ(other_colour.markers[kHidden].position, before.markers[kHidden].position);
}

namespace {
// Every marker a candidate at its truth, the moving one (kHidden) too: from kHiddenFrom it moves
// by `offset` over 10 frames while its neighbours stay still, so JF judges its candidate false
// tracking and leaves it free. Returns every frame's output.
std::vector<MarkerFrame> runWithFreeCandidate(const TrackerParams& params, const Eigen::Vector3d& offset) {
  const MarkerLayout layout = grid();
  MarkerTracker tracker(layout, params);
  std::vector<MarkerFrame> out;
  for (int f = 0; f < kFrames; ++f) {
    CandidateFrame frame;
    frame.stamp = f * kStep;
    for (std::size_t i = 0; i < layout.markers.size(); ++i) {
      Candidate c;
      c.position = i == kHidden ? hiddenTruth(layout, f, offset) : layout.markers[i].neutral_position;
      c.frontal_blob = static_cast<int>(i);
      c.left_blob = static_cast<int>(layout.markers.size() + i);
      c.mirrors = kMirrorLeftBit;
      frame.candidates.push_back(c);
    }
    out.push_back(tracker.process(frame));
  }
  return out;
}
}  // namespace

TEST(TrackerRays, AMarkerWhoseFreeCandidateMovesUnlikeItsNeighboursIsPlacedOnIt) {
  // Its candidate is judged false tracking (it moves unlike its still neighbours), so no marker
  // takes it; the estimate from the neighbours stays near the neutral position, within ray_gate.
  const MarkerLayout layout = grid();
  const Eigen::Vector3d offset(0.002, 0.0015, 0.001);
  const Eigen::Vector3d truth = hiddenTruth(layout, kFrames - 1, offset);
  TrackerParams off;
  off.blob_rays = false;
  const MarkerState before = runWithFreeCandidate(off, offset).back().markers[kHidden];
  const MarkerState s = runWithFreeCandidate(TrackerParams(), offset).back().markers[kHidden];
  ASSERT_EQ(before.status, MarkerStatus::Estimated);
  ASSERT_EQ(s.status, MarkerStatus::Estimated);
  std::printf("[ rays ] free candidate: %.3f mm off from the neighbours, %.3f mm placed on it\n",
              1e3 * (before.position - truth).norm(), 1e3 * (s.position - truth).norm());
  EXPECT_GT((before.position - truth).norm(), 0.5 * offset.norm());
  EXPECT_LT((s.position - truth).norm(), 1e-9);
  EXPECT_EQ(s.views, viewBit(View::Frontal) | viewBit(View::LeftMirror));
}

TEST(TrackerRays, AMarkerPlacedOnItsCandidateFollowsItBeyondTheGateOfItsEstimate) {
  // Out of the face's plane by 8 mm, farther from the neighbours' estimate than ray_gate: found
  // again each frame around its last placed position.
  const MarkerLayout layout = grid();
  const Eigen::Vector3d offset(0.0, 0.0, -0.008);
  TrackerParams off;
  off.blob_rays = false;
  const std::vector<MarkerFrame> before = runWithFreeCandidate(off, offset);
  const std::vector<MarkerFrame> after = runWithFreeCandidate(TrackerParams(), offset);
  double worst_before = 0.0, worst_after = 0.0;
  for (int f = kHiddenFrom; f < kFrames; ++f) {
    const Eigen::Vector3d truth = hiddenTruth(layout, f, offset);
    const MarkerState& s = after[f].markers[kHidden];
    worst_before = std::max(worst_before, (before[f].markers[kHidden].position - truth).norm());
    worst_after = std::max(worst_after, (s.position - truth).norm());
    if (s.status == MarkerStatus::Estimated) {
      EXPECT_NE(s.views, 0) << f;
    }
  }
  std::printf("[ rays ] free candidate beyond the gate: worst %.3f mm from the neighbours, %.3f mm followed\n",
              1e3 * worst_before, 1e3 * worst_after);
  EXPECT_GT(worst_before, 0.006);
  EXPECT_LT(worst_after, 1e-9);
  EXPECT_EQ(after.back().markers[kHidden].status, MarkerStatus::Estimated);
  // Its neighbours are untouched.
  for (std::size_t i = 0; i < layout.markers.size(); ++i) {
    if (i == kHidden) continue;
    EXPECT_EQ(after.back().markers[i].status, MarkerStatus::Tracked) << i;
    EXPECT_EQ(after.back().markers[i].position, before.back().markers[i].position) << i;
  }
}

TEST(TrackerRays, OffGivesTheResultWithoutRays) {
  TrackerParams off;
  off.blob_rays = false;
  const MarkerFrame without = run(TrackerParams(), kOffset, none);
  const MarkerFrame ignored =
      run(off, kOffset, [](const Eigen::Vector3d& p) { return std::vector<BlobRay>{rayThrough(kCamera, p, View::Frontal, 60)}; });
  for (std::size_t i = 0; i < without.markers.size(); ++i) {
    EXPECT_EQ(ignored.markers[i].position, without.markers[i].position) << i;
    EXPECT_EQ(ignored.markers[i].status, without.markers[i].status) << i;
    EXPECT_EQ(ignored.markers[i].views, without.markers[i].views) << i;
  }
}

TEST(TrackerRays, RayGateMustBePositive) {
  TrackerParams p;
  p.ray_gate = 0.0;
  try {
    validateTrackerParams(p);
    FAIL() << "ray_gate 0 accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("ray_gate"), std::string::npos) << e.what();
  }
}
