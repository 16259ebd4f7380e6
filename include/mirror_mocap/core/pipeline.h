// The whole per-frame pipeline of the method, ROS-free: image -> blobs -> candidates -> head pose
// -> head-frame candidates -> tracked markers, whose camera-frame positions gate the next frame's
// triangulation in depth. The offline `process` tool, the benchmarks and the
// end-to-end tests run exactly this; the nodelets run the same stages one per nodelet.
#pragma once

#include <opencv2/core.hpp>

#include <limits>
#include <memory>
#include <vector>

#include "mirror_mocap/core/colour_classes.h"
#include "mirror_mocap/core/depth_gate.h"
#include "mirror_mocap/core/extraction.h"
#include "mirror_mocap/core/head_pose.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/tracker.h"
#include "mirror_mocap/core/triangulation.h"
#include "mirror_mocap/core/types.h"

namespace mirror_mocap {
namespace core {

struct PipelineConfig {
  RigConfig rig;  // rig.camera is the camera model used (replace it with the camera_info's)
  std::vector<ColourClass> colours;
  MarkerLayout layout;
  ExtractionParams extraction;
  TriangulationOptions triangulation;
  HeadPoseParams head_pose;
  TrackerParams tracking;
};

// Thread CPU time of each stage for the last frame, seconds.
struct StageTimes {
  double extraction = 0.0;
  double triangulation = 0.0;
  double head_pose = 0.0;
  double tracking = 0.0;
  double total() const { return extraction + triangulation + head_pose + tracking; }
};

struct PipelineFrame {
  BlobFrame blobs;
  CandidateFrame candidates;  // camera frame
  HeadPoseEstimate head;
  CandidateFrame head_candidates;  // head frame; empty while the head is lost
  MarkerFrame markers;             // head frame
  StageTimes times;
};

class Pipeline {
 public:
  // Throws std::invalid_argument naming the stage and field of any bad configuration.
  explicit Pipeline(const PipelineConfig& config);

  // Runs every stage on one image. The returned frame is reused by the next call.
  const PipelineFrame& process(const cv::Mat& image, PixelFormat format, double stamp, std::uint32_t frame);
  // Runs the stages after extraction (for blobs from elsewhere, e.g. a Blobs topic or ground truth).
  const PipelineFrame& processBlobs(const BlobFrame& blobs);
  // The same for blobs extracted elsewhere (PipelineRunner's extraction thread), taken over (swapped
  // with the last frame's), with the CPU seconds their extraction took. The output is swapped into
  // `result` rather than copied: the pipeline keeps result's old vectors for their memory.
  void processExtracted(BlobFrame& blobs, double extraction_seconds, PipelineFrame& result);
  // Forget all temporal state (head filters, marker tracks).
  void reset();

  const PipelineConfig& config() const { return config_; }
  const MarkerExtractor& extractor() const { return *extractor_; }
  const CandidateTriangulator& triangulator() const { return *triangulator_; }
  const MarkerTracker& tracker() const { return *tracker_; }

 private:
  void runAfterExtraction();

  PipelineConfig config_;
  std::unique_ptr<MarkerExtractor> extractor_;
  std::unique_ptr<CandidateTriangulator> triangulator_;
  std::unique_ptr<HeadPoseEstimator> head_pose_;
  std::unique_ptr<MarkerTracker> tracker_;
  PipelineFrame out_;
  DepthGateFeedback depth_gate_;  // this frame's markers gate the next frame's triangulation
};

// Seconds of CPU time used by the calling thread (for per-stage figures that do not count the
// time other processes take).
double threadCpuSeconds();

}  // namespace core
}  // namespace mirror_mocap
