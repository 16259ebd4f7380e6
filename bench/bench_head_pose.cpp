// Head pose estimation cost per frame (paper-sized scene: 7 head + 300 facial markers, ghosts), for
// tracking, for a full search (first frame / re-lock), and for frames with every head marker hidden
// (the full search is tried and fails). The tracking benchmark also reports the accuracy of the
// Kalman-filtered pose and of the raw per-frame Kabsch fit as counters.
#include <benchmark/benchmark.h>

#include <cmath>
#include <random>
#include <vector>

#include "../test/unit/test_head_pose_scene.h"
#include "mirror_mocap/core/head_pose.h"

using namespace mirror_mocap::core;
using namespace head_pose_scene;

namespace {
std::vector<SceneFrame> makeClip(const MarkerLayout& layout, int frames, double ghost_ratio, bool hide_head) {
  std::mt19937 rng(17);
  SceneOptions opt;
  opt.ghost_ratio = ghost_ratio;
  if (hide_head) opt.hidden = {0, 1, 2, 3, 4, 5, 6};
  std::vector<SceneFrame> clip;
  for (int f = 0; f < frames; ++f) clip.push_back(makeFrame(layout, static_cast<std::uint32_t>(f), f / kFps, opt, rng));
  return clip;
}

void BM_HeadPoseTracking(benchmark::State& state) {
  const MarkerLayout layout = makeLayout(300);
  const double ghosts = static_cast<double>(state.range(0)) / 100.0;
  const std::vector<SceneFrame> clip = makeClip(layout, 600, ghosts, false);
  HeadPoseEstimator est(layout);
  std::size_t i = 0;
  double stamp_offset = 0.0;
  double rot2_f = 0, rot2_r = 0, tr2_f = 0, tr2_r = 0;
  long n = 0;
  for (auto _ : state) {
    CandidateFrame frame = clip[i].candidates;
    frame.stamp += stamp_offset;
    const HeadPoseEstimate e = est.process(frame);
    benchmark::DoNotOptimize(e.pose);
    if (i >= 30 && e.has_fit) {
      rot2_f += std::pow(rotationAngleBetween(e.pose.linear(), clip[i].truth.linear()), 2);
      rot2_r += std::pow(rotationAngleBetween(e.measured_pose.linear(), clip[i].truth.linear()), 2);
      tr2_f += (e.pose.translation() - clip[i].truth.translation()).squaredNorm();
      tr2_r += (e.measured_pose.translation() - clip[i].truth.translation()).squaredNorm();
      ++n;
    }
    if (++i == clip.size()) {  // loop the clip with increasing stamps (the head jumps: re-acquired)
      i = 0;
      stamp_offset += clip.size() / kFps + 1.0;
    }
  }
  state.counters["candidates"] = static_cast<double>(clip[0].candidates.candidates.size());
  if (n > 0) {
    state.counters["rot_rms_filtered_deg"] = std::sqrt(rot2_f / n) / kDeg;
    state.counters["rot_rms_raw_deg"] = std::sqrt(rot2_r / n) / kDeg;
    state.counters["trans_rms_filtered_mm"] = std::sqrt(tr2_f / n) * 1e3;
    state.counters["trans_rms_raw_mm"] = std::sqrt(tr2_r / n) * 1e3;
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_HeadPoseTracking)->Arg(50)->Arg(100)->Unit(benchmark::kMicrosecond);

void BM_HeadPoseFullSearch(benchmark::State& state) {
  const MarkerLayout layout = makeLayout(300);
  const std::vector<SceneFrame> clip = makeClip(layout, 50, static_cast<double>(state.range(0)) / 100.0, false);
  HeadPoseEstimator est(layout);
  std::size_t i = 0;
  for (auto _ : state) {
    est.reset();
    const HeadPoseEstimate e = est.process(clip[i].candidates);
    benchmark::DoNotOptimize(e.pose);
    if (e.status != HeadPoseStatus::Measured) state.SkipWithError("full search failed");
    i = (i + 1) % clip.size();
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_HeadPoseFullSearch)->Arg(50)->Arg(100)->Unit(benchmark::kMicrosecond);

void BM_HeadPoseAllHeadMarkersHidden(benchmark::State& state) {
  const MarkerLayout layout = makeLayout(300);
  const std::vector<SceneFrame> clip = makeClip(layout, 50, 1.0, true);
  HeadPoseEstimator est(layout);
  std::size_t i = 0;
  double stamp_offset = 0.0;
  for (auto _ : state) {
    CandidateFrame frame = clip[i].candidates;
    frame.stamp += stamp_offset;
    const HeadPoseEstimate e = est.process(frame);
    benchmark::DoNotOptimize(e.pose);
    if (e.status == HeadPoseStatus::Measured) state.SkipWithError("locked onto ghosts");
    if (++i == clip.size()) {
      i = 0;
      stamp_offset += clip.size() / kFps + 1.0;
    }
  }
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_HeadPoseAllHeadMarkersHidden)->Unit(benchmark::kMicrosecond);
}  // namespace

BENCHMARK_MAIN();
