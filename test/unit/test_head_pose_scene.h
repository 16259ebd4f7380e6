// A synthetic head-pose scene for tests (used until/besides the rig simulator): a layout of 7 rigid
// head markers (ears, nose column, forehead edges) and facial markers in 4 colour classes, a smooth
// head trajectory (+-25 deg, +-30 mm about a start pose that is not the identity), facial markers
// moving a little (expressions) or held far from the neutral face, and per frame candidates = true positions + Gaussian noise +
// ghosts.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rigid_transform.h"
#include "mirror_mocap/core/types.h"

namespace head_pose_scene {

using mirror_mocap::core::Candidate;
using mirror_mocap::core::CandidateFrame;
using mirror_mocap::core::MarkerLayout;
using mirror_mocap::core::MarkerSpec;

constexpr double kFps = 29.97;
constexpr double kDeg = M_PI / 180.0;

inline MarkerLayout makeLayout(int num_facial = 150, unsigned seed = 1) {
  MarkerLayout layout;
  // Head markers, head frame (camera axes at the neutral pose: x right, y down, z away), metres.
  const std::vector<Eigen::Vector3d> head = {
      {-0.075, 0.005, 0.010},   {0.075, 0.005, 0.010},   // ears
      {-0.072, -0.020, 0.020},  {0.072, -0.020, 0.020},  // above the ears
      {0.0, 0.030, -0.085},                              // nose column
      {-0.045, -0.065, -0.060}, {0.045, -0.065, -0.060}  // forehead edges
  };
  const int head_colours[] = {0, 1, 2, 3, 0, 1, 2};
  std::uint32_t id = 0;
  for (std::size_t i = 0; i < head.size(); ++i) {
    MarkerSpec m;
    m.id = id++;
    m.name = "head" + std::to_string(i);
    m.colour_class = static_cast<std::uint8_t>(head_colours[i]);
    m.head_marker = true;
    m.neutral_position = head[i];
    layout.markers.push_back(m);
  }
  // Facial markers on the front of an ellipsoid (semi-axes 70, 95, 90 mm) around the head centre.
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  while (static_cast<int>(layout.markers.size()) < 7 + num_facial) {
    const double az = 1.1 * u(rng), el = 0.9 * u(rng);
    MarkerSpec m;
    m.id = id++;
    m.name = "m" + std::to_string(m.id);
    m.colour_class = static_cast<std::uint8_t>(rng() % 4);
    m.neutral_position =
        Eigen::Vector3d(0.070 * std::sin(az) * std::cos(el), 0.095 * std::sin(el), -0.090 * std::cos(az) * std::cos(el));
    layout.markers.push_back(m);
  }
  return layout;
}

// Camera <- head at time t: +-25 deg about each axis, +-30 mm along each, around a start pose
// 0.55 m in front of the camera and turned by a few degrees.
inline Eigen::Isometry3d truePose(double t) {
  const Eigen::Vector3d angles(25.0 * kDeg * std::sin(2.0 * M_PI * 0.21 * t + 0.4),
                               25.0 * kDeg * std::sin(2.0 * M_PI * 0.17 * t + 1.1),
                               25.0 * kDeg * std::sin(2.0 * M_PI * 0.13 * t + 2.0));
  const Eigen::Vector3d trans(0.010 + 0.030 * std::sin(2.0 * M_PI * 0.19 * t + 0.3),
                              -0.020 + 0.030 * std::sin(2.0 * M_PI * 0.23 * t + 2.5),
                              0.55 + 0.030 * std::sin(2.0 * M_PI * 0.15 * t + 1.7));
  return mirror_mocap::core::poseFromEulerZYX(angles, trans);
}

struct SceneOptions {
  double noise_sigma = 0.2e-3;   // m, per coordinate
  double ghost_ratio = 0.5;      // false candidates per true marker
  std::vector<int> hidden;       // layout indices without a candidate this frame
  std::vector<int> replaced;     // layout indices whose candidate is a false one 3-8 mm off
  double facial_motion = 0.003;  // m: amplitude of each facial marker's motion along each axis
  double expression = 0.0;       // m: a held expression, each facial marker this far from its
                                 // neutral position (in a direction of its own)
};

struct SceneFrame {
  CandidateFrame candidates;
  Eigen::Isometry3d truth;
  std::vector<int> candidate_of_marker;  // per layout marker, its true candidate or -1
};

inline SceneFrame makeFrame(const MarkerLayout& layout, std::uint32_t frame, double stamp, const SceneOptions& opt,
                            std::mt19937& rng) {
  SceneFrame out;
  out.truth = truePose(stamp);
  out.candidates.stamp = stamp;
  out.candidates.frame = frame;
  std::normal_distribution<double> noise(0.0, opt.noise_sigma);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  auto in = [](const std::vector<int>& v, int i) { return std::find(v.begin(), v.end(), i) != v.end(); };
  out.candidate_of_marker.assign(layout.markers.size(), -1);
  for (std::size_t i = 0; i < layout.markers.size(); ++i) {
    const MarkerSpec& m = layout.markers[i];
    if (in(opt.hidden, static_cast<int>(i))) continue;
    Eigen::Vector3d p = m.neutral_position;
    if (!m.head_marker) {  // expressions: a few mm of facial motion
      p += opt.facial_motion * Eigen::Vector3d(std::sin(2.0 * M_PI * 0.7 * stamp + i),
                                               std::sin(2.0 * M_PI * 0.9 * stamp + 2.0 * i),
                                               std::sin(2.0 * M_PI * 0.5 * stamp + 3.0 * i));
      const double k = static_cast<double>(i);
      p += opt.expression * Eigen::Vector3d(std::sin(1.3 * k), std::cos(1.7 * k), std::sin(2.1 * k)).normalized();
    }
    Candidate c;
    c.colour_class = m.colour_class;
    c.frontal_blob = static_cast<std::int32_t>(i);
    c.left_blob = static_cast<std::int32_t>(1000 + i);
    c.mirrors = 1;
    c.position = out.truth * p + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    if (in(opt.replaced, static_cast<int>(i))) {
      Eigen::Vector3d dir(u(rng), u(rng), u(rng));
      c.position += dir.normalized() * (0.003 + 0.0025 * (u(rng) + 1.0));
      c.frontal_blob = -2;
    } else {
      out.candidate_of_marker[i] = static_cast<int>(out.candidates.candidates.size());
    }
    out.candidates.candidates.push_back(c);
  }
  // Ghosts: wrong mirror correspondences land anywhere around the face.
  const int ghosts = static_cast<int>(opt.ghost_ratio * static_cast<double>(layout.markers.size()));
  for (int g = 0; g < ghosts; ++g) {
    Candidate c;
    c.colour_class = static_cast<std::uint8_t>(rng() % 4);
    c.frontal_blob = -1;
    c.position = out.truth * Eigen::Vector3d(0.09 * u(rng), 0.11 * u(rng), -0.10 + 0.08 * u(rng));
    out.candidates.candidates.push_back(c);
  }
  std::shuffle(out.candidates.candidates.begin(), out.candidates.candidates.end(), rng);
  // Re-find the true candidates after the shuffle (frontal_blob = layout index).
  std::fill(out.candidate_of_marker.begin(), out.candidate_of_marker.end(), -1);
  for (std::size_t c = 0; c < out.candidates.candidates.size(); ++c) {
    const int b = out.candidates.candidates[c].frontal_blob;
    if (b >= 0) out.candidate_of_marker[static_cast<std::size_t>(b)] = static_cast<int>(c);
  }
  return out;
}

}  // namespace head_pose_scene
