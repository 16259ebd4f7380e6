// Fitted blendshape weights against known ones (core/blendshape_evaluation.h): pairing by stamp,
// shapes by name, the per-shape RMS and the groups reported apart.
#include <gtest/gtest.h>

#include <cmath>
#include <stdexcept>

#include "mirror_mocap/core/blendshape_evaluation.h"

using namespace mirror_mocap::core;

TEST(BlendshapeEvaluation, PerShapeRmsAndGroups) {
  EXPECT_EQ(shapeGroupOfName("eyeLookUp_L"), ShapeGroup::NoMarkedSkin);
  EXPECT_EQ(shapeGroupOfName("TongueOut"), ShapeGroup::NoMarkedSkin);
  EXPECT_EQ(shapeGroupOfName("pupilDilate_R"), ShapeGroup::NoMarkedSkin);
  EXPECT_EQ(shapeGroupOfName("jawOpen"), ShapeGroup::MarkedSkin);
  EXPECT_EQ(shapeGroupOfName("eyeBlink_L"), ShapeGroup::MarkedSkin);

  BlendshapeSeries truth, fitted;
  truth.names = {"jawOpen", "mouthSmile_L", "eyeLookUp_L", "cheekPuff_R"};
  fitted.names = {"mouthSmile_L", "jawOpen", "eyeLookUp_L"};  // another order; cheekPuff_R absent (0)
  for (int f = 0; f < 4; ++f) {
    truth.samples.push_back({0.1 * f, {0.5, 0.2, 0.4, 0.3}});
  }
  // Frames 0, 1, 3 fitted (frame 2 missing); an extra fitted frame without a truth is left out.
  fitted.samples.push_back({0.0, {0.2, 0.6, 0.0}});
  fitted.samples.push_back({0.1, {0.2, 0.4, 0.0}});
  fitted.samples.push_back({0.3, {0.2, 0.5, 0.0}});
  fitted.samples.push_back({0.35, {1.0, 1.0, 1.0}});
  const std::vector<std::string> shapes = {"jawOpen", "mouthSmile_L", "eyeLookUp_L", "cheekPuff_R"};
  const BlendshapeReport r = evaluateBlendshapes(truth, fitted, shapes, {true, true, true, false});
  EXPECT_EQ(r.paired_frames, 3u);
  ASSERT_EQ(r.shapes.size(), 4u);
  const double jaw = std::sqrt((0.01 + 0.01 + 0.0) / 3.0);
  EXPECT_NEAR(r.shapes[0].rms, jaw, 1e-12);
  EXPECT_NEAR(r.shapes[0].max, 0.1, 1e-12);
  EXPECT_NEAR(r.shapes[1].rms, 0.0, 1e-12);
  EXPECT_NEAR(r.shapes[2].rms, 0.4, 1e-12);
  EXPECT_NEAR(r.shapes[3].rms, 0.3, 1e-12);  // absent from the fit: 0 there
  EXPECT_EQ(r.shapes[2].group, ShapeGroup::NoMarkedSkin);
  EXPECT_EQ(r.shapes[3].group, ShapeGroup::NotSeenByLayout);
  EXPECT_EQ(r.marked_shapes, 2);
  EXPECT_EQ(r.other_shapes, 2);
  EXPECT_NEAR(r.marked_rms, std::sqrt((jaw * jaw + 0.0) / 2.0), 1e-12);
  EXPECT_NEAR(r.other_rms, std::sqrt((0.16 + 0.09) / 2.0), 1e-12);
  const std::string table = blendshapeTable(r);
  EXPECT_NE(table.find("cheekPuff_R"), std::string::npos);
  EXPECT_NE(table.find("over the 2 shapes that move marked skin"), std::string::npos) << table;

  // Nothing to pair, or flags that do not fit: errors.
  BlendshapeSeries later = fitted;
  for (auto& s : later.samples) s.stamp += 100.0;
  EXPECT_THROW(evaluateBlendshapes(truth, later, shapes), std::invalid_argument);
  EXPECT_THROW(evaluateBlendshapes(truth, fitted, shapes, {true}), std::invalid_argument);
  BlendshapeSeries ragged = fitted;
  ragged.samples[0].weights.pop_back();
  EXPECT_THROW(evaluateBlendshapes(truth, ragged, shapes), std::invalid_argument);
}
