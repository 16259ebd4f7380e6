// Marker tracking on the simulator's ground truth (its face mesh, marker placement, built-in
// talking expression and head motion, and real AnimFace motion): candidates from the core
// triangulation of the truth's blobs with centroid noise, ghosts included.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstdio>
#include <random>

#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/tracker.h"
#include "mirror_mocap/sim/simulator.h"
#include "test_tracker_clip.h"

using namespace mirror_mocap::core;
using namespace tracker_clip;
namespace sim = mirror_mocap::sim;

namespace {
const std::string kRig = std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/rig.yaml";

Truth fromSimulator(const sim::FrameTruth& ft) {
  Truth t;
  t.stamp = ft.stamp;
  t.head_pose = ft.head_pose;
  t.positions = ft.positions;
  t.visible = ft.visible;
  return t;
}

void print(const char* what, const ClipReport& r) {
  std::printf(
      "[%s] frames %zu markers %zu: candidates/marker %.2f ghosts/marker %.2f | swaps %zu missing %zu | "
      "tracked RMS %.3f mm (%zu) estimated RMS %.3f mm (%zu, max %.2f mm) | false tracking %.2f %% conflicts %.2f %% "
      "estimated %.2f %% per frame | derailed at 10/50/100 %%: %.1f / %.1f / %.1f %%\n",
      what, r.frames, r.markers, r.candidates_per_marker, r.ghosts_per_marker, r.identity_swaps, r.missing_outputs,
      r.tracked_rms * 1e3, r.tracked, r.estimated_rms * 1e3, r.estimated, r.max_estimated_error * 1e3,
      100 * r.false_tracking_rate, 100 * r.conflict_rate, 100 * r.estimated_rate, 100 * derailedAt(r, 0.1),
      100 * derailedAt(r, 0.5), 100 * derailedAt(r, 1.0));
  for (std::size_t k = 0; k < r.swaps.size() && k < 10; ++k) {
    const auto& e = r.swaps[k];
    std::printf("  swap: frame %u marker %zu (closer to %zu) status %d error %.2f mm\n", e.frame, e.marker, e.other, e.status,
                e.error * 1e3);
  }
}

ClipReport runSim(const sim::Simulator& s, std::uint32_t frames, const TrackerParams& params) {
  CandidateOptions options;
  options.triangulate = true;
  return runClip(
      s.layout(), [&](std::uint32_t f) { return fromSimulator(s.truth(f)); }, frames, s.rig(), params, options);
}
}  // namespace

TEST(TrackerSimulator, TalkingClipKeepsEveryIdentity) {
  sim::SimOptions o;
  o.num_markers = 300;
  o.expression = "talking";
  o.neutral_seconds = 0.5;
  const sim::Simulator s(loadRig(kRig), o);
  TrackerParams params;
  const ClipReport on = runSim(s, 2700, params);
  print("simulator talking, rectification on", on);
  EXPECT_EQ(on.identity_swaps, 0u);
  EXPECT_EQ(on.missing_outputs, 0u);
  EXPECT_LE(on.tracked_rms, 0.0005);
  EXPECT_LE(on.estimated_rms, 0.002);
  params.rectification = false;
  const ClipReport off = runSim(s, 2700, params);
  print("simulator talking, rectification off", off);
  EXPECT_GT(derailedAt(off, 1.0), 5.0 * std::max(0.002, derailedAt(on, 1.0)));
}

TEST(TrackerSimulator, RealJawMotionKeepsEveryIdentity) {
  sim::SimOptions o;
  o.num_markers = 300;
  o.motion_file = std::string(MIRROR_MOCAP_TEST_DATA_DIR) + "/animface_bournemouth/JawMoCap.csv";
  const sim::Simulator s(loadRig(kRig), o);
  const std::uint32_t frames = s.motionFrames();
  ASSERT_GT(frames, 500u);
  TrackerParams params;
  const ClipReport on = runSim(s, frames, params);
  print("simulator real jaw motion, rectification on", on);
  EXPECT_EQ(on.identity_swaps, 0u);
  EXPECT_EQ(on.missing_outputs, 0u);
  EXPECT_LE(on.tracked_rms, 0.0005);
  EXPECT_LE(on.estimated_rms, 0.002);
  params.rectification = false;
  const ClipReport off = runSim(s, frames, params);
  print("simulator real jaw motion, rectification off", off);
  EXPECT_GT(derailedAt(off, 1.0), 2.0 * std::max(0.002, derailedAt(on, 1.0)));
}

// The tracker keeps its markers in a spatial order of its own: the same layout in another order
// gives every marker the same result, to the bit, on a clip with ghosts, false tracking, conflicts
// and estimated markers. (In the layout's order, marker turns taken in another order gave some
// markers other candidates.)
TEST(TrackerSimulator, ResultDoesNotDependOnLayoutOrder) {
  sim::SimOptions o;
  o.num_markers = 1000;  // dense enough that the order of the markers' turns matters
  o.expression = "talking";
  o.neutral_seconds = 0.2;
  const sim::Simulator s(loadRig(kRig), o);
  const MarkerLayout& layout = s.layout();
  MarkerLayout shuffled = layout;
  std::mt19937 rng(7);
  std::shuffle(shuffled.markers.begin(), shuffled.markers.end(), rng);
  ASSERT_NE(shuffled.markers.front().id, layout.markers.front().id);
  std::vector<int> shuffled_index(layout.markers.size());
  for (std::size_t i = 0; i < layout.markers.size(); ++i) {
    shuffled_index[i] = shuffled.indexOf(layout.markers[i].id);
    ASSERT_GE(shuffled_index[i], 0);
  }
  CandidateOptions options;
  options.triangulate = true;
  CandidateSynthesiser synth(s.rig(), options, layout.markers.size());
  std::vector<std::uint8_t> colours;
  for (const MarkerSpec& m : layout.markers) colours.push_back(m.colour_class);
  MarkerTracker a(layout, TrackerParams()), b(shuffled, TrackerParams());
  std::size_t false_tracking = 0, conflicts = 0, estimated = 0, compared = 0;
  for (std::uint32_t f = 0; f < 400; ++f) {
    const CandidateFrame frame = synth.make(fromSimulator(s.truth(f)), f, colours, nullptr, nullptr);
    const MarkerFrame out_a = a.process(frame), out_b = b.process(frame);
    ASSERT_EQ(out_a.num_tracked, out_b.num_tracked) << "frame " << f;
    ASSERT_EQ(out_a.num_false_tracking, out_b.num_false_tracking) << "frame " << f;
    ASSERT_EQ(out_a.num_conflicts, out_b.num_conflicts) << "frame " << f;
    false_tracking += out_a.num_false_tracking;
    conflicts += out_a.num_conflicts;
    estimated += out_a.num_estimated;
    for (std::size_t i = 0; i < layout.markers.size(); ++i) {
      const MarkerState& ma = out_a.markers[i];
      const MarkerState& mb = out_b.markers[shuffled_index[i]];
      ASSERT_EQ(ma.id, mb.id);
      ASSERT_EQ(ma.status, mb.status) << "frame " << f << " marker " << ma.id;
      ASSERT_EQ(ma.candidate, mb.candidate) << "frame " << f << " marker " << ma.id;
      ASSERT_EQ(ma.views, mb.views);
      ASSERT_EQ(ma.quality, mb.quality);
      if (ma.status != MarkerStatus::Lost) {
        ASSERT_EQ(ma.position.x(), mb.position.x()) << "frame " << f << " marker " << ma.id;
        ASSERT_EQ(ma.position.y(), mb.position.y());
        ASSERT_EQ(ma.position.z(), mb.position.z());
      }
      ASSERT_EQ(a.lastJudgement()[i], b.lastJudgement()[shuffled_index[i]]);
      ++compared;
    }
  }
  std::printf("[layout order] %zu marker states equal; false tracking %zu, conflicts %zu, estimated %zu\n", compared,
              false_tracking, conflicts, estimated);
  // The clip exercises the order-sensitive parts: JF retries, conflicts and estimation.
  EXPECT_GT(false_tracking, 0u);
  EXPECT_GT(conflicts, 0u);
  EXPECT_GT(estimated, 0u);
}
