// Scaling of the whole per-frame core pipeline (core::Pipeline: extraction -> triangulation ->
// head pose -> tracking) in markers and in pixels, on one core, over simulated clips:
//   BM_Pipeline/<facial markers>/<width>/<height>/<colour classes>/<marker diameter, µm>/<depth gate>
// (depth gate 1: the triangulation's default, gated by the previous frame's tracked markers; 0: off,
// every pair along the whole face box as on the first frame). Three sweeps:
//   - markers with the default rig's 4 colours and 3.5 mm markers at 720x480 (100, 300, 1000);
//   - pixels: 300 markers at 720x480, 1280x720 and 1920x1080 (the default rig scaled: the same
//     scene with more pixels);
//   - dense layouts at 1920x1080 with 2 mm markers (3000 do not fit on a face at 720x480): 100,
//     300, 1000 and 3000 markers with 4 colours; 1000 and 3000 with 13 (hues 28 degrees apart,
//     about 75 markers per class at 1000 as on the default rig); 3000 with 40 (75 per class
//     again, but hues 9 degrees apart: rim pixels take neighbouring classes).
//   - constant crowding at 1920x1080: 100, 300, 1000 markers with the marker diameter in
//     proportion to their spacing (10.95, 6.32, 3.46 mm), ending at the 3000 markers of 2 mm above.
//     Fixed 2 mm markers crowd as they get denser (merged blobs, markers re-acquired from their
//     neighbours); this sweep keeps the gaps between markers in proportion and so shows the cost
//     of more markers alone.
// The dense points are also run without the depth gate, to show what it saves.
// The clip (talking with head motion, default noise) is played forward and back with stamps that
// keep increasing, so the trackers follow continuous motion and never reset. Counters per frame:
// CPU milliseconds of each stage, blobs, candidates and the fraction of markers TRACKED (a check
// that the pipeline works at that size, not just fails quickly); per marker, the tracker's work
// (core::TrackerStats): pairs in its association gates, markers it re-acquires from neighbours,
// and its re-predictions from neighbours. After the timed frames, one untimed forward-and-back pass
// compares the output with the simulator's truth, per facial marker seen in the frontal view and a
// mirror (the ones that can be triangulated): `crowded`, the share with another visible marker's
// frontal image within one marker diameter (seen face-on) of theirs, so that their discs touch or
// overlap in the image unless foreshortened (a property of the scene, not of the pipeline);
// `unresolved`, the share with no same-colour candidate within 1 mm of the truth; `missed`, the
// share with one that the tracker did not TRACK.
// Plot: bench_pipeline --benchmark_format=json > scaling.json && scripts/plot_scaling scaling.json
#include <benchmark/benchmark.h>

#include <opencv2/core.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "bench_clip.h"
#include "mirror_mocap/core/candidate_grid.h"
#include "mirror_mocap/core/colour_classes.h"
#include "mirror_mocap/core/pipeline.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/sim/simulator.h"

using namespace mirror_mocap;

namespace {

using bench::Clip;
using bench::kClipFrames;
using bench::pingPong;

// The clip of a configuration, rendered once (the last one is kept). Throws
// std::invalid_argument when the simulator does not support it.
const Clip& clip(int markers, int width, int height, int colours, int diameter_um) {
  static std::unique_ptr<Clip> last;
  if (last && last->markers == markers && last->width == width && last->height == height && last->colours == colours &&
      last->diameter_um == diameter_um) {
    return *last;
  }
  last.reset();
  last = bench::renderClip(markers, width, height, colours, diameter_um);
  return *last;
}

// The truth counters of one output frame (see the file comment), as counts.
struct TruthCounts {
  double seen = 0.0, crowded = 0.0, unresolved = 0.0, missed = 0.0;
};

void countAgainstTruth(const Clip& c, const sim::FrameTruth& truth, const core::PipelineFrame& out, core::CandidateGrid* grid,
                       TruthCounts* counts) {
  constexpr double kResolved = 0.001;  // metres
  const std::vector<core::MarkerSpec>& markers = c.config.layout.markers;
  const double diameter = 1e-6 * c.diameter_um;
  const double fx = c.config.rig.camera.fx();
  grid->build(out.candidates, 2.0 * kResolved);
  // Frontal image positions of the visible markers, ordered by x for the overlap search.
  std::vector<std::pair<double, std::size_t>> by_x;
  for (std::size_t i = 0; i < markers.size(); ++i) {
    if (truth.visible[i][0]) by_x.emplace_back(truth.pixels[i][0].x(), i);
  }
  std::sort(by_x.begin(), by_x.end());
  for (std::size_t k = 0; k < by_x.size(); ++k) {
    const std::size_t i = by_x[k].second;
    const std::array<bool, core::kNumViews>& v = truth.visible[i];
    if (markers[i].head_marker || !(v[1] || v[2])) continue;
    counts->seen += 1.0;
    // Projected diameter of marker i (seen face-on), pixels.
    const double reach = fx * diameter / truth.positions[i].z();
    bool crowded = false;
    for (std::size_t dir = 0; dir < 2 && !crowded; ++dir) {
      for (std::size_t j = k; !crowded;) {
        if (dir == 0 ? ++j >= by_x.size() : j-- == 0) break;
        if (std::abs(by_x[j].first - by_x[k].first) > reach) break;
        crowded = (truth.pixels[by_x[j].second][0] - truth.pixels[i][0]).norm() < reach;
      }
    }
    counts->crowded += crowded ? 1.0 : 0.0;
    const Eigen::Vector3d& p = truth.positions[i];
    bool resolved = false;
    grid->forEachNear(p, kResolved, markers[i].colour_class, [&](std::uint32_t cand) {
      resolved = resolved || (out.candidates.candidates[cand].position - p).norm() <= kResolved;
    });
    if (!resolved) {
      counts->unresolved += 1.0;
    } else if (out.markers.markers[i].status != core::MarkerStatus::Tracked) {
      counts->missed += 1.0;
    }
  }
}

void BM_Pipeline(benchmark::State& state) {
  const int markers = static_cast<int>(state.range(0));
  const int width = static_cast<int>(state.range(1)), height = static_cast<int>(state.range(2));
  const int colours = static_cast<int>(state.range(3)), diameter_um = static_cast<int>(state.range(4));
  const bool depth_gate = state.range(5) != 0;
  const Clip* c = nullptr;
  try {
    c = &clip(markers, width, height, colours, diameter_um);
  } catch (const std::invalid_argument& e) {
    state.SkipWithError((std::string("simulator: ") + e.what()).c_str());
    for (auto _ : state) {
    }
    return;
  }
  core::PipelineConfig config = c->config;
  if (!depth_gate) config.triangulation.depth_gate_margin = 0.0;
  core::Pipeline pipeline(config);
  long frame = 0;
  auto step = [&]() -> const core::PipelineFrame& { return bench::playFrame(pipeline, *c, frame++); };
  // Untimed: one forward-and-back pass, so that the head pose and the tracks are initialised.
  for (int i = 0; i < bench::kRoundTripFrames; ++i) step();

  core::StageTimes sum;
  double blobs = 0.0, candidates = 0.0, tracked = 0.0, gated = 0.0, gate_pairs = 0.0, reacquiring = 0.0, examined = 0.0;
  for (auto _ : state) {
    const core::PipelineFrame& out = step();
    benchmark::DoNotOptimize(out.markers.markers.data());
    sum.extraction += out.times.extraction;
    sum.triangulation += out.times.triangulation;
    sum.head_pose += out.times.head_pose;
    sum.tracking += out.times.tracking;
    blobs += static_cast<double>(out.blobs.blobs.size());
    candidates += static_cast<double>(out.candidates.candidates.size());
    gated += pipeline.triangulator().lastStats().depthBoundedFraction();
    tracked += static_cast<double>(out.markers.num_tracked) / static_cast<double>(c->config.layout.markers.size());
    const core::TrackerStats& work = pipeline.tracker().lastStats();
    gate_pairs += work.gate_pairs;
    reacquiring += work.reacquiring;
    examined += work.propagation_examined;
  }
  // Untimed: one more forward-and-back pass against the truth.
  TruthCounts truth;
  core::CandidateGrid grid;
  for (int i = 0; i < bench::kRoundTripFrames; ++i) {
    const int k = pingPong(frame, kClipFrames);
    countAgainstTruth(*c, c->truth[k], step(), &grid, &truth);
  }
  const double n = static_cast<double>(state.iterations());
  state.counters["extraction_ms"] = 1e3 * sum.extraction / n;
  state.counters["triangulation_ms"] = 1e3 * sum.triangulation / n;
  state.counters["head_pose_ms"] = 1e3 * sum.head_pose / n;
  state.counters["tracking_ms"] = 1e3 * sum.tracking / n;
  state.counters["blobs"] = blobs / n;
  state.counters["candidates"] = candidates / n;
  state.counters["tracked"] = tracked / n;
  state.counters["gated"] = gated / n;  // fraction of frontal blobs the depth gate bounded
  // The tracker's work per marker: pairs in the association gates, markers it had to re-acquire
  // from their neighbours, and the re-predictions that took.
  const double marker_count = static_cast<double>(c->config.layout.markers.size());
  state.counters["gate_pairs"] = gate_pairs / n / marker_count;
  state.counters["reacquiring"] = reacquiring / n / marker_count;
  state.counters["reexamined"] = examined / n / marker_count;
  const double seen = std::max(1.0, truth.seen);
  state.counters["crowded"] = truth.crowded / seen;
  state.counters["unresolved"] = truth.unresolved / seen;
  state.counters["missed"] = truth.missed / seen;
  state.counters["pixels"] = static_cast<double>(width) * height;
  state.counters["markers"] = marker_count;
  state.counters["colours"] = colours;
}

}  // namespace

// Arguments: facial markers, image width, image height, colour classes, marker diameter (µm), depth gate.
BENCHMARK(BM_Pipeline)
    ->Args({100, 720, 480, 4, 3500, 1})
    ->Args({300, 720, 480, 4, 3500, 1})
    ->Args({1000, 720, 480, 4, 3500, 1})
    ->Args({300, 1280, 720, 4, 3500, 1})
    ->Args({300, 1920, 1080, 4, 3500, 1})
    ->Args({100, 1920, 1080, 4, 2000, 1})
    ->Args({300, 1920, 1080, 4, 2000, 1})
    ->Args({1000, 1920, 1080, 4, 2000, 1})
    ->Args({3000, 1920, 1080, 4, 2000, 1})
    ->Args({1000, 1920, 1080, 13, 2000, 1})
    ->Args({3000, 1920, 1080, 13, 2000, 1})
    ->Args({3000, 1920, 1080, 40, 2000, 1})
    ->Args({100, 1920, 1080, 4, 10954, 1})
    ->Args({300, 1920, 1080, 4, 6325, 1})
    ->Args({1000, 1920, 1080, 4, 3464, 1})
    ->Args({300, 720, 480, 4, 3500, 0})
    ->Args({1000, 720, 480, 4, 3500, 0})
    ->Args({1000, 1920, 1080, 4, 2000, 0})
    ->Args({3000, 1920, 1080, 4, 2000, 0})
    ->Unit(benchmark::kMillisecond);

int main(int argc, char** argv) {
  cv::setNumThreads(1);  // one core
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
