// The per-frame work of FaceAnimationNodelet (and of process --blendshapes):
// core::BlendshapeSolver::solve on one frame of tracked head-frame markers, with the ICT face's
// 53 shapes registered to the simulator's ICT layout. The frames are the simulator's ICT face
// moved by its random weight curves ("--face ict --expressions random"), with 0.1 mm of noise, one
// marker in 17 LOST and one in 5 ESTIMATED, as tracking gives them. The goal is 0.5 ms a frame at
// 300 markers. Counters: facial markers used per frame, the weights' RMS error against the truth
// over the shapes the layout sees, and coordinate-descent sweeps per frame.
#include <benchmark/benchmark.h>

#include <Eigen/Geometry>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "mirror_mocap/core/blendshape_solver.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/sim/ict_face.h"
#include "mirror_mocap/sim/simulator.h"

using namespace mirror_mocap;

namespace {

struct Clip {
  core::MarkerLayout layout;
  std::vector<core::MarkerFrame> frames;     // head frame, as the tracker outputs them
  std::vector<std::vector<double>> weights;  // the truth per frame
};

Clip makeClip(int markers, int frames) {
  sim::SimOptions o;
  o.face = "ict";
  o.blendshape_curves = "random";
  o.num_markers = markers;
  const sim::Simulator s(core::loadRig(std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/rig.yaml"), o);
  Clip clip;
  clip.layout = s.layout();
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0.0, 0.0001);
  for (int f = 0; f < frames; ++f) {
    const sim::FrameTruth t = s.truth(static_cast<std::uint32_t>(f));
    core::MarkerFrame frame;
    frame.stamp = t.stamp;
    frame.frame = t.frame;
    const Eigen::Isometry3d head_from_camera = t.head_pose.inverse();
    for (std::size_t i = 0; i < t.positions.size(); ++i) {
      core::MarkerState m;
      m.id = clip.layout.markers[i].id;
      m.head_marker = clip.layout.markers[i].head_marker;
      m.position = head_from_camera * t.positions[i] + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
      m.status =
          i % 17 == 0 ? core::MarkerStatus::Lost : (i % 5 == 0 ? core::MarkerStatus::Estimated : core::MarkerStatus::Tracked);
      frame.markers.push_back(m);
    }
    clip.frames.push_back(std::move(frame));
    clip.weights.push_back(t.blendshape_weights);
  }
  return clip;
}

void BM_FaceAnimationFrame(benchmark::State& state) {
  const Clip clip = makeClip(static_cast<int>(state.range(0)), 300);
  core::BlendshapeSolver solver(sim::loadIctFace(std::string(MIRROR_MOCAP_SOURCE_DIR) + "/data").basis(), clip.layout);
  std::size_t i = 0;
  double sum2 = 0.0, markers = 0.0, sweeps = 0.0;
  long samples = 0, n = 0;
  for (auto _ : state) {
    const core::BlendshapeFit& fit = solver.solve(clip.frames[i]);
    benchmark::DoNotOptimize(fit.weights.data());
    markers += fit.num_markers;
    sweeps += fit.sweeps;
    ++n;
    for (std::size_t k = 0; k < fit.weights.size(); ++k) {
      if (!solver.observable(static_cast<int>(k))) continue;
      sum2 += std::pow(fit.weights[k] - clip.weights[i][k], 2);
      ++samples;
    }
    if (++i == clip.frames.size()) {  // the clip again from the start: a jump, as after a cut
      i = 0;
      solver.reset();
    }
  }
  state.counters["markers_used"] = n ? markers / n : 0.0;
  state.counters["sweeps"] = n ? sweeps / n : 0.0;
  state.counters["weight_rms"] = samples ? std::sqrt(sum2 / samples) : 0.0;
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_FaceAnimationFrame)->Arg(100)->Arg(300)->Arg(1000)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
