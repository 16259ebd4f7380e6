// OpenCV's image codecs behind the core's encodeImage / decodeImage (opened at run time).
#include <opencv2/imgcodecs.hpp>

#include "src/image_codecs/image_codecs_entry.h"

namespace ic = mirror_mocap::image_codecs;

extern "C" bool mirror_mocap_encode_image(const std::string& format, const cv::Mat& image, std::vector<unsigned char>& bytes,
                                          const std::vector<int>& params) {
  return cv::imencode(format, image, bytes, params);
}

extern "C" void mirror_mocap_decode_image(const std::vector<unsigned char>& bytes, int flags, cv::Mat& out) {
  out = cv::imdecode(bytes, flags);
}

// The types the core casts these to: a mismatch does not compile.
[[maybe_unused]] constexpr ic::EncodeFunction kEncode = &mirror_mocap_encode_image;
[[maybe_unused]] constexpr ic::DecodeFunction kDecode = &mirror_mocap_decode_image;
