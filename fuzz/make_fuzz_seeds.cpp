// Writes the seed inputs that come from the simulator into the corpus folders given:
//   make_fuzz_seeds EXTRACTION_DIR C3D_DIR YAML_DIR
// extraction: a rendered frame's left mirror, frontal and right mirror views side by side (crops
// around the visible markers, in the thirds fuzz_extraction uses as views), in each pixel format;
// c3d: a short clip of simulated markers; yaml: the simulator's marker layout (reader byte 1).
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "fuzz_common.h"
#include "mirror_mocap/core/c3d.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/sim/sim_data.h"
#include "mirror_mocap/sim/simulator.h"

using namespace mirror_mocap;

namespace {

void writeFile(const std::string& path, const std::vector<std::uint8_t>& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  if (!out) throw std::runtime_error("cannot write " + path);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: make_fuzz_seeds EXTRACTION_DIR C3D_DIR YAML_DIR\n");
    return 2;
  }
  const std::string extraction_dir = argv[1], c3d_dir = argv[2], yaml_dir = argv[3];
  const core::RigConfig rig = core::loadRig(MIRROR_MOCAP_SOURCE_DIR "/config/rig.yaml");
  // The simulator is linked in statically here: no share folder beside a shared library to find.
  sim::setDataDirectory(MIRROR_MOCAP_SOURCE_DIR "/data");

  {
    sim::SimOptions options;
    options.num_markers = 300;
    const sim::Simulator simulator(rig, options);
    const sim::FrameTruth truth = simulator.truth(10);
    cv::Mat bgr;
    simulator.render(truth, bgr);
    // One crop per view, centred on the mean pixel of its visible markers.
    constexpr int kCrop = 96;
    cv::Mat mosaic(kCrop, 3 * kCrop, CV_8UC3, cv::Scalar::all(0));
    const core::View order[] = {core::View::LeftMirror, core::View::Frontal, core::View::RightMirror};
    for (int k = 0; k < 3; ++k) {
      const int v = static_cast<int>(order[k]);
      Eigen::Vector2d sum = Eigen::Vector2d::Zero();
      int n = 0;
      for (std::size_t i = 0; i < truth.positions.size(); ++i) {
        if (truth.visible[i][v]) {
          sum += truth.pixels[i][v];
          ++n;
        }
      }
      if (n == 0) continue;
      const Eigen::Vector2d c = sum / n;
      const int x0 = std::clamp(static_cast<int>(c.x()) - kCrop / 2, 0, bgr.cols - kCrop);
      const int y0 = std::clamp(static_cast<int>(c.y()) - kCrop / 2, 0, bgr.rows - kCrop);
      bgr(cv::Rect(x0, y0, kCrop, kCrop)).copyTo(mosaic(cv::Rect(k * kCrop, 0, kCrop, kCrop)));
    }
    const int codes[] = {-1, cv::COLOR_BGR2RGB, cv::COLOR_BGR2BGRA, cv::COLOR_BGR2RGBA};
    for (int format = 0; format < 4; ++format) {
      cv::Mat image;
      if (codes[format] < 0)
        image = mosaic.clone();
      else
        cv::cvtColor(mosaic, image, codes[format]);
      fuzz::ExtractionInputHeader h{};
      h.format = static_cast<std::uint8_t>(format);
      h.width_minus_1 = static_cast<std::uint8_t>((image.cols - 1) % 256);
      h.wide = static_cast<std::uint8_t>((image.cols - 1) / 256);
      h.height_minus_1 = static_cast<std::uint8_t>(image.rows - 1);
      h.row_padding = static_cast<std::uint8_t>(format * 3);
      h.threshold = 63;       // 0.25, the default
      h.min_area = 3;         // 4
      h.merge_distance = 64;  // 4 px
      std::vector<std::uint8_t> bytes(sizeof h);
      std::memcpy(bytes.data(), &h, sizeof h);
      for (int y = 0; y < image.rows; ++y) {
        const std::uint8_t* row = image.ptr<std::uint8_t>(y);
        bytes.insert(bytes.end(), row, row + image.cols * image.channels());
        bytes.insert(bytes.end(), h.row_padding % 16, 0);
      }
      writeFile(extraction_dir + "/sim_frame_format" + std::to_string(format), bytes);
    }
  }

  {
    sim::SimOptions options;
    options.num_markers = 50;
    const sim::Simulator simulator(rig, options);
    std::vector<core::MarkerFrame> frames;
    for (std::uint32_t f = 0; f < 4; ++f) frames.push_back(simulator.truthMarkers(simulator.truth(f)));
    frames[2].markers[3].status = core::MarkerStatus::Estimated;
    frames[3].markers[5].status = core::MarkerStatus::Lost;
    writeFile(c3d_dir + "/sim_markers.c3d", core::c3d::writeToBuffer(core::c3d::fromMarkerFrames(frames)));

    const std::string layout_path = yaml_dir + "/layout.tmp.yaml";
    core::saveLayout(simulator.layout(), layout_path);
    std::ifstream in(layout_path, std::ios::binary);
    std::vector<std::uint8_t> bytes{1};  // fuzz_yaml's reader byte: the layout reader
    bytes.insert(bytes.end(), std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
    writeFile(yaml_dir + "/sim_layout", bytes);
    std::remove(layout_path.c_str());
  }
  return 0;
}
