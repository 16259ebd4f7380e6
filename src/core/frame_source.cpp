#include "mirror_mocap/core/frame_source.h"

#include <opencv2/core/utility.hpp>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include "mirror_mocap/core/run_time_library.h"
#include "src/video/frame_source_entry.h"

namespace mirror_mocap {
namespace core {

namespace fs = std::filesystem;

void validate(const FrameSourceOptions& options) {
  if (!std::isfinite(options.fps) || options.fps < 0.0)
    throw std::invalid_argument("FrameSourceOptions.fps must be >= 0 and finite, got " + std::to_string(options.fps));
  if (!std::isfinite(options.start_stamp)) throw std::invalid_argument("FrameSourceOptions.start_stamp must be finite");
}

bool isImageFileName(const std::string& path) {
  std::string ext = fs::path(path).extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  static const char* kExtensions[] = {".png", ".jpg", ".jpeg", ".bmp",  ".tif", ".tiff", ".ppm",
                                      ".pgm", ".pnm", ".pbm",  ".webp", ".exr", ".hdr"};
  for (const char* e : kExtensions)
    if (ext == e) return true;
  return false;
}

bool hasGlobCharacters(const std::string& name) { return name.find_first_of("*?[") != std::string::npos; }

void requireReadableFile(const std::string& path) {
  std::error_code ec;
  if (!fs::exists(path, ec)) throw std::runtime_error("no such file: " + path);
  if (fs::is_directory(path, ec)) throw std::runtime_error("is a folder, not a file: " + path);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot read file: " + path);
}

std::vector<std::string> listImageFiles(const std::string& input) {
  std::vector<std::string> files;
  std::error_code ec;
  if (hasGlobCharacters(fs::path(input).filename().string())) {
    std::vector<cv::String> matches;
    const fs::path dir = fs::path(input).parent_path();
    if (!dir.empty() && !fs::is_directory(dir, ec))
      throw std::runtime_error("no such folder: " + dir.string() + " (in " + input + ")");
    cv::glob(input, matches, false);
    for (const auto& m : matches)
      if (!fs::is_directory(std::string(m), ec)) files.push_back(m);
    if (files.empty()) throw std::runtime_error("no file matches " + input);
  } else if (fs::is_directory(input, ec)) {
    for (const auto& entry : fs::directory_iterator(input, ec))
      if (entry.is_regular_file() && isImageFileName(entry.path().string())) files.push_back(entry.path().string());
    if (files.empty()) throw std::runtime_error("no image file in folder " + input);
  } else {
    requireReadableFile(input);
    if (!isImageFileName(input)) throw std::runtime_error("not an image file name: " + input);
    files.push_back(input);
  }
  std::sort(files.begin(), files.end());
  return files;
}

std::unique_ptr<FrameSource> openFrameSource(const std::vector<std::string>& inputs, const FrameSourceOptions& options) {
  validate(options);
  static const auto open = reinterpret_cast<video::OpenFunction>(
      runTimeLibrarySymbol("mirror_mocap_video", video::kOpenSymbol, "reading video or image files"));
  return std::unique_ptr<FrameSource>(open(inputs, options));
}

}  // namespace core
}  // namespace mirror_mocap
