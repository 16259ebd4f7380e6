// The simulator's hidden head marker (simulate --hide-head-marker): a head marker seen in one view
// only, with a same-colour decoy where it would show in the others, run through the whole
// pipeline (render -> extraction -> triangulation -> head pose) against the true head pose.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>

#include "mirror_mocap/core/colour_classes.h"
#include "mirror_mocap/core/evaluation.h"
#include "mirror_mocap/core/pipeline.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/sim/hidden_head_marker.h"
#include "mirror_mocap/sim/simulator.h"

using namespace mirror_mocap;

namespace {
const std::string kRig = std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/rig.yaml";
const std::string kColours = std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/colours.yaml";
constexpr double kDeg = M_PI / 180.0;
}  // namespace

TEST(HiddenHeadMarker, ParsesItsSpecification) {
  const sim::HiddenHeadMarker h = sim::parseHiddenHeadMarker("303:40:60:frontal,right");
  EXPECT_EQ(h.id, 303u);
  EXPECT_EQ(h.first_frame, 40u);
  EXPECT_EQ(h.last_frame, 60u);
  EXPECT_EQ(h.views, core::viewBit(core::View::Frontal) | core::viewBit(core::View::RightMirror));
  EXPECT_EQ(sim::parseHiddenHeadMarker("1:0:0:none").views, 0);
  for (const char* bad : {"303:40:60", "303:60:40:frontal", "x:1:2:frontal", "303:-1:2:frontal", "303:1:2:top",
                          "303:1:2:frontal:left", "303:1:2:"}) {
    EXPECT_THROW(sim::parseHiddenHeadMarker(bad), std::invalid_argument) << bad;
  }
}

TEST(HiddenHeadMarker, TheHeadMarkerKeepsItsViewsAndTheDecoyTakesTheOthers) {
  const core::RigConfig rig = core::loadRig(kRig);
  sim::SimOptions options;
  const sim::Simulator plain(rig, options);
  options.hidden_head_markers.push_back(sim::parseHiddenHeadMarker("303:10:20:frontal"));
  const sim::Simulator hidden(rig, options);
  const std::size_t n = plain.layout().markers.size();
  ASSERT_EQ(hidden.layout().markers.size(), n + 1);
  const core::MarkerSpec& decoy = hidden.layout().markers.back();
  std::size_t head = n;
  for (std::size_t i = 0; i < n; ++i)
    if (plain.layout().markers[i].id == 303) head = i;
  ASSERT_LT(head, n);
  EXPECT_FALSE(decoy.head_marker);
  EXPECT_EQ(decoy.colour_class, plain.layout().markers[head].colour_class);
  const double offset = (decoy.neutral_position - plain.layout().markers[head].neutral_position).norm();
  EXPECT_NEAR(offset, sim::HiddenHeadMarker().decoy_offset, 1e-9);
  for (std::uint32_t f : {5u, 10u, 15u, 20u, 25u}) {
    const sim::FrameTruth a = plain.truth(f), b = hidden.truth(f);
    const bool inside = f >= 10 && f <= 20;
    for (std::size_t i = 0; i < n; ++i) {  // the rest of the clip is unchanged
      EXPECT_EQ((a.positions[i] - b.positions[i]).norm(), 0.0);
      if (i != head) {
        EXPECT_EQ(a.visible[i], b.visible[i]) << i;
      }
    }
    EXPECT_EQ(b.visible[head][0], a.visible[head][0]);
    for (int v : {1, 2}) {
      EXPECT_EQ(b.visible[head][v], inside ? false : a.visible[head][v]) << "frame " << f << " view " << v;
      // The decoy is seen where the head marker would be, and only there.
      EXPECT_EQ(b.visible[n][v], inside && a.visible[head][v]) << "frame " << f << " view " << v;
    }
    EXPECT_FALSE(b.visible[n][0]);
    EXPECT_NEAR((b.positions[n] - b.positions[head]).norm(), offset, 1e-9);
  }
  EXPECT_THROW(sim::Simulator(rig,
                              [] {
                                sim::SimOptions o;
                                o.hidden_head_markers.push_back(sim::parseHiddenHeadMarker("5:1:2:frontal"));  // a facial marker
                                return o;
                              }()),
               std::invalid_argument);
}

// Three head markers (forehead centre and left, left temple) seen only frontally for 60 frames:
// each frontal blob pairs with its decoy's mirror blobs into a candidate 4 mm off, next to its
// prediction, and the three decoys agree with one another and with some true head markers like a
// second head. The head pose stays within 0.6 degrees of the truth in every frame and never uses a
// decoy.
TEST(HiddenHeadMarker, PipelineKeepsTheHeadWithinTheLimitInEveryFrame) {
  core::PipelineConfig config;
  config.rig = core::loadRig(kRig);
  config.colours = core::loadColourClasses(kColours);
  sim::SimOptions options;
  options.seed = 6;
  for (const char* spec : {"302:20:79:frontal", "303:20:79:frontal", "305:20:79:frontal"})
    options.hidden_head_markers.push_back(sim::parseHiddenHeadMarker(spec));
  const sim::Simulator simulator(config.rig, options);
  config.layout = simulator.layout();
  core::Pipeline pipeline(config);
  const std::vector<int> head = config.layout.headMarkerIndices();
  const std::size_t first_decoy = config.layout.markers.size() - options.hidden_head_markers.size();
  double worst = 0.0, worst_window = 0.0;
  int decoy_candidates = 0, window_frames = 0, measured = 0;
  cv::Mat image;
  for (std::uint32_t f = 0; f < 100; ++f) {
    const sim::FrameTruth truth = simulator.truth(f);
    simulator.render(truth, image);
    const core::PipelineFrame& out = pipeline.process(image, core::PixelFormat::Bgr8, truth.stamp, f);
    ASSERT_NE(out.head.status, core::HeadPoseStatus::Lost) << "frame " << f;
    measured += out.head.status == core::HeadPoseStatus::Measured;
    const double err = core::evaluation::rotationError(out.head.pose, truth.head_pose) / kDeg;
    worst = std::max(worst, err);
    EXPECT_LE(err, 0.6) << "frame " << f;
    if (f < 20 || f > 79) continue;
    ++window_frames;
    worst_window = std::max(worst_window, err);
    for (const core::Candidate& c : out.candidates.candidates)
      for (std::size_t d = first_decoy; d < config.layout.markers.size(); ++d)
        if ((c.position - truth.positions[d]).norm() < 0.001) ++decoy_candidates;
    // Each head marker is either missing from the fit or fitted to a candidate at its truth.
    for (std::size_t h = 0; h < head.size(); ++h) {
      const int used = out.head.marker_candidate[h];
      if (used < 0) continue;
      const Eigen::Vector3d& p = out.candidates.candidates[static_cast<std::size_t>(used)].position;
      EXPECT_LT((p - truth.positions[static_cast<std::size_t>(head[h])]).norm(), 0.0015)
          << "frame " << f << " head marker " << config.layout.markers[static_cast<std::size_t>(head[h])].id;
    }
  }
  std::printf(
      "[hidden head marker] 302, 303, 305 seen only frontally in frames 20..79 beside decoys (%d decoy "
      "candidates in %d frames): head rotation error up to %.3f deg in the window, %.3f deg over 100 frames; "
      "%d of 100 measured\n",
      decoy_candidates, window_frames, worst_window, worst, measured);
  EXPECT_GT(decoy_candidates, window_frames);  // the scenario does put wrong candidates there
}
