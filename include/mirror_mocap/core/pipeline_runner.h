// Runs a Pipeline over a stream of frames on several threads, the stages of successive frames
// overlapped: frame k+1 is read (decoded, converted) and its blobs extracted while frame k is
// triangulated, its head pose found and its markers tracked. Triangulation waits for the last
// frame's markers (its depth gate), so every stage after extraction runs in frame order on the
// calling thread, and the output is the same, to the bit, as Pipeline::process frame by frame.
// Frame k-1's output is handed to the sink (written out) on a thread of its own meanwhile.
#pragma once

#include <opencv2/core.hpp>

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <vector>

#include "mirror_mocap/core/pipeline.h"

namespace mirror_mocap {
namespace core {

// Objects handed between threads and kept once done with, so that their buffers keep their
// memory for the next frame: take() gives a kept one (or a new one), give() keeps one.
template <class T>
class FreeList {
 public:
  std::unique_ptr<T> take() {
    std::lock_guard<std::mutex> lock(mutex_);
    if (free_.empty()) return std::make_unique<T>();
    std::unique_ptr<T> object = std::move(free_.back());
    free_.pop_back();
    return object;
  }
  void give(std::unique_ptr<T> object) {
    std::lock_guard<std::mutex> lock(mutex_);
    free_.push_back(std::move(object));
  }

 private:
  std::mutex mutex_;
  std::vector<std::unique_ptr<T>> free_;
};

// One frame on its way through the runner.
struct RunnerFrame {
  cv::Mat image;
  PixelFormat format = PixelFormat::Bgr8;
  double stamp = 0.0;
  std::uint32_t frame = 0;
  // What keeps the image's pixels alive (e.g. the message they belong to): let go, with the image,
  // as soon as the frame's blobs are extracted, so that its buffer can take another frame.
  std::shared_ptr<const void> image_data;
  // What the source wants back with the frame in the sink (e.g. the image's header).
  std::shared_ptr<const void> source_data;
};

class PipelineRunner {
 public:
  // threads: 1 runs everything on the calling thread; 2 reads and extracts on a second thread
  // while the calling thread runs the rest; 3 or more read on one thread and extract on another.
  // With 2 or more the sink runs on a thread of its own as well.
  // queue_depth: frames each hand-over holds at most (bounds the memory of frames read ahead).
  // Throws std::invalid_argument for threads or queue_depth < 1.
  PipelineRunner(Pipeline& pipeline, int threads, std::size_t queue_depth = 8);

  // Fills the next frame; false at the end. Called on a reader thread (threads > 1), one call at
  // a time. An exception ends the run and is thrown again by run().
  using Source = std::function<bool(RunnerFrame&)>;
  // Called in frame order, one call at a time, with the pipeline's output for each frame: on the
  // calling thread when threads is 1, else on the sink's thread.
  using Sink = std::function<void(const PipelineFrame&, const RunnerFrame&)>;

  // Runs until the source ends or the source or the sink throws (then throws that, after every
  // thread has stopped).
  void run(const Source& source, const Sink& sink);

  // True when each frame's blobs are extracted before the source is called for the next frame (1 or
  // 2 threads): the source may then hand over pixels that its next call overwrites.
  bool extractsBeforeNextRead() const { return threads_ <= 2; }

  // The number of threads the machine runs at once (at least 1).
  static int machineThreads();

 private:
  Pipeline& pipeline_;
  int threads_;
  std::size_t queue_depth_;
  std::unique_ptr<MarkerExtractor> extractor_;  // the extraction thread's
};

}  // namespace core
}  // namespace mirror_mocap
