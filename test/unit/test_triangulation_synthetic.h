// Synthetic markers for the triangulation tests and benchmark: points spread over a face-sized
// ellipsoid that moves inside the face box, seen by the rig's camera directly and in both mirrors
// (convex self-occlusion, finite mirrors, view regions), with Gaussian centroid noise.
#pragma once

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <random>
#include <set>
#include <tuple>
#include <vector>

#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/types.h"

namespace mirror_mocap {
namespace synthetic {

struct SyntheticMarker {
  Eigen::Vector3d position;
  std::uint8_t colour = 0;
  int blob[core::kNumViews] = {-1, -1, -1};  // index into the frame's blobs, -1 when not seen
};

struct SyntheticFrame {
  core::BlobFrame blobs;
  std::vector<SyntheticMarker> markers;
};

class SyntheticFace {
 public:
  SyntheticFace(const core::RigConfig& rig, int num_markers, std::uint32_t seed, int num_colours = 4) : rig_(rig), rng_(seed) {
    // Marker directions on the front part of the unit sphere, at least min_angle apart.
    std::normal_distribution<double> g(0.0, 1.0);
    std::uniform_int_distribution<int> colour(0, num_colours - 1);
    const double min_angle = 1.9 / std::sqrt(static_cast<double>(num_markers));
    int tries = 0;
    while (static_cast<int>(unit_.size()) < num_markers && tries < 200000) {
      ++tries;
      Eigen::Vector3d v(g(rng_), g(rng_), g(rng_));
      v.normalize();
      if (v.z() > 0.25) continue;  // the face: front and sides, not the back of the head
      bool ok = true;
      for (const Eigen::Vector3d& u : unit_) ok = ok && std::acos(std::min(1.0, u.dot(v))) > min_angle;
      if (!ok) continue;
      unit_.push_back(v);
      colours_.push_back(static_cast<std::uint8_t>(colour(rng_)));
    }
  }

  int size() const { return static_cast<int>(unit_.size()); }

  // A frame with a random head pose (±rotation_deg about each axis, ±translation_m) and pixel noise.
  SyntheticFrame frame(std::uint32_t index, double noise_px, double rotation_deg = 15.0, double translation_m = 0.02) {
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    std::normal_distribution<double> noise(0.0, noise_px);
    const double deg = M_PI / 180.0;
    const Eigen::Matrix3d R = (Eigen::AngleAxisd(rotation_deg * deg * u(rng_), Eigen::Vector3d::UnitY()) *
                               Eigen::AngleAxisd(rotation_deg * deg * u(rng_), Eigen::Vector3d::UnitX()) *
                               Eigen::AngleAxisd(0.5 * rotation_deg * deg * u(rng_), Eigen::Vector3d::UnitZ()))
                                  .toRotationMatrix();
    const Eigen::Vector3d centre = Eigen::Vector3d(0.0, -0.01, 0.58) + translation_m * Eigen::Vector3d(u(rng_), u(rng_), u(rng_));
    const Eigen::Vector3d semi(0.075, 0.10, 0.085);

    SyntheticFrame f;
    f.blobs.frame = index;
    f.blobs.stamp = index / rig_.fps;
    f.blobs.image_width = rig_.camera.width();
    f.blobs.image_height = rig_.camera.height();
    for (int i = 0; i < size(); ++i) {
      SyntheticMarker m;
      m.colour = colours_[i];
      // The face looks at the camera (-z): the ellipsoid's local point and its outward normal.
      const Eigen::Vector3d local = semi.cwiseProduct(unit_[i]);
      const Eigen::Vector3d local_normal = unit_[i].cwiseQuotient(semi).normalized();
      m.position = centre + R * local;
      const Eigen::Vector3d normal = R * local_normal;
      const Eigen::Vector3d eyes[core::kNumViews] = {Eigen::Vector3d::Zero(),
                                                     rig_.left_mirror.reflectPoint(Eigen::Vector3d::Zero()),
                                                     rig_.right_mirror.reflectPoint(Eigen::Vector3d::Zero())};
      for (int v = 0; v < core::kNumViews; ++v) {
        const core::View view = static_cast<core::View>(v);
        // Facing the (virtual) camera, with a grazing-angle cut like a real marker's.
        const Eigen::Vector3d to_eye = (eyes[v] - m.position).normalized();
        if (normal.dot(to_eye) < 0.15) continue;
        Eigen::Vector3d seen = m.position;
        if (view != core::View::Frontal) {
          const core::MirrorPlane& mirror = rig_.mirror(view);
          if (!mirror.seesInMirror(m.position)) continue;
          seen = mirror.reflectPoint(m.position);
        }
        if (seen.z() <= 0.0) continue;
        Eigen::Vector2d px = rig_.camera.project(seen);
        core::View region;
        if (!rig_.viewOf(px.x(), px.y(), &region) || region != view) continue;
        px += Eigen::Vector2d(noise(rng_), noise(rng_));
        core::Blob b;
        b.x = px.x();
        b.y = px.y();
        b.area = 12.0f;
        b.intensity = 0.8f;
        b.colour_class = m.colour;
        b.view = view;
        b.marker_id = i;
        m.blob[v] = static_cast<int>(f.blobs.blobs.size());
        f.blobs.blobs.push_back(b);
      }
      f.markers.push_back(m);
    }
    // Blob order must not carry the identity: shuffle, then re-index.
    std::vector<int> order(f.blobs.blobs.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = static_cast<int>(i);
    std::shuffle(order.begin(), order.end(), rng_);
    std::vector<core::Blob> shuffled(order.size());
    std::vector<int> new_index(order.size());
    for (std::size_t i = 0; i < order.size(); ++i) {
      shuffled[i] = f.blobs.blobs[order[i]];
      new_index[order[i]] = static_cast<int>(i);
    }
    f.blobs.blobs.swap(shuffled);
    for (SyntheticMarker& m : f.markers) {
      for (int& b : m.blob) {
        if (b >= 0) b = new_index[b];
      }
    }
    return f;
  }

 private:
  core::RigConfig rig_;
  std::mt19937 rng_;
  std::vector<Eigen::Vector3d> unit_;
  std::vector<std::uint8_t> colours_;
};

// The true pairs of a frame as (frontal, left, right) blob indices, -1 for a view not in the pair:
// each marker seen frontally gives a pair with each mirror that sees it, and a 3-view triple when
// both do (the keys a candidate's blobs are compared with).
inline std::set<std::tuple<int, int, int>> truePairKeys(const SyntheticFrame& frame) {
  std::set<std::tuple<int, int, int>> keys;
  for (const SyntheticMarker& m : frame.markers) {
    if (m.blob[0] < 0) continue;
    if (m.blob[1] >= 0) keys.insert({m.blob[0], m.blob[1], -1});
    if (m.blob[2] >= 0) keys.insert({m.blob[0], -1, m.blob[2]});
    if (m.blob[1] >= 0 && m.blob[2] >= 0) keys.insert({m.blob[0], m.blob[1], m.blob[2]});
  }
  return keys;
}

}  // namespace synthetic
}  // namespace mirror_mocap
