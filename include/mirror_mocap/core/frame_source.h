// Frames from the files users record: a video file (AVI/MP4/MKV/... through FFmpeg's libraries,
// as OpenCV's VideoCapture reads them) or a sequence of image files (a folder, a glob pattern or a list of files, in
// name order). Each frame comes as an 8-bit BGR image with a stamp start + index / fps, where the
// index counts every frame of the input, so that a frame skipped because it failed to decode
// leaves a gap in the stamps instead of shifting the following frames in time.
//
// The decoding itself is the library mirror_mocap_video's (video/frame_source.h), which
// openFrameSource opens at run time (core/run_time_library.h): it brings FFmpeg, OpenCV's video and
// image codecs and their libraries, which the programs that read only bags never load.
//
// Errors: a missing or unreadable file, an input that matches no image, a video that cannot be
// opened, an image whose size differs from the first one's: std::runtime_error naming the file.
// A frame that exists but fails to decode is skipped and counted (skipped(), skippedNames()).
#pragma once

#include <opencv2/core.hpp>

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace mirror_mocap {
namespace core {

struct SourceFrame {
  cv::Mat image;            // CV_8UC3, BGR
  double stamp = 0.0;       // seconds
  std::uint32_t index = 0;  // position in the input (counting skipped frames)
  std::string name;         // the image file, or "<video>#index"
};

struct FrameSourceOptions {
  // Frames per second for the stamps. Image files need it (> 0); for a video, 0 takes the
  // container's rate (an error when it has none).
  double fps = 0.0;
  double start_stamp = 0.0;  // stamp of frame 0, seconds
  // A video's decoder has a thread a processor. Whether it may decode frames ahead on them
  // (frame threading), or only split each frame's slices over them. A program that keeps the
  // processors busy itself (process --threads 2) says false: frames held on decoder threads that
  // wait for a processor stall the reading, while a frame's slices end with the frame.
  bool decoder_frame_threads = true;
};
// Throws std::invalid_argument naming the field: fps negative or not finite, start_stamp not finite.
void validate(const FrameSourceOptions& options);

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  // The next decodable frame; false at the end of the input.
  virtual bool next(SourceFrame& frame) = 0;
  // Frames in the input (-1 when the container does not say), for progress display.
  virtual long size() const = 0;
  virtual const std::string& description() const = 0;
  double fps() const { return fps_; }
  int width() const { return width_; }  // 0 before the first frame
  int height() const { return height_; }
  std::size_t skipped() const { return skipped_names_.size(); }
  const std::vector<std::string>& skippedNames() const { return skipped_names_; }

 protected:
  double fps_ = 0.0;
  int width_ = 0, height_ = 0;
  std::vector<std::string> skipped_names_;
};

// Whether a file name has an image extension OpenCV's imread handles (png, jpg, jpeg, bmp, tif,
// tiff, ppm, pgm, pnm, pbm, webp, exr, hdr; any case).
bool isImageFileName(const std::string& path);
// The image files an input names, sorted: a folder (its image files), a glob pattern (* ? [ in
// the last component), or one image file. Throws std::runtime_error naming the input when it
// does not exist or names no image file.
std::vector<std::string> listImageFiles(const std::string& input);

// A source for one input: a folder, a glob pattern or an image file -> ImageSequenceSource;
// any other existing file -> VideoFileSource. Several inputs must all be image files (a list).
std::unique_ptr<FrameSource> openFrameSource(const std::vector<std::string>& inputs, const FrameSourceOptions& options);

// A file that exists and can be opened for reading; std::runtime_error naming it otherwise.
void requireReadableFile(const std::string& path);
// Whether `name` (a path's last component) is a glob pattern (holds * ? or [).
bool hasGlobCharacters(const std::string& name);

}  // namespace core
}  // namespace mirror_mocap
