// The marker layout: every marker's id, name, colour class, neutral position in the head frame and
// whether it is a rigid head marker. Written by the simulator and by automatic initialisation, read
// by head-pose estimation and tracking.
//
// File format (YAML, metres, head frame = camera axes at the neutral pose, origin at the head centre):
//   frame_id: head
//   markers:
//     - {id: 0, name: m000, colour: 2, head: 0, position: [0.012, -0.034, -0.081]}
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

namespace mirror_mocap {
namespace core {

struct MarkerSpec {
  std::uint32_t id = 0;
  std::string name;
  std::uint8_t colour_class = 0;
  bool head_marker = false;
  Eigen::Vector3d neutral_position = Eigen::Vector3d::Zero();  // head frame, metres
};

struct MarkerLayout {
  std::string frame_id = "head";
  std::vector<MarkerSpec> markers;

  std::vector<int> headMarkerIndices() const;
  // Index of the marker with this id, or -1.
  int indexOf(std::uint32_t id) const;
};

// Throws std::runtime_error naming the file and the offending entry: duplicate ids, non-finite
// positions, colour classes >= max_colour_classes, or no head markers when require_head_markers.
// The default bound is the classifier's (254 classes, colour_classes.h).
MarkerLayout loadLayout(const std::string& path, int max_colour_classes = 254, bool require_head_markers = false);
void saveLayout(const MarkerLayout& layout, const std::string& path);
// Markers lie within this distance of the head origin (metres).
constexpr double kMaxLayoutRadius = 1.0;
// Throws std::runtime_error describing the first inconsistency (used by loadLayout): those above
// and positions farther than kMaxLayoutRadius from the head origin (naming the marker, the key
// 'position' and the value).
void validateLayout(const MarkerLayout& layout, int max_colour_classes, bool require_head_markers, const std::string& source);

}  // namespace core
}  // namespace mirror_mocap
