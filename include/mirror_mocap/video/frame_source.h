// The decoders behind core::openFrameSource (core/frame_source.h): video files through FFmpeg's
// libraries and image files through imread. This library is opened at run time by
// openFrameSource; a program may also link it and use the sources directly.
#pragma once

#include <opencv2/core.hpp>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "mirror_mocap/core/frame_source.h"

namespace mirror_mocap {
namespace core {

class ImageSequenceSource : public FrameSource {
 public:
  // files in the given order; every file must exist and be readable (checked here).
  ImageSequenceSource(std::vector<std::string> files, const FrameSourceOptions& options);
  bool next(SourceFrame& frame) override;
  long size() const override { return static_cast<long>(files_.size()); }
  const std::string& description() const override { return description_; }
  const std::vector<std::string>& files() const { return files_; }

 private:
  std::vector<std::string> files_;
  std::size_t position_ = 0;
  double start_ = 0.0;
  std::string description_;
};

// A video file through FFmpeg's libraries (libavformat, libavcodec, libswscale), decoded and
// converted to BGR as OpenCV's VideoCapture does it (the same pixels, frame count and rate), with
// frame threading as FrameSourceOptions::decoder_frame_threads says.
class VideoFileSource : public FrameSource {
 public:
  VideoFileSource(const std::string& path, const FrameSourceOptions& options);
  ~VideoFileSource() override;
  bool next(SourceFrame& frame) override;
  long size() const override { return frame_count_; }
  const std::string& description() const override { return description_; }

 private:
  struct Decoder;  // FFmpeg's state
  // A buffer no frame handed out holds any more (converted into again), or a new one. A frame's
  // image is its buffer's visible part (the buffer's rows have FFmpeg's stride).
  cv::Mat& freeBuffer();

  std::string path_;
  std::unique_ptr<Decoder> decoder_;
  // The images decoded into, reused once every frame holding one is gone: a new 1 MB image a
  // frame costs a page fault per 4 kB when the frames are freed on another thread (the pipeline
  // runner's writer), whose heap gives the memory back to the system each time.
  std::vector<cv::Mat> buffers_;
  cv::Mat unkept_;  // decoded into when every buffer is held
  long frame_count_ = -1;
  std::uint32_t position_ = 0;
  double start_ = 0.0;
  std::string description_;
};

}  // namespace core
}  // namespace mirror_mocap
