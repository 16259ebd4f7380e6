#include "mirror_mocap/core/blendshape_evaluation.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <stdexcept>

namespace mirror_mocap {
namespace core {

const char* shapeGroupName(ShapeGroup group) {
  switch (group) {
    case ShapeGroup::MarkedSkin: return "marked skin";
    case ShapeGroup::NoMarkedSkin: return "eye look / tongue / pupils (no marked skin)";
    case ShapeGroup::NotSeenByLayout: return "not seen by the layout";
  }
  return "?";
}

ShapeGroup shapeGroupOfName(const std::string& name) {
  std::string lower = name;
  for (char& c : lower) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  for (const char* prefix : {"eyelook", "tongue", "pupil"}) {
    if (lower.rfind(prefix, 0) == 0) return ShapeGroup::NoMarkedSkin;
  }
  return ShapeGroup::MarkedSkin;
}

namespace {

std::vector<int> columns(const BlendshapeSeries& s, const std::vector<std::string>& shapes, const char* what) {
  for (const BlendshapeSample& x : s.samples) {
    if (x.weights.size() != s.names.size()) {
      throw std::invalid_argument(std::string("evaluateBlendshapes: a sample of the ") + what + " has " +
                                  std::to_string(x.weights.size()) + " weights for " + std::to_string(s.names.size()) + " names");
    }
  }
  std::vector<int> out;
  for (const std::string& n : shapes) {
    const auto it = std::find(s.names.begin(), s.names.end(), n);
    out.push_back(it == s.names.end() ? -1 : static_cast<int>(it - s.names.begin()));
  }
  return out;
}

}  // namespace

BlendshapeReport evaluateBlendshapes(const BlendshapeSeries& truth, const BlendshapeSeries& fitted,
                                     const std::vector<std::string>& shapes, const std::vector<bool>& seen,
                                     double stamp_tolerance) {
  if (!seen.empty() && seen.size() != shapes.size()) {
    throw std::invalid_argument("evaluateBlendshapes: one 'seen' flag per shape needed");
  }
  const std::vector<int> in_truth = columns(truth, shapes, "truth"), in_fit = columns(fitted, shapes, "fit");
  std::vector<const BlendshapeSample*> by_time;
  for (const BlendshapeSample& s : truth.samples) by_time.push_back(&s);
  std::sort(by_time.begin(), by_time.end(), [](const auto* a, const auto* b) { return a->stamp < b->stamp; });
  const std::size_t K = shapes.size();
  std::vector<double> sum2(K, 0.0), worst(K, 0.0), truth_max(K, 0.0);
  BlendshapeReport report;
  for (const BlendshapeSample& f : fitted.samples) {
    const auto it = std::lower_bound(by_time.begin(), by_time.end(), f.stamp - stamp_tolerance,
                                     [](const BlendshapeSample* a, double t) { return a->stamp < t; });
    if (it == by_time.end() || (*it)->stamp > f.stamp + stamp_tolerance) continue;
    const BlendshapeSample& t = **it;
    ++report.paired_frames;
    for (std::size_t k = 0; k < K; ++k) {
      const double a = in_truth[k] >= 0 ? t.weights[in_truth[k]] : 0.0;
      const double b = in_fit[k] >= 0 ? f.weights[in_fit[k]] : 0.0;
      sum2[k] += (a - b) * (a - b);
      worst[k] = std::max(worst[k], std::abs(a - b));
      truth_max[k] = std::max(truth_max[k], a);
    }
  }
  if (report.paired_frames == 0) {
    throw std::invalid_argument("evaluateBlendshapes: no fitted frame has a true frame at its stamp");
  }
  const double n = static_cast<double>(report.paired_frames);
  double marked2 = 0.0, other2 = 0.0;
  for (std::size_t k = 0; k < K; ++k) {
    ShapeError e;
    e.name = shapes[k];
    e.group = !seen.empty() && !seen[k] ? ShapeGroup::NotSeenByLayout : shapeGroupOfName(shapes[k]);
    e.rms = std::sqrt(sum2[k] / n);
    e.max = worst[k];
    e.truth_max = truth_max[k];
    if (e.group == ShapeGroup::MarkedSkin) {
      marked2 += sum2[k] / n;
      ++report.marked_shapes;
    } else {
      other2 += sum2[k] / n;
      ++report.other_shapes;
    }
    report.shapes.push_back(e);
  }
  report.marked_rms = report.marked_shapes ? std::sqrt(marked2 / report.marked_shapes) : 0.0;
  report.other_rms = report.other_shapes ? std::sqrt(other2 / report.other_shapes) : 0.0;
  return report;
}

std::string blendshapeTable(const BlendshapeReport& r) {
  std::ostringstream o;
  char line[256];
  o << "blendshape weights: " << r.paired_frames << " frames, " << r.shapes.size() << " shapes\n";
  std::snprintf(line, sizeof(line), "  %-18s %8s %8s %9s  %s\n", "shape", "RMS", "max", "true max", "group");
  o << line;
  for (const ShapeError& e : r.shapes) {
    std::snprintf(line, sizeof(line), "  %-18s %8.4f %8.4f %9.3f  %s\n", e.name.c_str(), e.rms, e.max, e.truth_max,
                  shapeGroupName(e.group));
    o << line;
  }
  std::snprintf(line, sizeof(line), "  weight RMS %.4f over the %d shapes that move marked skin; %.4f over the other %d\n",
                r.marked_rms, r.marked_shapes, r.other_rms, r.other_shapes);
  o << line;
  return o.str();
}

}  // namespace core
}  // namespace mirror_mocap
