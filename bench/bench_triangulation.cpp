// Candidate triangulation speed: one frame of N markers (frontal + both mirrors) per iteration, on
// one core. Goal: 300 markers in <= 50 µs.
#include <benchmark/benchmark.h>

#include <string>
#include <vector>

#include "../test/unit/test_triangulation_synthetic.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/triangulation.h"

using namespace mirror_mocap;

namespace {
const std::string kRig = std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/rig.yaml";

void BM_Triangulate(benchmark::State& state) {
  const core::RigConfig rig = core::loadRig(kRig);
  synthetic::SyntheticFace face(rig, static_cast<int>(state.range(0)), 1);
  std::vector<synthetic::SyntheticFrame> frames;
  for (int f = 0; f < 16; ++f) frames.push_back(face.frame(f, 0.1));
  core::TriangulationOptions options;
  options.band_px = static_cast<double>(state.range(1)) / 10.0;
  core::CandidateTriangulator triangulator(rig, options);
  core::CandidateFrame out;
  std::size_t i = 0;
  long candidates = 0, blobs = 0, band_tests = 0;
  for (auto _ : state) {
    const synthetic::SyntheticFrame& frame = frames[i++ % frames.size()];
    triangulator.triangulate(frame.blobs, out);
    benchmark::DoNotOptimize(out.candidates.data());
    candidates += static_cast<long>(out.candidates.size());
    blobs += static_cast<long>(frame.blobs.blobs.size());
    band_tests += triangulator.lastStats().band_tests;
  }
  state.counters["markers"] = static_cast<double>(face.size());
  state.counters["blobs/frame"] = static_cast<double>(blobs) / state.iterations();
  state.counters["candidates/frame"] = static_cast<double>(candidates) / state.iterations();
  state.counters["band_tests/frame"] = static_cast<double>(band_tests) / state.iterations();
  state.counters["frames/s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
}  // namespace

// Arguments: markers, band k in tenths of a pixel.
BENCHMARK(BM_Triangulate)
    ->Args({100, 15})
    ->Args({300, 10})
    ->Args({300, 15})
    ->Args({300, 30})
    ->Args({1000, 15})
    ->Unit(benchmark::kMicrosecond);

BENCHMARK_MAIN();
