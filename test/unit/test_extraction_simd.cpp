// The SIMD pixel pass of extraction against the scalar reference: the same blobs and statistics,
// bit for bit, on every instruction set this machine runs (each compiled target forced in turn),
// for simulated frames in every pixel format and row stride, noise images that classify every
// kind of pixel, and the physically rendered clip.
#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "mirror_mocap/core/colour_classes.h"
#include "mirror_mocap/core/extraction.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/sim/simulator.h"
#include "rendered_truth.h"
#include "../../src/core/extraction_pixels.h"  // the instruction sets, to force each in turn

using namespace mirror_mocap;
using core::MarkerExtractor;

namespace {

bool sameBits(double a, double b) { return std::memcmp(&a, &b, sizeof(a)) == 0; }
bool sameBits(float a, float b) { return std::memcmp(&a, &b, sizeof(a)) == 0; }

// Every field of every blob and every statistic equal, floating-point values to the bit.
void expectSameBlobs(const core::BlobFrame& simd, const MarkerExtractor::Stats& simd_stats, const core::BlobFrame& scalar,
                     const MarkerExtractor::Stats& scalar_stats, const std::string& what) {
  ASSERT_EQ(simd.blobs.size(), scalar.blobs.size()) << what;
  for (std::size_t i = 0; i < simd.blobs.size(); ++i) {
    const core::Blob &a = simd.blobs[i], &b = scalar.blobs[i];
    EXPECT_TRUE(sameBits(a.x, b.x) && sameBits(a.y, b.y) && sameBits(a.area, b.area) && sameBits(a.intensity, b.intensity) &&
                a.colour_class == b.colour_class && a.view == b.view)
        << what << ": blob " << i << " SIMD (" << a.x << ", " << a.y << ", area " << a.area << ", class " << int(a.colour_class)
        << ") scalar (" << b.x << ", " << b.y << ", area " << b.area << ", class " << int(b.colour_class) << ")";
  }
  EXPECT_EQ(simd_stats.bright_pixels, scalar_stats.bright_pixels) << what;
  EXPECT_EQ(simd_stats.components, scalar_stats.components) << what;
  EXPECT_EQ(simd_stats.joined, scalar_stats.joined) << what;
  EXPECT_EQ(simd_stats.merged, scalar_stats.merged) << what;
  EXPECT_EQ(simd_stats.dropped_small, scalar_stats.dropped_small) << what;
  EXPECT_EQ(simd_stats.split, scalar_stats.split) << what;
  EXPECT_EQ(simd.image_width, scalar.image_width) << what;
  EXPECT_EQ(simd.image_height, scalar.image_height) << what;
}

// Extracts `image` with the scalar reference, then with the SIMD pass on each instruction set
// Highway compiled and this machine supports, and compares. Returns the reference's blob count.
std::size_t compareOnEveryTarget(MarkerExtractor& extractor, const cv::Mat& image, core::PixelFormat format,
                                 const std::string& what) {
  core::BlobFrame scalar, simd;
  extractor.setPixelPass(MarkerExtractor::PixelPass::Scalar);
  extractor.extract(image, format, scalar);
  const MarkerExtractor::Stats scalar_stats = extractor.lastStats();
  extractor.setPixelPass(MarkerExtractor::PixelPass::Simd);
  for (const std::string& target : core::pixelPassTargets()) {
    EXPECT_TRUE(core::usePixelPassTarget(target)) << target;
    extractor.extract(image, format, simd);
    expectSameBlobs(simd, extractor.lastStats(), scalar, scalar_stats, what + " on " + target);
  }
  core::usePixelPassTarget("");  // back to the best
  return scalar.blobs.size();
}

core::RigConfig defaultRig() { return core::loadRig(MIRROR_MOCAP_SOURCE_DIR "/config/rig.yaml"); }
std::vector<core::ColourClass> shippedColours() {
  return core::loadColourClasses(MIRROR_MOCAP_SOURCE_DIR "/config/colours.yaml");
}

// The image in another channel order (bgr8 in, the format's layout out).
cv::Mat inFormat(const cv::Mat& bgr, core::PixelFormat format) {
  cv::Mat out;
  switch (format) {
    case core::PixelFormat::Bgr8: out = bgr.clone(); break;
    case core::PixelFormat::Rgb8: cv::cvtColor(bgr, out, cv::COLOR_BGR2RGB); break;
    case core::PixelFormat::Bgra8: cv::cvtColor(bgr, out, cv::COLOR_BGR2BGRA); break;
    case core::PixelFormat::Rgba8: cv::cvtColor(bgr, out, cv::COLOR_BGR2RGBA); break;
  }
  return out;
}

}  // namespace

TEST(ExtractionSimd, MoreThanTheFallbackIsCompiled) {
  // The targets compared below: at least one SIMD instruction set besides the portable fallback
  // on any x86-64 machine (SSSE3 and SSE4 are older than every CPU this runs on).
  const std::vector<std::string> targets = core::pixelPassTargets();
  std::string names;
  for (const std::string& t : targets) names += " " + t;
  std::printf("pixel pass targets compared:%s; dispatched here: %s\n", names.c_str(), MarkerExtractor::pixelPassTarget());
  EXPECT_GE(targets.size(), 2u) << names;
  EXPECT_EQ(targets.front(), MarkerExtractor::pixelPassTarget());
  EXPECT_FALSE(core::usePixelPassTarget("no such instruction set"));
}

TEST(ExtractionSimd, SimulatedFramesInEveryFormatAndStrideMatchTheScalarReference) {
  const core::RigConfig rig = defaultRig();
  sim::SimOptions options;
  options.num_markers = 300;
  const sim::Simulator simulator(rig, options);
  MarkerExtractor extractor(shippedColours(), rig, core::ExtractionParams{});
  const core::PixelFormat formats[] = {core::PixelFormat::Bgr8, core::PixelFormat::Rgb8, core::PixelFormat::Bgra8,
                                       core::PixelFormat::Rgba8};
  cv::Mat bgr;
  for (std::uint32_t frame = 0; frame < 60; frame += 7) {
    simulator.render(simulator.truth(frame), bgr);
    for (const core::PixelFormat format : formats) {
      const cv::Mat image = inFormat(bgr, format);
      const std::string what = "frame " + std::to_string(frame) + " format " + std::to_string(int(format));
      EXPECT_GT(compareOnEveryTarget(extractor, image, format, what), 500u) << what;
      // A window of the image: odd width (pixels after the last whole vector), rows longer than
      // the pixels (a stride), a start that is not vector-aligned.
      const cv::Mat window = image(cv::Rect(3, 5, image.cols - 20, image.rows - 9));
      compareOnEveryTarget(extractor, window, format, what + " window");
    }
  }
}

TEST(ExtractionSimd, NoiseImagesMatchTheScalarReference) {
  // Every colour and brightness, and bright pixels next to each other of changing classes: every
  // cell of the class table and every run boundary case, at the brightness threshold and beside it.
  const core::RigConfig rig = defaultRig();
  MarkerExtractor extractor(shippedColours(), rig, core::ExtractionParams{});
  std::mt19937 rng(7);
  for (int k = 0; k < 4; ++k) {
    cv::Mat noise(rig.camera.height(), rig.camera.width(), CV_8UC3);
    cv::randu(noise, 0, 256);
    if (k % 2) {  // sparse bright pixels on black
      cv::Mat keep(noise.size(), CV_8U);
      cv::randu(keep, 0, 256);
      noise.setTo(cv::Scalar::all(0), keep < 200);
    }
    compareOnEveryTarget(extractor, noise, core::PixelFormat::Bgr8, "noise " + std::to_string(k));
    compareOnEveryTarget(extractor, inFormat(noise, core::PixelFormat::Rgba8), core::PixelFormat::Rgba8,
                         "noise rgba " + std::to_string(k));
    // Narrow images: rows shorter than one vector of the widest instruction set.
    const int width = 1 + static_cast<int>(rng() % 70);
    compareOnEveryTarget(extractor, noise(cv::Rect(0, 0, width, 50)), core::PixelFormat::Bgr8,
                         "noise width " + std::to_string(width));
  }
}

TEST(ExtractionSimd, RenderedClipMatchesTheScalarReference) {
  SKIP_WITHOUT_RENDERED_CLIP();
  namespace rt = rendered_truth;
  MarkerExtractor extractor(core::loadColourClasses(rt::fixtureDir() + "/colours.yaml"),
                            core::loadRig(rt::fixtureDir() + "/rig.yaml"), core::ExtractionParams{});
  for (std::size_t k = 0; k < rt::frames().size(); ++k) {
    const std::string what = "rendered frame " + std::to_string(k);
    EXPECT_GT(compareOnEveryTarget(extractor, rt::frames()[k], core::PixelFormat::Bgr8, what), 100u) << what;
  }
}

TEST(ExtractionSimd, BlockEdgesMatchTheScalarReference) {
  // The SIMD pass works a block of rows at a time: markers across the blocks' first and last rows,
  // and a bright first pixel of a block's first row (3 channels: no byte before it in the block),
  // alone in its block or with others, in images whose rows end inside a vector.
  const core::RigConfig rig = defaultRig();
  MarkerExtractor extractor(shippedColours(), rig, core::ExtractionParams{});
  for (const int width : {1, 2, 17, 100}) {
    cv::Mat image(70, width, CV_8UC3, cv::Scalar::all(0));
    for (int y = 0; y < image.rows; y += 16) image.at<cv::Vec3b>(y, 0) = cv::Vec3b(40, 200, 90);  // alone at first
    if (width > 2) {
      cv::circle(image, cv::Point(width / 2, 16), 3, cv::Scalar(220, 60, 30), cv::FILLED);  // across rows 15 and 16
      cv::circle(image, cv::Point(width - 1, 47), 2, cv::Scalar(30, 60, 220), cv::FILLED);  // across rows 47 and 48
    }
    const std::string what = "block edges, width " + std::to_string(width);
    compareOnEveryTarget(extractor, image, core::PixelFormat::Bgr8, what);
    EXPECT_GE(extractor.lastStats().components, width > 2 ? 7u : 5u) << what;  // compared above, with the blobs
    compareOnEveryTarget(extractor, inFormat(image, core::PixelFormat::Rgb8), core::PixelFormat::Rgb8, what + " rgb");
    compareOnEveryTarget(extractor, inFormat(image, core::PixelFormat::Bgra8), core::PixelFormat::Bgra8, what + " bgra");
  }
}

TEST(ExtractionSimd, EveryPixelBrightMatchesTheScalarReference) {
  // Every pixel bright: every lane of every vector compressed into the block's lists, which then
  // hold a pixel for each of the block's pixels; rows one pixel shorter or longer than whole vectors.
  const core::RigConfig rig = defaultRig();
  MarkerExtractor extractor(shippedColours(), rig, core::ExtractionParams{});
  for (const int width : {63, 64, 65, 129, 255}) {
    cv::Mat image(40, width, CV_8UC3);
    cv::randu(image, 0, 256);
    for (int y = 0; y < image.rows; ++y)
      for (int x = 0; x < width; ++x) image.at<cv::Vec3b>(y, x)[(x + y) % 3] = 200;  // brightest >= threshold
    const std::string what = "every pixel bright, width " + std::to_string(width);
    compareOnEveryTarget(extractor, image, core::PixelFormat::Bgr8, what);
    EXPECT_EQ(extractor.lastStats().bright_pixels, static_cast<std::size_t>(width) * image.rows) << what;
    compareOnEveryTarget(extractor, inFormat(image, core::PixelFormat::Rgba8), core::PixelFormat::Rgba8, what + " rgba");
  }
}

TEST(ExtractionSimd, LongRunsMatchTheScalarReference) {
  // The SIMD pass takes a run's sums from prefix sums modulo 2^32 and the bounds its first and
  // last columns give; runs whose bounds lie 2^32 or more apart (long, far from column 0) are
  // summed pixel by pixel. Both kinds side by side, in a row longer than 2^11 pixels.
  cv::Mat image(48, 3000, CV_8UC3, cv::Scalar::all(0));
  core::RigConfig rig = defaultRig();
  const double sx = static_cast<double>(image.cols) / rig.camera.width(),
               sy = static_cast<double>(image.rows) / rig.camera.height();
  for (core::ImageRegion& r : rig.view_regions)
    r = {r.x_min * sx, r.y_min * sy, r.x_max * sx, r.y_max * sy};  // the views' blobs count
  MarkerExtractor extractor(shippedColours(), rig, core::ExtractionParams{});
  cv::rectangle(image, cv::Rect(100, 3, 2890, 6), cv::Scalar(220, 60, 30), cv::FILLED);  // 2890 pixels a row
  cv::rectangle(image, cv::Rect(2600, 14, 390, 5), cv::Scalar(30, 60, 220), cv::FILLED);
  for (int x = 20; x < 2980; x += 45)  // short and middling runs, near column 0 and far from it
    cv::rectangle(image, cv::Rect(x, 24 + x % 7, 1 + x % 41, 3 + x % 5), cv::Scalar(40, 200, 90), cv::FILLED);
  cv::Mat shade(image.size(), CV_8UC3);
  cv::randu(shade, 0, 30);  // brightness varies along the runs: every pixel's weight counts
  image -= shade;           // saturating: the dark pixels stay black
  compareOnEveryTarget(extractor, image, core::PixelFormat::Bgr8, "long runs");
  EXPECT_GE(extractor.lastStats().components, 60u);  // compared above, with the blobs
  EXPECT_EQ(extractor.lastStats().outside_views, 0u);
  compareOnEveryTarget(extractor, inFormat(image, core::PixelFormat::Rgba8), core::PixelFormat::Rgba8, "long runs rgba");
}
