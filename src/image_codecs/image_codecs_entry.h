// The entry points of the library mirror_mocap_image_codecs, found by name when the core opens it
// (core/image_codecs.h).
#pragma once

#include <opencv2/core.hpp>

#include <string>
#include <vector>

namespace mirror_mocap {
namespace image_codecs {

using EncodeFunction = bool (*)(const std::string& format, const cv::Mat& image, std::vector<unsigned char>& bytes,
                                const std::vector<int>& params);
using DecodeFunction = void (*)(const std::vector<unsigned char>& bytes, int flags, cv::Mat& out);

constexpr const char* kEncodeSymbol = "mirror_mocap_encode_image";
constexpr const char* kDecodeSymbol = "mirror_mocap_decode_image";

}  // namespace image_codecs
}  // namespace mirror_mocap
