// A head marker seen only in some views for a span of frames, with a decoy: a same-colour facial
// marker close to where the head marker shows in the other views. This is what happens when hair
// or an ear hides a head marker from a mirror: the marker, seen in one view only, has no 3D
// candidate, and a wrong candidate lies next to its prediction.
//
// The decoy sits decoy_offset from the head marker along the ray of the first view the head
// marker stays visible in (frontal, left, right; towards that view's camera), so that in that
// view it would cover the head marker, and it is seen in the views the head marker is hidden
// from, during the span only. Paired with the head marker's own blob or its own, it triangulates
// to a candidate decoy_offset from the true head marker.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <vector>

#include "mirror_mocap/core/rig.h"

namespace mirror_mocap {
namespace sim {

struct HiddenHeadMarker {
  std::uint32_t id = 0;           // layout id of the head marker
  std::uint32_t first_frame = 0;  // frames first_frame..last_frame (inclusive)
  std::uint32_t last_frame = 0;
  std::uint8_t views = 0;       // core::viewBit mask of the views it stays visible in
  double decoy_offset = 0.004;  // m: decoy to head marker
};

// Parses "ID:FROM:TO:VIEWS", VIEWS a comma-separated list of frontal, left, right (or "none").
// Throws std::invalid_argument naming the part that is wrong.
HiddenHeadMarker parseHiddenHeadMarker(const std::string& spec);

// The decoy's position (camera frame) for a head marker at `head_marker` (camera frame).
Eigen::Vector3d decoyPosition(const core::RigConfig& rig, const HiddenHeadMarker& hidden, const Eigen::Vector3d& head_marker);

// Applies the spans to one frame's visibility (indexed like the layout, views by core::View):
// the head marker at `head_index` keeps only its views, its decoy at `decoy_index` is seen in the
// others (where it is visible at all) inside the span and nowhere outside it.
void applyHiddenHeadMarker(const HiddenHeadMarker& hidden, std::uint32_t frame, std::size_t head_index, std::size_t decoy_index,
                           std::vector<std::array<bool, core::kNumViews>>* visible);

}  // namespace sim
}  // namespace mirror_mocap
