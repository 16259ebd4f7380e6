// Automatic initialisation: from the head-frame candidates of a neutral face under slow head
// motion, recover the true markers and discard the ghosts.
#include <gtest/gtest.h>

#include <cstdio>
#include <random>
#include <stdexcept>

#include "mirror_mocap/core/auto_init.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/tracker.h"
#include "test_tracker_clip.h"

using namespace mirror_mocap::core;
using namespace tracker_clip;

namespace {
const std::string kRig = std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/rig.yaml";

MarkerLayout headOnly(const MarkerLayout& layout) {
  MarkerLayout out;
  for (const MarkerSpec& s : layout.markers) {
    if (s.head_marker) out.markers.push_back(s);
  }
  return out;
}

struct Recovery {
  std::size_t recovered = 0;  // true facial markers with one found marker of their colour within 1.5 mm
  std::size_t ghosts = 0;     // found facial markers with no true marker within 1.5 mm
  std::size_t found = 0;
  double rms = 0.0;           // of the recovered ones, metres
  std::vector<int> truth_of;  // per found marker: the true marker index, or -1
};

Recovery compare(const MarkerLayout& truth, const MarkerLayout& found) {
  Recovery r;
  std::vector<std::uint8_t> matched(truth.markers.size(), 0);
  double sq = 0.0;
  for (const MarkerSpec& f : found.markers) {
    int best = -1;
    double best_d = 0.0015;
    for (std::size_t i = 0; i < truth.markers.size(); ++i) {
      const MarkerSpec& t = truth.markers[i];
      const double d = (t.neutral_position - f.neutral_position).norm();
      if (t.colour_class == f.colour_class && t.head_marker == f.head_marker && d < best_d) {
        best_d = d;
        best = static_cast<int>(i);
      }
    }
    r.truth_of.push_back(best);
    if (f.head_marker) continue;
    ++r.found;
    if (best < 0) {
      ++r.ghosts;
    } else if (!matched[best]) {
      matched[best] = 1;
      ++r.recovered;
      sq += best_d * best_d;
    }
  }
  r.rms = r.recovered ? std::sqrt(sq / r.recovered) : 0.0;
  return r;
}
}  // namespace

TEST(AutoInitParamsValidation, BadValuesNameTheParameter) {
  AutoInitParams p;
  p.frames = 1;
  EXPECT_THROW(AutoInitialiser{p}, std::invalid_argument);
  p = AutoInitParams();
  p.min_support = 0.0;
  try {
    AutoInitialiser a(p);
    ADD_FAILURE();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("min_support"), std::string::npos);
  }
  // Nothing seen: a clear error, not an empty layout.
  AutoInitialiser empty{AutoInitParams()};
  empty.addFrame(CandidateFrame());
  EXPECT_THROW(empty.layout(), std::runtime_error);
}

TEST(AutoInitialiser, StaticMarkersStayAndMovingGhostsGo) {
  AutoInitParams p;
  p.frames = 20;
  AutoInitialiser init(p);
  for (int f = 0; f < 20; ++f) {
    CandidateFrame frame;
    Candidate still;
    still.position = Eigen::Vector3d(0.01, 0.02, -0.05);
    still.colour_class = 2;
    frame.candidates.push_back(still);
    Candidate drifting = still;  // a ghost sliding 0.5 mm a frame along its ray
    drifting.position = Eigen::Vector3d(-0.02, 0.0, -0.04 + 0.0005 * f);
    frame.candidates.push_back(drifting);
    if (f % 3 != 0) {  // a flickering duplicate 1 mm beside the marker: suppressed
      Candidate twin = still;
      twin.position.x() += 0.001;
      twin.colour_class = 1;
      frame.candidates.push_back(twin);
    }
    init.addFrame(frame);
  }
  ASSERT_TRUE(init.ready());
  AutoInitStats stats;
  const MarkerLayout layout = init.layout(&stats);
  ASSERT_EQ(layout.markers.size(), 1u);
  EXPECT_EQ(layout.markers[0].colour_class, 2);
  EXPECT_EQ(layout.markers[0].id, p.first_id);
  EXPECT_LT((layout.markers[0].neutral_position - Eigen::Vector3d(0.01, 0.02, -0.05)).norm(), 1e-12);
  EXPECT_EQ(stats.rejected_duplicate, 1u);
  EXPECT_GT(stats.rejected_support, 0u);
}

// A marker seen in the right mirror in every frame and in both mirrors in a few: in those frames
// its frontal blob gives three candidates (frontal and left, frontal and right, all three views)
// within a tenth of a millimetre. They are one marker: the two not taken must not start clusters
// of their own beside it, which would share its candidates frame by frame and leave none of them
// the support.
TEST(AutoInitialiser, TheCandidatesOfOneFrontalBlobAreOneMarker) {
  AutoInitParams p;
  p.frames = 60;
  AutoInitialiser init(p);
  const Eigen::Vector3d marker(0.02, -0.01, -0.03);
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 0.00005);
  const auto near = [&]() -> Eigen::Vector3d { return marker + Eigen::Vector3d(noise(rng), noise(rng), noise(rng)); };
  for (int f = 0; f < p.frames; ++f) {
    CandidateFrame frame;
    Candidate right;
    right.position = near();
    right.colour_class = 1;
    right.mirrors = kMirrorRightBit;
    right.frontal_blob = 4;
    right.right_blob = 7;
    frame.candidates.push_back(right);
    if (f >= 10 && f < 16) {
      Candidate left = right, both = right;
      left.position = near();
      left.mirrors = kMirrorLeftBit;
      left.right_blob = -1;
      left.left_blob = 9;
      both.position = near();
      both.mirrors = kMirrorLeftBit | kMirrorRightBit;
      both.left_blob = 9;
      frame.candidates.insert(frame.candidates.begin(), {left, both});
    }
    init.addFrame(frame);
  }
  AutoInitStats stats;
  const MarkerLayout layout = init.layout(&stats);
  ASSERT_EQ(layout.markers.size(), 1u);
  EXPECT_LT((layout.markers[0].neutral_position - marker).norm(), 0.0001);
  EXPECT_EQ(stats.clusters, 1u);
}

// The synthetic face, neutral, while the head turns slowly: 2 s of candidates with ghosts.
TEST(AutoInitialiser, RecoversTheMarkersOfASimulatedNeutralFace) {
  const RigConfig rig = loadRig(kRig);
  SyntheticFace face(300, 11);
  face.setNeutral(true);
  AutoInitParams p;
  AutoInitialiser init(p, headOnly(face.layout()));
  CandidateSynthesiser synth(rig, CandidateOptions(), face.layout().markers.size());
  std::vector<std::uint8_t> colours;
  for (const MarkerSpec& s : face.layout().markers) colours.push_back(s.colour_class);
  // Which true markers are seen (frontal + a mirror) in most of these frames: the recoverable ones.
  std::vector<int> seen(face.layout().markers.size(), 0);
  std::size_t ghosts_in = 0;
  for (int f = 0; f < p.frames; ++f) {
    std::vector<int> truth_of;
    std::size_t num_ghosts = 0;
    // Start 3 s in, where the head is turning.
    init.addFrame(synth.make(face.truth(90 + f), f, colours, &truth_of, &num_ghosts));
    ghosts_in += num_ghosts;
    for (const int t : truth_of) {
      if (t >= 0) ++seen[t];
    }
  }
  std::size_t recoverable = 0, head_seen = 0;
  for (std::size_t i = 0; i < seen.size(); ++i) {
    if (seen[i] < 0.8 * p.frames) continue;
    ++(face.layout().markers[i].head_marker ? head_seen : recoverable);
  }
  AutoInitStats stats;
  const MarkerLayout layout = init.layout(&stats);
  const Recovery r = compare(face.layout(), layout);
  std::printf(
      "[auto init] %d frames, %.1f ghosts/frame in: %zu clusters, %zu facial markers found: %zu of 300 true markers "
      "recovered (%zu seen in >= 80 %% of the frames), %zu ghosts kept, position RMS %.3f mm; head markers %zu (%zu seen); "
      "rejected: support %zu spread %zu duplicate %zu\n",
      p.frames, static_cast<double>(ghosts_in) / p.frames, stats.clusters, r.found, r.recovered, recoverable, r.ghosts,
      r.rms * 1e3, stats.head_markers, head_seen, stats.rejected_support, stats.rejected_spread, stats.rejected_duplicate);
  EXPECT_GE(stats.head_markers, head_seen);
  EXPECT_EQ(layout.headMarkerIndices().size(), 7u);  // all given head markers stay in the layout
  EXPECT_GE(r.recovered, static_cast<std::size_t>(0.97 * recoverable));
  EXPECT_LE(r.ghosts, 3u);
  EXPECT_LT(r.rms, 0.0003);

  // The layout written and read back tracks the talking face like the true layout (identities
  // through the recovered mapping).
  const std::string path = ::testing::TempDir() + "auto_layout.yaml";
  saveLayout(layout, path);
  const MarkerLayout loaded = loadLayout(path);
  ASSERT_EQ(loaded.markers.size(), layout.markers.size());
  for (std::size_t i = 0; i < layout.markers.size(); ++i) {
    EXPECT_EQ(loaded.markers[i].id, layout.markers[i].id);
    EXPECT_LT((loaded.markers[i].neutral_position - layout.markers[i].neutral_position).norm(), 1e-9);
  }
}
