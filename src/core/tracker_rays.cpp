// MarkerTracker::placeOnRays: estimated markers moved onto the rays of the blobs no candidate uses.
#include <cmath>
#include <limits>

#include "mirror_mocap/core/tracker.h"
#include "mirror_mocap/core/triangulation.h"

namespace mirror_mocap {
namespace core {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
// A pairing is unambiguous when no rival (another ray of the view for the marker, another marker
// for the ray) lies within this many times the distance, as in re-acquisition.
constexpr double kRayRivalRatio = 1.6;
// Rays of two or three views of one marker are met only when they pass this near their meeting
// point (metres, RMS); else the nearest ray alone is used.
constexpr double kRayMeetTolerance = 0.001;

// Squared distance of p from the ray, or infinity when p is behind its origin.
inline double rayDistance2(const BlobRay& r, const Eigen::Vector3d& p) {
  const Eigen::Vector3d w = p - r.origin;
  const double along = w.dot(r.direction);
  if (!(along > 0.0)) return kInf;
  return std::max(0.0, w.squaredNorm() - along * along);
}
}  // namespace

void MarkerTracker::placeOnRays(const CandidateFrame& frame) {
  const std::size_t n = tracks_.size();
  ray_views_.assign(n, 0);
  if (!params_.rectification || !params_.blob_rays || frame.rays.empty()) return;
  const double gate2 = params_.ray_gate * params_.ray_gate;
  const double rival2 = kRayRivalRatio * kRayRivalRatio;
  // Each estimated facial marker's nearest and second-nearest ray per view.
  ray_choice_.resize(n);
  ray_point_.resize(n);
  bool any = false;
  for (std::size_t i = 0; i < n; ++i) {
    if (!estimated_[i]) continue;
    for (RayChoice& c : ray_choice_[i]) c = {kInf, kInf, -1};
    const Eigen::Vector3d estimate = neutral_[i] + motion_[i];
    for (std::size_t k = 0; k < frame.rays.size(); ++k) {
      const BlobRay& r = frame.rays[k];
      if (r.colour_class != colour_[i] || !r.origin.allFinite() || !r.direction.allFinite()) continue;
      const double d2 = rayDistance2(r, estimate);
      RayChoice& c = ray_choice_[i][static_cast<int>(r.view)];
      if (d2 < c.d1) {
        c.d2 = c.d1;
        c.d1 = d2;
        c.ray = static_cast<std::int32_t>(k);
      } else if (d2 < c.d2) {
        c.d2 = d2;
      }
    }
    for (RayChoice& c : ray_choice_[i]) {
      if (c.ray >= 0 && c.d1 <= gate2 && c.d2 >= rival2 * c.d1) {
        any = true;
      } else {
        c.ray = -1;
      }
    }
  }
  if (!any) return;
  // A ray goes to a marker only when that marker is its nearest (tracked markers and head markers
  // count as rivals: the blob may be one of theirs, seen in a view their candidate does not use).
  const auto positionOf = [&](std::size_t j, Eigen::Vector3d* p) {
    if (valid_[j]) {
      *p = frame.candidates[assigned_[j]].position;
      return true;
    }
    if (estimated_[j]) {
      *p = neutral_[j] + motion_[j];
      return true;
    }
    return false;
  };
  for (std::size_t i = 0; i < n; ++i) {
    if (!estimated_[i]) continue;
    Ray rays[kNumViews];
    std::uint8_t views[kNumViews] = {0, 0, 0};
    int count = 0;
    double nearest2 = kInf;
    int nearest = -1;
    for (RayChoice& c : ray_choice_[i]) {
      if (c.ray < 0) continue;
      const BlobRay& r = frame.rays[c.ray];
      bool unrivalled = true;
      for (std::size_t j = 0; j < n && unrivalled; ++j) {
        if (j == i || colour_[j] != colour_[i]) continue;
        Eigen::Vector3d p;
        if (!positionOf(j, &p)) continue;
        unrivalled = rayDistance2(r, p) >= rival2 * c.d1;
      }
      if (!unrivalled) continue;
      if (c.d1 < nearest2) {
        nearest2 = c.d1;
        nearest = count;
      }
      views[count] = viewBit(r.view);
      rays[count++] = {r.origin, r.direction};
    }
    if (count == 0) continue;
    const Eigen::Vector3d estimate = neutral_[i] + motion_[i];
    Eigen::Vector3d& point = ray_point_[i];
    double rms = kInf;
    if (count >= 2 && triangulateRays(rays, count, &point, &rms) && rms <= kRayMeetTolerance &&
        (point - estimate).squaredNorm() <= gate2) {
      for (int k = 0; k < count; ++k) ray_views_[i] |= views[k];
    } else {
      // Depth from the neighbours, the rest from the image: the ray's point nearest the estimate.
      const Ray& r = rays[nearest];
      point = r.origin + r.direction.dot(estimate - r.origin) * r.direction;
      ray_views_[i] = views[nearest];
    }
  }
  // Applied after every marker has chosen, so that the rivals are the estimates of this frame.
  for (std::size_t i = 0; i < n; ++i) {
    if (ray_views_[i]) motion_[i] = ray_point_[i] - neutral_[i];
  }
}

}  // namespace core
}  // namespace mirror_mocap
