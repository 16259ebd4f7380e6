// Image file codecs (OpenCV's imencode / imdecode: PNG, JPEG, ...) for the few runs that encode or
// decode an image in memory: plots, pictures, the simulator's JPEG artefacts. They live in the
// library mirror_mocap_image_codecs, opened on first use (core/run_time_library.h), so that the
// programs that never do (process on a bag, the nodelets) do not load OpenCV's codec libraries.
#pragma once

#include <opencv2/core.hpp>

#include <string>
#include <vector>

namespace mirror_mocap {
namespace core {

// cv::imencode(format, image, bytes, params): false when OpenCV cannot encode the image so
// (cv::Exception passes through).
bool encodeImage(const std::string& format, const cv::Mat& image, std::vector<unsigned char>& bytes,
                 const std::vector<int>& params = {});
// cv::imdecode(bytes, flags): empty when the bytes do not decode.
cv::Mat decodeImage(const std::vector<unsigned char>& bytes, int flags);

}  // namespace core
}  // namespace mirror_mocap
