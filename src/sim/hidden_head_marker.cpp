#include "mirror_mocap/sim/hidden_head_marker.h"

#include <sstream>
#include <stdexcept>

namespace mirror_mocap {
namespace sim {

namespace {

std::uint32_t parseUnsigned(const std::string& text, const std::string& what, const std::string& spec) {
  std::size_t used = 0;
  unsigned long v = 0;
  try {
    if (text.empty() || text[0] == '-' || text[0] == '+') throw std::invalid_argument(text);
    v = std::stoul(text, &used, 10);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != text.size() || used == 0 || v > 0xFFFFFFFFul) {
    throw std::invalid_argument("hidden head marker '" + spec + "': " + what + " '" + text +
                                "' is not a whole number 0..4294967295");
  }
  return static_cast<std::uint32_t>(v);
}

}  // namespace

HiddenHeadMarker parseHiddenHeadMarker(const std::string& spec) {
  std::vector<std::string> parts;
  std::stringstream in(spec);
  for (std::string part; std::getline(in, part, ':');) parts.push_back(part);
  if (parts.size() != 4) {
    throw std::invalid_argument("hidden head marker '" + spec + "': expected ID:FROM:TO:VIEWS (e.g. 303:40:60:frontal)");
  }
  HiddenHeadMarker h;
  h.id = parseUnsigned(parts[0], "ID", spec);
  h.first_frame = parseUnsigned(parts[1], "FROM", spec);
  h.last_frame = parseUnsigned(parts[2], "TO", spec);
  if (h.last_frame < h.first_frame) {
    throw std::invalid_argument("hidden head marker '" + spec + "': TO (" + parts[2] + ") is before FROM (" + parts[1] + ")");
  }
  if (parts[3] != "none") {
    std::stringstream views(parts[3]);
    for (std::string v; std::getline(views, v, ',');) {
      if (v == "frontal") {
        h.views |= core::viewBit(core::View::Frontal);
      } else if (v == "left") {
        h.views |= core::viewBit(core::View::LeftMirror);
      } else if (v == "right") {
        h.views |= core::viewBit(core::View::RightMirror);
      } else {
        throw std::invalid_argument("hidden head marker '" + spec + "': view '" + v +
                                    "' is not frontal, left or right (VIEWS is a comma-separated list, or none)");
      }
    }
  }
  return h;
}

Eigen::Vector3d decoyPosition(const core::RigConfig& rig, const HiddenHeadMarker& hidden, const Eigen::Vector3d& head_marker) {
  // The camera the first visible view sees from: the real one, or a mirror's virtual camera
  // (the camera centre reflected in the mirror, behind it: the light goes along that line).
  Eigen::Vector3d camera = Eigen::Vector3d::Zero();
  for (int v = 0; v < core::kNumViews; ++v) {
    const core::View view = static_cast<core::View>(v);
    if (!(hidden.views & core::viewBit(view))) continue;
    if (view != core::View::Frontal) camera = rig.mirror(view).reflectPoint(Eigen::Vector3d::Zero());
    break;
  }
  return head_marker + hidden.decoy_offset * (camera - head_marker).normalized();
}

void applyHiddenHeadMarker(const HiddenHeadMarker& hidden, std::uint32_t frame, std::size_t head_index, std::size_t decoy_index,
                           std::vector<std::array<bool, core::kNumViews>>* visible) {
  const bool inside = frame >= hidden.first_frame && frame <= hidden.last_frame;
  for (int v = 0; v < core::kNumViews; ++v) {
    const bool keeps = (hidden.views & core::viewBit(static_cast<core::View>(v))) != 0;
    auto& head = (*visible)[head_index][static_cast<std::size_t>(v)];
    auto& decoy = (*visible)[decoy_index][static_cast<std::size_t>(v)];
    if (!inside) {
      decoy = false;
    } else {
      decoy = decoy && !keeps;
      head = head && keeps;
    }
  }
}

}  // namespace sim
}  // namespace mirror_mocap
