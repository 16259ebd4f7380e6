#include "mirror_mocap/core/marker_layout.h"

#include "mirror_mocap/core/yaml_io.h"

#include <algorithm>
#include <cmath>
#include <limits>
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

void validateLayout(const MarkerLayout& layout, int max_colour_classes, bool require_head_markers, const std::string& source) {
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
      os << where << " '" << m.name << "': position [" << m.neutral_position.x() << ", " << m.neutral_position.y() << ", "
         << m.neutral_position.z() << "] is " << m.neutral_position.norm() << " m from the head origin (at most "
         << kMaxLayoutRadius << " m)";
      throw std::runtime_error(os.str());
    }
    if (m.colour_class >= max_colour_classes) {
      throw std::runtime_error(where + ": colour class " + std::to_string(m.colour_class) +
                               " >= " + std::to_string(max_colour_classes));
    }
  }
  if (layout.markers.empty()) throw std::runtime_error("layout '" + source + "': no markers");
  if (require_head_markers && layout.headMarkerIndices().size() < 3) {
    throw std::runtime_error("layout '" + source + "': needs at least 3 head markers, has " +
                             std::to_string(layout.headMarkerIndices().size()));
  }
}

namespace {

// `head`: true or false, or 1 or 0 (what saveLayout writes, which every YAML reader reads alike).
bool headFlag(const YamlFileReader& r, const YAML::Node& node, const std::string& key) {
  const bool digits =
      node.IsScalar() && !node.Scalar().empty() && std::string("+-0123456789").find(node.Scalar()[0]) != std::string::npos;
  return digits ? r.integer(node, key, 0, 1) == 1 : r.boolean(node, key);
}

}  // namespace

MarkerLayout loadLayout(const std::string& path, int max_colour_classes, bool require_head_markers) {
  const YamlFileReader r("layout", path);
  const YAML::Node& root = r.root();
  r.onlyKeys(root, "", {"frame_id", "markers"});
  MarkerLayout layout;
  if (r.has(root, "frame_id")) layout.frame_id = r.string(root["frame_id"], "frame_id");
  if (!r.has(root, "markers") || !root["markers"].IsSequence()) r.fail(root["markers"], "markers", "list missing");
  const YAML::Node list = root["markers"];
  // Class numbers index the classes of the colours file (at most 254: 8 bits, 255 meaning "none",
  // colour_classes.h); a number past them is an error here, naming the key and the value, not a
  // class that wraps around.
  const std::int64_t max_class = std::min<std::int64_t>(253, std::max(max_colour_classes, 1) - 1);
  for (std::size_t i = 0; i < list.size(); ++i) {
    const std::string where = "markers[" + std::to_string(i) + "]";
    const YAML::Node n = list[i];
    if (!n.IsMap()) r.fail(n, where, "not a map of keys");
    for (const auto& kv : n) {
      const std::string& key = kv.first.Scalar();
      if (key != "id" && key != "name" && key != "colour" && key != "head" && key != "position")
        r.fail(kv.first, where, "unknown key '" + key + "'");
    }
    MarkerSpec m;
    m.id = static_cast<std::uint32_t>(r.integer(n["id"], where + ".id", 0, std::numeric_limits<std::uint32_t>::max()));
    const std::int64_t colour = r.integer(n["colour"], where + ".colour", 0, 253);
    if (colour > max_class) {
      r.fail(n["colour"], where + ".colour",
             "class " + std::to_string(colour) + " is not defined (the colour classes are 0.." + std::to_string(max_class) + ")");
    }
    m.colour_class = static_cast<std::uint8_t>(colour);
    m.head_marker = r.has(n, "head") && headFlag(r, n["head"], where + ".head");
    m.name = r.has(n, "name") ? r.string(n["name"], where + ".name") : "m" + std::to_string(m.id);
    m.neutral_position = r.vec3(n["position"], where + ".position");
    layout.markers.push_back(m);
  }
  validateLayout(layout, max_colour_classes, require_head_markers, path);
  return layout;
}

void saveLayout(const MarkerLayout& layout, const std::string& path) {
  YAML::Emitter out;
  out.SetIndent(2);
  out << YAML::BeginMap;
  out << YAML::Key << "frame_id" << YAML::Value;
  emitString(out, layout.frame_id);
  out << YAML::Key << "markers" << YAML::Value << YAML::BeginSeq;
  for (const MarkerSpec& m : layout.markers) {
    // One marker per line.
    out << YAML::Flow << YAML::BeginMap;
    out << YAML::Key << "id" << YAML::Value << m.id;
    out << YAML::Key << "name" << YAML::Value;
    emitString(out, m.name);
    out << YAML::Key << "colour" << YAML::Value << static_cast<int>(m.colour_class);
    out << YAML::Key << "head" << YAML::Value << (m.head_marker ? 1 : 0);
    out << YAML::Key << "position" << YAML::Value;
    emitDoubles(out, {m.neutral_position.x(), m.neutral_position.y(), m.neutral_position.z()});
    out << YAML::EndMap;
  }
  out << YAML::EndSeq;
  out << YAML::EndMap;
  writeYamlFile(out, path, "layout");
}

}  // namespace core
}  // namespace mirror_mocap
