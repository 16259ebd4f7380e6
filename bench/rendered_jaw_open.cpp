// jawOpen on the physically rendered clip (../shared/data/rendered/blender_jaw: the ICT head moved
// by the real recorded AnimFace jaw motion) against the jaw's true opening. The clip has no truth
// for the weights, so this reports and plots; it asserts nothing.
//
//   rendered_jaw_open OUT.png
//
// The frames go through core::Pipeline (as process and the nodelets run it) with the clip's rig,
// colours and layout (test/fixtures/blender_jaw), and every frame's markers through the
// BlendshapeSolver on the ICT face (as FaceAnimationNodelet and process --blendshapes do). The
// jaw's opening is from the truth: the distance of the chin's marker (the lowest facial marker
// within 1 cm of the face's middle) from the nasion head marker, minus that in the layout (the
// clip's first frame, which the solver takes as neutral). The plot shows it divided by the same
// opening of the ICT face's jawOpen at weight 1 (the solver's model of the layout), so that both
// curves read on the weight's scale. Prints Pearson's correlation of the two over the frames with
// a fit. Exit status 0, or 1 when the clip is absent or a step fails.
#include <Eigen/Core>
#include <opencv2/core.hpp>

#include <cmath>
#include <cstdio>
#include <exception>
#include <string>
#include <vector>

#include "../test/unit/rendered_truth.h"
#include "mirror_mocap/core/blendshape_solver.h"
#include "mirror_mocap/core/evaluation.h"
#include "mirror_mocap/core/pipeline.h"
#include "mirror_mocap/sim/ict_face.h"

using namespace mirror_mocap;
namespace rt = rendered_truth;

namespace {

double pearson(const std::vector<double>& a, const std::vector<double>& b) {
  const double n = static_cast<double>(a.size());
  double ma = 0.0, mb = 0.0;
  for (std::size_t k = 0; k < a.size(); ++k) {
    ma += a[k] / n;
    mb += b[k] / n;
  }
  double sab = 0.0, saa = 0.0, sbb = 0.0;
  for (std::size_t k = 0; k < a.size(); ++k) {
    sab += (a[k] - ma) * (b[k] - mb);
    saa += (a[k] - ma) * (a[k] - ma);
    sbb += (b[k] - mb) * (b[k] - mb);
  }
  return sab / std::sqrt(saa * sbb);
}

int run(const std::string& png) {
  if (!rt::clipPresent()) {
    std::fprintf(stderr, "rendered_jaw_open: %s\n", rt::kClipMissing);
    return 1;
  }
  core::PipelineConfig config;
  config.rig = core::loadRig(rt::fixtureDir() + "/rig.yaml");
  config.colours = core::loadColourClasses(rt::fixtureDir() + "/colours.yaml");
  config.layout = core::loadLayout(rt::fixtureDir() + "/layout.yaml", 4, true);
  const core::MarkerLayout& layout = config.layout;
  core::BlendshapeSolver solver(sim::loadIctFace(MIRROR_MOCAP_SOURCE_DIR "/data").basis(), layout);
  int jaw = -1;
  for (std::size_t k = 0; k < solver.names().size(); ++k)
    if (solver.names()[k] == "jawOpen") jaw = static_cast<int>(k);
  if (jaw < 0 || !solver.observable(jaw)) throw std::runtime_error("the layout does not see the ICT face's jawOpen");

  int nasion = -1, chin = -1;
  for (std::size_t i = 0; i < layout.markers.size(); ++i)
    if (layout.markers[i].name == "nasion") nasion = static_cast<int>(i);
  if (nasion < 0) throw std::runtime_error("the clip's layout has no nasion marker");
  const Eigen::Vector3d& top = layout.markers[nasion].neutral_position;
  for (std::size_t i = 0; i < layout.markers.size(); ++i) {
    const core::MarkerSpec& m = layout.markers[i];
    if (m.head_marker || std::abs(m.neutral_position.x() - top.x()) > 0.01) continue;
    if (chin < 0 || m.neutral_position.y() > layout.markers[chin].neutral_position.y()) chin = static_cast<int>(i);
  }
  if (chin < 0) throw std::runtime_error("no facial marker below the nasion");
  const double rest = (layout.markers[chin].neutral_position - top).norm();
  std::vector<double> full_jaw(solver.names().size(), 0.0);
  full_jaw[jaw] = 1.0;
  const double model_opening = (solver.predictMarkers(full_jaw)[chin] - top).norm() - rest;
  if (!(model_opening > 0.0)) throw std::runtime_error("the model's jawOpen does not open the chin marker's distance");

  const rt::Truth& truth = rt::truth();
  const std::vector<cv::Mat>& images = rt::frames();
  core::Pipeline pipeline(config);
  std::vector<double> t, weight, opening, paired_weight, paired_opening;
  double lo = 1e9, hi = -1e9;
  for (std::size_t k = 0; k < images.size() && k < truth.frames.size(); ++k) {
    const rt::TruthFrame& f = truth.frames[k];
    const std::vector<Eigen::Vector3d> head = f.markersInHeadFrame();
    // The truth's head frame is the neutral head's camera axes; the layout's is frame 0's: a
    // distance is the same in both.
    const double open = (head[chin] - head[nasion]).norm() - rest;
    lo = std::min(lo, open);
    hi = std::max(hi, open);
    const core::PipelineFrame& out = pipeline.process(images[k], core::PixelFormat::Bgr8, f.t, static_cast<std::uint32_t>(k));
    const core::BlendshapeFit& fit = solver.solve(out.markers);
    t.push_back(f.t);
    opening.push_back(open / model_opening);
    weight.push_back(fit.ok ? fit.weights[jaw] : std::nan(""));
    if (fit.ok) {
      paired_weight.push_back(fit.weights[jaw]);
      paired_opening.push_back(open);
    }
  }
  if (paired_weight.size() < 3) throw std::runtime_error("fewer than 3 frames with a fit");
  const double r = pearson(paired_weight, paired_opening);
  std::printf("rendered_jaw_open: %zu frames, %zu with a fit; chin marker %s, %.2f mm from the nasion in the layout\n", t.size(),
              paired_weight.size(), layout.markers[chin].name.c_str(), 1e3 * rest);
  std::printf("rendered_jaw_open: the jaw's opening (truth) %.2f .. %.2f mm; the ICT jawOpen at weight 1 opens it %.2f mm\n",
              1e3 * lo, 1e3 * hi, 1e3 * model_opening);
  std::printf("rendered_jaw_open: jawOpen against the jaw's opening: Pearson r = %.3f\n", r);
  char title[160];
  std::snprintf(title, sizeof(title), "Rendered clip (real AnimFace jaw motion): jawOpen and the jaw's opening, r = %.3f", r);
  core::evaluation::writeLineChart(
      png, title, "weight; opening / ICT jawOpen's at 1", t,
      {{"jawOpen (fitted)", {{200, 90, 20}}, weight}, {"jaw opening (truth)", {{20, 130, 240}}, opening}});
  std::printf("rendered_jaw_open: plot %s\n", png.c_str());
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: rendered_jaw_open OUT.png\n");
    return 2;
  }
  try {
    return run(argv[1]);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "rendered_jaw_open: %s\n", e.what());
    return 1;
  }
}
