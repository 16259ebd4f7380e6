// libFuzzer target: random images (size, encoding, row stride, content) and extraction parameters
// into MarkerExtractor::extract. The view regions are thirds of a 288 px wide image (the seeds are
// three 96 px views side by side), so that small images reach every stage (merging, splitting,
// view assignment). One extractor serves all inputs (building its colour table per input would
// make fuzzing slow); only its parameters change.
#include <opencv2/core.hpp>

#include <cstdint>
#include <cstring>
#include <memory>
#include <vector>

#include "fuzz_common.h"
#include "mirror_mocap/core/colour_classes.h"
#include "mirror_mocap/core/extraction.h"
#include "mirror_mocap/core/rig.h"

using namespace mirror_mocap;

namespace {

constexpr double kViewWidth = 96.0;

core::RigConfig fuzzRig() {
  core::RigConfig rig = core::loadRig(MIRROR_MOCAP_SOURCE_DIR "/config/rig.yaml");
  rig.view_regions[static_cast<int>(core::View::LeftMirror)] = {0.0, 0.0, kViewWidth, 1e6};
  rig.view_regions[static_cast<int>(core::View::Frontal)] = {kViewWidth, 0.0, 2.0 * kViewWidth, 1e6};
  rig.view_regions[static_cast<int>(core::View::RightMirror)] = {2.0 * kViewWidth, 0.0, 3.0 * kViewWidth, 1e6};
  return rig;
}

struct Fixture {
  std::vector<core::ColourClass> classes = core::loadColourClasses(MIRROR_MOCAP_SOURCE_DIR "/config/colours.yaml");
  core::RigConfig rig = fuzzRig();
  core::MarkerExtractor extractor{classes, rig, core::ExtractionParams()};
};

Fixture& fixture() {
  static Fixture f;
  return f;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < fuzz::kExtractionHeaderSize) return -1;
  fuzz::ExtractionInputHeader h;
  std::memcpy(&h, data, sizeof h);
  data += sizeof h;
  size -= sizeof h;

  const core::PixelFormat format = static_cast<core::PixelFormat>(h.format % 4);
  const int channels = core::channelsOf(format);
  const int width = 1 + h.width_minus_1 + 256 * (h.wide & 1);
  const int height = 1 + h.height_minus_1;
  const std::size_t step = static_cast<std::size_t>(width) * channels + h.row_padding % 16;

  // Exactly step * height bytes, so that ASan sees any read past the image.
  std::vector<std::uint8_t> pixels(step * height, 0);
  std::memcpy(pixels.data(), data, std::min(size, pixels.size()));
  const cv::Mat image(height, width, CV_8UC(channels), pixels.data(), step);

  const core::RigConfig& rig = fixture().rig;
  core::ExtractionParams params;
  params.brightness_threshold = (1 + h.threshold) / 256.0;
  params.min_area = 1 + h.min_area % 32;
  params.merge_distance = h.merge_distance / 16.0;
  params.split_distance = params.merge_distance * (2.5 / 4.0);  // the defaults' ratio (the header has no byte for it)
  core::MarkerExtractor& extractor = fixture().extractor;
  extractor.setParams(params);

  core::BlobFrame out;
  extractor.extract(image, format, out);
  if (out.image_width != width || out.image_height != height) __builtin_trap();
  for (const core::Blob& b : out.blobs) {
    // Every blob lies in the image, in a view, with a known class and a positive area.
    core::View v;
    if (!(b.x >= 0.0 && b.x < width && b.y >= 0.0 && b.y < height)) __builtin_trap();
    if (!rig.viewOf(b.x, b.y, &v) || v != b.view) __builtin_trap();
    if (b.colour_class >= fixture().classes.size()) __builtin_trap();
    if (!(b.area > 0.0f) || !(b.intensity >= 0.0f && b.intensity <= 1.0f)) __builtin_trap();
  }
  return 0;
}
