// The animated face as a visualization_msgs/Marker TRIANGLE_LIST: three points a triangle, in the
// mesh's frame (the head frame), each corner coloured by its displacement from the rest mesh:
// grey-blue at rest through yellow to red at `full_scale` metres and beyond.
#pragma once

#include <visualization_msgs/Marker.h>

#include <array>
#include <vector>

#include "mirror_mocap/core/face_deformer.h"

namespace mirror_mocap {
namespace conversions {

// Fills `marker`'s geometry (points, colours, type, pose, scale); header, ns and id are the caller's.
// Reuses the marker's storage from frame to frame.
void toFaceMeshMarker(const core::MeshVertices& vertices, const core::MeshVertices& rest,
                      const std::vector<std::array<int, 3>>& triangles, double full_scale, visualization_msgs::Marker& marker);

}  // namespace conversions
}  // namespace mirror_mocap
