#include "mirror_mocap/video/frame_source.h"

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <stdexcept>

#include <unistd.h>

extern "C" {
#include <libavcodec/avcodec.h>
#include <libavformat/avformat.h>
#include <libavutil/frame.h>
#include <libswscale/swscale.h>
}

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

// FFmpeg's demuxer, decoder and colour conversion for one video stream. Each step is OpenCV's
// (VideoCapture's FFmpeg back end) so that the frames, their number and the rate are the ones
// OpenCV gives: the first video stream, frame count from the stream or its duration, rate as
// av_guess_frame_rate says, BGR by a bicubic swscale context of the coded size into a buffer
// aligned to 32 bytes.
struct VideoFileSource::Decoder {
  AVFormatContext* format = nullptr;
  AVCodecContext* codec = nullptr;
  AVPacket* packet = nullptr;
  AVFrame* picture = nullptr;
  SwsContext* convert = nullptr;
  int bgr_width = 0, bgr_height = 0, bgr_stride = 0;  // what `convert` converts to
  int stream = -1;
  bool draining = false;  // the demuxer ended: the decoder gives what it holds

  ~Decoder() {
    sws_freeContext(convert);
    av_frame_free(&picture);
    av_packet_free(&packet);
    avcodec_free_context(&codec);
    avformat_close_input(&format);
  }

  static double seconds(AVRational r) { return r.num == 0 || r.den == 0 ? 0.0 : double(r.num) / double(r.den); }

  bool open(const std::string& path, bool frame_threads) {
    if (avformat_open_input(&format, path.c_str(), nullptr, nullptr) < 0) return false;
    if (avformat_find_stream_info(format, nullptr) < 0) return false;
    for (unsigned i = 0; i < format->nb_streams && stream < 0; ++i) {
      if (format->streams[i]->codecpar->codec_type == AVMEDIA_TYPE_VIDEO) stream = static_cast<int>(i);
    }
    if (stream < 0) return false;
    const AVCodecParameters* parameters = format->streams[stream]->codecpar;
    const AVCodec* decoder = avcodec_find_decoder(parameters->codec_id);
    if (decoder == nullptr) return false;
    codec = avcodec_alloc_context3(decoder);
    if (codec == nullptr || avcodec_parameters_to_context(codec, parameters) < 0) return false;
    // A thread a processor online, as OpenCV gives it.
    codec->thread_count = static_cast<int>(sysconf(_SC_NPROCESSORS_ONLN));
    if (!frame_threads) codec->thread_type = FF_THREAD_SLICE;
    if (avcodec_open2(codec, decoder, nullptr) < 0) return false;
    packet = av_packet_alloc();
    picture = av_frame_alloc();
    return packet != nullptr && picture != nullptr;
  }

  double fps() const { return seconds(av_guess_frame_rate(format, format->streams[stream], nullptr)); }

  long frameCount() const {
    const AVStream* st = format->streams[stream];
    if (st->nb_frames > 0) return static_cast<long>(st->nb_frames);
    double duration = double(format->duration) / AV_TIME_BASE;
    if (duration < 1e-6) duration = double(st->duration) * seconds(st->time_base);
    const double count = std::floor(duration * fps() + 0.5);
    return count > 0.0 ? static_cast<long>(count) : -1;
  }

  // The next picture in decoding output order; false at the end of the stream.
  bool decode() {
    for (;;) {
      const int received = avcodec_receive_frame(codec, picture);
      if (received >= 0) return true;
      if (received != AVERROR(EAGAIN)) return false;  // AVERROR_EOF: drained; or a decoding error
      if (draining) return false;
      const int read = av_read_frame(format, packet);
      if (read == AVERROR(EAGAIN)) continue;
      if (read < 0) {
        draining = true;
        avcodec_send_packet(codec, nullptr);
        continue;
      }
      if (packet->stream_index == stream) avcodec_send_packet(codec, packet);  // a bad packet: its frame is missing
      av_packet_unref(packet);
    }
  }

  // The picture as 8-bit BGR, converted straight into `storage`: rows of the stride an FFmpeg frame
  // buffer aligned to 32 bytes has (what OpenCV converts into and then copies out of), so that
  // swscale writes the same bytes without the copy. `image` is storage's visible part and shares its
  // reference count.
  bool convertTo(cv::Mat& storage, cv::Mat& image) {
    if (picture->data[0] == nullptr) return false;
    if (convert == nullptr || bgr_width != codec->coded_width || bgr_height != codec->coded_height) {
      convert =
          sws_getCachedContext(convert, codec->coded_width, codec->coded_height, static_cast<AVPixelFormat>(picture->format),
                               codec->coded_width, codec->coded_height, AV_PIX_FMT_BGR24, SWS_BICUBIC, nullptr, nullptr, nullptr);
      if (convert == nullptr) return false;
      // The stride FFmpeg's allocator gives such a frame, asked of a frame allocated once for it.
      AVFrame* probe = av_frame_alloc();
      if (probe == nullptr) return false;
      probe->format = AV_PIX_FMT_BGR24;
      probe->width = codec->coded_width;
      probe->height = codec->coded_height;
      const bool allocated = av_frame_get_buffer(probe, 32) == 0;
      bgr_stride = probe->linesize[0];
      av_frame_free(&probe);
      if (!allocated) return false;
      bgr_width = codec->coded_width;
      bgr_height = codec->coded_height;
    }
    storage.create(bgr_height, bgr_stride, CV_8U);
    std::uint8_t* const rows[4] = {storage.data, nullptr, nullptr, nullptr};
    const int strides[4] = {bgr_stride, 0, 0, 0};
    sws_scale(convert, picture->data, picture->linesize, 0, picture->height, rows, strides);
    image = storage(cv::Rect(0, 0, 3 * codec->width, codec->height)).reshape(3);
    return true;
  }
};

VideoFileSource::VideoFileSource(const std::string& path, const FrameSourceOptions& options)
    : path_(path), decoder_(std::make_unique<Decoder>()) {
  validate(options);
  requireReadableFile(path);
  if (!decoder_->open(path, options.decoder_frame_threads)) throw std::runtime_error("cannot open video file: " + path);
  frame_count_ = decoder_->frameCount();
  fps_ = options.fps > 0.0 ? options.fps : decoder_->fps();
  if (!(fps_ > 0.0) || !std::isfinite(fps_))
    throw std::runtime_error("video file " + path + " gives no frame rate: pass one (fps)");
  start_ = options.start_stamp;
  description_ = "video file " + path;
}

VideoFileSource::~VideoFileSource() = default;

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
    if (!decoder_->decode()) {
      // A container that knows its length and stops early lost its remaining frames: count them.
      for (long k = index; k < frame_count_; ++k) skipped_names_.push_back(path_ + "#" + std::to_string(k));
      frame_count_ = index;
      return false;
    }
    ++position_;
    cv::Mat decoded;
    if (!decoder_->convertTo(freeBuffer(), decoded) || decoded.empty()) {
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
