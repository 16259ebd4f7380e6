#include "mirror_mocap/video/frame_source.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <filesystem>
#include <stdexcept>

#include "src/video/frame_source_entry.h"

namespace mirror_mocap {
namespace core {

namespace fs = std::filesystem;

namespace {

// Any 8-bit or 16-bit, 1/3/4-channel decoded image as 8-bit BGR.
cv::Mat toBgr8(const cv::Mat& image) {
  cv::Mat eight = image;
  if (image.depth() == CV_16U)
    image.convertTo(eight, CV_8U, 1.0 / 257.0);
  else if (image.depth() != CV_8U)
    image.convertTo(eight, CV_8U, 255.0);  // float images are 0..1
  if (eight.channels() == 3) return eight;
  cv::Mat bgr;
  cv::cvtColor(eight, bgr, eight.channels() == 1 ? cv::COLOR_GRAY2BGR : cv::COLOR_BGRA2BGR);
  return bgr;
}

// A source for the inputs (core::openFrameSource has checked the options).
std::unique_ptr<FrameSource> openHere(const std::vector<std::string>& inputs, const FrameSourceOptions& options) {
  if (inputs.empty()) throw std::runtime_error("no input given");
  if (inputs.size() == 1) {
    const std::string& in = inputs.front();
    std::error_code ec;
    const bool glob = hasGlobCharacters(fs::path(in).filename().string());
    if (glob || fs::is_directory(in, ec) || isImageFileName(in))
      return std::make_unique<ImageSequenceSource>(listImageFiles(in), options);
    return std::make_unique<VideoFileSource>(in, options);
  }
  for (const auto& f : inputs) {
    requireReadableFile(f);
    if (!isImageFileName(f)) throw std::runtime_error("several inputs must all be image files, not " + f);
  }
  return std::make_unique<ImageSequenceSource>(inputs, options);
}

}  // namespace

ImageSequenceSource::ImageSequenceSource(std::vector<std::string> files, const FrameSourceOptions& options)
    : files_(std::move(files)) {
  validate(options);
  if (files_.empty()) throw std::runtime_error("no image files given");
  if (!(options.fps > 0.0)) throw std::invalid_argument("image files need a frame rate (fps > 0) for their stamps");
  for (const auto& f : files_) requireReadableFile(f);
  fps_ = options.fps;
  start_ = options.start_stamp;
  description_ = std::to_string(files_.size()) + " image file(s) from " + files_.front();
}

bool ImageSequenceSource::next(SourceFrame& frame) {
  while (position_ < files_.size()) {
    const std::size_t index = position_++;
    const std::string& file = files_[index];
    const cv::Mat decoded = cv::imread(file, cv::IMREAD_UNCHANGED);
    if (decoded.empty()) {
      // Exists (checked at construction) but does not decode: a broken frame, not a broken input.
      skipped_names_.push_back(file);
      continue;
    }
    if (width_ == 0) {
      width_ = decoded.cols;
      height_ = decoded.rows;
    } else if (decoded.cols != width_ || decoded.rows != height_) {
      throw std::runtime_error("image size " + std::to_string(decoded.cols) + "x" + std::to_string(decoded.rows) + " of " + file +
                               " differs from the first image's " + std::to_string(width_) + "x" + std::to_string(height_));
    }
    frame.image = toBgr8(decoded);
    frame.index = static_cast<std::uint32_t>(index);
    frame.stamp = start_ + double(index) / fps_;
    frame.name = file;
    return true;
  }
  return false;
}

VideoFileSource::VideoFileSource(const std::string& path, const FrameSourceOptions& options) : path_(path) {
  validate(options);
  requireReadableFile(path);
  if (!capture_.open(path) || !capture_.isOpened()) throw std::runtime_error("cannot open video file: " + path);
  const double count = capture_.get(cv::CAP_PROP_FRAME_COUNT);
  frame_count_ = count > 0.0 && std::isfinite(count) ? static_cast<long>(std::llround(count)) : -1;
  fps_ = options.fps > 0.0 ? options.fps : capture_.get(cv::CAP_PROP_FPS);
  if (!(fps_ > 0.0) || !std::isfinite(fps_))
    throw std::runtime_error("video file " + path + " gives no frame rate: pass one (fps)");
  start_ = options.start_stamp;
  description_ = "video file " + path;
}

cv::Mat& VideoFileSource::freeBuffer() {
  // Frames in flight in the pipeline runner's queues and threads, with room to spare; a source
  // whose frames are kept longer allocates as before.
  constexpr std::size_t kMaxBuffers = 16;
  for (cv::Mat& buffer : buffers_) {
    // Empty (a frame that did not decode), or held by this list only: no frame handed out still
    // refers to it (the count is atomic, and only this thread hands out new references).
    if (buffer.u == nullptr || __atomic_load_n(&buffer.u->refcount, __ATOMIC_ACQUIRE) == 1) return buffer;
  }
  if (buffers_.size() < kMaxBuffers) return buffers_.emplace_back();
  unkept_ = cv::Mat();
  return unkept_;
}

bool VideoFileSource::next(SourceFrame& frame) {
  while (true) {
    const std::uint32_t index = position_;
    if (frame_count_ >= 0 && long(index) >= frame_count_) return false;
    if (!capture_.grab()) {
      // A container that knows its length and stops early lost its remaining frames: count them.
      for (long k = index; k < frame_count_; ++k) skipped_names_.push_back(path_ + "#" + std::to_string(k));
      frame_count_ = index;
      return false;
    }
    ++position_;
    cv::Mat& decoded = freeBuffer();
    if (!capture_.retrieve(decoded) || decoded.empty()) {
      skipped_names_.push_back(path_ + "#" + std::to_string(index));
      continue;
    }
    if (width_ == 0) {
      width_ = decoded.cols;
      height_ = decoded.rows;
    } else if (decoded.cols != width_ || decoded.rows != height_) {
      throw std::runtime_error("frame " + std::to_string(index) + " of " + path_ + " changes size");
    }
    frame.image = toBgr8(decoded);
    frame.index = index;
    frame.stamp = start_ + double(index) / fps_;
    frame.name = path_ + "#" + std::to_string(index);
    return true;
  }
}

}  // namespace core
}  // namespace mirror_mocap

// The entry point core::openFrameSource finds by name.
extern "C" mirror_mocap::core::FrameSource* mirror_mocap_open_frame_source(
    const std::vector<std::string>& inputs, const mirror_mocap::core::FrameSourceOptions& options) {
  return mirror_mocap::core::openHere(inputs, options).release();
}

// The type the core casts it to: a mismatch does not compile.
[[maybe_unused]] constexpr mirror_mocap::video::OpenFunction kOpen = &mirror_mocap_open_frame_source;
