// A fixed number of frames of one bench_pipeline configuration, for counting the instructions
// they take (scripts/count_instructions runs this under `valgrind --tool=callgrind`). A count of
// instructions does not change with the host's load as a time does, so two builds can be compared
// to a fraction of a percent on a shared machine; it does not see cache misses or mispredicted
// branches, so it complements the times of bench_pipeline and does not replace them.
//   count_pipeline <facial markers> <width> <height> <colour classes> <marker diameter, µm> [frames]
// Renders the clip, plays it forward and back once (the head pose and the tracks initialise,
// as in bench_pipeline), then plays `frames` more (default 46, forward and back once more) inside
// count_pipeline_frames(), the only function the script has callgrind count. Under callgrind,
// rendering and warming up run without instrumentation (much faster). Prints the configuration,
// the frames counted, the TRACKED share and each stage's CPU time per frame (meaningful without
// valgrind only).
#include <benchmark/benchmark.h>

#include <opencv2/core.hpp>

#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>

#if __has_include(<valgrind/callgrind.h>)
#include <valgrind/callgrind.h>
#define MIRROR_MOCAP_START_INSTRUMENTATION() CALLGRIND_START_INSTRUMENTATION
#else
#define MIRROR_MOCAP_START_INSTRUMENTATION() ((void)0)
#endif

#include "bench_clip.h"

using namespace mirror_mocap;

namespace {

struct Totals {
  core::StageTimes times;
  double tracked = 0.0;
};

}  // namespace

// The counted frames (not inlined, and with a name callgrind's --toggle-collect can match).
extern "C" __attribute__((noinline)) void count_pipeline_frames(core::Pipeline& pipeline, const bench::Clip& clip, long* frame,
                                                                int frames, Totals* totals) {
  for (int i = 0; i < frames; ++i) {
    const core::PipelineFrame& out = bench::playFrame(pipeline, clip, (*frame)++);
    benchmark::DoNotOptimize(out.markers.markers.data());
    totals->times.extraction += out.times.extraction;
    totals->times.triangulation += out.times.triangulation;
    totals->times.head_pose += out.times.head_pose;
    totals->times.tracking += out.times.tracking;
    totals->tracked += static_cast<double>(out.markers.num_tracked) / static_cast<double>(out.markers.markers.size());
  }
}

int main(int argc, char** argv) {
  if (argc != 6 && argc != 7) {
    std::fprintf(stderr,
                 "usage: count_pipeline <facial markers> <width> <height> <colour classes> <marker diameter, um> "
                 "[frames, default %d]\n",
                 bench::kRoundTripFrames);
    return 2;
  }
  int value[6] = {0, 0, 0, 0, 0, bench::kRoundTripFrames};
  for (int i = 1; i < argc; ++i) {
    char* end = nullptr;
    const long v = std::strtol(argv[i], &end, 10);
    if (end == argv[i] || *end != '\0' || v <= 0 || v > 100000) {
      std::fprintf(stderr, "count_pipeline: argument %d ('%s') must be a positive integer\n", i, argv[i]);
      return 2;
    }
    value[i - 1] = static_cast<int>(v);
  }
  cv::setNumThreads(1);  // one core, as bench_pipeline
  std::unique_ptr<bench::Clip> clip;
  try {
    clip = bench::renderClip(value[0], value[1], value[2], value[3], value[4]);
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "count_pipeline: simulator: %s\n", e.what());
    return 1;
  }
  core::Pipeline pipeline(clip->config);
  long frame = 0;
  for (int i = 0; i < bench::kRoundTripFrames; ++i) bench::playFrame(pipeline, *clip, frame++);
  MIRROR_MOCAP_START_INSTRUMENTATION();
  Totals totals;
  const int frames = value[5];
  count_pipeline_frames(pipeline, *clip, &frame, frames, &totals);
  const double ms = 1e3 / frames;
  std::printf(
      "%d markers, %dx%d, %d colours, %d um: %d frames counted, tracked %.1f %%, CPU ms per frame: extraction "
      "%.3f, triangulation %.3f, head pose %.3f, tracking %.3f\n",
      value[0], value[1], value[2], value[3], value[4], frames, 100.0 * totals.tracked / frames, ms * totals.times.extraction,
      ms * totals.times.triangulation, ms * totals.times.head_pose, ms * totals.times.tracking);
  return 0;
}
