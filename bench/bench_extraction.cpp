// Speed of marker extraction (core::MarkerExtractor) against two OpenCV pipelines in the same binary:
//   BM_OpenCvBaseline: what an OpenCV user would write for the same output: a bright mask from the
//     brightest channel, one cv::connectedComponentsWithStats, each component classified by the
//     normalised colour of its mean colour (summed over its bounding box), minimum area, view;
//   BM_OpenCvPerClass: brightness mask, per colour class cv::inRange on every pixel's normalised
//     colour (in float), a cv::connectedComponentsWithStats per class, minimum area and the same
//     merge of near components.
// BM_Ours runs the SIMD pixel pass (the machine's best instruction set), BM_OursScalar the scalar
// reference it is tested against (the same blobs, bit for bit).
// Frames: simulated 720x480 (the default rig) and 1920x1080 (the rig with K and view regions
// scaled) with 300 facial and 7 head markers seen in three views.
// Single thread. At the end, prints our speed-up over each baseline at each size.
#include <benchmark/benchmark.h>

#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdio>
#include <map>
#include <string>

#include "mirror_mocap/core/extraction.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/sim/simulator.h"
#include "bench_frames.h"

using namespace mirror_mocap;

namespace {

// Simulated frames (sim::Simulator: 300 facial + 7 head markers, talking with head motion,
// default noise) of the default rig, or of the rig scaled to another image size.
struct BenchFrame {
  core::RigConfig rig;
  std::vector<cv::Mat> bgr;  // a few frames of the clip, cycled through
};

BenchFrame makeFrame(int width, int height) {
  BenchFrame f;
  f.rig = bench::scaledRig(core::loadRig(MIRROR_MOCAP_SOURCE_DIR "/config/rig.yaml"), width, height);
  sim::SimOptions options;
  options.num_markers = 300;
  const sim::Simulator simulator(f.rig, options);
  for (std::uint32_t frame = 0; frame < 40; frame += 5) {
    f.bgr.emplace_back();
    simulator.render(simulator.truth(frame), f.bgr.back());
  }
  return f;
}

const BenchFrame& frame(int width, int height) {
  static std::map<int, BenchFrame> frames;
  auto it = frames.find(width);
  if (it == frames.end()) it = frames.emplace(width, makeFrame(width, height)).first;
  return it->second;
}

std::vector<core::ColourClass> classes() { return core::loadColourClasses(MIRROR_MOCAP_SOURCE_DIR "/config/colours.yaml"); }

// The OpenCV pipeline an OpenCV user would write for the same output. It does less than ours:
// touching markers are left unsplit (two touching markers of different colours are one component
// of a mixed colour, two of one colour one blob), centroids are not weighted by brightness, and no
// near components are merged (fragments, the fields of interlaced video).
class OpenCvBaseline {
 public:
  OpenCvBaseline(const std::vector<core::ColourClass>& classes, const core::RigConfig& rig, const core::ExtractionParams& p)
      : classes_(classes), rig_(rig), params_(p) {}

  void extract(const cv::Mat& bgr, core::BlobFrame& out) {
    cv::split(bgr, channels_);
    cv::max(channels_[0], channels_[1], bright_);
    cv::max(bright_, channels_[2], bright_);
    cv::compare(bright_, params_.brightness_threshold * 255.0 - 1e-6, bright_, cv::CMP_GE);
    const int n = cv::connectedComponentsWithStats(bright_, labels_, stats_, centroids_, 8, CV_32S);
    out.blobs.clear();
    for (int i = 1; i < n; ++i) {
      core::Blob b;
      b.area = static_cast<float>(stats_.at<int>(i, cv::CC_STAT_AREA));
      b.x = centroids_.at<double>(i, 0);
      b.y = centroids_.at<double>(i, 1);
      core::View v;
      if (b.area < params_.min_area || !rig_.viewOf(b.x, b.y, &v)) continue;
      // The component's colour sums over its bounding box (the stats give it).
      const int left = stats_.at<int>(i, cv::CC_STAT_LEFT), top = stats_.at<int>(i, cv::CC_STAT_TOP);
      double sum[3] = {0.0, 0.0, 0.0};  // r, g, b
      for (int y = top; y < top + stats_.at<int>(i, cv::CC_STAT_HEIGHT); ++y) {
        const int* label = labels_.ptr<int>(y);
        const cv::Vec3b* pixel = bgr.ptr<cv::Vec3b>(y);
        for (int x = left; x < left + stats_.at<int>(i, cv::CC_STAT_WIDTH); ++x) {
          if (label[x] != i) continue;
          sum[0] += pixel[x][2];
          sum[1] += pixel[x][1];
          sum[2] += pixel[x][0];
        }
      }
      b.colour_class = core::nearestColourClass(classes_, core::normalisedColour(sum[0], sum[1], sum[2]));
      b.view = v;
      out.blobs.push_back(b);
    }
  }

 private:
  std::vector<core::ColourClass> classes_;
  core::RigConfig rig_;
  core::ExtractionParams params_;
  std::vector<cv::Mat> channels_;
  cv::Mat bright_, labels_, stats_, centroids_;
};

// The OpenCV pipeline of the same stages as ours with library calls, a class at a time.
class OpenCvPerClass {
 public:
  OpenCvPerClass(const std::vector<core::ColourClass>& classes, const core::RigConfig& rig, const core::ExtractionParams& p)
      : rig_(rig), params_(p) {
    // Each class's box in normalised colour: its samples' bounds widened to a margin that keeps
    // boxes of different classes apart.
    for (const auto& c : classes) {
      cv::Scalar lo(1, 1, 1), hi(0, 0, 0);
      for (const auto& s : c.samples)
        for (int k = 0; k < 3; ++k) {
          lo[k] = std::min(lo[k], s[2 - k] - 0.08);  // BGR order
          hi[k] = std::max(hi[k], s[2 - k] + 0.08);
        }
      lo_.push_back(lo);
      hi_.push_back(hi);
    }
  }

  void extract(const cv::Mat& bgr, core::BlobFrame& out) {
    cv::split(bgr, channels_);
    cv::max(channels_[0], channels_[1], bright_);
    cv::max(bright_, channels_[2], bright_);
    cv::compare(bright_, params_.brightness_threshold * 255.0 - 1e-6, bright_, cv::CMP_GE);
    bgr.convertTo(float_, CV_32FC3);
    cv::multiply(float_, float_, squared_);
    cv::transform(squared_, norm_, cv::Matx13f(1, 1, 1));
    cv::sqrt(norm_, norm_);
    norm_ += 1e-6f;
    cv::Mat norm3;
    cv::merge(std::vector<cv::Mat>{norm_, norm_, norm_}, norm3);
    cv::divide(float_, norm3, normalised_);
    out.blobs.clear();
    for (size_t c = 0; c < lo_.size(); ++c) {
      cv::inRange(normalised_, lo_[c], hi_[c], mask_);
      cv::bitwise_and(mask_, bright_, mask_);
      const int n = cv::connectedComponentsWithStats(mask_, labels_, stats_, centroids_, 8, CV_32S);
      std::vector<core::Blob> found;
      for (int i = 1; i < n; ++i) {
        core::Blob b;
        b.x = centroids_.at<double>(i, 0);
        b.y = centroids_.at<double>(i, 1);
        b.area = static_cast<float>(stats_.at<int>(i, cv::CC_STAT_AREA));
        b.colour_class = static_cast<std::uint8_t>(c);
        found.push_back(b);
      }
      // Merge near components (area-weighted), then drop small ones and assign views.
      for (size_t i = 0; i < found.size(); ++i) {
        if (found[i].area <= 0) continue;
        for (size_t j = i + 1; j < found.size(); ++j) {
          if (found[j].area <= 0) continue;
          if (std::hypot(found[i].x - found[j].x, found[i].y - found[j].y) < params_.merge_distance) {
            const double a = found[i].area, b = found[j].area;
            found[i].x = (found[i].x * a + found[j].x * b) / (a + b);
            found[i].y = (found[i].y * a + found[j].y * b) / (a + b);
            found[i].area = static_cast<float>(a + b);
            found[j].area = 0;
          }
        }
      }
      for (auto& b : found) {
        core::View v;
        if (b.area >= params_.min_area && rig_.viewOf(b.x, b.y, &v)) {
          b.view = v;
          out.blobs.push_back(b);
        }
      }
    }
  }

 private:
  core::RigConfig rig_;
  core::ExtractionParams params_;
  std::vector<cv::Scalar> lo_, hi_;
  std::vector<cv::Mat> channels_;
  cv::Mat bright_, float_, squared_, norm_, normalised_, mask_, labels_, stats_, centroids_;
};

void runOurs(benchmark::State& state, core::MarkerExtractor::PixelPass pass) {
  const int width = static_cast<int>(state.range(0)), height = static_cast<int>(state.range(1));
  const BenchFrame& f = frame(width, height);
  core::MarkerExtractor ex(classes(), f.rig, bench::extractionParamsFor(width));
  ex.setPixelPass(pass);
  core::BlobFrame out;
  std::size_t i = 0;
  for (auto _ : state) {
    ex.extract(f.bgr[i++ % f.bgr.size()], core::PixelFormat::Bgr8, out);
    benchmark::DoNotOptimize(out.blobs.data());
  }
  state.counters["blobs"] = static_cast<double>(out.blobs.size());
  state.counters["bright_px"] = static_cast<double>(ex.lastStats().bright_pixels);
  state.counters["components"] = static_cast<double>(ex.lastStats().components);
  state.counters["merged"] = static_cast<double>(ex.lastStats().merged);
}

void BM_Ours(benchmark::State& state) {
  runOurs(state, core::MarkerExtractor::PixelPass::Simd);
  state.SetLabel(core::MarkerExtractor::pixelPassTarget());
}
void BM_OursScalar(benchmark::State& state) { runOurs(state, core::MarkerExtractor::PixelPass::Scalar); }

template <class Pipeline>
void runOpenCv(benchmark::State& state) {
  const int width = static_cast<int>(state.range(0)), height = static_cast<int>(state.range(1));
  const BenchFrame& f = frame(width, height);
  Pipeline pipeline(classes(), f.rig, bench::extractionParamsFor(width));
  core::BlobFrame out;
  std::size_t i = 0;
  for (auto _ : state) {
    pipeline.extract(f.bgr[i++ % f.bgr.size()], out);
    benchmark::DoNotOptimize(out.blobs.data());
  }
  state.counters["blobs"] = static_cast<double>(out.blobs.size());
}
void BM_OpenCvBaseline(benchmark::State& state) { runOpenCv<OpenCvBaseline>(state); }
void BM_OpenCvPerClass(benchmark::State& state) { runOpenCv<OpenCvPerClass>(state); }

BENCHMARK(BM_Ours)->Args({720, 480})->Args({1920, 1080})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_OursScalar)->Args({720, 480})->Args({1920, 1080})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_OpenCvBaseline)->Args({720, 480})->Args({1920, 1080})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_OpenCvPerClass)->Args({720, 480})->Args({1920, 1080})->Unit(benchmark::kMillisecond);

// Console output plus a closing summary: per frame size, our CPU time, the scalar reference's, each
// OpenCV pipeline's and our speed-up over them (CPU time: the machine may be shared; the median of
// the repetitions when there are several).
class SummaryReporter : public benchmark::ConsoleReporter {
 public:
  void ReportRuns(const std::vector<Run>& runs) override {
    for (const auto& run : runs) {
      if (run.error_occurred) continue;
      auto& t = times_[run.run_name.args][run.run_name.function_name];
      if (run.run_type == Run::RT_Aggregate && run.aggregate_name == "median") {
        t = {run.GetAdjustedCPUTime(), true};
      } else if (run.run_type == Run::RT_Iteration && !t.median) {
        t = {run.GetAdjustedCPUTime(), false};
      }
    }
    ConsoleReporter::ReportRuns(runs);
  }
  void Finalize() override {
    ConsoleReporter::Finalize();
    for (const auto& [size, t] : times_) {
      if (!t.count("BM_Ours")) continue;
      const double ours = t.at("BM_Ours").ms;
      std::printf("frame %-10s ours %.4f ms (%s)", size.c_str(), ours, core::MarkerExtractor::pixelPassTarget());
      const char* others[][2] = {{"BM_OursScalar", "scalar reference"},
                                 {"BM_OpenCvBaseline", "OpenCV baseline"},
                                 {"BM_OpenCvPerClass", "OpenCV per class"}};
      for (const auto& [name, what] : others) {
        if (t.count(name)) std::printf(", %s %.4f ms (%.2fx)", what, t.at(name).ms, t.at(name).ms / ours);
      }
      std::printf("\n");
    }
  }

 private:
  struct Time {
    double ms = 0.0;
    bool median = false;
  };
  std::map<std::string, std::map<std::string, Time>> times_;
};

}  // namespace

int main(int argc, char** argv) {
  cv::setNumThreads(1);  // single thread, for the baseline too
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  SummaryReporter reporter;
  benchmark::RunSpecifiedBenchmarks(&reporter);
  benchmark::Shutdown();
  return 0;
}
