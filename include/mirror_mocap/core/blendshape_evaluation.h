// Fitted blendshape weights against known ones (the simulator's ICT face moved by known weights),
// shape by shape. Frames are paired by stamp, shapes by name (a shape absent from a series counts
// as weight 0 there).
//
// Groups: the overall figure is the RMS over the shapes that move marked skin. Reported apart:
// shapes that move no marked skin by nature (eye look, which turns the eyeball and barely moves
// the lids; tongue; pupils: names beginning eyeLook, tongue or pupil, either case) and shapes the
// layout's markers cannot see (BlendshapeSolver::unobservable(), fixed at 0 by the solver).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace mirror_mocap {
namespace core {

struct BlendshapeSample {
  double stamp = 0.0;           // seconds
  std::vector<double> weights;  // per name of its series
};

struct BlendshapeSeries {
  std::vector<std::string> names;
  std::vector<BlendshapeSample> samples;
};

enum class ShapeGroup { MarkedSkin, NoMarkedSkin, NotSeenByLayout };
const char* shapeGroupName(ShapeGroup group);  // "marked skin", "eye look / tongue / pupils", ...
// NoMarkedSkin for eye-look, tongue and pupil shapes, else MarkedSkin.
ShapeGroup shapeGroupOfName(const std::string& name);

struct ShapeError {
  std::string name;
  ShapeGroup group = ShapeGroup::MarkedSkin;
  double rms = 0.0;        // weight error over the paired frames
  double max = 0.0;        // largest |error|
  double truth_max = 0.0;  // largest true weight (0: the shape never moved)
};

struct BlendshapeReport {
  std::size_t paired_frames = 0;
  std::vector<ShapeError> shapes;  // in the order of `shapes` given to evaluateBlendshapes
  double marked_rms = 0.0;         // RMS over the marked-skin shapes' errors (all their samples)
  int marked_shapes = 0;
  double other_rms = 0.0;  // the same over the rest
  int other_shapes = 0;
};

// shapes: the names to report (e.g. the solver's); seen: per shape, whether the layout sees it
// (empty: all). Samples are paired when their stamps differ by at most stamp_tolerance seconds.
// Throws std::invalid_argument when sizes disagree or no frame pairs.
BlendshapeReport evaluateBlendshapes(const BlendshapeSeries& truth, const BlendshapeSeries& fitted,
                                     const std::vector<std::string>& shapes, const std::vector<bool>& seen = {},
                                     double stamp_tolerance = 1e-6);

// Table: one row per shape (name, RMS, max error, group), then the overall lines.
std::string blendshapeTable(const BlendshapeReport& report);

}  // namespace core
}  // namespace mirror_mocap
