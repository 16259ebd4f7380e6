// evaluate_face_mesh: the face mesh the markers drive (core/face_deformer.h) and its retargeting
// (core/face_retarget.h) against the ICT face's truth, their cost per frame, and the glTF writer.
//
//   rosrun mirror_mocap evaluate_face_mesh [--markers 300] [--frames 200] [--seed 1]
//
// A program of its own: the truth is the simulator's dense ICT mesh moved by known weights, not a
// clip's markers, so it needs no bag.
#include <sys/stat.h>

#include <algorithm>
#include <ctime>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <random>
#include <string>
#include <vector>

#include "mirror_mocap/core/face_deformer.h"
#include "mirror_mocap/core/face_retarget.h"
#include "mirror_mocap/core/gltf_export.h"
#include "mirror_mocap/ros/face_mesh_marker.h"
#include "mirror_mocap/sim/ict_face.h"
#include "mirror_mocap/sim/ict_markers.h"
#include "command_line.h"

using namespace mirror_mocap;
namespace po = boost::program_options;

namespace {

const char* kHead = R"(usage: evaluate_face_mesh [options]

Places MARKERS markers on the ICT face (data/ict_face, the simulator's placement), moves the face
by FRAMES sets of known ARKit weights (1 to 4 random shapes at 0.2..1 each) and compares:
  - the ICT neutral driven through the face deformer by the markers' displacements with the true
    dense mesh, over the skin between the markers (skin vertices no farther from a marker than the
    markers' median spacing): RMS, 99th percentile and largest distance, for both RBF distances;
  - the motion retargeted onto another ICT identity (random identity weights, the 68 landmarks as
    correspondences) with that identity moved by the same weights;
  - the CPU time per frame of the deformer and of the face animation nodelet's face mesh (deformation
    and its visualization_msgs/Marker), and the glTF writer's time and file size for a 900-frame
    clip (the compact RBF morph set and the ICT face's 53 ARKit shapes).
)";

const char* kTail = "exit codes: 0 success, 1 runtime failure, 2 bad options, 3 above --max-rms or --max-retarget-rms.\n";

// CPU seconds of this process (a loaded machine's waits are not the program's cost).
double cpuNow() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}
double seconds(double since) { return cpuNow() - since; }

std::vector<std::vector<double>> randomWeightSets(int shapes, int count, std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> pick(0, shapes - 1), active(1, 4);
  std::uniform_real_distribution<double> value(0.2, 1.0);
  std::vector<std::vector<double>> out;
  for (int f = 0; f < count; ++f) {
    std::vector<double> w(shapes, 0.0);
    for (int a = active(rng); a > 0; --a) w[pick(rng)] = value(rng);
    out.push_back(w);
  }
  return out;
}

long fileSize(const std::string& path) {
  struct stat st {};
  return ::stat(path.c_str(), &st) == 0 ? static_cast<long>(st.st_size) : -1;
}

}  // namespace

int main(int argc, char** argv) {
  int num_markers = 300, num_frames = 200, seed = 1, identity_seed = 7;
  double max_rms = -1.0, max_retarget_rms = -1.0;
  std::string out_dir = "/tmp";
  try {
    po::options_description options = tools::optionGroup("options");
    options.add_options()("markers", tools::atLeast(&num_markers, 20)->default_value(num_markers)->value_name("N"),
                          "facial markers")("frames", tools::atLeast(&num_frames, 1)->default_value(num_frames)->value_name("N"),
                                            "weight sets compared")(
        "seed", po::value(&seed)->default_value(seed)->value_name("S"), "seed of the placement and the weights")(
        "identity-seed", po::value(&identity_seed)->default_value(identity_seed)->value_name("S"),
        "seed of the retargeting target's identity weights")(
        "tmp", po::value(&out_dir)->default_value(out_dir)->value_name("DIR"), "folder for the timed glTF files (removed)")(
        "max-rms", tools::atLeast(&max_rms, 0.0)->value_name("M"),
        "exit with status 3 when a distance's deformed-mesh RMS exceeds M metres")(
        "max-retarget-rms", tools::atLeast(&max_retarget_rms, 0.0)->value_name("M"),
        "exit with status 3 when a distance's retargeted RMS exceeds M metres");
    tools::addHelpOption(options);
    if (tools::parseCommandLine(tools::arguments(argc, argv), options, po::positional_options_description(),
                                po::options_description())
            .help) {
      std::cout << tools::helpText(kHead, options, kTail);
      return 0;
    }
  } catch (const tools::UsageError& e) {
    return tools::reportUsageError(std::cerr, "evaluate_face_mesh", e.what());
  }
  try {
    const sim::IctFace ict = sim::loadIctFace();
    const sim::IctMarkers markers = sim::placeIctMarkers(ict, num_markers, static_cast<std::uint32_t>(seed));
    const sim::IctFace target = sim::loadIctFace("", 1.0, sim::randomIdentityWeights(static_cast<std::uint32_t>(identity_seed)));
    const auto weight_sets =
        randomWeightSets(static_cast<int>(ict.expression_names.size()), num_frames, static_cast<std::uint32_t>(seed) + 1000);
    std::vector<core::MarkerFrame> frames;
    for (const auto& w : weight_sets) frames.push_back(sim::ictMarkerFrame(ict, markers, w));
    const std::vector<int> skin = sim::skinBetweenMarkers(ict, markers.layout);
    std::printf(
        "evaluate_face_mesh: ICT face %zu vertices, %zu markers (%zu facial), %d frames, %zu skin vertices "
        "between the markers\n",
        ict.face.mesh.vertices.size(), markers.layout.markers.size(),
        markers.layout.markers.size() - ict.face.head_marker_vertices.size(), num_frames, skin.size());
    bool above = false;
    for (const core::RbfDistance distance : {core::RbfDistance::Euclidean, core::RbfDistance::Geodesic}) {
      const char* name = core::rbfDistanceName(distance);
      core::FaceDeformerOptions options;
      options.distance = distance;
      auto start = cpuNow();
      core::FaceDeformer deformer(ict.face.mesh.vertices, ict.face.mesh.triangles, markers.layout, options);
      const double setup = seconds(start);
      sim::MeshErrorAccumulator error;
      core::MeshVertices vertices, displacements;
      double deform_time = 0.0;
      std::vector<Eigen::Vector3d> truth;
      for (std::size_t f = 0; f < frames.size(); ++f) {
        ict.deform(weight_sets[f], &truth);
        deformer.centreDisplacements(frames[f], &displacements);
        start = cpuNow();
        deformer.deform(displacements, &vertices);
        deform_time += seconds(start);
        error.add(vertices, truth, skin);
      }
      const sim::MeshError e = error.summary();
      std::printf(
          "evaluate_face_mesh: %-9s deformed vs true mesh: RMS %.3f mm, p99 %.3f mm, max %.3f mm "
          "(set-up %.2f s, %.3f ms a frame, support %.1f mm)\n",
          name, 1e3 * e.rms, 1e3 * e.p99, 1e3 * e.max, setup, 1e3 * deform_time / frames.size(), 1e3 * deformer.support());
      if (max_rms >= 0.0 && e.rms > max_rms) above = true;

      // Retargeted onto another identity.
      std::vector<Eigen::Vector3d> source_neutral(deformer.numVertices());
      for (int v = 0; v < deformer.numVertices(); ++v) source_neutral[v] = deformer.neutral().row(v).cast<double>().transpose();
      core::FaceRetargetOptions retarget_options;
      retarget_options.target.distance = distance;
      core::FaceRetargeter retarget(markers.layout, target.face.mesh.vertices, target.face.mesh.triangles,
                                    core::vertexPairs(ict.landmarks_68, source_neutral, target.face.mesh.vertices),
                                    retarget_options);
      const std::vector<int> target_skin = sim::skinBetweenMarkers(target, retarget.target().layout());
      sim::MeshErrorAccumulator retarget_error;
      for (std::size_t f = 0; f < frames.size(); ++f) {
        target.deform(weight_sets[f], &truth);
        retarget.deform(frames[f], &vertices);
        retarget_error.add(vertices, truth, target_skin);
      }
      const sim::MeshError r = retarget_error.summary();
      std::printf(
          "evaluate_face_mesh: %-9s retargeted vs true identity (landmark residual %.2f mm, scale %.3f): "
          "RMS %.3f mm, p99 %.3f mm, max %.3f mm\n",
          name, 1e3 * retarget.pairResidualRms(), retarget.similarityScale(), 1e3 * r.rms, 1e3 * r.p99, 1e3 * r.max);
      if (max_retarget_rms >= 0.0 && r.rms > max_retarget_rms) above = true;

      if (distance == core::RbfDistance::Geodesic) {
        // The nodelet's face mesh work per frame: the deformation and its Marker message.
        visualization_msgs::Marker marker;
        start = cpuNow();
        for (const auto& frame : frames) {
          deformer.deform(frame, &vertices);
          conversions::toFaceMeshMarker(vertices, deformer.neutral(), deformer.triangles(), 0.01, marker);
        }
        std::printf("evaluate_face_mesh: nodelet face mesh per frame (deformation + Marker of %zu points): %.3f ms\n",
                    marker.points.size(), 1e3 * seconds(start) / frames.size());

        // glTF: a 900-frame clip (the weight sets repeated).
        const int clip_frames = 900;
        std::vector<core::MeshVertices> clip;
        std::vector<double> times;
        deformer.reset();
        for (int f = 0; f < clip_frames; ++f) {
          deformer.centreDisplacements(frames[f % frames.size()], &displacements);
          clip.push_back(displacements);
          times.push_back(f / 30.0);
        }
        const std::string rbf_path = out_dir + "/evaluate_face_mesh_rbf.glb";
        start = cpuNow();
        const core::MorphAnimation compact = core::compactMorphAnimation(deformer, clip, times);
        core::writeGltfAnimation(compact, rbf_path);
        std::printf("evaluate_face_mesh: glTF, %d frames, RBF mesh with %zu per-clip morph targets: %.2f s, %.2f MB\n",
                    clip_frames, compact.targets.size(), seconds(start), fileSize(rbf_path) / 1e6);
        std::remove(rbf_path.c_str());

        core::MorphAnimation arkit;
        arkit.base = core::MeshVertices(ict.face.mesh.vertices.size(), 3);
        for (std::size_t v = 0; v < ict.face.mesh.vertices.size(); ++v) {
          arkit.base.row(v) = ict.face.mesh.vertices[v].cast<float>().transpose();
        }
        arkit.triangles = ict.face.mesh.triangles;
        arkit.target_names = ict.expression_names;
        for (const auto& shape : ict.expressions) {
          core::MeshVertices t(shape.size(), 3);
          for (std::size_t v = 0; v < shape.size(); ++v) t.row(v) = shape[v].cast<float>().transpose();
          arkit.targets.push_back(t);
        }
        for (int f = 0; f < clip_frames; ++f) {
          const auto& w = weight_sets[f % weight_sets.size()];
          arkit.weights.emplace_back(w.begin(), w.end());
        }
        arkit.times = times;
        const std::string arkit_path = out_dir + "/evaluate_face_mesh_arkit.glb";
        start = cpuNow();
        core::writeGltfAnimation(arkit, arkit_path);
        std::printf("evaluate_face_mesh: glTF, %d frames, ICT face with %zu ARKit morph targets: %.2f s, %.2f MB\n", clip_frames,
                    arkit.targets.size(), seconds(start), fileSize(arkit_path) / 1e6);
        std::remove(arkit_path.c_str());
      }
    }
    if (above) {
      std::printf("evaluate_face_mesh: above --max-rms or --max-retarget-rms\n");
      return 3;
    }
  } catch (const std::exception& e) {
    std::cerr << "evaluate_face_mesh: " << e.what() << "\n";
    return 1;
  }
  return 0;
}
