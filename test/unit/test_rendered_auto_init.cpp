// Automatic initialisation (no facial layout) on the rendered clip: the pipeline runs with the head
// markers only, AutoInitialiser builds the facial layout from the first 2 s of head-frame
// candidates, and the rest of the clip is tracked with it. Found markers are matched to the clip's
// true markers by their neutral positions; ghosts are found markers with no true marker near.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <map>

#include "mirror_mocap/core/auto_init.h"
#include "mirror_mocap/core/neighbour_model.h"
#include "mirror_mocap/core/pipeline.h"
#include "rendered_truth.h"

using namespace mirror_mocap::core;
namespace rt = rendered_truth;

namespace {

MarkerLayout headMarkersOf(const MarkerLayout& layout) {
  MarkerLayout out = layout;
  out.markers.clear();
  for (const MarkerSpec& s : layout.markers) {
    if (s.head_marker) out.markers.push_back(s);
  }
  return out;
}

TEST(RenderedAutoInit, FindsMarkersWithoutALayoutAndTracksThem) {
  SKIP_WITHOUT_RENDERED_CLIP();
  const rt::Truth& t = rt::truth();
  ASSERT_EQ(rt::frames().size(), t.frames.size());
  const MarkerLayout truth_layout = loadLayout(rt::fixtureDir() + "/layout.yaml", 4, true);
  PipelineConfig config;
  config.rig = loadRig(rt::fixtureDir() + "/rig.yaml");
  config.colours = loadColourClasses(rt::fixtureDir() + "/colours.yaml");
  config.layout = headMarkersOf(truth_layout);
  Pipeline pipeline(config);
  const AutoInitParams params;
  AutoInitialiser initialiser(params, config.layout);

  // Recoverable: facial markers seen frontally and in a mirror in >= 80 % of the initialisation frames.
  std::vector<int> seen(t.markers.size(), 0);
  std::size_t k = 0;
  for (; k < t.frames.size() && !initialiser.ready(); ++k) {
    for (std::size_t j = 0; j < t.markers.size(); ++j) {
      const auto& v = t.frames[k].visible[j];
      seen[j] += v[0] && (v[1] || v[2]);
    }
    const PipelineFrame& f = pipeline.process(rt::frames()[k], PixelFormat::Bgr8, t.frames[k].t, k);
    if (f.head.status != HeadPoseStatus::Lost) initialiser.addFrame(f.head_candidates);
  }
  ASSERT_TRUE(initialiser.ready()) << "the head pose must hold through the initialisation frames";
  AutoInitStats stats;
  const MarkerLayout found = initialiser.layout(&stats);

  // Match found facial markers to true ones: same colour, nearest neutral position within 1.5 mm,
  // each true marker at most once. The truth layout's neutral positions are frame 0's in the head
  // frame; the face moves a little over the initialisation frames, hence the tolerance.
  std::vector<int> truth_of(found.markers.size(), -1);
  std::vector<bool> taken(truth_layout.markers.size(), false);
  std::size_t facial_found = 0, recovered = 0, ghosts = 0, facial_true = 0;
  std::size_t recoverable = 0;
  for (const MarkerSpec& s : truth_layout.markers) {
    facial_true += !s.head_marker;
    recoverable += !s.head_marker && seen[s.id] >= 0.8 * params.frames;
  }
  double sq_layout = 0.0;
  for (std::size_t i = 0; i < found.markers.size(); ++i) {
    const MarkerSpec& f = found.markers[i];
    if (f.head_marker) continue;
    ++facial_found;
    int best = -1;
    double best_d = 0.0015;
    for (std::size_t j = 0; j < truth_layout.markers.size(); ++j) {
      const MarkerSpec& s = truth_layout.markers[j];
      if (s.head_marker || taken[j] || s.colour_class != f.colour_class) continue;
      const double d = (s.neutral_position - f.neutral_position).norm();
      if (d < best_d) best_d = d, best = static_cast<int>(j);
    }
    if (best < 0) {
      ++ghosts;
      continue;
    }
    taken[best] = true;
    truth_of[i] = best;
    ++recovered;
    sq_layout += best_d * best_d;
  }

  // Track the rest of the clip with the found layout; compare the recovered markers with the truth
  // (head frame: R_k^T (X_k - t_k)). A swap: nearer another true marker than its own for more than
  // 3 frames in a row.
  MarkerTracker tracker(found, TrackerParams{});
  // A found marker with fewer than 4 found markers within the neighbourhood radius ε (a hole of
  // the found layout around it) is estimated from its 4 nearest, however far: its estimates are
  // counted apart.
  std::vector<bool> thin(found.markers.size(), false);
  for (std::size_t q = 0; q < tracker.internalOrder().size(); ++q) {
    const std::vector<Neighbour>& list = tracker.neighbourModel().neighbours(q);
    thin[tracker.internalOrder()[q]] = !list.empty() && list.back().distance > tracker.params().neighbours.radius;
  }
  long tracked = 0, estimated = 0, swaps = 0, estimated_thin = 0;
  double sq_tracked = 0.0, sq_estimated = 0.0, sq_estimated_thin = 0.0;
  std::map<std::size_t, int> nearer_run;
  for (; k < t.frames.size(); ++k) {
    const PipelineFrame& f = pipeline.process(rt::frames()[k], PixelFormat::Bgr8, t.frames[k].t, k);
    ASSERT_NE(f.head.status, HeadPoseStatus::Lost) << "frame " << k;
    const MarkerFrame markers = tracker.process(f.head_candidates);
    ASSERT_EQ(markers.markers.size(), found.markers.size()) << "every found marker every frame";
    const rt::TruthFrame& tf = t.frames[k];
    const std::vector<Eigen::Vector3d> truth_head = tf.markersInHeadFrame();
    for (std::size_t i = 0; i < markers.markers.size(); ++i) {
      const MarkerState& m = markers.markers[i];
      if (truth_of[i] < 0 || m.status == MarkerStatus::Lost || !m.position.allFinite()) continue;
      const double e = (m.position - truth_head[truth_layout.markers[truth_of[i]].id]).norm();
      bool nearer_other = false;
      for (std::size_t j = 0; j < truth_head.size() && !nearer_other; ++j) {
        nearer_other =
            j != static_cast<std::size_t>(truth_layout.markers[truth_of[i]].id) && (m.position - truth_head[j]).norm() < e;
      }
      int& run = nearer_run[i];
      run = nearer_other ? run + 1 : 0;
      swaps += run == 4;
      if (m.status == MarkerStatus::Tracked) {
        ++tracked;
        sq_tracked += e * e;
      } else if (thin[i]) {
        ++estimated_thin;
        sq_estimated_thin += e * e;
      } else {
        ++estimated;
        sq_estimated += e * e;
      }
    }
  }
  const double rms_tracked = 1e3 * std::sqrt(sq_tracked / std::max(1L, tracked));
  const double rms_estimated = 1e3 * std::sqrt(sq_estimated / std::max(1L, estimated));
  const double rms_estimated_thin = 1e3 * std::sqrt(sq_estimated_thin / std::max(1L, estimated_thin));
  const double rms_estimated_all = 1e3 * std::sqrt((sq_estimated + sq_estimated_thin) / std::max(1L, estimated + estimated_thin));
  std::printf(
      "[ rendered ] automatic initialisation over %zu frames: %zu clusters, %zu facial markers found: %zu of %zu true "
      "markers recovered (%zu seen in >= 80 %% of the frames; layout RMS %.3f mm), %zu ghosts; rejected: support %zu spread %zu "
      "duplicate %zu | tracking "
      "%zu frames: tracked %ld (RMS %.3f mm), estimated %ld (RMS %.3f mm) with at least 4 found markers within %.0f mm "
      "and %ld (RMS %.3f mm) with fewer (all: RMS %.3f mm), identity swaps %ld\n",
      stats.frames, stats.clusters, facial_found, recovered, facial_true, recoverable,
      1e3 * std::sqrt(sq_layout / std::max<std::size_t>(1, recovered)), ghosts, stats.rejected_support, stats.rejected_spread,
      stats.rejected_duplicate, t.frames.size() - params.frames, tracked, rms_tracked, estimated, rms_estimated,
      1e3 * tracker.params().neighbours.radius, estimated_thin, rms_estimated_thin, rms_estimated_all, swaps);
  EXPECT_EQ(stats.head_markers, 7u);
  // The clip's face is not neutral at the start (its jaw already moves), so markers that move more
  // than the cluster radius over the 2 s split into weak clusters and are not found. Bounds that
  // hold today's figures (README "Rendered footage": 190 recovered, 7 ghosts, 0 swaps, TRACKED
  // 0.485 mm, ESTIMATED 1.40 mm with a full neighbourhood) against regressions; the markers found
  // track as well as with the truth's layout. In the found layout's holes the estimates are
  // poorer (4.8 mm RMS): the chin's tip moves 17 mm with the jaw, and the found markers nearest
  // to it, a ghost 18 mm away and three markers 36-39 mm away, move 6-8 mm.
  EXPECT_GE(recovered, 160u);
  EXPECT_LE(ghosts, 12u);
  EXPECT_LE(swaps, 2);
  EXPECT_LE(rms_tracked, 0.65);
  EXPECT_LE(rms_estimated, 2.0);
  EXPECT_LE(rms_estimated_thin, 8.0);
}

}  // namespace
