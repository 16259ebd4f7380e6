#include "mirror_mocap/core/pipeline.h"

#include <ctime>
#include <stdexcept>
#include <utility>

namespace mirror_mocap {
namespace core {

double threadCpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

namespace {
template <typename Make>
auto makeStage(const char* stage, Make&& make) {
  try {
    return make();
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(std::string(stage) + ": " + e.what());
  }
}
}  // namespace

Pipeline::Pipeline(const PipelineConfig& config) : config_(config) {
  extractor_ = makeStage("extraction",
                         [&] { return std::make_unique<MarkerExtractor>(config_.colours, config_.rig, config_.extraction); });
  triangulator_ =
      makeStage("triangulation", [&] { return std::make_unique<CandidateTriangulator>(config_.rig, config_.triangulation); });
  head_pose_ = makeStage("head_pose", [&] { return std::make_unique<HeadPoseEstimator>(config_.layout, config_.head_pose); });
  tracker_ = makeStage("tracking", [&] { return std::make_unique<MarkerTracker>(config_.layout, config_.tracking); });
}

void Pipeline::reset() {
  head_pose_->reset();
  tracker_->reset();
  triangulator_->clearDepthPrior();
  depth_gate_.reset();
}

const PipelineFrame& Pipeline::process(const cv::Mat& image, PixelFormat format, double stamp, std::uint32_t frame) {
  const double t0 = threadCpuSeconds();
  out_.blobs.stamp = stamp;
  out_.blobs.frame = frame;
  extractor_->extract(image, format, out_.blobs);
  out_.times.extraction = threadCpuSeconds() - t0;
  runAfterExtraction();
  return out_;
}

const PipelineFrame& Pipeline::processBlobs(const BlobFrame& blobs) {
  out_.blobs = blobs;
  out_.times.extraction = 0.0;
  runAfterExtraction();
  return out_;
}

void Pipeline::processExtracted(BlobFrame& blobs, double extraction_seconds, PipelineFrame& result) {
  std::swap(out_.blobs, blobs);
  out_.times.extraction = extraction_seconds;
  runAfterExtraction();
  // Every field of out_ is written again by the next frame, so what result held can take its place.
  std::swap(out_, result);
}

void Pipeline::runAfterExtraction() {
  double t = threadCpuSeconds();
  triangulator_->triangulate(out_.blobs, out_.candidates);
  out_.candidates.stamp = out_.blobs.stamp;
  out_.candidates.frame = out_.blobs.frame;
  double now = threadCpuSeconds();
  out_.times.triangulation = now - t;
  t = now;

  out_.head = head_pose_->process(out_.candidates);
  if (out_.head.status != HeadPoseStatus::Lost) {
    out_.head_candidates = toHeadFrame(out_.candidates, out_.head.pose);
  } else {
    // No head frame to express candidates in: the tracker sees an empty frame and estimates.
    out_.head_candidates.candidates.clear();
  }
  out_.head_candidates.stamp = out_.blobs.stamp;
  out_.head_candidates.frame = out_.blobs.frame;
  now = threadCpuSeconds();
  out_.times.head_pose = now - t;
  t = now;

  out_.markers = tracker_->process(out_.head_candidates);
  now = threadCpuSeconds();
  out_.times.tracking = now - t;
  t = now;
  // The markers gate the next frame's triangulation, in the camera frame through this
  // frame's head pose (none while the head is lost), moving with the head since its last pose when
  // that one is recent (not across a reset or a long loss).
  const bool have_head = out_.head.status != HeadPoseStatus::Lost;
  depth_gate_.feedInOrder(out_.markers, have_head ? &out_.head.pose : nullptr, out_.blobs.stamp, *triangulator_);
  out_.times.triangulation += threadCpuSeconds() - t;  // the gate is the triangulation's work
}

}  // namespace core
}  // namespace mirror_mocap
