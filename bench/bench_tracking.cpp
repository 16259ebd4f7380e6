// Cost of MarkerTracker::process per frame for 300, 1000 and 3000 facial markers (+7 head
// markers) on the synthetic talking face, with ~0.8 ghosts per marker and dropped blobs. Two
// settings of the gates for denser faces: the defaults, which the tracker shrinks with the
// layout's marker spacing (idw), or the 5 mm association gate and 2 cm neighbourhood fixed in
// millimetres (idw_fixed_gates: reference_spacing 0), where a gate holds more markers as they get
// denser.
#include <benchmark/benchmark.h>

#include <map>
#include <memory>

#include "../test/unit/test_tracker_clip.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/tracker.h"

using namespace mirror_mocap::core;
using namespace tracker_clip;

namespace {
struct Clip {
  MarkerLayout layout;
  std::vector<CandidateFrame> frames;
};

const Clip& clip(int markers) {
  static std::map<int, std::unique_ptr<Clip>> cache;
  auto& slot = cache[markers];
  if (!slot) {
    slot = std::make_unique<Clip>();
    const RigConfig rig = loadRig(std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/rig.yaml");
    // A denser face for more markers: the same face area, so the marker spacing shrinks.
    const SyntheticFace face(markers, 3);
    slot->layout = face.layout();
    CandidateSynthesiser synth(rig, CandidateOptions(), face.layout().markers.size());
    std::vector<std::uint8_t> colours;
    for (const MarkerSpec& s : face.layout().markers) colours.push_back(s.colour_class);
    const std::uint32_t frames = markers > 1000 ? 150 : 300;
    for (std::uint32_t f = 0; f < frames; ++f) slot->frames.push_back(synth.make(face.truth(f), f, colours));
  }
  return *slot;
}

void BM_TrackFrame(benchmark::State& state, EstimationMethod method, bool rectification, bool scaled_gates = true) {
  const int markers = static_cast<int>(state.range(0));
  const Clip& c = clip(markers);
  TrackerParams params;
  params.estimation = method;
  params.rectification = rectification;
  if (!scaled_gates) params.reference_spacing = 0.0;
  MarkerTracker tracker(c.layout, params);
  std::size_t k = 0;
  std::size_t candidates = 0, tracked = 0;
  for (auto _ : state) {
    if (k == c.frames.size()) {
      state.PauseTiming();
      tracker.reset();
      k = 0;
      state.ResumeTiming();
    }
    const MarkerFrame out = tracker.process(c.frames[k]);
    candidates += c.frames[k].candidates.size();
    tracked += out.num_tracked;
    benchmark::DoNotOptimize(out.markers.data());
    ++k;
  }
  state.counters["markers"] = static_cast<double>(c.layout.markers.size());
  double neighbours = 0.0;
  for (std::size_t i = 0; i < c.layout.markers.size(); ++i) neighbours += tracker.neighbourModel().neighbours(i).size();
  state.counters["neighbours"] = neighbours / c.layout.markers.size();  // per marker (facial: up to max_neighbours)
  state.counters["gate_mm"] = 1e3 * tracker.params().search_radius;
  state.counters["candidates"] = benchmark::Counter(static_cast<double>(candidates), benchmark::Counter::kAvgIterations);
  state.counters["tracked"] = benchmark::Counter(static_cast<double>(tracked), benchmark::Counter::kAvgIterations);
}
}  // namespace

BENCHMARK_CAPTURE(BM_TrackFrame, idw, EstimationMethod::InverseDistance, true)
    ->Arg(300)
    ->Arg(1000)
    ->Arg(3000)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_TrackFrame, idw_fixed_gates, EstimationMethod::InverseDistance, true, false)
    ->Arg(300)
    ->Arg(1000)
    ->Arg(3000)
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_TrackFrame, rbf, EstimationMethod::RadialBasis, true)->Arg(300)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_TrackFrame, no_rectification, EstimationMethod::InverseDistance, false)
    ->Arg(300)
    ->Unit(benchmark::kMicrosecond);

BENCHMARK_MAIN();
