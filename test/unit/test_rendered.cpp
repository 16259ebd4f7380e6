// The physically rendered clip (shared data rendered/blender_jaw: Blender Cycles, real mirror
// reflections, shaded marker spheres, silhouettes, sampling noise) against its exact ground truth:
// the committed fixtures, the colour classes learned from it, extraction and candidates.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>

#include "mirror_mocap/core/colour_classes.h"
#include "mirror_mocap/core/extraction.h"
#include "mirror_mocap/core/triangulation.h"
#include "rendered_truth.h"

using namespace mirror_mocap::core;
namespace rt = rendered_truth;

namespace {

constexpr double kCrowdedPx = 5.0;  // a same-colour marker closer than this in a view: crowded
constexpr double kMatchPx = 1.5;    // a blob this close to the projected truth is that marker's

// The fixtures are what rigFromTruth/layoutFromTruth make of truth.json (regenerated with
// MIRROR_MOCAP_WRITE_FIXTURES=1).
TEST(RenderedFixtures, RigAndLayoutMatchTheTruth) {
  SKIP_WITHOUT_RENDERED_CLIP();
  const rt::Truth& t = rt::truth();
  ASSERT_EQ(t.frames.size(), 180u);
  ASSERT_EQ(t.markers.size(), 307u);
  const RigConfig derived = rt::rigFromTruth(t);
  const MarkerLayout derived_layout = rt::layoutFromTruth(t);
  if (std::getenv("MIRROR_MOCAP_WRITE_FIXTURES")) {
    saveRig(derived, rt::fixtureDir() + "/rig.yaml");
    saveLayout(derived_layout, rt::fixtureDir() + "/layout.yaml");
  }
  const RigConfig rig = loadRig(rt::fixtureDir() + "/rig.yaml");
  EXPECT_EQ(rig.camera.width(), 720);
  EXPECT_EQ(rig.camera.height(), 480);
  EXPECT_FALSE(rig.camera.hasDistortion());
  for (int i = 0; i < 9; ++i) EXPECT_NEAR(rig.camera.K()[i], t.K[i], 1e-9);
  for (int side = 0; side < 2; ++side) {
    const MirrorPlane& m = side == 0 ? rig.left_mirror : rig.right_mirror;
    const rt::TruthMirror& tm = side == 0 ? t.left : t.right;
    EXPECT_LT((m.normal() - tm.normal).norm(), 1e-9);
    EXPECT_NEAR(m.distance(), tm.distance, 1e-9);
    EXPECT_LT((m.centre() - tm.centre).norm(), 1e-9);
  }
  for (int v = 0; v < kNumViews; ++v) {
    EXPECT_DOUBLE_EQ(rig.view_regions[v].x_min, derived.view_regions[v].x_min);
    EXPECT_DOUBLE_EQ(rig.view_regions[v].x_max, derived.view_regions[v].x_max);
  }
  EXPECT_LT((rig.face_box.min - derived.face_box.min).norm(), 1e-9);
  EXPECT_LT((rig.face_box.max - derived.face_box.max).norm(), 1e-9);
  // Every marker of every frame lies in the face box and in its views' regions.
  for (const auto& f : t.frames)
    for (std::size_t i = 0; i < f.markers.size(); ++i) {
      ASSERT_TRUE(rig.face_box.contains(f.markers[i])) << "marker " << i;
      for (int v = 0; v < kNumViews; ++v) {
        if (!rt::visibleInImage(t, f, i, v)) continue;
        const Eigen::Vector2d p = rt::projectInView(t, f.markers[i], v);
        View seen;
        ASSERT_TRUE(rig.viewOf(p.x(), p.y(), &seen));
        ASSERT_EQ(int(seen), v) << "marker " << i << " at " << p.transpose();
      }
    }

  const MarkerLayout layout = loadLayout(rt::fixtureDir() + "/layout.yaml", 4, true);
  ASSERT_EQ(layout.markers.size(), t.markers.size());
  EXPECT_EQ(layout.headMarkerIndices().size(), 7u);
  const rt::TruthFrame& f0 = t.frames[0];
  for (const auto& s : layout.markers) {
    EXPECT_EQ(s.colour_class, t.markers[s.id].colour);
    EXPECT_EQ(s.head_marker, t.markers[s.id].head);
    // The layout in the head frame of frame 0 maps back onto frame 0's true positions.
    EXPECT_LT((f0.head_R * s.neutral_position + f0.head_t - f0.markers[s.id]).norm(), 2e-6) << s.name;
  }
}

// Fraction of each marker's projected pixels (a 3x3 patch at its frame-0 centres) that a set of
// colour classes gives the marker's own class.
double ownClassFraction(const std::vector<ColourClass>& classes, std::vector<double>* per_class) {
  const rt::Truth& t = rt::truth();
  const ColourLookup lookup(classes);
  std::vector<int> hit(4, 0), total(4, 0);
  for (std::size_t k = 0; k < rt::frames().size(); k += 30) {
    const cv::Mat& img = rt::frames()[k];
    const rt::TruthFrame& f = t.frames[k];
    for (std::size_t i = 0; i < f.markers.size(); ++i)
      for (int v = 0; v < 3; ++v) {
        if (!rt::visibleInImage(t, f, i, v)) continue;
        const Eigen::Vector2d p = rt::projectInView(t, f.markers[i], v);
        const int cx = int(std::lround(p.x())), cy = int(std::lround(p.y()));
        const cv::Vec3b bgr = img.at<cv::Vec3b>(cy, cx);
        if (std::max({bgr[0], bgr[1], bgr[2]}) < 0.3 * 255) continue;  // dim centre: not a colour sample
        const int c = t.markers[i].colour;
        ++total[c];
        hit[c] += lookup.classify(bgr[2], bgr[1], bgr[0]) == c;
      }
  }
  int h = 0, n = 0;
  for (int c = 0; c < 4; ++c) {
    h += hit[c];
    n += total[c];
    if (per_class) per_class->push_back(total[c] ? double(hit[c]) / total[c] : 0.0);
  }
  return n ? double(h) / n : 0.0;
}

// The committed colours were learned by train_colours from every 6th frame (numbered as
// config/colours.yaml, whose classes are the clip's 0..3). Learning again from the clip gives
// classes that label the markers' centre pixels as well.
TEST(RenderedColours, LearnedClassesClassifyTheMarkers) {
  SKIP_WITHOUT_RENDERED_CLIP();
  ASSERT_EQ(rt::frames().size(), 180u);
  const auto committed = loadColourClasses(rt::fixtureDir() + "/colours.yaml");
  ASSERT_EQ(committed.size(), 4u);
  std::vector<Eigen::Vector3f> colours;
  for (std::size_t k = 0; k < rt::frames().size(); k += 6) collectBrightColours(rt::frames()[k], 0.3, 4, colours);
  ColourLearningOptions options;
  auto relearned = learnColourClasses(colours, options);
  matchToReference(relearned, loadColourClasses(MIRROR_MOCAP_SOURCE_DIR "/config/colours.yaml"));
  std::vector<double> committed_per_class, relearned_per_class;
  const double committed_rate = ownClassFraction(committed, &committed_per_class);
  const double relearned_rate = ownClassFraction(relearned, &relearned_per_class);
  std::printf("[ rendered ] marker centre pixels in their own class: committed %.4f, relearned %.4f\n", committed_rate,
              relearned_rate);
  for (int c = 0; c < 4; ++c)
    std::printf("[ rendered ]   class %d %-10s committed %.4f relearned %.4f\n", c, committed[c].name.c_str(),
                committed_per_class[c], relearned_per_class[c]);
  EXPECT_GE(committed_rate, 0.995);
  EXPECT_GE(relearned_rate, committed_rate - 0.003);
  for (int c = 0; c < 4; ++c) EXPECT_EQ(relearned[c].name, committed[c].name);
}

struct ViewCounts {
  long visible = 0, found = 0, crowded = 0, crowded_found = 0, crowded_split_wrong = 0;
  double sq_error = 0.0;
  long blobs = 0, spurious = 0, wrong_class = 0;
};

struct ExtractionResult {
  ViewCounts views[3];
  // Per frame: the index of the blob found for each marker in each view (-1: none).
  std::vector<std::vector<std::array<int, 3>>> blob_of;
  std::vector<std::vector<std::array<bool, 3>>> crowded;  // per frame, marker, view
  std::vector<BlobFrame> blob_frames;
};

const ExtractionResult& extractClip() {
  static const ExtractionResult result = [] {
    ExtractionResult r;
    const rt::Truth& t = rt::truth();
    const RigConfig rig = loadRig(rt::fixtureDir() + "/rig.yaml");
    MarkerExtractor extractor(loadColourClasses(rt::fixtureDir() + "/colours.yaml"), rig, ExtractionParams{});
    const std::size_t n = t.markers.size();
    for (std::size_t k = 0; k < rt::frames().size(); ++k) {
      BlobFrame bf;
      extractor.extract(rt::frames()[k], PixelFormat::Bgr8, bf);
      const rt::TruthFrame& f = t.frames[k];
      std::vector<std::array<int, 3>> blob_of(n, {-1, -1, -1});
      std::vector<std::array<bool, 3>> crowded_of(n, {false, false, false});
      std::vector<std::array<Eigen::Vector2d, 3>> proj(n);
      for (std::size_t i = 0; i < n; ++i)
        for (int v = 0; v < 3; ++v) proj[i][v] = rt::projectInView(t, f.markers[i], v);
      for (int v = 0; v < 3; ++v) {
        ViewCounts& c = r.views[v];
        for (std::size_t i = 0; i < n; ++i) {
          if (!rt::visibleInImage(t, f, i, v)) continue;
          bool crowded = false;
          for (std::size_t j = 0; j < n && !crowded; ++j)
            crowded = j != i && f.visible[j][v] && t.markers[j].colour == t.markers[i].colour &&
                      (proj[j][v] - proj[i][v]).norm() < kCrowdedPx;
          int best = -1;
          double best_d = kMatchPx;
          for (std::size_t b = 0; b < bf.blobs.size(); ++b) {
            const Blob& blob = bf.blobs[b];
            if (int(blob.view) != v || blob.colour_class != t.markers[i].colour) continue;
            const double d = (Eigen::Vector2d(blob.x, blob.y) - proj[i][v]).norm();
            if (d < best_d) best_d = d, best = int(b);
          }
          blob_of[i][v] = best;
          crowded_of[i][v] = crowded;
          if (crowded) {
            ++c.crowded;
            c.crowded_found += best >= 0;
          } else {
            ++c.visible;
            if (best >= 0) {
              ++c.found;
              c.sq_error += best_d * best_d;
            }
          }
        }
        // A blob is spurious when no marker (visible or not: a marker whose centre is hidden may
        // still show a sliver) of any colour projects within 3 px of it in its view.
        for (const Blob& blob : bf.blobs) {
          if (int(blob.view) != v) continue;
          ++c.blobs;
          double nearest = 1e9;
          int nearest_colour = -1;
          for (std::size_t i = 0; i < n; ++i) {
            const double d = (Eigen::Vector2d(blob.x, blob.y) - proj[i][v]).norm();
            if (d < nearest) nearest = d, nearest_colour = t.markers[i].colour;
          }
          if (nearest > 3.0)
            ++c.spurious;
          else if (nearest_colour != blob.colour_class)
            ++c.wrong_class;
        }
      }
      r.blob_of.push_back(std::move(blob_of));
      r.crowded.push_back(std::move(crowded_of));
      r.blob_frames.push_back(std::move(bf));
    }
    return r;
  }();
  return result;
}

TEST(RenderedExtraction, FindsTheVisibleMarkersAtTheirProjectedCentres) {
  SKIP_WITHOUT_RENDERED_CLIP();
  ASSERT_EQ(rt::frames().size(), 180u);
  const ExtractionResult& r = extractClip();
  for (int v = 0; v < 3; ++v) {
    const ViewCounts& c = r.views[v];
    const double found = double(c.found) / c.visible;
    const double rms = std::sqrt(c.sq_error / c.found);
    const double spurious = double(c.spurious) / c.blobs;
    std::printf(
        "[ rendered ] %-7s uncrowded %ld found %.4f centroid RMS %.3f px | crowded %ld (%.1f %% of visible) found "
        "%.4f | blobs %ld spurious %.4f wrong class %.4f\n",
        viewName(View(v)), c.visible, found, rms, c.crowded, 100.0 * c.crowded / (c.crowded + c.visible),
        double(c.crowded_found) / std::max(1L, c.crowded), c.blobs, spurious, double(c.wrong_class) / c.blobs);
    EXPECT_GE(found, 0.99) << viewName(View(v));
    EXPECT_LE(rms, 0.3) << viewName(View(v));
    EXPECT_LE(spurious, 0.01) << viewName(View(v));
  }
}

// The true pair (the blobs extraction found for the marker in both views) among the candidates,
// for 99 % of the samples seen frontally and in a mirror, crowded or not, and of those uncrowded in
// both views.
TEST(RenderedCandidates, TruePairPresentForMarkersSeenFrontallyAndInAMirror) {
  SKIP_WITHOUT_RENDERED_CLIP();
  const rt::Truth& t = rt::truth();
  const ExtractionResult& r = extractClip();
  CandidateTriangulator triangulator(loadRig(rt::fixtureDir() + "/rig.yaml"));
  long pairs = 0, present = 0, uncrowded = 0, uncrowded_present = 0, found_blobs = 0, found_present = 0, candidates = 0;
  double sq_error = 0.0;
  for (std::size_t k = 0; k < r.blob_frames.size(); ++k) {
    CandidateFrame cf;
    triangulator.triangulate(r.blob_frames[k], cf);
    candidates += long(cf.candidates.size());
    const rt::TruthFrame& f = t.frames[k];
    for (std::size_t i = 0; i < f.markers.size(); ++i)
      for (int side = 0; side < 2; ++side) {
        const int v = 1 + side;
        if (!rt::visibleInImage(t, f, i, 0) || !rt::visibleInImage(t, f, i, v)) continue;
        ++pairs;
        const bool clear = !r.crowded[k][i][0] && !r.crowded[k][i][v];
        uncrowded += clear;
        const int fb = r.blob_of[k][i][0], mb = r.blob_of[k][i][v];
        const bool blobs_found = fb >= 0 && mb >= 0;
        found_blobs += blobs_found;
        bool ok = false;
        for (const Candidate& c : cf.candidates) {
          if (!blobs_found || c.frontal_blob != fb || (side == 0 ? c.left_blob : c.right_blob) != mb) continue;
          if (!ok) sq_error += (c.position - f.markers[i]).squaredNorm();
          ok = true;
        }
        present += ok;
        uncrowded_present += ok && clear;
        found_present += ok && blobs_found;
      }
  }
  const double rate = double(present) / pairs, uncrowded_rate = double(uncrowded_present) / uncrowded;
  std::printf(
      "[ rendered ] candidates: %ld frontal+mirror samples, true pair present %.4f; uncrowded in both views %ld: "
      "%.4f; both blobs found %ld: %.4f; 3D RMS of true pairs %.3f mm; %.1f candidates a frame\n",
      pairs, rate, uncrowded, uncrowded_rate, found_blobs, double(found_present) / found_blobs,
      1000.0 * std::sqrt(sq_error / present), double(candidates) / r.blob_frames.size());
  EXPECT_GE(uncrowded_rate, 0.99);
  EXPECT_GE(rate, 0.99);
  EXPECT_LE(1000.0 * std::sqrt(sq_error / present), 0.6);
}

}  // namespace
