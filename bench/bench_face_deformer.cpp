// Face deformer cost per frame: the ICT face's 9409 vertices driven by 300 markers (the paper's
// count), Euclidean and geodesic weights (the same product per frame once precomputed), and the
// set-up (registration + weights) per distance. Counters: vertices and centres.
#include <benchmark/benchmark.h>

#include <vector>

#include "mirror_mocap/core/face_deformer.h"
#include "mirror_mocap/sim/ict_face.h"
#include "mirror_mocap/sim/ict_markers.h"
#include "../test/unit/ict_face_fixture.h"

using namespace mirror_mocap;

namespace {

using test::ictFace;

const sim::IctMarkers& ictMarkers() { return test::ictMarkers<300, 1>(); }

core::FaceDeformerOptions optionsFor(int distance) {
  core::FaceDeformerOptions o;
  o.distance = distance == 0 ? core::RbfDistance::Euclidean : core::RbfDistance::Geodesic;
  return o;
}

void BM_FaceDeformerFrame(benchmark::State& state) {
  core::FaceDeformer d(ictFace().face.mesh.vertices, ictFace().face.mesh.triangles, ictMarkers().layout,
                       optionsFor(static_cast<int>(state.range(0))));
  std::vector<double> w(ictFace().expression_names.size(), 0.0);
  w[ictFace().expressionIndex("jawOpen")] = 0.6;
  w[ictFace().expressionIndex("mouthSmile_L")] = 0.8;
  const core::MarkerFrame frame = sim::ictMarkerFrame(ictFace(), ictMarkers(), w);
  core::MeshVertices displacements, vertices;
  for (auto _ : state) {
    d.centreDisplacements(frame, &displacements);
    d.deform(displacements, &vertices);
    benchmark::DoNotOptimize(vertices.data());
  }
  state.SetLabel(core::rbfDistanceName(optionsFor(static_cast<int>(state.range(0))).distance));
  state.counters["vertices"] = d.numVertices();
  state.counters["centres"] = d.numCentres();
}
BENCHMARK(BM_FaceDeformerFrame)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

void BM_FaceDeformerSetUp(benchmark::State& state) {
  for (auto _ : state) {
    core::FaceDeformer d(ictFace().face.mesh.vertices, ictFace().face.mesh.triangles, ictMarkers().layout,
                         optionsFor(static_cast<int>(state.range(0))));
    benchmark::DoNotOptimize(d.neutral().data());
  }
  state.SetLabel(core::rbfDistanceName(optionsFor(static_cast<int>(state.range(0))).distance));
}
BENCHMARK(BM_FaceDeformerSetUp)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond)->Iterations(1);

}  // namespace

BENCHMARK_MAIN();
