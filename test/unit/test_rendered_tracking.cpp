// Tracking the rendered clip end to end with core::Pipeline (image -> blobs -> candidates -> head
// pose -> tracked markers) and the truth-derived layout (test/fixtures/blender_jaw/layout.yaml),
// against the exact ground truth; and automatic initialisation without a layout.
#include <gtest/gtest.h>

#if __has_include("mirror_mocap/core/pipeline.h")
#include <Eigen/Geometry>

#include <cmath>
#include <cstdio>

#include "mirror_mocap/core/pipeline.h"
#include "rendered_truth.h"
#if __has_include("mirror_mocap/core/auto_init.h")
#include "mirror_mocap/core/auto_init.h"
#define MIRROR_MOCAP_HAVE_AUTO_INIT 1
#endif

using namespace mirror_mocap::core;
namespace rt = rendered_truth;

namespace {

PipelineConfig clipConfig() {
  PipelineConfig config;
  config.rig = loadRig(rt::fixtureDir() + "/rig.yaml");
  config.colours = loadColourClasses(rt::fixtureDir() + "/colours.yaml");
  config.layout = loadLayout(rt::fixtureDir() + "/layout.yaml", 4, true);
  return config;
}

Eigen::Isometry3d truthPose(const rt::TruthFrame& f) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = f.head_R;
  T.translation() = f.head_t;
  return T;
}

TEST(RenderedTracking, TruthLayoutTracksEveryMarkerWithoutSwaps) {
  const rt::Truth& t = rt::truth();
  ASSERT_EQ(rt::frames().size(), t.frames.size());
  const PipelineConfig config = clipConfig();
  Pipeline pipeline(config);
  const std::size_t n = config.layout.markers.size();
  long tracked = 0, estimated = 0, lost = 0, swaps = 0, missing = 0;
  double sq_tracked = 0.0, sq_estimated = 0.0, sq_rot = 0.0, sq_trans = 0.0;
  double max_tracked = 0.0;
  int head_frames = 0;
  Eigen::Isometry3d first_pose = Eigen::Isometry3d::Identity();
  bool have_first = false;
  for (std::size_t k = 0; k < t.frames.size(); ++k) {
    const rt::TruthFrame& f = t.frames[k];
    const PipelineFrame& out = pipeline.process(rt::frames()[k], PixelFormat::Bgr8, f.t, static_cast<std::uint32_t>(k));
    // Head motion relative to frame 0, estimated vs true.
    if (out.head.status != HeadPoseStatus::Lost) {
      if (!have_first && k == 0) {
        first_pose = out.head.pose;
        have_first = true;
      }
      if (have_first) {
        const Eigen::Isometry3d est = out.head.pose * first_pose.inverse();
        const Eigen::Isometry3d tru = truthPose(f) * truthPose(t.frames[0]).inverse();
        const Eigen::AngleAxisd err(est.linear() * tru.linear().transpose());
        sq_rot += err.angle() * err.angle();
        sq_trans += (est.translation() - tru.translation()).squaredNorm();
        ++head_frames;
      }
    }
    // Markers in the head frame: the truth there is R_k^T (X_k - t_k).
    std::vector<Eigen::Vector3d> truth_head(t.markers.size());
    for (std::size_t i = 0; i < t.markers.size(); ++i) truth_head[i] = f.head_R.transpose() * (f.markers[i] - f.head_t);
    if (out.markers.markers.size() != n) ++missing;
    for (const MarkerState& m : out.markers.markers) {
      if (m.status == MarkerStatus::Lost || !m.position.allFinite()) {
        ++lost;
        continue;
      }
      const double e = (m.position - truth_head[m.id]).norm();
      double nearest_other = 1e9;
      for (std::size_t j = 0; j < truth_head.size(); ++j)
        if (j != m.id) nearest_other = std::min(nearest_other, (m.position - truth_head[j]).norm());
      if (nearest_other < e) ++swaps;
      if (m.status == MarkerStatus::Tracked) {
        ++tracked;
        sq_tracked += e * e;
        max_tracked = std::max(max_tracked, e);
      } else {
        ++estimated;
        sq_estimated += e * e;
      }
    }
  }
  const double rms_tracked = 1000.0 * std::sqrt(sq_tracked / std::max(1L, tracked));
  const double rms_estimated = 1000.0 * std::sqrt(sq_estimated / std::max(1L, estimated));
  const double rms_rot = std::sqrt(sq_rot / std::max(1, head_frames)) * 180.0 / M_PI;
  const double rms_trans = 1000.0 * std::sqrt(sq_trans / std::max(1, head_frames));
  std::printf(
      "[ rendered ] tracking %zu frames x %zu markers: tracked %ld (RMS %.3f mm, max %.2f mm), estimated %ld (RMS "
      "%.3f mm), lost %ld, identity swaps %ld | head pose in %d frames: relative motion RMS %.3f deg %.3f mm\n",
      t.frames.size(), n, tracked, rms_tracked, 1000.0 * max_tracked, estimated, rms_estimated, lost, swaps, head_frames,
      rms_rot, rms_trans);
  EXPECT_EQ(missing, 0);
  EXPECT_EQ(lost, 0);
  EXPECT_EQ(swaps, 0);
  EXPECT_LE(rms_tracked, 0.5);
  EXPECT_LE(rms_estimated, 2.0);
  EXPECT_EQ(head_frames, int(t.frames.size()));
  EXPECT_LE(rms_rot, 0.3);
  EXPECT_LE(rms_trans, 0.5);
}

#ifdef MIRROR_MOCAP_HAVE_AUTO_INIT
// Without a layout: the first frames' head-frame candidates (the head pose from the 7 head markers
// of the truth layout, which a user measures once) give the markers; each found marker is matched
// to the nearest true marker of frame 0 (head frame) within 2 mm, the rest are ghosts.
TEST(RenderedTracking, AutomaticInitialisationFindsTheMarkers) {
  const rt::Truth& t = rt::truth();
  PipelineConfig config = clipConfig();
  MarkerLayout head_only;
  for (const auto& s : config.layout.markers)
    if (s.head_marker) head_only.markers.push_back(s);
  config.layout = head_only;
  Pipeline pipeline(config);
  AutoInitParams params;
  AutoInitialiser init(params, head_only);
  for (std::size_t k = 0; k < t.frames.size() && !init.ready(); ++k) {
    const PipelineFrame& out = pipeline.process(rt::frames()[k], PixelFormat::Bgr8, t.frames[k].t, std::uint32_t(k));
    if (out.head.status != HeadPoseStatus::Lost) init.addFrame(out.head_candidates);
  }
  ASSERT_TRUE(init.ready());
  AutoInitStats stats;
  const MarkerLayout found = init.layout(&stats);
  const MarkerLayout truth_layout = loadLayout(rt::fixtureDir() + "/layout.yaml", 4, true);
  long matched = 0, ghosts = 0, wrong_colour = 0;
  std::vector<int> claimed(truth_layout.markers.size(), 0);
  for (const auto& s : found.markers) {
    if (s.head_marker) continue;
    double best = 0.002;
    int best_i = -1;
    for (std::size_t i = 0; i < truth_layout.markers.size(); ++i) {
      const double d = (truth_layout.markers[i].neutral_position - s.neutral_position).norm();
      if (d < best) best = d, best_i = int(i);
    }
    if (best_i < 0) {
      ++ghosts;
      continue;
    }
    ++matched;
    ++claimed[best_i];
    wrong_colour += truth_layout.markers[best_i].colour_class != s.colour_class;
  }
  long duplicates = 0;
  for (int c : claimed) duplicates += c > 1 ? c - 1 : 0;
  std::printf(
      "[ rendered ] auto init over %zu frames: %zu head + %zu facial markers found; %ld match a true marker (of 300), "
      "%ld ghosts, %ld duplicates, %ld wrong colour\n",
      init.frames(), stats.head_markers, stats.facial_markers, matched, ghosts, duplicates, wrong_colour);
  EXPECT_EQ(stats.head_markers, 7u);
  EXPECT_GE(matched, 270);
  EXPECT_LE(ghosts, 15);
}
#endif

}  // namespace
#endif
