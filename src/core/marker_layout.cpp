#include "mirror_mocap/core/marker_layout.h"

#include <opencv2/core.hpp>

#include "mirror_mocap/core/yaml_check.h"

#include <cmath>
#include <set>
#include <sstream>
#include <stdexcept>

namespace mirror_mocap {
namespace core {

std::vector<int> MarkerLayout::headMarkerIndices() const {
  std::vector<int> out;
  for (size_t i = 0; i < markers.size(); ++i) {
    if (markers[i].head_marker) out.push_back(static_cast<int>(i));
  }
  return out;
}

int MarkerLayout::indexOf(std::uint32_t id) const {
  for (size_t i = 0; i < markers.size(); ++i) {
    if (markers[i].id == id) return static_cast<int>(i);
  }
  return -1;
}

void validateLayout(const MarkerLayout& layout, int max_colour_classes, bool require_head_markers,
                    const std::string& source) {
  std::set<std::uint32_t> ids;
  for (size_t i = 0; i < layout.markers.size(); ++i) {
    const MarkerSpec& m = layout.markers[i];
    const std::string where = "layout '" + source + "': marker " + std::to_string(i) + " (id " + std::to_string(m.id) + ")";
    if (!ids.insert(m.id).second) throw std::runtime_error(where + ": duplicate id");
    if (!m.neutral_position.allFinite()) throw std::runtime_error(where + ": position is not finite");
    // A face fits well inside this sphere about the head origin; a coordinate beyond it is a typo
    // or a value the parser made up, and would send the head-pose search far from any candidate.
    if (!(m.neutral_position.norm() <= kMaxLayoutRadius)) {
      std::ostringstream os;
      os.precision(17);
      os << where << " '" << m.name << "': position [" << m.neutral_position.x() << ", " << m.neutral_position.y()
         << ", " << m.neutral_position.z() << "] is " << m.neutral_position.norm()
         << " m from the head origin (at most " << kMaxLayoutRadius << " m)";
      throw std::runtime_error(os.str());
    }
    if (m.colour_class >= max_colour_classes) {
      throw std::runtime_error(where + ": colour class " + std::to_string(m.colour_class) + " >= " +
                               std::to_string(max_colour_classes));
    }
  }
  if (layout.markers.empty()) throw std::runtime_error("layout '" + source + "': no markers");
  if (require_head_markers && layout.headMarkerIndices().size() < 3) {
    throw std::runtime_error("layout '" + source + "': needs at least 3 head markers, has " +
                             std::to_string(layout.headMarkerIndices().size()));
  }
}

MarkerLayout loadLayout(const std::string& path, int max_colour_classes, bool require_head_markers) {
  cv::FileStorage fs;
  // Text OpenCV's parser would hang on is rejected before it is parsed.
  if (const std::string problem = yamlFileIndentationProblem(path); !problem.empty())
    throw std::runtime_error("layout '" + path + "': not valid YAML: " + problem);
  bool opened = false;
  try {
    opened = fs.open(path, cv::FileStorage::READ);
  } catch (const cv::Exception& e) {
    throw std::runtime_error("layout '" + path + "': not valid YAML (it must start with '%YAML 1.0'): " + e.what());
  } catch (const std::exception& e) {
    // OpenCV's parser rethrows what it hits on some malformed text (std::length_error).
    throw std::runtime_error("layout '" + path + "': not valid YAML: " + e.what());
  }
  if (!opened) throw std::runtime_error("layout '" + path + "': cannot be opened");
  // FileStorage::operator[] throws cv::Exception on a top level that is not a map.
  if (!fs.root().isMap()) throw std::runtime_error("layout '" + path + "': the top level is not a map of keys");
  MarkerLayout layout;
  if (!fs["frame_id"].empty()) {
    if (!fs["frame_id"].isString()) throw std::runtime_error("layout '" + path + "': 'frame_id' is not a string");
    layout.frame_id = static_cast<std::string>(fs["frame_id"]);
  }
  const cv::FileNode list = fs["markers"];
  if (list.empty() || !list.isSeq()) throw std::runtime_error("layout '" + path + "': 'markers' list missing");
  int i = 0;
  for (const cv::FileNode& n : list) {
    const std::string where = "layout '" + path + "': markers[" + std::to_string(i++) + "]";
    // FileNode::keys() throws cv::Exception on anything but a map.
    if (!n.isMap()) throw std::runtime_error(where + ": not a map of keys");
    for (const auto& key : n.keys()) {
      if (key != "id" && key != "name" && key != "colour" && key != "head" && key != "position") {
        throw std::runtime_error(where + ": unknown key '" + key + "'");
      }
    }
    if (!n["id"].isInt() || static_cast<int>(n["id"]) < 0) throw std::runtime_error(where + ": 'id' must be an integer >= 0");
    if (!n["colour"].isInt() || static_cast<int>(n["colour"]) < 0) {
      throw std::runtime_error(where + ": 'colour' must be an integer >= 0");
    }
    const cv::FileNode p = n["position"];
    if (!p.isSeq() || p.size() != 3) throw std::runtime_error(where + ": 'position' must be [x, y, z]");
    MarkerSpec m;
    m.id = static_cast<std::uint32_t>(static_cast<int>(n["id"]));
    m.colour_class = static_cast<std::uint8_t>(static_cast<int>(n["colour"]));
    m.head_marker = !n["head"].empty() && static_cast<int>(n["head"]) != 0;
    m.name = n["name"].empty() ? "m" + std::to_string(m.id) : static_cast<std::string>(n["name"]);
    m.neutral_position = {static_cast<double>(p[0]), static_cast<double>(p[1]), static_cast<double>(p[2])};
    layout.markers.push_back(m);
  }
  validateLayout(layout, max_colour_classes, require_head_markers, path);
  return layout;
}

void saveLayout(const MarkerLayout& layout, const std::string& path) {
  cv::FileStorage fs(path, cv::FileStorage::WRITE | cv::FileStorage::FORMAT_YAML);
  if (!fs.isOpened()) throw std::runtime_error("cannot write layout '" + path + "'");
  fs << "frame_id" << layout.frame_id;
  fs << "markers" << "[";
  for (const MarkerSpec& m : layout.markers) {
    fs << "{:" << "id" << static_cast<int>(m.id) << "name" << m.name << "colour" << static_cast<int>(m.colour_class)
       << "head" << (m.head_marker ? 1 : 0) << "position" << "[:" << m.neutral_position.x() << m.neutral_position.y()
       << m.neutral_position.z() << "]" << "}";
  }
  fs << "]";
}

}  // namespace core
}  // namespace mirror_mocap
