#include "mirror_mocap/ros/face_mesh_marker.h"

#include <algorithm>

namespace mirror_mocap {
namespace conversions {

void toFaceMeshMarker(const core::MeshVertices& vertices, const core::MeshVertices& rest,
                      const std::vector<std::array<int, 3>>& triangles, double full_scale, visualization_msgs::Marker& marker) {
  marker.type = visualization_msgs::Marker::TRIANGLE_LIST;
  marker.action = visualization_msgs::Marker::ADD;
  marker.pose.orientation.w = 1.0;
  marker.scale.x = marker.scale.y = marker.scale.z = 1.0;
  marker.color.r = marker.color.g = marker.color.b = marker.color.a = 1.0;
  marker.points.resize(3 * triangles.size());
  marker.colors.resize(3 * triangles.size());
  const float inv = full_scale > 0.0 ? static_cast<float>(1.0 / full_scale) : 0.0f;
  std::size_t k = 0;
  for (const auto& tri : triangles) {
    for (int v : tri) {
      geometry_msgs::Point& p = marker.points[k];
      p.x = vertices(v, 0);
      p.y = vertices(v, 1);
      p.z = vertices(v, 2);
      // 0 -> (0.6, 0.7, 0.8), 0.5 -> yellow, 1 -> red.
      const float s = std::min(1.0f, (vertices.row(v) - rest.row(v)).norm() * inv);
      std_msgs::ColorRGBA& c = marker.colors[k];
      if (s < 0.5f) {
        const float t = 2.0f * s;
        c.r = 0.6f + 0.4f * t;
        c.g = 0.7f + 0.2f * t;
        c.b = 0.8f * (1.0f - t);
      } else {
        const float t = 2.0f * s - 1.0f;
        c.r = 1.0f;
        c.g = 0.9f * (1.0f - t);
        c.b = 0.0f;
      }
      c.a = 1.0f;
      ++k;
    }
  }
}

}  // namespace conversions
}  // namespace mirror_mocap
