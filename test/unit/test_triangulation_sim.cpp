// Candidate triangulation on the simulator's ground truth: its blobs (true centroids plus
// centroid noise) and blobs extracted from its rendered frames.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <random>
#include <tuple>

#include "mirror_mocap/core/colour_classes.h"
#include "mirror_mocap/core/extraction.h"
#include "mirror_mocap/core/pipeline.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/triangulation.h"
#include "mirror_mocap/sim/simulator.h"

using namespace mirror_mocap;

namespace {
const std::string kRig = std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/rig.yaml";
const std::string kColours = std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/colours.yaml";

struct SimMeasure {
  int true_pairs = 0, found_pairs = 0, true_triples = 0, found_triples = 0;
  double sq2 = 0.0, sq3 = 0.0;
  long two_view = 0, three_view = 0, all_pairs = 0;
  double rms2() const { return std::sqrt(sq2 / std::max(1, found_pairs)); }
  double rms3() const { return std::sqrt(sq3 / std::max(1, found_triples)); }
};

// Scores one frame: `blob_marker[i]` is the layout index of the marker blob i belongs to (-1: none).
void score(const core::BlobFrame& blobs, const std::vector<int>& blob_marker, const sim::FrameTruth& truth,
           const core::CandidateFrame& out, SimMeasure* m) {
  std::map<std::tuple<int, int, int>, Eigen::Vector3d> by_blobs;
  for (const core::Candidate& c : out.candidates) {
    by_blobs[{c.frontal_blob, c.left_blob, c.right_blob}] = c.position;
    (c.mirrors == 3 ? m->three_view : m->two_view)++;
  }
  // Per marker, its blob in each view.
  std::vector<std::array<int, 3>> of_marker(truth.positions.size(), {-1, -1, -1});
  for (std::size_t i = 0; i < blobs.blobs.size(); ++i) {
    if (blob_marker[i] >= 0) of_marker[blob_marker[i]][static_cast<int>(blobs.blobs[i].view)] = static_cast<int>(i);
  }
  for (std::size_t k = 0; k < of_marker.size(); ++k) {
    const auto& b = of_marker[k];
    if (b[0] < 0) continue;
    for (int side = 1; side <= 2; ++side) {
      if (b[side] < 0) continue;
      ++m->true_pairs;
      auto it = by_blobs.find(side == 1 ? std::make_tuple(b[0], b[1], -1) : std::make_tuple(b[0], -1, b[2]));
      if (it == by_blobs.end()) continue;
      ++m->found_pairs;
      m->sq2 += (it->second - truth.positions[k]).squaredNorm();
    }
    if (b[1] >= 0 && b[2] >= 0) {
      ++m->true_triples;
      auto it = by_blobs.find({b[0], b[1], b[2]});
      if (it != by_blobs.end()) {
        ++m->found_triples;
        m->sq3 += (it->second - truth.positions[k]).squaredNorm();
      }
    }
  }
  std::map<std::pair<int, int>, long> count;
  for (const core::Blob& b : blobs.blobs) ++count[{static_cast<int>(b.view), b.colour_class}];
  for (const auto& kv : count) {
    if (kv.first.first != 0) continue;
    for (int v = 1; v <= 2; ++v) {
      auto it = count.find({v, kv.first.second});
      if (it != count.end()) m->all_pairs += kv.second * it->second;
    }
  }
}

SimMeasure onTruthBlobs(const core::RigConfig& rig, double band_px, double noise_px, int frames) {
  sim::SimOptions options;
  sim::Simulator simulator(rig, options);
  core::TriangulationOptions to;
  to.band_px = band_px;
  core::CandidateTriangulator triangulator(rig, to);
  std::mt19937 rng(17);
  std::normal_distribution<double> noise(0.0, noise_px);
  SimMeasure m;
  core::CandidateFrame out;
  for (int f = 0; f < frames; ++f) {
    const sim::FrameTruth truth = simulator.truth(static_cast<std::uint32_t>(7 * f));
    core::BlobFrame blobs = simulator.truthBlobs(truth);
    std::vector<int> blob_marker;
    for (core::Blob& b : blobs.blobs) {
      b.x += noise(rng);
      b.y += noise(rng);
      blob_marker.push_back(simulator.layout().indexOf(static_cast<std::uint32_t>(b.marker_id)));
    }
    triangulator.triangulate(blobs, out);
    score(blobs, blob_marker, truth, out, &m);
  }
  return m;
}
}  // namespace

TEST(TriangulationSim, TrueBlobsWithCentroidNoise) {
  const core::RigConfig rig = core::loadRig(kRig);
  for (double noise : {0.1, 0.2}) {
    const SimMeasure m = onTruthBlobs(rig, 1.5, noise, 30);
    std::printf(
        "[triangulation sim] truth blobs + %.2f px noise, k 1.5: %d true pairs found %.3f%%, %d triples found "
        "%.3f%%; RMS 2-view %.4f mm, 3-view %.4f mm\n",
        noise, m.true_pairs, 100.0 * m.found_pairs / m.true_pairs, m.true_triples,
        100.0 * m.found_triples / std::max(1, m.true_triples), 1e3 * m.rms2(), 1e3 * m.rms3());
    ASSERT_GT(m.true_pairs, 3000);
    EXPECT_GE(double(m.found_pairs) / m.true_pairs, 0.999);
    EXPECT_LE(m.rms2(), noise * 3.0e-3);  // 0.3 mm at 0.1 px, scaling with the noise
    EXPECT_LE(m.rms3(), noise * 3.0e-3);
    if (m.true_triples > 100) {
      EXPECT_GE(double(m.found_triples) / m.true_triples, 0.999);
    }
  }
}

TEST(TriangulationSim, CandidatesPerTrueMarker) {
  const core::RigConfig rig = core::loadRig(kRig);
  for (double k : {1.0, 1.5, 3.0}) {
    const SimMeasure m = onTruthBlobs(rig, k, 0.1, 15);
    const double per_pair = double(m.two_view) / m.true_pairs;
    std::printf(
        "[triangulation sim] k %.1f px: 2-view candidates per true pair %.3f (found %.3f%%), 3-view per true "
        "triple %.3f; N_f*N_s per true pair %.1f\n",
        k, per_pair, 100.0 * m.found_pairs / m.true_pairs, double(m.three_view) / std::max(1, m.true_triples),
        double(m.all_pairs) / m.true_pairs);
    EXPECT_LT(per_pair, 3.5);
    EXPECT_LT(per_pair * 10.0, double(m.all_pairs) / m.true_pairs);
  }
}

// End to end: blobs extracted from rendered frames, matched to the truth by position.
TEST(TriangulationSim, ExtractedBlobsOfRenderedFrames) {
  const core::RigConfig rig = core::loadRig(kRig);
  sim::SimOptions options;
  sim::Simulator simulator(rig, options);
  core::MarkerExtractor extractor(core::loadColourClasses(kColours), rig, core::ExtractionParams());
  core::CandidateTriangulator triangulator(rig);
  SimMeasure m;
  double sq_centroid = 0.0;
  int n_centroid = 0;
  core::CandidateFrame out;
  for (int f = 0; f < 8; ++f) {
    const sim::FrameTruth truth = simulator.truth(static_cast<std::uint32_t>(11 * f));
    cv::Mat image;
    simulator.render(truth, image);
    core::BlobFrame blobs;
    extractor.extract(image, core::PixelFormat::Bgr8, blobs);
    // An extracted blob is marker k's when it lies within 1 px of k's true centroid in its view
    // and no other marker's true centroid of that class is within 3 px (merged blobs are no one's).
    std::vector<int> blob_marker(blobs.blobs.size(), -1);
    for (std::size_t i = 0; i < blobs.blobs.size(); ++i) {
      const core::Blob& b = blobs.blobs[i];
      const int v = static_cast<int>(b.view);
      int best = -1, near = 0;
      double best_d = 1.0;
      for (std::size_t k = 0; k < truth.positions.size(); ++k) {
        if (!truth.visible[k][v] || simulator.layout().markers[k].colour_class != b.colour_class) continue;
        const double d = (truth.pixels[k][v] - Eigen::Vector2d(b.x, b.y)).norm();
        if (d < 3.0) ++near;
        if (d < best_d) best_d = d, best = static_cast<int>(k);
      }
      if (best >= 0 && near == 1) {
        blob_marker[i] = best;
        sq_centroid += best_d * best_d;
        ++n_centroid;
      }
    }
    triangulator.triangulate(blobs, out);
    score(blobs, blob_marker, truth, out, &m);
  }
  const double centroid_rms = std::sqrt(sq_centroid / std::max(1, n_centroid));
  std::printf(
      "[triangulation sim] extracted blobs of rendered frames: centroid error RMS %.3f px; %d true pairs found "
      "%.3f%%, %d triples found %.3f%%; RMS 2-view %.4f mm, 3-view %.4f mm\n",
      centroid_rms, m.true_pairs, 100.0 * m.found_pairs / std::max(1, m.true_pairs), m.true_triples,
      100.0 * m.found_triples / std::max(1, m.true_triples), 1e3 * m.rms2(), 1e3 * m.rms3());
  ASSERT_GT(m.true_pairs, 500);
  EXPECT_GE(double(m.found_pairs) / m.true_pairs, 0.99);
  EXPECT_LE(m.rms2(), std::max(0.3e-3, 3.0e-3 * centroid_rms));
}

// The pipeline's depth gate follows the head: the simulated clip played 8 times faster (markers move
// up to 23 mm in depth a frame) leaves no more markers without a true candidate than with the gate
// off, while the gate still drops candidates. A prior that stayed where the head was (no head
// velocity) left 0.76 % of the markers seen unresolved here; the gate off, 0.24 %.
TEST(TriangulationSim, PipelineDepthGateFollowsAFastHead) {
  core::PipelineConfig config;
  config.rig = core::loadRig(kRig);
  config.colours = core::loadColourClasses(kColours);
  sim::SimOptions options;
  const sim::Simulator simulator(config.rig, options);
  config.layout = simulator.layout();
  core::PipelineConfig ungated_config = config;
  ungated_config.triangulation.depth_gate_margin = 0.0;
  core::Pipeline gated(config), ungated(ungated_config);
  constexpr int kSpeed = 8, kFrames = 90;
  long seen = 0, unresolved[2] = {0, 0}, candidates[2] = {0, 0}, gated_frames = 0;
  cv::Mat image;
  for (int f = 0; f < kFrames; ++f) {
    const sim::FrameTruth truth = simulator.truth(static_cast<std::uint32_t>(f * kSpeed));
    simulator.render(truth, image);
    const double stamp = f / config.rig.fps;
    core::Pipeline* pipelines[2] = {&gated, &ungated};
    for (int k = 0; k < 2; ++k) {
      const core::PipelineFrame& out =
          pipelines[k]->process(image, core::PixelFormat::Bgr8, stamp, static_cast<std::uint32_t>(f));
      if (k == 0) gated_frames += pipelines[k]->triangulator().lastStats().depth_gate ? 1 : 0;
      if (f < 5) continue;  // the head pose and the tracks start
      candidates[k] += static_cast<long>(out.candidates.candidates.size());
      for (std::size_t i = 0; i < truth.positions.size(); ++i) {
        const std::array<bool, core::kNumViews>& v = truth.visible[i];
        if (!(v[0] && (v[1] || v[2]))) continue;
        seen += k == 0 ? 1 : 0;
        bool resolved = false;
        for (const core::Candidate& c : out.candidates.candidates) {
          resolved = resolved || (c.colour_class == config.layout.markers[i].colour_class &&
                                  (c.position - truth.positions[i]).norm() < 0.001);
        }
        unresolved[k] += resolved ? 0 : 1;
      }
    }
  }
  std::printf(
      "[triangulation sim] clip at %dx speed: %ld markers seen; unresolved %.2f %% gated, %.2f %% ungated; "
      "candidates %.0f / %.0f a frame\n",
      kSpeed, seen, 100.0 * unresolved[0] / seen, 100.0 * unresolved[1] / seen, double(candidates[0]) / (kFrames - 5),
      double(candidates[1]) / (kFrames - 5));
  EXPECT_GE(gated_frames, kFrames - 2);
  EXPECT_GT(seen, 200L * (kFrames - 5));
  EXPECT_LE(unresolved[0], unresolved[1] + seen / 1000);
  EXPECT_LT(candidates[0], 0.9 * candidates[1]);
}
