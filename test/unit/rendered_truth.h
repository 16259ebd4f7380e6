// Ground truth of the physically rendered clip (shared data rendered/blender_jaw/truth.json, read
// with OpenCV's JSON FileStorage) and what the project derives from it: the rig (camera, mirrors,
// view regions, face box) and the marker layout of the first frame. Used by the rendered-footage
// tests, which also check that the committed fixtures (test/fixtures/blender_jaw/) match it.
#pragma once

#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rig.h"

namespace rendered_truth {

inline std::string clipDir() { return MIRROR_MOCAP_SHARED_DATA_DIR "/rendered/blender_jaw"; }
// The clip is too large for the checkout: it lies in the shared data folder beside it, and
// the tests on it skip, naming the folder, where it is absent.
constexpr const char* kClipMissing = "needs ../shared/data/rendered/blender_jaw (not beside this checkout)";
inline bool clipPresent(const std::string& truth_file = clipDir() + "/truth.json") { return std::ifstream(truth_file).good(); }
inline std::string fixtureDir() { return MIRROR_MOCAP_SOURCE_DIR "/test/fixtures/blender_jaw"; }
inline std::string framePath(int k) {
  char name[32];
  std::snprintf(name, sizeof(name), "/frame_%05d.png", k);
  return clipDir() + name;
}

struct TruthMirror {
  std::string side;  // "left" (-x) or "right" (+x)
  Eigen::Vector3d centre, normal;
  double distance = 0.0, width = 0.0, height = 0.0;
};

struct TruthMarker {
  int id = 0;
  int colour = 0;
  bool head = false;
};

struct TruthFrame {
  double t = 0.0;
  std::vector<Eigen::Vector3d> markers;  // camera frame, metres
  Eigen::Matrix3d head_R;
  Eigen::Vector3d head_t;
  // Per marker, per project view (Frontal, LeftMirror, RightMirror): ray to the centre unblocked.
  std::vector<std::array<bool, 3>> visible;

  // The markers in the head frame, R^T (X - t): what the tracker outputs.
  std::vector<Eigen::Vector3d> markersInHeadFrame() const {
    std::vector<Eigen::Vector3d> head(markers.size());
    for (std::size_t i = 0; i < markers.size(); ++i) head[i] = head_R.transpose() * (markers[i] - head_t);
    return head;
  }
};

struct Truth {
  int width = 0, height = 0;
  std::array<double, 9> K{};
  std::array<double, 5> dist{};
  TruthMirror left, right;
  std::vector<TruthMarker> markers;
  std::vector<TruthFrame> frames;
};

inline Eigen::Vector3d vec3(const cv::FileNode& n) { return {double(n[0]), double(n[1]), double(n[2])}; }

inline Truth loadTruth(const std::string& path = clipDir() + "/truth.json") {
  cv::FileStorage fs(path, cv::FileStorage::READ | cv::FileStorage::FORMAT_JSON);
  if (!fs.isOpened()) throw std::runtime_error("cannot read " + path);
  Truth t;
  t.width = int(fs["image"][0]);
  t.height = int(fs["image"][1]);
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) t.K[3 * r + c] = double(fs["K"][r][c]);
  for (int i = 0; i < 5; ++i) t.dist[i] = double(fs["dist"][i]);
  // truth.json's mirrors[] order is its own (mirrors[0] is the right one); the visibility flags
  // follow that order, so remember which index is which side.
  int left_index = -1, right_index = -1;
  const cv::FileNode mirrors = fs["mirrors"];
  for (int i = 0; i < int(mirrors.size()); ++i) {
    TruthMirror m;
    m.side = mirrors[i]["side"].string();
    m.centre = vec3(mirrors[i]["centre"]);
    m.normal = vec3(mirrors[i]["normal"]);
    m.distance = double(mirrors[i]["distance"]);
    m.width = double(mirrors[i]["width"]);
    m.height = double(mirrors[i]["height"]);
    if (m.side == "left") {
      t.left = m;
      left_index = i;
    } else if (m.side == "right") {
      t.right = m;
      right_index = i;
    }
  }
  if (left_index < 0 || right_index < 0) throw std::runtime_error(path + ": needs a left and a right mirror");
  for (const auto& n : fs["markers"]) t.markers.push_back({int(n["id"]), int(n["colour"]), int(n["head"]) != 0});
  for (std::size_t i = 0; i < t.markers.size(); ++i)
    if (t.markers[i].id != int(i)) throw std::runtime_error(path + ": marker ids are not 0..N-1 in order");
  for (const auto& f : fs["frames"]) {
    TruthFrame tf;
    tf.t = double(f["t"]);
    for (const auto& p : f["markers"]) tf.markers.push_back(vec3(p));
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) tf.head_R(r, c) = double(f["head_R"][r][c]);
    tf.head_t = vec3(f["head_t"]);
    for (const auto& v : f["visible"])
      tf.visible.push_back({int(v[0]) != 0, int(v[1 + left_index]) != 0, int(v[1 + right_index]) != 0});
    if (tf.markers.size() != t.markers.size() || tf.visible.size() != t.markers.size())
      throw std::runtime_error(path + ": a frame's marker count differs from markers[]");
    t.frames.push_back(std::move(tf));
  }
  return t;
}

inline mirror_mocap::core::MirrorPlane mirrorOf(const TruthMirror& m) {
  return mirror_mocap::core::MirrorPlane(m.side, m.normal, m.distance, m.centre, m.width, m.height);
}

// Where marker X is seen in view v (pixels; no distortion in this clip).
inline Eigen::Vector2d projectInView(const Truth& t, const Eigen::Vector3d& X, int view) {
  Eigen::Vector3d p = X;
  if (view != 0) {
    const TruthMirror& m = view == 1 ? t.left : t.right;
    p = X - 2.0 * (m.normal.dot(X) + m.distance) * m.normal;
  }
  return {t.K[0] * p.x() / p.z() + t.K[1] * p.y() / p.z() + t.K[2], t.K[4] * p.y() / p.z() + t.K[5]};
}

// truth.json's visibility is the ray's: a marker seen in a mirror may still project outside the
// image (the mirrors reach beyond the frame). A view sample counts as visible when the ray is
// unblocked and the marker's whole blob (its centre 2 px or more inside) is in the image.
constexpr double kImageMarginPx = 2.0;
inline bool visibleInImage(const Truth& t, const TruthFrame& f, std::size_t marker, int view) {
  if (!f.visible[marker][view]) return false;
  const Eigen::Vector2d p = projectInView(t, f.markers[marker], view);
  return p.x() >= kImageMarginPx - 0.5 && p.y() >= kImageMarginPx - 0.5 && p.x() <= t.width - 0.5 - kImageMarginPx &&
         p.y() <= t.height - 0.5 - kImageMarginPx;
}

// The rig of the clip: its camera (zero distortion), its mirrors; view borders in the middle of the
// dark gaps between where the markers appear over the whole clip; the face box: the markers' extent
// over the clip plus 3 cm (as the default rig's, which holds the face's full range of motion + 3 cm).
inline mirror_mocap::core::RigConfig rigFromTruth(const Truth& t) {
  using namespace mirror_mocap::core;
  RigConfig rig;
  rig.fps = 29.97;
  rig.camera = CameraModel(t.width, t.height, t.K, t.dist);
  rig.left_mirror = mirrorOf(t.left);
  rig.right_mirror = mirrorOf(t.right);
  const double inf = std::numeric_limits<double>::infinity();
  double left_max = -inf, frontal_min = inf, frontal_max = -inf, right_min = inf;
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(inf), hi = -lo;
  for (const auto& f : t.frames)
    for (std::size_t i = 0; i < f.markers.size(); ++i) {
      lo = lo.cwiseMin(f.markers[i]);
      hi = hi.cwiseMax(f.markers[i]);
      if (visibleInImage(t, f, i, 0)) {
        const double x = projectInView(t, f.markers[i], 0).x();
        frontal_min = std::min(frontal_min, x);
        frontal_max = std::max(frontal_max, x);
      }
      if (visibleInImage(t, f, i, 1)) left_max = std::max(left_max, projectInView(t, f.markers[i], 1).x());
      if (visibleInImage(t, f, i, 2)) right_min = std::min(right_min, projectInView(t, f.markers[i], 2).x());
    }
  if (!(left_max < frontal_min && frontal_max < right_min)) throw std::runtime_error("views overlap in the image");
  const double left_border = std::round(0.5 * (left_max + frontal_min));
  const double right_border = std::round(0.5 * (frontal_max + right_min));
  rig.view_regions[int(View::Frontal)] = {left_border, 0.0, right_border, double(t.height)};
  rig.view_regions[int(View::LeftMirror)] = {0.0, 0.0, left_border, double(t.height)};
  rig.view_regions[int(View::RightMirror)] = {right_border, 0.0, double(t.width), double(t.height)};
  const Eigen::Vector3d margin = Eigen::Vector3d::Constant(0.03);
  rig.face_box.min = ((lo - margin) * 100.0).array().floor() / 100.0;
  rig.face_box.max = ((hi + margin) * 100.0).array().ceil() / 100.0;
  return rig;
}

// Names of the 7 rigid head markers, ids 300..306 in the order the clip's README lists them.
inline const char* headMarkerName(int k) {
  static const char* names[7] = {"nasion",         "nose_bridge", "forehead_left", "forehead_centre",
                                 "forehead_right", "temple_left", "temple_right"};
  return k >= 0 && k < 7 ? names[k] : "head";
}

// The layout of frame 0: head frame = the head's pose in frame 0 (p_head = R0^T (X0 - t0)), so the
// head pose of frame k in this frame is the truth's T_k T_0^-1 ... composed with T_0.
inline mirror_mocap::core::MarkerLayout layoutFromTruth(const Truth& t) {
  mirror_mocap::core::MarkerLayout layout;
  const TruthFrame& f0 = t.frames.at(0);
  int head_seen = 0;
  for (const auto& m : t.markers) {
    mirror_mocap::core::MarkerSpec s;
    s.id = static_cast<std::uint32_t>(m.id);
    s.colour_class = static_cast<std::uint8_t>(m.colour);
    s.head_marker = m.head;
    char name[16];
    std::snprintf(name, sizeof(name), "m%03d", m.id);
    s.name = m.head ? headMarkerName(head_seen++) : name;
    s.neutral_position = f0.head_R.transpose() * (f0.markers[m.id] - f0.head_t);
    layout.markers.push_back(s);
  }
  return layout;
}

// Decoded frames, BGR, read once per test binary.
inline const std::vector<cv::Mat>& frames() {
  static const std::vector<cv::Mat> images = [] {
    std::vector<cv::Mat> v;
    // Up to the first frame number with no file (imread would warn about the missing one).
    for (int k = 0; std::filesystem::exists(framePath(k)); ++k) {
      cv::Mat img = cv::imread(framePath(k), cv::IMREAD_COLOR);
      if (img.empty()) break;
      v.push_back(img);
    }
    return v;
  }();
  return images;
}

inline const Truth& truth() {
  static const Truth t = loadTruth();
  return t;
}

}  // namespace rendered_truth

// First statement of a test on the clip (GTEST_SKIP returns from the test body itself).
#define SKIP_WITHOUT_RENDERED_CLIP() \
  if (!rendered_truth::clipPresent()) GTEST_SKIP() << rendered_truth::kClipMissing
