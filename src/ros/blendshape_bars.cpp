#include "mirror_mocap/ros/blendshape_bars.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace mirror_mocap {
namespace visualization {

namespace {

// rviz refuses a zero scale; an empty bar is drawn this thin.
constexpr double kThinnest = 1e-4;

visualization_msgs::Marker cube(const std_msgs::Header& header, const char* ns, int id) {
  visualization_msgs::Marker m;
  m.header = header;
  m.ns = ns;
  m.id = id;
  m.type = visualization_msgs::Marker::CUBE;
  m.action = visualization_msgs::Marker::ADD;
  m.pose.orientation.w = 1.0;
  return m;
}

}  // namespace

visualization_msgs::MarkerArray blendshapeBars(const std_msgs::Header& header, const std::vector<std::string>& names,
                                               const std::vector<float>& weights, const std::vector<bool>& observable,
                                               const BlendshapeBarLayout& layout) {
  if (weights.size() != names.size() || (!observable.empty() && observable.size() != names.size())) {
    throw std::invalid_argument("blendshapeBars: one weight (and observable flag) per name needed");
  }
  visualization_msgs::MarkerArray out;
  out.markers.reserve(3 * names.size());
  for (std::size_t k = 0; k < names.size(); ++k) {
    const int id = static_cast<int>(k);
    const bool seen = observable.empty() || observable[k];
    const double y = layout.origin.y() + layout.row_pitch * static_cast<double>(k);
    const float w = weights[k];
    const double length = std::isfinite(w) ? std::clamp(static_cast<double>(w), 0.0, 1.0) * layout.full_length : 0.0;

    visualization_msgs::Marker bar = cube(header, "blendshape_bars", id);
    bar.scale.x = std::max(length, kThinnest);
    bar.scale.y = layout.thickness;
    bar.scale.z = layout.thickness;
    bar.pose.position.x = layout.origin.x() + 0.5 * bar.scale.x;
    bar.pose.position.y = y;
    bar.pose.position.z = layout.origin.z();
    // Blue at rest to orange at full weight; grey for shapes the layout cannot see.
    const double t = length / layout.full_length;
    bar.color.r = seen ? static_cast<float>(0.15 + 0.85 * t) : 0.5f;
    bar.color.g = seen ? static_cast<float>(0.45 + 0.15 * t) : 0.5f;
    bar.color.b = seen ? static_cast<float>(0.9 - 0.8 * t) : 0.5f;
    bar.color.a = std::isfinite(w) ? 1.0f : 0.0f;
    out.markers.push_back(bar);

    visualization_msgs::Marker range = cube(header, "blendshape_bar_range", id);
    range.scale.x = layout.full_length;
    range.scale.y = layout.thickness;
    range.scale.z = 0.5 * layout.thickness;
    range.pose.position.x = layout.origin.x() + 0.5 * layout.full_length;
    range.pose.position.y = y;
    range.pose.position.z = layout.origin.z() + 0.5 * layout.thickness;  // behind the bar, seen from the camera
    range.color.r = range.color.g = range.color.b = 0.6f;
    range.color.a = 0.25f;
    out.markers.push_back(range);

    visualization_msgs::Marker name;
    name.header = header;
    name.ns = "blendshape_names";
    name.id = id;
    name.type = visualization_msgs::Marker::TEXT_VIEW_FACING;
    name.action = visualization_msgs::Marker::ADD;
    name.pose.orientation.w = 1.0;
    name.text = names[k];
    name.scale.z = layout.text_height;
    // rviz centres a text on its position: half its width (about 0.55 of the height a letter)
    // to the left of the gap before the bar.
    name.pose.position.x = layout.origin.x() - layout.name_gap - 0.5 * 0.55 * layout.text_height * names[k].size();
    name.pose.position.y = y;
    name.pose.position.z = layout.origin.z();
    name.color.r = name.color.g = name.color.b = seen ? 0.9f : 0.55f;
    name.color.a = 1.0f;
    out.markers.push_back(name);
  }
  return out;
}

}  // namespace visualization
}  // namespace mirror_mocap
