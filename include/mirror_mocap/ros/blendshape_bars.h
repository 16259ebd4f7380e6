// rviz picture of blendshape weights: one horizontal bar per shape, its length the weight, with
// the shape's name beside it and a faint bar of full length behind it (weight 1), in a column
// beside the head. Everything is in the frame of the given header (the head frame, so that the
// column follows the head); sizes in metres.
//
// Namespaces: "blendshape_bars" (CUBE, id = shape index: scale.x = weight x full_length, centred on
// the bar's middle), "blendshape_bar_range" (CUBE, full length, translucent) and
// "blendshape_names" (TEXT_VIEW_FACING). Shapes the layout cannot see are drawn grey.
#pragma once

#include <std_msgs/Header.h>
#include <visualization_msgs/MarkerArray.h>

#include <Eigen/Core>

#include <string>
#include <vector>

namespace mirror_mocap {
namespace visualization {

struct BlendshapeBarLayout {
  // Left end of the first (top) bar: beside the subject's left cheek in the head frame
  // (sim/face_model.h: x the subject's left, y down, z away from the camera).
  Eigen::Vector3d origin = Eigen::Vector3d(0.15, -0.12, 0.0);
  double row_pitch = 0.0045;  // between bars, along +y
  double full_length = 0.06;  // a bar at weight 1, along +x
  double thickness = 0.0035;
  double text_height = 0.004;
  double name_gap = 0.003;  // between a name's right end and its bar
};

// weights and observable: per name (observable may be empty: all seen). Weights are clamped to
// 0..1 for drawing; a NaN weight draws no bar.
visualization_msgs::MarkerArray blendshapeBars(const std_msgs::Header& header, const std::vector<std::string>& names,
                                               const std::vector<float>& weights, const std::vector<bool>& observable,
                                               const BlendshapeBarLayout& layout = BlendshapeBarLayout());

}  // namespace visualization
}  // namespace mirror_mocap
