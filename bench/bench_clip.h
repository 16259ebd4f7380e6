// The simulated clips of bench_pipeline's configurations, shared with count_pipeline: a talking
// clip with head motion on the default rig scaled to an image size, with a number of facial
// markers, colour classes and a marker diameter, and the playback that keeps its stamps
// increasing.
#pragma once

#include <opencv2/core.hpp>

#include <cstdint>
#include <memory>
#include <vector>

#include "bench_frames.h"
#include "mirror_mocap/core/colour_classes.h"
#include "mirror_mocap/core/pipeline.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/sim/simulator.h"

namespace mirror_mocap {
namespace bench {

constexpr int kClipFrames = 24;
// Frames of one forward-and-back pass of the playback below.
constexpr int kRoundTripFrames = 2 * (kClipFrames - 1);

struct Clip {
  int markers = 0, width = 0, height = 0, colours = 0, diameter_um = 0;
  core::PipelineConfig config;
  std::vector<cv::Mat> bgr;
  std::vector<sim::FrameTruth> truth;  // per clip frame, without the mesh
  double fps = 30.0;
};

// Renders the clip of a configuration. Throws std::invalid_argument when the simulator does not
// support it.
inline std::unique_ptr<Clip> renderClip(int markers, int width, int height, int colours, int diameter_um) {
  auto c = std::make_unique<Clip>();
  c->markers = markers;
  c->width = width;
  c->height = height;
  c->colours = colours;
  c->diameter_um = diameter_um;
  const core::RigConfig base = core::loadRig(MIRROR_MOCAP_SOURCE_DIR "/config/rig.yaml");
  c->config.rig = scaledRig(base, width, height);
  c->fps = base.fps;
  sim::SimOptions options;
  options.num_markers = markers;
  options.num_colour_classes = colours;
  options.marker_diameter_m = 1e-6 * diameter_um;
  const sim::Simulator simulator(c->config.rig, options);
  // The default pigments have their shipped classifier file; other palettes the simulator's own.
  c->config.colours = colours == sim::kNumColourClasses ? core::loadColourClasses(MIRROR_MOCAP_SOURCE_DIR "/config/colours.yaml")
                                                        : sim::renderedColourClasses(colours);
  c->config.layout = simulator.layout();
  c->config.extraction = extractionParamsFor(width, options.marker_diameter_m / sim::SimOptions{}.marker_diameter_m);
  for (int f = 0; f < kClipFrames; ++f) {
    c->bgr.emplace_back();
    c->truth.push_back(simulator.truth(static_cast<std::uint32_t>(f)));
    simulator.render(c->truth.back(), c->bgr.back());
    c->truth.back().mesh_vertices.clear();
  }
  return c;
}

// Clip frame of playback frame i: 0, 1, ..., n-1, n-2, ..., 1, 0, 1, ...
inline int pingPong(long i, int n) {
  const long period = 2L * (n - 1);
  const long k = i % period;
  return static_cast<int>(k < n ? k : period - k);
}

// Playback frame `frame` of a clip through a pipeline, stamped at the clip's rate.
inline const core::PipelineFrame& playFrame(core::Pipeline& pipeline, const Clip& c, long frame) {
  return pipeline.process(c.bgr[static_cast<std::size_t>(pingPong(frame, kClipFrames))], core::PixelFormat::Bgr8,
                          static_cast<double>(frame) / c.fps, static_cast<std::uint32_t>(frame));
}

}  // namespace bench
}  // namespace mirror_mocap
