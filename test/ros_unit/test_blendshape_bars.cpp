// The rviz bars of blendshape weights (ros/blendshape_bars.h): one bar per shape scaled by its
// weight and clamped to 0..1, names beside them, unseen shapes grey, NaN weights not drawn.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <map>
#include <stdexcept>

#include "mirror_mocap/ros/blendshape_bars.h"

using mirror_mocap::visualization::BlendshapeBarLayout;
using mirror_mocap::visualization::blendshapeBars;

TEST(BlendshapeBars, OneBarPerShapeScaledByItsWeight) {
  std_msgs::Header header;
  header.frame_id = "head";
  header.stamp = ros::Time(3.5);
  const std::vector<std::string> names = {"jawOpen", "mouthSmile_L", "tongueOut", "browDown_R"};
  const std::vector<float> weights = {0.5f, 1.7f, std::numeric_limits<float>::quiet_NaN(), -0.2f};
  const std::vector<bool> observable = {true, true, false, true};
  BlendshapeBarLayout layout;
  const visualization_msgs::MarkerArray a = blendshapeBars(header, names, weights, observable, layout);
  std::map<std::string, std::vector<visualization_msgs::Marker>> by_ns;
  for (const auto& m : a.markers) {
    EXPECT_EQ(m.header.frame_id, "head");
    EXPECT_EQ(m.header.stamp, header.stamp);
    by_ns[m.ns].push_back(m);
  }
  ASSERT_EQ(by_ns["blendshape_bars"].size(), 4u);
  ASSERT_EQ(by_ns["blendshape_bar_range"].size(), 4u);
  ASSERT_EQ(by_ns["blendshape_names"].size(), 4u);
  const auto& bars = by_ns["blendshape_bars"];
  EXPECT_NEAR(bars[0].scale.x, 0.5 * layout.full_length, 1e-9);
  EXPECT_NEAR(bars[1].scale.x, layout.full_length, 1e-9);  // clamped to 1
  EXPECT_GT(bars[3].scale.x, 0.0);                         // clamped to 0, still a valid scale for rviz
  EXPECT_LT(bars[3].scale.x, 1e-3);
  EXPECT_EQ(bars[2].color.a, 0.0f);  // NaN: not drawn
  // Each bar starts at the origin's x, rows go down (+y) one pitch each.
  for (std::size_t k = 0; k < bars.size(); ++k) {
    EXPECT_EQ(bars[k].type, visualization_msgs::Marker::CUBE);
    EXPECT_NEAR(bars[k].pose.position.x - 0.5 * bars[k].scale.x, layout.origin.x(), 1e-12);
    EXPECT_NEAR(bars[k].pose.position.y, layout.origin.y() + layout.row_pitch * k, 1e-12);
    EXPECT_EQ(by_ns["blendshape_names"][k].text, names[k]);
    EXPECT_LT(by_ns["blendshape_names"][k].pose.position.x, layout.origin.x());  // the name left of its bar
  }
  // The unseen shape is grey.
  EXPECT_EQ(bars[2].color.r, bars[2].color.g);
  EXPECT_EQ(bars[2].color.g, bars[2].color.b);
  EXPECT_NE(bars[0].color.r, bars[0].color.b);

  EXPECT_THROW(blendshapeBars(header, names, {0.1f}, {}, layout), std::invalid_argument);
  EXPECT_NO_THROW(blendshapeBars(header, names, weights, {}, layout));
}
