// Tracking the rendered clip end to end through core::Pipeline (image -> blobs -> candidates ->
// head pose -> head-frame candidates -> tracked markers, the next frame's depth gate from them)
// with the truth-derived layout (test/fixtures/blender_jaw/layout.yaml), against the exact ground
// truth.
#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include <cmath>
#include <cstdio>

#include "mirror_mocap/core/evaluation.h"
#include "mirror_mocap/core/extraction.h"
#include "mirror_mocap/core/head_pose.h"
#include "mirror_mocap/core/pipeline.h"
#include "mirror_mocap/core/tracker.h"
#include "mirror_mocap/core/triangulation.h"
#include "rendered_truth.h"

using namespace mirror_mocap::core;
namespace rt = rendered_truth;

namespace {

PipelineConfig renderedConfig() {
  PipelineConfig config;
  config.rig = loadRig(rt::fixtureDir() + "/rig.yaml");
  config.colours = loadColourClasses(rt::fixtureDir() + "/colours.yaml");
  config.layout = loadLayout(rt::fixtureDir() + "/layout.yaml", 4, true);
  return config;
}

// The goals are 0 identity swaps (a marker nearer another marker's truth for more than 3 frames,
// as core::evaluation and the rostests count them) and RMS <= 0.5 mm for TRACKED markers: met in
// the camera frame (0.491 mm); in the head frame, which adds the head pose's error, the clip gives
// 0.553 mm (README "Rendered footage"), held against regressions.
TEST(RenderedTracking, TruthLayoutTracksEveryMarkerEveryFrame) {
  SKIP_WITHOUT_RENDERED_CLIP();
  const rt::Truth& t = rt::truth();
  ASSERT_EQ(rt::frames().size(), t.frames.size());
  const PipelineConfig config = renderedConfig();
  const MarkerLayout& layout = config.layout;
  Pipeline pipeline(config);
  long tracked = 0, estimated = 0, lost = 0, nearer_other = 0, incomplete = 0;
  std::vector<evaluation::TruthFrame> truth_frames;
  std::vector<evaluation::ResultFrame> result_frames;
  double sq_tracked = 0.0, sq_estimated = 0.0, sq_rot = 0.0, sq_centre = 0.0;
  int head_frames = 0;
  Eigen::Isometry3d first = Eigen::Isometry3d::Identity();
  for (std::size_t k = 0; k < t.frames.size(); ++k) {
    const rt::TruthFrame& f = t.frames[k];
    const PipelineFrame& out = pipeline.process(rt::frames()[k], PixelFormat::Bgr8, f.t, static_cast<std::uint32_t>(k));
    const HeadPoseEstimate& head = out.head;
    if (head.status == HeadPoseStatus::Lost) {
      ++incomplete;
      continue;
    }
    if (k == 0) first = head.pose;
    // Head motion relative to frame 0: rotation R_k R_0^T and the head centre's displacement.
    const Eigen::AngleAxisd rot_err((head.pose.linear() * first.linear().transpose()) *
                                    (f.head_R * t.frames[0].head_R.transpose()).transpose());
    sq_rot += rot_err.angle() * rot_err.angle();
    sq_centre += ((head.pose.translation() - first.translation()) - (f.head_t - t.frames[0].head_t)).squaredNorm();
    ++head_frames;
    const MarkerFrame& markers = out.markers;
    if (markers.markers.size() != layout.markers.size()) ++incomplete;
    evaluation::TruthFrame truth_frame;
    truth_frame.markers.stamp = f.t;
    truth_frame.markers.frame = static_cast<std::uint32_t>(k);
    for (std::size_t i = 0; i < f.markers.size(); ++i) {
      MarkerState s;
      s.id = static_cast<std::uint32_t>(i);
      s.position = f.markers[i];
      s.status = MarkerStatus::Tracked;
      truth_frame.markers.markers.push_back(s);
    }
    truth_frame.camera_from_head.linear() = f.head_R;
    truth_frame.camera_from_head.translation() = f.head_t;
    truth_frames.push_back(truth_frame);
    evaluation::ResultFrame result_frame;
    result_frame.markers = markers;
    result_frame.markers.stamp = f.t;
    result_frame.has_head_pose = true;
    result_frame.camera_from_head = head.pose;
    result_frames.push_back(result_frame);
    const std::vector<Eigen::Vector3d> truth_head = f.markersInHeadFrame();
    for (const MarkerState& m : markers.markers) {
      if (m.status == MarkerStatus::Lost || !m.position.allFinite()) {
        ++lost;
        continue;
      }
      const double e = (m.position - truth_head[m.id]).norm();
      double nearest_other = 1e9;
      for (std::size_t j = 0; j < truth_head.size(); ++j)
        if (j != m.id) nearest_other = std::min(nearest_other, (m.position - truth_head[j]).norm());
      nearer_other += nearest_other < e;  // this frame, nearer another marker's true position than its own
      if (m.status == MarkerStatus::Tracked) {
        ++tracked;
        sq_tracked += e * e;
      } else {
        ++estimated;
        sq_estimated += e * e;
      }
    }
  }
  // Identity swaps as the issue and the rostests count them: runs of more than 3 frames.
  const evaluation::Report report = evaluation::evaluate(truth_frames, result_frames);
  const long swaps = static_cast<long>(report.identity_swaps);
  const double rms_tracked = 1000.0 * std::sqrt(sq_tracked / std::max(1L, tracked));
  const double rms_estimated = 1000.0 * std::sqrt(sq_estimated / std::max(1L, estimated));
  const double rms_rot = std::sqrt(sq_rot / std::max(1, head_frames)) * 180.0 / M_PI;
  const double rms_centre = 1000.0 * std::sqrt(sq_centre / std::max(1, head_frames));
  std::printf(
      "[ rendered ] tracking %zu frames x %zu markers: tracked %ld (RMS %.3f mm), estimated %ld (RMS %.3f mm), lost "
      "%ld, identity swaps %ld (%zu markers; samples nearer another marker's truth: %ld) | head pose in %d frames, "
      "motion relative to frame 0: RMS %.3f deg, centre %.3f mm\n",
      t.frames.size(), layout.markers.size(), tracked, rms_tracked, estimated, rms_estimated, lost, swaps, report.swapped_markers,
      nearer_other, head_frames, rms_rot, rms_centre);
  EXPECT_EQ(incomplete, 0);
  EXPECT_EQ(lost, 0);
  EXPECT_EQ(head_frames, int(t.frames.size()));
  // In the camera frame (through the estimated head pose, as rviz and the rostests see the
  // markers): the reconstruction's error without the head pose's.
  const double rms_tracked_camera = 1000.0 * report.tracked_camera.rms;
  const double rms_estimated_camera = 1000.0 * report.estimated_camera.rms;
  std::printf("[ rendered ]   camera frame: tracked RMS %.3f mm, estimated RMS %.3f mm\n", rms_tracked_camera,
              rms_estimated_camera);
  for (const evaluation::SwapEvent& s : report.swaps)
    std::printf("[ rendered ]   swap: marker %u nearer marker %u's truth in frames %u-%u\n", s.marker_id, s.other_id,
                s.first_frame, s.last_frame);
  EXPECT_EQ(swaps, 0);
  EXPECT_LE(nearer_other, 40);
  EXPECT_LE(rms_tracked, 0.65);
  EXPECT_LE(rms_tracked_camera, 0.5);
  EXPECT_LE(rms_estimated_camera, 2.0);
  EXPECT_LE(rms_estimated, 2.0);
  EXPECT_LE(rms_rot, 0.3);
  EXPECT_LE(rms_centre, 0.5);
}

// The depth gate (the previous frame's facial markers bound each frontal blob's pairs in depth)
// drops false pairs only: every pair of the ungated triangulation within 1 mm of a true marker
// position is also among the gated candidates, from the same blobs. On this clip (300 markers)
// it drops about a fifth of the candidates; a gate that drops nothing fails here.
TEST(RenderedTracking, DepthGateDropsOnlyFalsePairs) {
  SKIP_WITHOUT_RENDERED_CLIP();
  const rt::Truth& t = rt::truth();
  const PipelineConfig config = renderedConfig();
  Pipeline pipeline(config);
  TriangulationOptions ungated_options = config.triangulation;
  ungated_options.depth_gate_margin = 0.0;
  CandidateTriangulator ungated(config.rig, ungated_options);
  long gated_total = 0, ungated_total = 0, true_pairs = 0, true_pairs_kept = 0, gated_frames = 0;
  long gated_blobs = 0, frontal_blobs = 0;
  CandidateFrame reference;
  for (std::size_t k = 0; k < t.frames.size(); ++k) {
    const rt::TruthFrame& f = t.frames[k];
    const PipelineFrame& out = pipeline.process(rt::frames()[k], PixelFormat::Bgr8, f.t, static_cast<std::uint32_t>(k));
    const TriangulationStats& stats = pipeline.triangulator().lastStats();
    gated_frames += stats.depth_gate ? 1 : 0;
    gated_blobs += stats.gated_frontal_blobs;
    frontal_blobs += stats.frontal_blobs;
    ungated.triangulate(out.blobs, reference);
    gated_total += static_cast<long>(out.candidates.candidates.size());
    ungated_total += static_cast<long>(reference.candidates.size());
    const std::vector<Eigen::Vector3d>& truth_camera = f.markers;
    for (const Candidate& c : reference.candidates) {
      bool is_true = false;
      for (const Eigen::Vector3d& p : truth_camera) is_true = is_true || (c.position - p).norm() < 0.001;
      if (!is_true) continue;
      ++true_pairs;
      for (const Candidate& g : out.candidates.candidates) {
        if (g.frontal_blob == c.frontal_blob && g.left_blob == c.left_blob && g.right_blob == c.right_blob) {
          ++true_pairs_kept;
          break;
        }
      }
    }
  }
  std::printf(
      "[ rendered ] depth gate: %ld of %zu frames gated, %.1f %% of frontal blobs bounded; candidates %.0f "
      "per frame (ungated %.0f); true pairs kept %ld of %ld\n",
      gated_frames, t.frames.size(), 100.0 * gated_blobs / std::max(1L, frontal_blobs), double(gated_total) / t.frames.size(),
      double(ungated_total) / t.frames.size(), true_pairs_kept, true_pairs);
  // Every frame after the first has the previous frame's tracked markers.
  EXPECT_EQ(gated_frames, long(t.frames.size()) - 1);
  EXPECT_GT(gated_blobs, 0.9 * frontal_blobs);
  EXPECT_GT(true_pairs, 300L * long(t.frames.size()));
  EXPECT_EQ(true_pairs_kept, true_pairs);
  EXPECT_LT(gated_total, 0.85 * ungated_total);
}

}  // namespace
