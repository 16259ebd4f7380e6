// Simulation speed: ground truth alone and truth + rendering, 720x480 and 1280x720, 300 and 1000
// markers, built-in and recorded facial motion.
#include <benchmark/benchmark.h>

#include <opencv2/core.hpp>

#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/sim/simulator.h"

using namespace mirror_mocap;

namespace {

sim::Simulator make(const std::string& rig_name, int markers, bool recorded) {
  sim::SimOptions o;
  o.num_markers = markers;
  if (recorded) o.motion_file = std::string(MIRROR_MOCAP_TEST_DATA_DIR) + "/animface_bournemouth/JawMoCap.csv";
  return sim::Simulator(core::loadRig(std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/" + rig_name), o);
}

void BM_Truth(benchmark::State& state) {
  const sim::Simulator s = make("rig.yaml", static_cast<int>(state.range(0)), state.range(1) != 0);
  std::uint32_t f = 0;
  for (auto _ : state) benchmark::DoNotOptimize(s.truth(f++ % 600));
  state.counters["frames/s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_Truth)->Args({300, 0})->Args({1000, 0})->Args({300, 1})->Unit(benchmark::kMicrosecond);

void BM_TruthAndRender(benchmark::State& state, const std::string& rig_name) {
  const sim::Simulator s = make(rig_name, static_cast<int>(state.range(0)), false);
  std::uint32_t f = 0;
  cv::Mat image;
  for (auto _ : state) {
    const sim::FrameTruth t = s.truth(f++ % 600);
    s.render(t, image);
    benchmark::DoNotOptimize(image.data);
  }
  state.counters["frames/s"] = benchmark::Counter(static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
}
BENCHMARK_CAPTURE(BM_TruthAndRender, 720x480, std::string("rig.yaml"))->Arg(300)->Arg(1000)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_TruthAndRender, 1280x720, std::string("rig_1280x720.yaml"))->Arg(300)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
