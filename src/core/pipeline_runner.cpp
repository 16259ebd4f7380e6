#include "mirror_mocap/core/pipeline_runner.h"

#include <condition_variable>
#include <deque>
#include <exception>
#include <mutex>
#include <memory>
#include <optional>
#include <stdexcept>
#include <thread>
#include <utility>
#include <vector>

namespace mirror_mocap {
namespace core {

namespace {

// A frame read, and once extracted its blobs.
struct Item {
  RunnerFrame frame;
  BlobFrame blobs;
  double extraction_seconds = 0.0;
};

// A bounded hand-over between two threads. close() ends it for both sides: push() then drops (and
// says so), and pop() returns nothing once it is empty.
template <class T>
class Queue {
 public:
  explicit Queue(std::size_t depth) : depth_(depth) {}
  bool push(T&& item) {
    std::unique_lock<std::mutex> lock(mutex_);
    not_full_.wait(lock, [&] { return closed_ || items_.size() < depth_; });
    if (closed_) return false;
    items_.push_back(std::move(item));
    not_empty_.notify_one();
    return true;
  }
  std::optional<T> pop() {
    std::unique_lock<std::mutex> lock(mutex_);
    not_empty_.wait(lock, [&] { return closed_ || !items_.empty(); });
    if (items_.empty()) return std::nullopt;
    T item = std::move(items_.front());
    items_.pop_front();
    not_full_.notify_one();
    return item;
  }
  void close() {
    std::lock_guard<std::mutex> lock(mutex_);
    closed_ = true;
    not_full_.notify_all();
    not_empty_.notify_all();
  }

 private:
  std::size_t depth_;
  std::mutex mutex_;
  std::condition_variable not_full_, not_empty_;
  std::deque<T> items_;
  bool closed_ = false;
};

// A frame's output on its way to the sink's thread: the pipeline's, swapped out of it (its vectors
// go back to the pipeline for a later frame), kept for the next frame once written so that its
// vectors keep their memory.
struct Output {
  PipelineFrame result;
  RunnerFrame frame;
};

void extractInto(MarkerExtractor& extractor, Item& item) {
  const double t0 = threadCpuSeconds();
  item.blobs.stamp = item.frame.stamp;
  item.blobs.frame = item.frame.frame;
  extractor.extract(item.frame.image, item.frame.format, item.blobs);
  item.extraction_seconds = threadCpuSeconds() - t0;
  // The blobs are all the later stages need of the image.
  item.frame.image = cv::Mat();
  item.frame.image_data.reset();
}

// The first exception of any thread, thrown again on the calling thread.
class FirstError {
 public:
  void keep(std::exception_ptr e) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (!error_) error_ = std::move(e);
  }
  void rethrow() {
    if (error_) std::rethrow_exception(error_);
  }

 private:
  std::mutex mutex_;
  std::exception_ptr error_;
};

}  // namespace

int PipelineRunner::machineThreads() {
  const unsigned n = std::thread::hardware_concurrency();
  return n > 0 ? static_cast<int>(n) : 1;
}

PipelineRunner::PipelineRunner(Pipeline& pipeline, int threads, std::size_t queue_depth)
    : pipeline_(pipeline), threads_(threads), queue_depth_(queue_depth) {
  if (threads < 1) throw std::invalid_argument("threads must be >= 1, got " + std::to_string(threads));
  if (queue_depth < 1) throw std::invalid_argument("queue_depth must be >= 1");
  const PipelineConfig& c = pipeline.config();
  if (threads > 1) extractor_ = std::make_unique<MarkerExtractor>(c.colours, c.rig, c.extraction);
}

void PipelineRunner::run(const Source& source, const Sink& sink) {
  if (threads_ == 1) {
    RunnerFrame frame;
    while (source(frame)) sink(pipeline_.process(frame.image, frame.format, frame.stamp, frame.frame), frame);
    return;
  }
  extractor_->setParams(pipeline_.config().extraction);
  FirstError error;
  Queue<Item> read(queue_depth_), extracted(queue_depth_);
  Queue<std::unique_ptr<Output>> outputs(queue_depth_);
  FreeList<Output> spares;
  std::vector<std::thread> workers;
  // Each worker closes the queue it fills when it ends (its input's end, an error, or a closed
  // queue downstream), so that the next stage ends too; an error also closes the queues upstream,
  // so that the stages before it stop.
  auto reader = [&](bool extract) {
    Queue<Item>& out = extract ? extracted : read;
    try {
      for (;;) {
        Item item;
        if (!source(item.frame)) break;
        if (extract) extractInto(*extractor_, item);
        if (!out.push(std::move(item))) break;
      }
    } catch (...) {
      error.keep(std::current_exception());
      read.close();
    }
    out.close();
  };
  auto extractor = [&] {
    try {
      while (std::optional<Item> item = read.pop()) {
        extractInto(*extractor_, *item);
        if (!extracted.push(std::move(*item))) break;
      }
    } catch (...) {
      error.keep(std::current_exception());
    }
    read.close();
    extracted.close();
  };
  // The sink writes frame k while the calling thread tracks frame k+1.
  auto writer = [&] {
    try {
      while (std::optional<std::unique_ptr<Output>> output = outputs.pop()) {
        sink((*output)->result, (*output)->frame);
        (*output)->frame = RunnerFrame();  // lets the frame's image go
        spares.give(std::move(*output));
      }
    } catch (...) {
      error.keep(std::current_exception());
      read.close();
      extracted.close();
    }
    outputs.close();
  };
  if (threads_ == 2) {
    workers.emplace_back(reader, true);
  } else {
    workers.emplace_back(reader, false);
    workers.emplace_back(extractor);
  }
  std::thread writing(writer);
  try {
    while (std::optional<Item> item = extracted.pop()) {
      std::unique_ptr<Output> output = spares.take();
      pipeline_.processExtracted(item->blobs, item->extraction_seconds, output->result);
      output->frame = std::move(item->frame);
      if (!outputs.push(std::move(output))) break;
    }
  } catch (...) {
    error.keep(std::current_exception());
  }
  // Stops the workers however the loop ended (a worker's error closed only its own side); the
  // sink first writes every frame handed to it.
  read.close();
  extracted.close();
  outputs.close();
  writing.join();
  for (std::thread& t : workers) t.join();
  error.rethrow();
}

}  // namespace core
}  // namespace mirror_mocap
