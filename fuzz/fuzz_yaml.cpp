// libFuzzer target: random text as a rig, marker layout, colours file or the face model's landmark
// table (first byte chooses the reader). The readers take a path and parse with yaml-cpp (after
// rewriting OpenCV's YAML dialect), so the text goes to a temp file. Their documented rejection is
// std::runtime_error naming the file; any other exception, a crash, a hang or a sanitizer report is
// a finding.
#include <unistd.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <stdexcept>
#include <string>

#include "mirror_mocap/core/colour_classes.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/sim/face_model.h"

using namespace mirror_mocap::core;

namespace {

const std::string& tempPath() {
  static const std::string path = [] {
    const char* dir = std::getenv("TMPDIR");
    return std::string(dir ? dir : "/tmp") + "/mirror_mocap_fuzz_yaml_" + std::to_string(getpid()) + ".yaml";
  }();
  return path;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return -1;
  const int reader = data[0] % 4;
  {
    std::FILE* f = std::fopen(tempPath().c_str(), "wb");
    if (!f) std::abort();
    if (size > 1 && std::fwrite(data + 1, 1, size - 1, f) != size - 1) std::abort();
    std::fclose(f);
  }
  try {
    switch (reader) {
      case 0: {
        const RigConfig rig = loadRig(tempPath());
        // An accepted rig is usable: its camera gives a finite ray through the image centre.
        const Eigen::Vector3d ray = rig.camera.pixelToRay({rig.camera.width() / 2.0, rig.camera.height() / 2.0});
        if (!ray.allFinite()) __builtin_trap();
        break;
      }
      case 1: {
        const MarkerLayout layout = loadLayout(tempPath(), 4, data[size - 1] & 1);
        for (const MarkerSpec& m : layout.markers) {
          if (!m.neutral_position.allFinite() || m.colour_class >= 4) __builtin_trap();
        }
        break;
      }
      case 3: {
        const mirror_mocap::sim::LandmarkTable table = mirror_mocap::sim::loadLandmarkTable(tempPath());
        if (!(table.mesh_units_m > 0.0) || !table.head_centre.allFinite() || table.mesh_file.empty()) __builtin_trap();
        break;
      }
      default: {
        const auto classes = loadColourClasses(tempPath());
        const ColourLookup lookup(classes);  // an accepted file must make a lookup table
        (void)lookup.classify(200, 100, 50);
        break;
      }
    }
  } catch (const std::runtime_error&) {
  }
  return 0;
}
