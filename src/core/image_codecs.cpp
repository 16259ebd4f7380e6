#include "mirror_mocap/core/image_codecs.h"

#include "mirror_mocap/core/run_time_library.h"
#include "src/image_codecs/image_codecs_entry.h"

namespace mirror_mocap {
namespace core {

namespace {

const char* const kLibrary = "mirror_mocap_image_codecs";

}  // namespace

bool encodeImage(const std::string& format, const cv::Mat& image, std::vector<unsigned char>& bytes,
                 const std::vector<int>& params) {
  static const auto encode = reinterpret_cast<image_codecs::EncodeFunction>(
      runTimeLibrarySymbol(kLibrary, image_codecs::kEncodeSymbol, "encoding an image (" + format + ")"));
  return encode(format, image, bytes, params);
}

cv::Mat decodeImage(const std::vector<unsigned char>& bytes, int flags) {
  static const auto decode = reinterpret_cast<image_codecs::DecodeFunction>(
      runTimeLibrarySymbol(kLibrary, image_codecs::kDecodeSymbol, "decoding an image"));
  cv::Mat out;
  decode(bytes, flags, out);
  return out;
}

}  // namespace core
}  // namespace mirror_mocap
