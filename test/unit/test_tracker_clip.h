// Test clips for the tracker: ground truth of a marked face (a face-like surface with jaw, smile,
// brow and pucker motion under head motion, or the simulator's), turned into head-frame candidates
// as the triangulation would give them — noisy true candidates of markers seen frontally and in at
// least one mirror, plus ghosts from wrong same-colour pairings of a frontal blob with a mirror blob
// of another marker inside its epipolar band, with consistent 2D blob indices.
#pragma once

#include <Eigen/Geometry>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <fstream>
#include <functional>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <random>
#include <string>
#include <vector>

#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/rigid_transform.h"
#include "mirror_mocap/core/tracker.h"
#include "mirror_mocap/core/triangulation.h"
#include "mirror_mocap/core/types.h"

namespace tracker_clip {

using mirror_mocap::core::Candidate;
using mirror_mocap::core::CandidateFrame;
using mirror_mocap::core::MarkerFrame;
using mirror_mocap::core::MarkerLayout;
using mirror_mocap::core::MarkerSpec;
using mirror_mocap::core::MarkerStatus;
using mirror_mocap::core::RigConfig;
using mirror_mocap::core::View;

// One frame of ground truth in the simulator's terms.
struct Truth {
  double stamp = 0.0;
  Eigen::Isometry3d head_pose = Eigen::Isometry3d::Identity();  // camera <- head
  std::vector<Eigen::Vector3d> positions;                       // camera frame
  std::vector<Eigen::Vector3d> normals;                         // camera frame (empty: visibility given)
  std::vector<std::array<bool, 3>> visible;                     // by core::View
};

inline double smoothstep(double x) {
  x = std::min(1.0, std::max(0.0, x));
  return x * x * (3.0 - 2.0 * x);
}

// A raised-cosine bump of `width` seconds centred on `centre`.
inline double bump(double t, double centre, double width) {
  const double x = (t - centre) / width;
  return std::abs(x) >= 0.5 ? 0.0 : 0.5 * (1.0 + std::cos(2.0 * M_PI * x));
}

// A face-like surface (front of an ellipsoid with an eye region and a mouth slit) carrying
// `num_markers` Poisson-disk facial markers in 4 colour classes and 7 rigid head markers; it
// talks (jaw at syllable rate), smiles, raises brows and purses the lips while the head turns.
class SyntheticFace {
 public:
  SyntheticFace(int num_markers, std::uint32_t seed, double fps = 29.97) : fps_(fps) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> ux(-0.06, 0.06), uy(-0.085, 0.105);
    const std::array<Eigen::Vector2d, 7> head_xy = {Eigen::Vector2d(0.0, -0.082),   Eigen::Vector2d(-0.045, -0.072),
                                                    Eigen::Vector2d(0.045, -0.072), Eigen::Vector2d(-0.064, -0.02),
                                                    Eigen::Vector2d(0.064, -0.02),  Eigen::Vector2d(0.0, -0.028),
                                                    Eigen::Vector2d(0.0, 0.012)};
    for (int h = 0; h < 7; ++h) {
      MarkerSpec s;
      s.id = static_cast<std::uint32_t>(h);
      s.name = "head" + std::to_string(h);
      s.colour_class = static_cast<std::uint8_t>(h % 4);
      s.head_marker = true;
      s.neutral_position = surface(head_xy[h].x(), head_xy[h].y());
      if (h >= 5) s.neutral_position.z() -= h == 5 ? 0.008 : 0.02;  // nose bridge and tip stand out
      layout_.markers.push_back(s);
    }
    std::vector<Eigen::Vector3d> placed;
    double spacing = 0.011;
    while (static_cast<int>(placed.size()) < num_markers) {
      for (int attempt = 0; attempt < 20000 && static_cast<int>(placed.size()) < num_markers; ++attempt) {
        const double x = ux(rng), y = uy(rng);
        if (!onFace(x, y)) continue;
        const Eigen::Vector3d p = surface(x, y);
        bool ok = true;
        for (const Eigen::Vector3d& q : placed) ok = ok && (q - p).norm() >= spacing;
        for (int h = 0; h < 7 && ok; ++h) ok = (layout_.markers[h].neutral_position - p).norm() >= spacing;
        if (ok) placed.push_back(p);
      }
      spacing *= 0.95;
    }
    std::uniform_int_distribution<int> colour(0, 3);
    for (std::size_t i = 0; i < placed.size(); ++i) {
      MarkerSpec s;
      s.id = static_cast<std::uint32_t>(100 + i);
      s.name = "m" + std::to_string(i);
      s.colour_class = static_cast<std::uint8_t>(colour(rng));
      s.neutral_position = placed[i];
      layout_.markers.push_back(s);
    }
    std::uniform_real_distribution<double> phase(0.0, 2.0 * M_PI);
    for (double& p : phase_) p = phase(rng);
    neutral_pose_ = Eigen::Isometry3d::Identity();
    neutral_pose_.translation() = Eigen::Vector3d(0.0, 0.0, 0.62);
  }

  const MarkerLayout& layout() const { return layout_; }
  double minSpacing() const {
    double best = 1e9;
    for (std::size_t i = 0; i < layout_.markers.size(); ++i)
      for (std::size_t j = i + 1; j < layout_.markers.size(); ++j)
        best = std::min(best, (layout_.markers[i].neutral_position - layout_.markers[j].neutral_position).norm());
    return best;
  }

  // Expression controls at time t (seconds), each 0..1.
  struct Controls {
    double jaw = 0, smile = 0, brow = 0, pucker = 0;
  };
  // A neutral face (no facial motion; the head still moves), for initialisation.
  void setNeutral(bool neutral) { neutral_ = neutral; }

  Controls controls(double t) const {
    Controls c;
    if (neutral_) return c;
    // Syllables at ~4 Hz modulated by phrases; a wide open jaw every 9 s.
    const double phrase = 0.5 + 0.5 * std::sin(2.0 * M_PI * 0.23 * t + phase_[0]);
    const double syllable = 0.5 + 0.5 * std::sin(2.0 * M_PI * 3.9 * t + phase_[1]) * std::sin(2.0 * M_PI * 1.1 * t + phase_[2]);
    c.jaw = 0.35 * phrase * syllable;
    const double cycle = std::fmod(t, 12.0);
    c.jaw += 0.6 * bump(cycle, 2.0, 1.6);
    c.smile = bump(cycle, 5.0, 2.0);
    c.brow = bump(cycle, 7.5, 1.5) + 0.5 * bump(cycle, 5.0, 2.0);
    c.pucker = bump(cycle, 10.0, 1.8);
    c.jaw = std::min(1.0, c.jaw);
    // The clip starts on the neutral face (the layout), still for half a second.
    const double start = smoothstep((t - 0.5) / 1.0);
    c.jaw *= start;
    c.smile *= start;
    c.brow *= start;
    c.pucker *= start;
    return c;
  }

  // Head-frame position of marker i at time t.
  Eigen::Vector3d facial(std::size_t i, double t) const {
    const MarkerSpec& s = layout_.markers[i];
    const Eigen::Vector3d& p = s.neutral_position;
    if (s.head_marker) return p;
    const Controls c = controls(t);
    Eigen::Vector3d d = Eigen::Vector3d::Zero();
    // Jaw: lower face rotates about a pivot near the ears; a sharp edge at the lips.
    // Sharp between the lips, blending smoothly over the cheeks beyond the mouth corners.
    const double edge = 0.004 + 0.03 * smoothstep((std::abs(p.x()) - 0.022) / 0.015);
    const double below = smoothstep((p.y() - kMouthY) / edge + 0.5 * (edge > 0.0045 ? 1.0 : 0.0));
    const double side = 1.0 - smoothstep((std::abs(p.x()) - 0.045) / 0.03);
    const double jaw_weight = below * (0.25 + 0.75 * side);
    if (jaw_weight > 0.0) {
      const double angle = c.jaw * 12.0 * M_PI / 180.0;
      const Eigen::Vector3d pivot(0.0, 0.0, 0.04);
      const Eigen::Vector3d rotated = Eigen::AngleAxisd(angle, Eigen::Vector3d::UnitX()) * (p - pivot) + pivot;
      d += jaw_weight * (rotated - p);
    }
    // Upper lip lifts a little as the jaw opens.
    d.y() -= 0.0015 * c.jaw * (1.0 - below) * std::exp(-std::pow((p.y() - kMouthY) / 0.012, 2) - std::pow(p.x() / 0.03, 2));
    // Smile: mouth corners out, up and back; cheeks rise.
    for (const double sx : {-1.0, 1.0}) {
      const double r2 = (std::pow(p.x() - sx * 0.028, 2) + std::pow(p.y() - kMouthY, 2)) / (0.018 * 0.018);
      const double w = std::exp(-r2);
      d += c.smile * w * Eigen::Vector3d(sx * 0.006, -0.004, 0.002);
    }
    // Brows rise with the forehead.
    const double brow_weight = smoothstep((-0.02 - p.y()) / 0.02);
    d.y() -= c.brow * 0.006 * brow_weight;
    // Pucker: lips forward and inward.
    const double lips = std::exp(-(std::pow(p.x() / 0.025, 2) + std::pow((p.y() - kMouthY) / 0.015, 2)));
    d += c.pucker * lips * Eigen::Vector3d(-0.3 * p.x(), 0.0, -0.006);
    return p + d;
  }

  Eigen::Isometry3d headPose(double t) const {
    const double rx = 10.0 * M_PI / 180.0 * std::sin(2.0 * M_PI * 0.09 * t + phase_[3]);
    const double ry = 15.0 * M_PI / 180.0 * std::sin(2.0 * M_PI * 0.07 * t + phase_[4]);
    const double rz = 8.0 * M_PI / 180.0 * std::sin(2.0 * M_PI * 0.05 * t + phase_[5]);
    Eigen::Isometry3d pose = neutral_pose_;
    pose.linear() = (Eigen::AngleAxisd(rz, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(ry, Eigen::Vector3d::UnitY()) *
                     Eigen::AngleAxisd(rx, Eigen::Vector3d::UnitX()))
                        .toRotationMatrix();
    pose.translation() += Eigen::Vector3d(0.015 * std::sin(2.0 * M_PI * 0.06 * t), 0.01 * std::sin(2.0 * M_PI * 0.08 * t),
                                          0.02 * std::sin(2.0 * M_PI * 0.04 * t));
    return pose;
  }

  double fps() const { return fps_; }
  // The neutral head pose (camera <- head).
  const Eigen::Isometry3d& neutralPose() const { return neutral_pose_; }
  // Surface normal at a head-frame point (the ellipsoid's).
  static Eigen::Vector3d normal(const Eigen::Vector3d& p) {
    return Eigen::Vector3d(p.x() / (kA * kA), p.y() / (kB * kB), p.z() / (kC * kC)).normalized();
  }

  Truth truth(std::uint32_t frame) const {
    Truth out;
    out.stamp = frame / fps_;
    out.head_pose = headPose(out.stamp);
    const std::size_t n = layout_.markers.size();
    out.positions.resize(n);
    out.normals.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      out.positions[i] = out.head_pose * facial(i, out.stamp);
      const Eigen::Vector3d& p = layout_.markers[i].neutral_position;
      out.normals[i] =
          out.head_pose.linear() * Eigen::Vector3d(p.x() / (kA * kA), p.y() / (kB * kB), p.z() / (kC * kC)).normalized();
    }
    return out;
  }

 public:
  static constexpr double kA = 0.075, kB = 0.10, kC = 0.095, kMouthY = 0.05;

 private:
  static bool onFace(double x, double y) {
    if (std::pow(x / 0.06, 2) + std::pow((y - 0.01) / 0.095, 2) > 1.0) return false;
    if (std::pow(x / kA, 2) + std::pow(y / kB, 2) > 0.8) return false;
    if (std::abs(y - kMouthY) < 0.003 && std::abs(x) < 0.024) return false;  // mouth slit
    for (const double sx : {-1.0, 1.0}) {
      if (std::pow((x - sx * 0.032) / 0.015, 2) + std::pow((y + 0.012) / 0.008, 2) < 1.0) return false;  // eyes
    }
    return true;
  }
  static Eigen::Vector3d surface(double x, double y) {
    const double r = 1.0 - std::pow(x / kA, 2) - std::pow(y / kB, 2);
    return Eigen::Vector3d(x, y, -kC * std::sqrt(std::max(0.0, r)));
  }

  double fps_;
  bool neutral_ = false;
  MarkerLayout layout_;
  std::array<double, 6> phase_{};
  Eigen::Isometry3d neutral_pose_;
};

// The face's markers moved by REAL facial motion: the 41-marker AnimFace capture (cm, 60 Hz)
// with its rigid head motion removed (Kabsch on the forehead and nose markers), its neutral
// markers mapped onto the face, and each marker's displacement interpolated (normalised Gaussian
// weights) from the captured ones — from the lower-lip/chin group below the lips and the rest
// above, blended across the lip edge. The captured head motion moves the head.
class RealMotionFace {
 public:
  RealMotionFace(const SyntheticFace& face, const std::string& csv_path) : face_(face) {
    std::ifstream in(csv_path);
    if (!in) throw std::runtime_error("cannot read " + csv_path);
    std::string line;
    std::vector<std::string> names;
    while (std::getline(in, line)) {
      if (line.empty() || line[0] == '#') continue;
      std::stringstream ss(line);
      std::string cell;
      std::vector<std::string> cells;
      while (std::getline(ss, cell, ',')) cells.push_back(cell);
      if (names.empty()) {
        for (std::size_t k = 2; k + 2 < cells.size(); k += 3) names.push_back(cells[k].substr(0, cells[k].size() - 2));
        continue;
      }
      times_.push_back(std::stod(cells[1]));
      std::vector<Eigen::Vector3d> frame;
      for (std::size_t m = 0; m < names.size(); ++m) {
        // Maya: x to the subject's left, y up, z towards the viewer (cm) -> head axes (m):
        // x right in the image, y down, z away from the camera.
        frame.emplace_back(0.01 * std::stod(cells[2 + 3 * m]), -0.01 * std::stod(cells[3 + 3 * m]),
                           -0.01 * std::stod(cells[4 + 3 * m]));
      }
      frames_.push_back(frame);
    }
    if (frames_.size() < 2) throw std::runtime_error(csv_path + ": no frames");
    const auto index = [&](const std::string& n) {
      for (std::size_t m = 0; m < names.size(); ++m)
        if (names[m] == n) return m;
      throw std::runtime_error(csv_path + ": no marker " + n);
    };
    for (const char* n : {"ForeHead_M", "ForeHead_L", "ForeHead_R", "NoseTop", "NoseHead"}) rigid_.push_back(index(n));
    lower_.assign(names.size(), 0);
    for (const char* n : {"Mouth_Down", "Mouth_DownL", "Mouth_DownR", "Chin", "Chin_R1", "Chin_R2", "Chin_L1", "Chin_L2"})
      lower_[index(n)] = 1;
    both_.assign(names.size(), 0);
    for (const char* n : {"Mouth_Lend", "Mouth_Rend"}) both_[index(n)] = 1;
    // Captured neutral (frame 0) mapped onto the face: centred on the mouth, scaled so the
    // forehead-to-chin height matches.
    const std::vector<Eigen::Vector3d>& f0 = frames_[0];
    const Eigen::Vector3d mouth = 0.5 * (f0[index("Mouth_Up")] + f0[index("Mouth_Down")]);
    const double height = f0[index("Chin")].y() - f0[index("ForeHead_M")].y();
    const double scale = (0.10 - (-0.075)) / height;
    for (const Eigen::Vector3d& p : f0) {
      const Eigen::Vector2d q = scale * (p - mouth).head<2>() + Eigen::Vector2d(0.0, SyntheticFace::kMouthY);
      anchors_.push_back(q);
    }
    // Per frame: captured head motion (rigid fit frame 0 -> t) and displacements in the head frame.
    std::vector<Eigen::Vector3d> from, to;
    for (std::size_t m : rigid_) from.push_back(f0[m]);
    for (const auto& frame : frames_) {
      to.clear();
      for (std::size_t m : rigid_) to.push_back(frame[m]);
      const auto fit = mirror_mocap::core::fitRigidTransform(from, to);
      Eigen::Isometry3d motion = fit.isometry();
      // Rotate about the head centre rather than the capture origin.
      head_motion_.push_back(motion);
      std::vector<Eigen::Vector3d> d;
      const Eigen::Isometry3d inverse = motion.inverse();
      for (std::size_t m = 0; m < frame.size(); ++m) d.push_back(inverse * frame[m] - f0[m]);
      displacements_.push_back(d);
    }
    const std::size_t n = face.layout().markers.size();
    weights_upper_.resize(n);
    weights_lower_.resize(n);
    below_.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d& p = face.layout().markers[i].neutral_position;
      const double edge = 0.004 + 0.03 * smoothstep((std::abs(p.x()) - 0.022) / 0.015);
      below_[i] = smoothstep((p.y() - SyntheticFace::kMouthY) / edge + 0.5 * (edge > 0.0045 ? 1.0 : 0.0));
      weights_upper_[i].assign(anchors_.size(), 0.0);
      weights_lower_[i].assign(anchors_.size(), 0.0);
      double su = 0.0, sl = 0.0;
      for (std::size_t m = 0; m < anchors_.size(); ++m) {
        const double w = std::exp(-(anchors_[m] - p.head<2>()).squaredNorm() / (2.0 * 0.012 * 0.012)) + 1e-12;
        if (!lower_[m] || both_[m]) {
          weights_upper_[i][m] = w;
          su += w;
        }
        if (lower_[m] || both_[m]) {
          weights_lower_[i][m] = w;
          sl += w;
        }
      }
      for (double& w : weights_upper_[i]) w /= su;
      for (double& w : weights_lower_[i]) w /= sl;
    }
  }

  std::uint32_t frames(double fps) const { return static_cast<std::uint32_t>(times_.back() * fps); }
  const mirror_mocap::core::MarkerLayout& layout() const { return face_.layout(); }

  Truth truth(std::uint32_t frame) const {
    const double t = frame / face_.fps();
    // Linear interpolation between the captured samples.
    const std::size_t k = std::min<std::size_t>(
        times_.size() - 2, static_cast<std::size_t>(std::upper_bound(times_.begin(), times_.end(), t) - times_.begin()) - 1);
    const double a = std::min(1.0, std::max(0.0, (t - times_[k]) / (times_[k + 1] - times_[k])));
    Truth out;
    out.stamp = t;
    const Eigen::Isometry3d& m0 = head_motion_[k];
    const Eigen::Isometry3d& m1 = head_motion_[k + 1];
    Eigen::Isometry3d motion = Eigen::Isometry3d::Identity();
    motion.linear() = Eigen::Quaterniond(m0.linear()).slerp(a, Eigen::Quaterniond(m1.linear())).toRotationMatrix();
    motion.translation() = (1 - a) * m0.translation() + a * m1.translation();
    // Captured head motion about the head centre (its rotation and the motion of the forehead).
    Eigen::Isometry3d about_centre = Eigen::Isometry3d::Identity();
    about_centre.linear() = motion.linear();
    about_centre.translation() = motion * rigidCentre0() - motion.linear() * rigidCentre0();
    out.head_pose = face_.neutralPose() * about_centre;
    const std::size_t n = face_.layout().markers.size();
    out.positions.resize(n);
    out.normals.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      const auto& spec = face_.layout().markers[i];
      Eigen::Vector3d p = spec.neutral_position;
      if (!spec.head_marker) {
        Eigen::Vector3d up = Eigen::Vector3d::Zero(), low = Eigen::Vector3d::Zero();
        for (std::size_t m = 0; m < anchors_.size(); ++m) {
          const Eigen::Vector3d d = (1 - a) * displacements_[k][m] + a * displacements_[k + 1][m];
          up += weights_upper_[i][m] * d;
          low += weights_lower_[i][m] * d;
        }
        p += (1.0 - below_[i]) * up + below_[i] * low;
      }
      out.positions[i] = out.head_pose * p;
      out.normals[i] = out.head_pose.linear() * SyntheticFace::normal(spec.neutral_position);
    }
    return out;
  }

 private:
  Eigen::Vector3d rigidCentre0() const {
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (std::size_t m : rigid_) c += frames_[0][m];
    return c / static_cast<double>(rigid_.size());
  }

  const SyntheticFace& face_;
  std::vector<double> times_;
  std::vector<std::vector<Eigen::Vector3d>> frames_;
  std::vector<std::size_t> rigid_;
  std::vector<std::uint8_t> lower_, both_;
  std::vector<Eigen::Vector2d> anchors_;
  std::vector<Eigen::Isometry3d> head_motion_;
  std::vector<std::vector<Eigen::Vector3d>> displacements_;
  std::vector<std::vector<double>> weights_upper_, weights_lower_;
  std::vector<double> below_;
};

struct CandidateOptions {
  double noise_sigma = 0.00015;       // metres per axis (3D RMS ~0.26 mm)
  double band_px = 1.5;               // epipolar band half width for ghost pairings
  double ghost_ratio = 0.8;           // at most this many ghosts per marker (random subset)
  double drop_probability = 0.01;     // per view per frame: a blob disappears (occlusion, colour error)...
  double recover_probability = 0.25;  // ...and comes back
  double min_facing = 0.17;           // cos of the steepest angle a view still sees a marker at
  std::uint32_t seed = 7;
  // Instead of synthesising candidates: project the markers into the three views (blobs with
  // centroid noise, inside each view's image region) and run the core triangulation on them.
  bool triangulate = false;
  double centroid_sigma_px = 0.15;
};

// Candidates of consecutive frames, with the hidden truth of each candidate (marker index or -1).
class CandidateSynthesiser {
 public:
  CandidateSynthesiser(const RigConfig& rig, const CandidateOptions& options, std::size_t num_markers)
      : rig_(rig), options_(options), rng_(options.seed), dropped_(num_markers, {false, false, false}) {}

  CandidateFrame make(const Truth& truth, std::uint32_t frame, const std::vector<std::uint8_t>& colours,
                      std::vector<int>* truth_of_candidate = nullptr, std::size_t* num_ghosts = nullptr) {
    const std::size_t n = truth.positions.size();
    std::uniform_real_distribution<double> u01(0.0, 1.0);
    std::normal_distribution<double> noise(0.0, options_.noise_sigma);
    const Eigen::Vector3d virtual_camera[3] = {Eigen::Vector3d::Zero(), rig_.left_mirror.reflectPoint(Eigen::Vector3d::Zero()),
                                               rig_.right_mirror.reflectPoint(Eigen::Vector3d::Zero())};
    std::vector<std::array<bool, 3>> seen(n);
    std::vector<std::array<int, 3>> blob(n, {-1, -1, -1});
    std::array<int, 3> next_blob = {0, 0, 0};
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d& p = truth.positions[i];
      for (int v = 0; v < 3; ++v) {
        bool geometric;
        if (!truth.normals.empty()) {
          const Eigen::Vector3d to_camera = (virtual_camera[v] - p).normalized();
          geometric = truth.normals[i].dot(to_camera) > options_.min_facing;
          if (v == 1) geometric = geometric && rig_.left_mirror.seesInMirror(p);
          if (v == 2) geometric = geometric && rig_.right_mirror.seesInMirror(p);
        } else {
          geometric = truth.visible[i][v];
        }
        bool& gone = dropped_[i][v];
        gone = gone ? u01(rng_) > options_.recover_probability : u01(rng_) < options_.drop_probability;
        seen[i][v] = geometric && !gone;
        if (seen[i][v] && !options_.triangulate) blob[i][v] = next_blob[v]++;
      }
    }
    if (options_.triangulate) return triangulated(truth, frame, colours, seen, truth_of_candidate, num_ghosts);
    // Blob indices shuffled within each view (the extraction's order knows nothing of markers).
    for (int v = 0; v < 3; ++v) {
      std::vector<int> perm(next_blob[v]);
      for (int k = 0; k < next_blob[v]; ++k) perm[k] = k;
      std::shuffle(perm.begin(), perm.end(), rng_);
      for (std::size_t i = 0; i < n; ++i) {
        if (blob[i][v] >= 0) blob[i][v] = perm[blob[i][v]];
      }
    }
    CandidateFrame out;
    out.stamp = truth.stamp;
    out.frame = frame;
    const Eigen::Isometry3d head_from_camera = truth.head_pose.inverse();
    std::vector<int> hidden;
    auto add = [&](const Eigen::Vector3d& camera_point, std::uint8_t colour, int f, int l, int r, int who) {
      Candidate c;
      c.position = head_from_camera * (camera_point + Eigen::Vector3d(noise(rng_), noise(rng_), noise(rng_)));
      c.colour_class = colour;
      c.frontal_blob = f;
      c.left_blob = l;
      c.right_blob = r;
      c.mirrors = static_cast<std::uint8_t>((l >= 0 ? 1 : 0) | (r >= 0 ? 2 : 0));
      out.candidates.push_back(c);
      hidden.push_back(who);
    };
    for (std::size_t i = 0; i < n; ++i) {
      if (seen[i][0] && (seen[i][1] || seen[i][2])) {
        add(truth.positions[i], colours[i], blob[i][0], blob[i][1], blob[i][2], static_cast<int>(i));
      }
    }
    const std::size_t num_true = out.candidates.size();
    // Ghosts: frontal ray of a against the mirrored ray of b, inside the band and the face box.
    struct Ghost {
      Eigen::Vector3d p;
      std::uint8_t colour;
      int f, l, r;
    };
    std::vector<Ghost> ghosts;
    const double f_px = rig_.camera.fx();
    for (std::size_t a = 0; a < n; ++a) {
      if (!seen[a][0]) continue;
      const Eigen::Vector3d da = truth.positions[a].normalized();
      for (std::size_t b = 0; b < n; ++b) {
        if (b == a || colours[b] != colours[a]) continue;
        for (int v = 1; v <= 2; ++v) {
          if (!seen[b][v]) continue;
          const Eigen::Vector3d& o2 = virtual_camera[v];
          const Eigen::Vector3d db = (truth.positions[b] - o2).normalized();
          // Closest points of the lines s·da and o2 + u·db.
          const double bd = da.dot(db);
          const double denom = 1.0 - bd * bd;
          if (denom < 1e-9) continue;
          const double e = da.dot(o2), g = db.dot(o2);
          const double s = (e - bd * g) / denom;
          const double u = (bd * e - g) / denom;
          if (s <= 0.0 || u <= 0.0) continue;
          const Eigen::Vector3d p1 = s * da, p2 = o2 + u * db;
          const Eigen::Vector3d mid = 0.5 * (p1 + p2);
          if ((p1 - p2).norm() * f_px / mid.z() > options_.band_px) continue;
          if (!rig_.face_box.contains(mid)) continue;
          ghosts.push_back({mid, colours[a], blob[a][0], v == 1 ? blob[b][1] : -1, v == 2 ? blob[b][2] : -1});
        }
      }
    }
    std::shuffle(ghosts.begin(), ghosts.end(), rng_);
    const std::size_t keep = std::min(ghosts.size(), static_cast<std::size_t>(options_.ghost_ratio * n));
    for (std::size_t k = 0; k < keep; ++k) add(ghosts[k].p, ghosts[k].colour, ghosts[k].f, ghosts[k].l, ghosts[k].r, -1);
    if (num_ghosts) *num_ghosts = keep;
    // Candidates in no particular order either.
    std::vector<std::size_t> order(out.candidates.size());
    for (std::size_t k = 0; k < order.size(); ++k) order[k] = k;
    std::shuffle(order.begin(), order.end(), rng_);
    CandidateFrame shuffled = out;
    std::vector<int> hidden_shuffled(order.size());
    for (std::size_t k = 0; k < order.size(); ++k) {
      shuffled.candidates[k] = out.candidates[order[k]];
      hidden_shuffled[k] = hidden[order[k]];
    }
    (void)num_true;
    if (truth_of_candidate) *truth_of_candidate = hidden_shuffled;
    return shuffled;
  }

 private:
  CandidateFrame triangulated(const Truth& truth, std::uint32_t frame, const std::vector<std::uint8_t>& colours,
                              const std::vector<std::array<bool, 3>>& seen, std::vector<int>* truth_of_candidate,
                              std::size_t* num_ghosts) {
    if (!triangulator_) triangulator_ = std::make_unique<mirror_mocap::core::CandidateTriangulator>(rig_);
    std::normal_distribution<double> noise(0.0, options_.centroid_sigma_px);
    mirror_mocap::core::BlobFrame blobs;
    blobs.stamp = truth.stamp;
    blobs.frame = frame;
    blobs.image_width = rig_.camera.width();
    blobs.image_height = rig_.camera.height();
    std::vector<int> owner;
    for (std::size_t i = 0; i < truth.positions.size(); ++i) {
      for (int v = 0; v < 3; ++v) {
        if (!seen[i][v]) continue;
        const Eigen::Vector3d& p = truth.positions[i];
        const Eigen::Vector3d seen_at = v == 0 ? p : (v == 1 ? rig_.left_mirror : rig_.right_mirror).reflectPoint(p);
        const Eigen::Vector2d px = rig_.camera.project(seen_at) + Eigen::Vector2d(noise(rng_), noise(rng_));
        if (!rig_.view_regions[v].contains(px.x(), px.y())) continue;
        mirror_mocap::core::Blob b;
        b.x = px.x();
        b.y = px.y();
        b.area = 12.0f;
        b.colour_class = colours[i];
        b.view = static_cast<View>(v);
        b.marker_id = static_cast<std::int32_t>(i);
        blobs.blobs.push_back(b);
      }
    }
    std::shuffle(blobs.blobs.begin(), blobs.blobs.end(), rng_);
    CandidateFrame camera;
    triangulator_->triangulate(blobs, camera);
    CandidateFrame out = camera;
    const Eigen::Isometry3d head_from_camera = truth.head_pose.inverse();
    std::vector<int> hidden;
    std::size_t ghosts = 0;
    for (Candidate& c : out.candidates) {
      c.position = head_from_camera * c.position;
      const int f = blobs.blobs[c.frontal_blob].marker_id;
      bool same = true;
      for (const int m : {c.left_blob, c.right_blob}) same = same && (m < 0 || blobs.blobs[m].marker_id == f);
      hidden.push_back(same ? f : -1);
      ghosts += same ? 0 : 1;
    }
    out.stamp = truth.stamp;
    out.frame = frame;
    if (truth_of_candidate) *truth_of_candidate = hidden;
    if (num_ghosts) *num_ghosts = ghosts;
    return out;
  }

  std::unique_ptr<mirror_mocap::core::CandidateTriangulator> triangulator_;
  RigConfig rig_;
  CandidateOptions options_;
  std::mt19937 rng_;
  std::vector<std::array<bool, 3>> dropped_;
};

// What a clip's tracking came to, against the truth.
struct ClipReport {
  std::size_t frames = 0;
  std::size_t markers = 0;
  std::size_t missing_outputs = 0;                // marker absent from the frame, LOST, or NaN
  std::size_t identity_swaps = 0;                 // closer to another marker's truth for > 3 frames in a row
  double tracked_rms = 0.0, estimated_rms = 0.0;  // metres
  std::size_t tracked = 0, estimated = 0;
  double false_tracking_rate = 0.0;  // per frame, fraction of markers
  double conflict_rate = 0.0;
  double estimated_rate = 0.0;
  double ghosts_per_marker = 0.0;
  double candidates_per_marker = 0.0;
  std::vector<double> derailed_fraction;  // per frame: markers more than `derail_distance` off
  double max_estimated_error = 0.0;
  double seconds = 0.0;  // time spent in MarkerTracker::process
  struct Event {
    std::uint32_t frame;
    std::size_t marker;
    std::size_t other;
    int status;
    double error;
  };
  std::vector<Event> swaps;  // the first frame of each identity swap
};

inline double derailedAt(const ClipReport& r, double fraction_of_clip) {
  if (r.derailed_fraction.empty()) return 0.0;
  const std::size_t k =
      std::min(r.derailed_fraction.size() - 1, static_cast<std::size_t>(fraction_of_clip * r.derailed_fraction.size()));
  return r.derailed_fraction[k];
}

using TruthSource = std::function<Truth(std::uint32_t)>;

inline ClipReport runClip(const MarkerLayout& layout, const TruthSource& truth_of, std::uint32_t num_frames, const RigConfig& rig,
                          const mirror_mocap::core::TrackerParams& params, const CandidateOptions& options,
                          double derail_distance = 0.004, std::uint32_t first_frame = 0) {
  mirror_mocap::core::MarkerTracker tracker(layout, params);
  CandidateSynthesiser synth(rig, options, layout.markers.size());
  std::vector<std::uint8_t> colours;
  for (const MarkerSpec& s : layout.markers) colours.push_back(s.colour_class);
  const std::size_t n = layout.markers.size();
  ClipReport r;
  r.markers = n;
  std::vector<int> swap_run(n, 0);
  std::vector<std::uint8_t> swapped(n, 0);
  std::vector<Eigen::Vector3d> truth_head(n);
  double tracked_sq = 0.0, estimated_sq = 0.0;
  double false_tracking = 0.0, conflicts = 0.0, estimated_markers = 0.0, ghosts = 0.0, candidates = 0.0;
  for (std::uint32_t f = 0; f < num_frames; ++f) {
    const Truth truth = truth_of(first_frame + f);
    std::size_t num_ghosts = 0;
    const CandidateFrame cands = synth.make(truth, f, colours, nullptr, &num_ghosts);
    ghosts += num_ghosts;
    candidates += cands.candidates.size();
    const auto start = std::chrono::steady_clock::now();
    const MarkerFrame out = tracker.process(cands);
    r.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    const Eigen::Isometry3d head_from_camera = truth.head_pose.inverse();
    for (std::size_t i = 0; i < n; ++i) truth_head[i] = head_from_camera * truth.positions[i];
    std::size_t derailed = 0;
    if (out.markers.size() != n) {
      r.missing_outputs += n;
      continue;
    }
    for (std::size_t i = 0; i < n; ++i) {
      const auto& m = out.markers[i];
      if (m.id != layout.markers[i].id || m.status == MarkerStatus::Lost || !m.position.allFinite()) {
        ++r.missing_outputs;
        ++derailed;
        continue;
      }
      const double err = (m.position - truth_head[i]).norm();
      if (m.status == MarkerStatus::Tracked) {
        tracked_sq += err * err;
        ++r.tracked;
      } else {
        estimated_sq += err * err;
        ++r.estimated;
        r.max_estimated_error = std::max(r.max_estimated_error, err);
      }
      if (err > derail_distance) ++derailed;
      // Identity: is another marker's truth closer than its own?
      bool other_closer = false;
      std::size_t other = i;
      for (std::size_t j = 0; j < n && !other_closer; ++j) {
        if (j != i && (m.position - truth_head[j]).norm() < err) {
          other_closer = true;
          other = j;
        }
      }
      swap_run[i] = other_closer ? swap_run[i] + 1 : 0;
      if (swap_run[i] > 3 && !swapped[i]) {
        swapped[i] = 1;
        ++r.identity_swaps;
        r.swaps.push_back({f, i, other, static_cast<int>(m.status), err});
      }
      if (!other_closer) swapped[i] = 0;
    }
    r.derailed_fraction.push_back(static_cast<double>(derailed) / n);
    false_tracking += static_cast<double>(out.num_false_tracking) / n;
    conflicts += static_cast<double>(out.num_conflicts) / n;
    estimated_markers += static_cast<double>(out.num_estimated) / n;
    ++r.frames;
  }
  r.tracked_rms = r.tracked ? std::sqrt(tracked_sq / r.tracked) : 0.0;
  r.estimated_rms = r.estimated ? std::sqrt(estimated_sq / r.estimated) : 0.0;
  const double frames = std::max<std::size_t>(1, r.frames);
  r.false_tracking_rate = false_tracking / frames;
  r.conflict_rate = conflicts / frames;
  r.estimated_rate = estimated_markers / frames;
  r.ghosts_per_marker = ghosts / frames / n;
  r.candidates_per_marker = candidates / frames / n;
  return r;
}

}  // namespace tracker_clip
