// MarkerTracker::placeOnRays: estimated markers moved onto what the image still shows of them: a
// candidate no tracked marker uses, else the rays of the blobs no candidate uses.
#include <algorithm>
#include <cmath>
#include <limits>

#include "mirror_mocap/core/tracker.h"
#include "mirror_mocap/core/triangulation.h"

namespace mirror_mocap {
namespace core {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
// A pairing is unambiguous when no rival (another ray of the view or another free candidate for the
// marker, another marker for the ray or candidate) lies within this many times the distance, as in
// re-acquisition.
constexpr double kRayRivalRatio = 1.6;
// Rays of two or three views of one marker are met only when they pass this near their meeting
// point (metres, RMS); else the nearest ray alone is used.
constexpr double kRayMeetTolerance = 0.001;
// A marker tracked or placed on an observation within the last kContinuityFrames frames looks for
// it again around that last position, carried on by its step per frame then for at most
// kMaxFollowSteps frames: a free candidate within kFollowGate ray gates of it per frame since (at
// most kMaxFollowSteps), else rays within ray_gate; never farther than kContinuityReach ray gates
// from the neighbours' estimate.
constexpr std::uint32_t kContinuityFrames = 10;
constexpr double kFollowGate = 0.3;
constexpr double kContinuityReach = 2.0;
constexpr double kMaxFollowSteps = 3.0;

// Squared distance of p from the ray, or infinity when p is behind its origin.
inline double rayDistance2(const BlobRay& r, const Eigen::Vector3d& p) {
  const Eigen::Vector3d w = p - r.origin;
  const double along = w.dot(r.direction);
  if (!(along > 0.0)) return kInf;
  return std::max(0.0, w.squaredNorm() - along * along);
}

std::uint8_t blobViewBits(const Candidate& c) {
  return static_cast<std::uint8_t>((c.frontal_blob >= 0 ? viewBit(View::Frontal) : 0) |
                                   (c.left_blob >= 0 ? viewBit(View::LeftMirror) : 0) |
                                   (c.right_blob >= 0 ? viewBit(View::RightMirror) : 0));
}
}  // namespace

bool MarkerTracker::rivalNear(std::size_t i, const CandidateFrame& frame, const BlobRay* ray, const Eigen::Vector3d& point,
                              double d2) const {
  // Tracked and head markers count as rivals: the blob may be one of theirs, seen in a view their
  // candidate does not use; estimated ones at this frame's estimates (step 6).
  const double reach2 = kRayRivalRatio * kRayRivalRatio * d2;
  for (std::size_t j = 0; j < tracks_.size(); ++j) {
    if (j == i || colour_[j] != colour_[i]) continue;
    Eigen::Vector3d p;
    if (valid_[j]) {
      p = frame.candidates[assigned_[j]].position;
    } else if (estimated_[j]) {
      p = neutral_[j] + motion_[j];
    } else {
      continue;
    }
    const double e2 = ray ? rayDistance2(*ray, p) : (p - point).squaredNorm();
    if (e2 < reach2) return true;
  }
  return false;
}

Eigen::Vector3d MarkerTracker::lastObservedNow(std::size_t i) const {
  // Its last observed position carried on by its step then, for at most kMaxFollowSteps frames.
  const double steps = std::min<double>(observed_age_[i] + 1.0, kMaxFollowSteps);
  return observed_position_[i] + steps * observed_step_[i];
}

bool MarkerTracker::followCandidate(std::size_t i, const CandidateFrame& frame, const Eigen::Vector3d& estimate,
                                    Eigen::Vector3d* point, std::uint8_t* views) const {
  // A free candidate (no valid marker uses it or its blobs; not a crossed pairing) right where the
  // marker was last seen: its own pairing, which JF judged unlike the neighbours (a marker moving
  // unlike them under a large expression). Only this near its last position: a ghost in place of
  // a missing marker, which JF rejects too, lies anywhere in the gate.
  const Eigen::Vector3d last = lastObservedNow(i);
  // The gate grows with the frames since: the farther the position is carried on, the less sure.
  const double gate = kFollowGate * params_.ray_gate * std::min<double>(observed_age_[i] + 1.0, kMaxFollowSteps);
  double c1 = kInf, c2 = kInf;
  std::int32_t best = -1;
  grid_.forEachNear(last, kRayRivalRatio * gate, colour_[i], [&](std::uint32_t c) {
    const Candidate& cand = frame.candidates[c];
    if (dominated_[c] || !blobsFree(cand)) return;
    const double d2 = (cand.position - last).squaredNorm();
    if (d2 < c1) {
      c2 = c1;
      c1 = d2;
      best = static_cast<std::int32_t>(c);
    } else if (d2 < c2) {
      c2 = d2;
    }
  });
  if (best < 0 || c1 > gate * gate || c2 < kRayRivalRatio * kRayRivalRatio * c1) return false;
  // Only where the neighbours' estimate has left the marker's path: a ghost near a well estimated
  // marker lies farther from its path than the estimate does.
  if (c1 >= (estimate - last).squaredNorm()) return false;
  const Candidate& cand = frame.candidates[best];
  if (rivalNear(i, frame, nullptr, cand.position, c1)) return false;
  *point = cand.position;
  *views = blobViewBits(cand);
  return true;
}

bool MarkerTracker::choosePlacement(std::size_t i, const CandidateFrame& frame, const Eigen::Vector3d& reference,
                                    const Eigen::Vector3d& depth_from, Eigen::Vector3d* point, std::uint8_t* views) const {
  const double gate2 = params_.ray_gate * params_.ray_gate;
  const double rival2 = kRayRivalRatio * kRayRivalRatio;
  if (frame.rays.empty()) return false;
  // The rays of the marker's blobs that no candidate uses: per view the nearest same-colour ray,
  // unrivalled.
  RayChoice choice[kNumViews];
  for (RayChoice& c : choice) c = {kInf, kInf, -1};
  for (std::size_t k = 0; k < frame.rays.size(); ++k) {
    const BlobRay& r = frame.rays[k];
    if (r.colour_class != colour_[i] || !r.origin.allFinite() || !r.direction.allFinite()) continue;
    const double d2 = rayDistance2(r, reference);
    RayChoice& c = choice[static_cast<int>(r.view)];
    if (d2 < c.d1) {
      c.d2 = c.d1;
      c.d1 = d2;
      c.ray = static_cast<std::int32_t>(k);
    } else if (d2 < c.d2) {
      c.d2 = d2;
    }
  }
  Ray rays[kNumViews];
  std::uint8_t ray_views[kNumViews] = {0, 0, 0};
  int count = 0;
  double nearest2 = kInf;
  int nearest = -1;
  for (const RayChoice& c : choice) {
    if (c.ray < 0 || c.d1 > gate2 || c.d2 < rival2 * c.d1) continue;
    const BlobRay& r = frame.rays[c.ray];
    if (rivalNear(i, frame, &r, reference, c.d1)) continue;
    if (c.d1 < nearest2) {
      nearest2 = c.d1;
      nearest = count;
    }
    ray_views[count] = viewBit(r.view);
    rays[count++] = {r.origin, r.direction};
  }
  if (count == 0) return false;
  double rms = kInf;
  if (count >= 2 && triangulateRays(rays, count, point, &rms) && rms <= kRayMeetTolerance &&
      (*point - reference).squaredNorm() <= gate2) {
    *views = 0;
    for (int k = 0; k < count; ++k) *views |= ray_views[k];
    return true;
  }
  // Depth from the neighbours, the rest from the image: the ray's point nearest their estimate.
  const Ray& r = rays[nearest];
  *point = r.origin + r.direction.dot(depth_from - r.origin) * r.direction;
  *views = ray_views[nearest];
  return true;
}

void MarkerTracker::placeOnRays(const CandidateFrame& frame) {
  const std::size_t n = tracks_.size();
  ray_views_.assign(n, 0);
  if (!params_.rectification || !params_.blob_rays) return;
  ray_point_.resize(n);
  const double reach2 = kContinuityReach * kContinuityReach * params_.ray_gate * params_.ray_gate;
  for (std::size_t i = 0; i < n; ++i) {
    if (!estimated_[i]) continue;
    const Eigen::Vector3d estimate = neutral_[i] + motion_[i];
    // Continuity: a marker on an observation lately (tracked, or placed by this step) looks for it
    // again around its last position there, which the neighbours' estimate may have left behind (a
    // marker that moves unlike its neighbours under a large expression).
    const bool recent = observed_age_[i] < kContinuityFrames;
    Eigen::Vector3d point;
    std::uint8_t views = 0;
    if (recent && followCandidate(i, frame, estimate, &point, &views) && (point - estimate).squaredNorm() <= reach2) {
      ray_point_[i] = point;
      ray_views_[i] = views;
      continue;
    }
    if (choosePlacement(i, frame, estimate, estimate, &ray_point_[i], &ray_views_[i])) continue;
    if (recent && choosePlacement(i, frame, lastObservedNow(i), estimate, &point, &views) &&
        (point - estimate).squaredNorm() <= reach2) {
      ray_point_[i] = point;
      ray_views_[i] = views;
    }
  }
  // Applied after every marker has chosen, so that the rivals are the estimates of this frame.
  for (std::size_t i = 0; i < n; ++i) {
    if (ray_views_[i]) motion_[i] = ray_point_[i] - neutral_[i];
  }
}

}  // namespace core
}  // namespace mirror_mocap
