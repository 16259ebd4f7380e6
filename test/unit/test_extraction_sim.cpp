// Marker extraction measured against the simulator's ground truth: a clip with head motion and
// facial motion, per view. Prints the figures (recall, precision, colour, centroid RMS, near
// same-class pairs) so that they can be quoted.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <limits>
#include <vector>

#include "mirror_mocap/core/colour_classes.h"
#include "mirror_mocap/core/extraction.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/sim/simulator.h"

using namespace mirror_mocap;

namespace {

core::RigConfig defaultRig() { return core::loadRig(MIRROR_MOCAP_SOURCE_DIR "/config/rig.yaml"); }
std::vector<core::ColourClass> shippedColours() {
  return core::loadColourClasses(MIRROR_MOCAP_SOURCE_DIR "/config/colours.yaml");
}

struct ClipScore {
  std::size_t truth = 0, extracted = 0, matched = 0, colour_right = 0;
  double sum_sq = 0.0;
  std::size_t near_pairs = 0;           // same-class truth pairs in one view closer than 2 merge distances
  std::size_t near_pairs_merged = 0;    // ... of which extraction gave one blob for both
  std::size_t near_pairs_touching = 0;  // ... closer than the merge distance
  std::array<std::size_t, core::kNumViews> truth_per_view{}, extracted_per_view{};
  std::vector<std::size_t> blobs_per_frame;

  double recall() const { return truth ? double(matched) / truth : 0.0; }
  double precision() const { return extracted ? double(matched) / extracted : 0.0; }
  double colourRate() const { return matched ? double(colour_right) / matched : 0.0; }
  double rms() const { return matched ? std::sqrt(sum_sq / matched) : 0.0; }
  void print(const char* what) const {
    std::printf(
        "%s: %zu truth blobs, %zu extracted, recall %.4f, precision %.4f, colour %.5f, centroid RMS %.4f px; "
        "same-class pairs < 2 merge distances: %zu (%zu < merge distance), merged into one blob: %zu\n",
        what, truth, extracted, recall(), precision(), colourRate(), rms(), near_pairs, near_pairs_touching, near_pairs_merged);
  }
};

// One-to-one matching, greedy by distance, truth blob <-> extracted blob of the same view within
// `gate` pixels.
ClipScore scoreClip(const sim::Simulator& simulator, core::MarkerExtractor& extractor, std::uint32_t first, std::uint32_t frames,
                    std::uint32_t step, double gate) {
  ClipScore score;
  cv::Mat bgr;
  const double merge = extractor.params().merge_distance;
  for (std::uint32_t f = first; f < first + frames * step; f += step) {
    const sim::FrameTruth truth = simulator.truth(f);
    simulator.render(truth, bgr);
    core::BlobFrame out;
    extractor.extract(bgr, core::PixelFormat::Bgr8, out);
    const core::BlobFrame expected = simulator.truthBlobs(truth);
    score.truth += expected.blobs.size();
    score.extracted += out.blobs.size();
    score.blobs_per_frame.push_back(out.blobs.size());
    for (const auto& b : expected.blobs) ++score.truth_per_view[static_cast<int>(b.view)];
    for (const auto& b : out.blobs) ++score.extracted_per_view[static_cast<int>(b.view)];

    struct Pair {
      double d;
      std::size_t t, e;
    };
    std::vector<Pair> pairs;
    for (std::size_t t = 0; t < expected.blobs.size(); ++t)
      for (std::size_t e = 0; e < out.blobs.size(); ++e) {
        const auto& a = expected.blobs[t];
        const auto& b = out.blobs[e];
        if (a.view != b.view) continue;
        const double d = std::hypot(a.x - b.x, a.y - b.y);
        if (d < gate) pairs.push_back({d, t, e});
      }
    std::sort(pairs.begin(), pairs.end(), [](const Pair& a, const Pair& b) { return a.d < b.d; });
    std::vector<int> truth_to(expected.blobs.size(), -1), taken(out.blobs.size(), 0);
    for (const auto& p : pairs) {
      if (truth_to[p.t] >= 0 || taken[p.e]) continue;
      truth_to[p.t] = static_cast<int>(p.e);
      taken[p.e] = 1;
      ++score.matched;
      score.colour_right += expected.blobs[p.t].colour_class == out.blobs[p.e].colour_class;
      score.sum_sq += p.d * p.d;
    }
    // Near same-class pairs: does each keep its own blob?
    for (std::size_t i = 0; i < expected.blobs.size(); ++i)
      for (std::size_t j = i + 1; j < expected.blobs.size(); ++j) {
        const auto& a = expected.blobs[i];
        const auto& b = expected.blobs[j];
        if (a.view != b.view || a.colour_class != b.colour_class) continue;
        const double d = std::hypot(a.x - b.x, a.y - b.y);
        if (d >= 2.0 * merge) continue;
        ++score.near_pairs;
        score.near_pairs_touching += d < merge;
        score.near_pairs_merged += truth_to[i] < 0 || truth_to[j] < 0;
      }
  }
  return score;
}

}  // namespace

TEST(ExtractionVsSimulator, ShippedColoursMatchTheSimulatorsClassColours) {
  const auto classes = shippedColours();
  ASSERT_EQ(classes.size(), static_cast<size_t>(sim::kNumColourClasses));
  const core::ColourLookup lookup(classes);
  for (int c = 0; c < sim::kNumColourClasses; ++c) {
    const auto& rgb = sim::kClassRgb[c];
    const Eigen::Vector3d n = core::normalisedColour(rgb[0], rgb[1], rgb[2]);
    EXPECT_EQ(core::nearestColourClass(classes, n), c);
    // At the brightness of a dim marker, after 8-bit rounding.
    const double peak = std::max({rgb[0], rgb[1], rgb[2]});
    for (double level : {80.0, 160.0, 250.0}) {
      const unsigned r = std::lround(level * rgb[0] / peak), g = std::lround(level * rgb[1] / peak),
                     b = std::lround(level * rgb[2] / peak);
      EXPECT_EQ(lookup.classify(r, g, b), c) << classes[c].name << " at " << level;
    }
  }
}

TEST(ExtractionVsSimulator, ClipWithHeadMotionMeetsTheAccuracyTargets) {
  const core::RigConfig rig = defaultRig();
  sim::SimOptions options;  // 300 markers, default noise, talking, head motion
  const sim::Simulator simulator(rig, options);
  core::MarkerExtractor extractor(shippedColours(), rig, core::ExtractionParams());
  const ClipScore score = scoreClip(simulator, extractor, 0, 40, 7, 1.5);
  score.print("progressive");
  EXPECT_GT(score.truth, 40u * 500u);
  EXPECT_GE(score.recall(), 0.995);
  EXPECT_GE(score.precision(), 0.995);
  EXPECT_GE(score.colourRate(), 0.999);
  EXPECT_LE(score.rms(), 0.15);

  options.interlaced = true;
  const sim::Simulator interlaced(rig, options);
  // The truth is the even field's instant; the odd field is half a frame later, so a moving
  // marker's blob lies between the two: a wider gate, and no centroid target.
  const ClipScore combed = scoreClip(interlaced, extractor, 0, 40, 7, 3.0);
  combed.print("interlaced");
  EXPECT_GE(combed.recall(), 0.995);
  EXPECT_GE(combed.precision(), 0.995);
  EXPECT_GE(combed.colourRate(), 0.999);
  // Same counts: no doubled blobs from the two fields.
  for (int v = 0; v < core::kNumViews; ++v) {
    const double a = static_cast<double>(score.extracted_per_view[v]), b = static_cast<double>(combed.extracted_per_view[v]);
    EXPECT_NEAR(b / a, 1.0, 0.005) << core::viewName(static_cast<core::View>(v));
  }
}

// Classes learned from one clip classify another clip (other seed: other layout, brightness,
// noise) as well as the hand-written file.
TEST(ExtractionVsSimulator, LearnedColoursClassifyAnotherClipAsWellAsTheShippedFile) {
  const core::RigConfig rig = defaultRig();
  sim::SimOptions train_options;
  train_options.seed = 11;
  const sim::Simulator train(rig, train_options);
  std::vector<Eigen::Vector3f> colours;
  cv::Mat bgr;
  for (std::uint32_t f = 0; f < 60; f += 12) {
    train.render(train.truth(f), bgr);
    core::collectBrightColours(bgr, 0.3, 1, colours);
  }
  const auto shipped = shippedColours();
  auto learned = core::learnColourClasses(colours, core::ColourLearningOptions());
  core::matchToReference(learned, shipped);

  sim::SimOptions test_options;
  test_options.seed = 12;
  const sim::Simulator test(rig, test_options);
  core::MarkerExtractor by_hand(shipped, rig, core::ExtractionParams());
  core::MarkerExtractor by_learned(learned, rig, core::ExtractionParams());
  const ClipScore h = scoreClip(test, by_hand, 0, 15, 11, 1.5);
  const ClipScore l = scoreClip(test, by_learned, 0, 15, 11, 1.5);
  h.print("test clip, shipped colours");
  l.print("test clip, learned colours");
  EXPECT_GE(l.colourRate(), 0.999);
  EXPECT_GE(l.colourRate(), h.colourRate() - 0.0005);
  EXPECT_GE(l.recall(), h.recall() - 0.001);
  EXPECT_GE(l.precision(), h.precision() - 0.001);
}

// A denser layout painted with more colours (1000 markers, 13 hues: about 75 markers per class, as
// on the default rig), classified with the colour classes the simulator renders them in. Hues
// 28 degrees apart are closer than the 4 pigments: where markers of neighbouring hues touch, the
// blended rim takes a hue in between, so about 1.5 % of the blobs get a neighbouring class (the
// 4-colour clip: 0.1 %) and the rims make a few spurious blobs.
TEST(ExtractionVsSimulator, DenseLayoutWithThirteenColoursIsExtracted) {
  const core::RigConfig rig = defaultRig();
  sim::SimOptions options;
  options.num_markers = 1000;
  options.num_colour_classes = 13;
  const sim::Simulator simulator(rig, options);
  std::array<int, 13> per_class{};
  for (const auto& m : simulator.layout().markers) {
    ASSERT_LT(m.colour_class, 13);
    ++per_class[m.colour_class];
  }
  for (int c = 0; c < 13; ++c) EXPECT_NEAR(per_class[c], 1007 / 13.0, 0.11 * 1007 / 13.0 + 1) << "class " << c;
  const std::vector<core::ColourClass> classes = sim::renderedColourClasses(13);
  ASSERT_EQ(classes.size(), 13u);
  core::MarkerExtractor extractor(classes, rig, core::ExtractionParams());
  const ClipScore score = scoreClip(simulator, extractor, 0, 6, 11, 1.5);
  score.print("1000 markers, 13 colours");
  EXPECT_GT(score.truth, 6u * 1800u);
  EXPECT_GE(score.recall(), 0.98);
  EXPECT_GE(score.precision(), 0.96);
  EXPECT_GE(score.colourRate(), 0.975);
  EXPECT_LE(score.rms(), 0.3);
}
