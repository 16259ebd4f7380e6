// RBF interpolation, the face deformer (Euclidean and geodesic distances) and retargeting on the
// ICT face (data/ict_face), their bad inputs, and the glTF / OBJ exports (validated with the
// Khronos validator and played with three.js when node and the npm packages are present, and read
// back with tinygltf).
#include <gtest/gtest.h>
#include <tiny_gltf.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <limits>
#include <random>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "mirror_mocap/core/face_deformer.h"
#include "mirror_mocap/core/face_retarget.h"
#include "mirror_mocap/core/gltf_export.h"
#include "mirror_mocap/core/rbf.h"
#include "mirror_mocap/sim/ict_face.h"
#include "mirror_mocap/sim/ict_markers.h"
#include "ict_face_fixture.h"

using namespace mirror_mocap;

namespace {

using test::ictFace;

const sim::IctMarkers& ictMarkers() { return test::ictMarkers<200, 3>(); }

core::FaceDeformer& deformer(core::RbfDistance distance) {
  auto make = [](core::RbfDistance d) {
    core::FaceDeformerOptions o;
    o.distance = d;
    return core::FaceDeformer(ictFace().face.mesh.vertices, ictFace().face.mesh.triangles, ictMarkers().layout, o);
  };
  static core::FaceDeformer euclidean = make(core::RbfDistance::Euclidean);
  static core::FaceDeformer geodesic = make(core::RbfDistance::Geodesic);
  return distance == core::RbfDistance::Euclidean ? euclidean : geodesic;
}

std::vector<double> weightsOf(std::initializer_list<std::pair<const char*, double>> named) {
  std::vector<double> w(ictFace().expression_names.size(), 0.0);
  for (const auto& [name, value] : named) {
    const int k = ictFace().expressionIndex(name);
    EXPECT_GE(k, 0) << name;
    if (k >= 0) w[k] = value;
  }
  return w;
}

sim::MeshError meshError(core::FaceDeformer& d, const std::vector<double>& w, const std::vector<int>& vertices) {
  std::vector<Eigen::Vector3d> truth;
  ictFace().deform(w, &truth);
  core::MeshVertices out;
  d.reset();
  d.deform(sim::ictMarkerFrame(ictFace(), ictMarkers(), w), &out);
  sim::MeshErrorAccumulator acc;
  acc.add(out, truth, vertices);
  return acc.summary();
}

std::string tempPath(const std::string& name) {
  return ::testing::TempDir() + "/mirror_mocap_face_" + std::to_string(::getpid()) + "_" + name;
}

}  // namespace

TEST(Rbf, InterpolatesTheCentresAndReproducesAffineFields) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-0.1, 0.1);
  std::vector<Eigen::Vector3d> centres(30), values(30), affine(30);
  Eigen::Matrix3d A = Eigen::Matrix3d::Random();
  const Eigen::Vector3d b(0.01, -0.02, 0.03);
  for (int i = 0; i < 30; ++i) {
    centres[i] = Eigen::Vector3d(u(rng), u(rng), u(rng));
    values[i] = Eigen::Vector3d(u(rng), u(rng), u(rng));
    affine[i] = A * centres[i] + b;
  }
  const core::RbfInterpolator rbf(centres, 0.0);
  const Eigen::MatrixXd coef = rbf.fit(values);
  for (int i = 0; i < 30; ++i) EXPECT_LT((rbf.evaluate(coef, centres[i]) - values[i]).norm(), 1e-10);
  const Eigen::MatrixXd coef_affine = rbf.fit(affine);
  const Eigen::Vector3d x(0.05, 0.02, -0.07);
  EXPECT_LT((rbf.evaluate(coef_affine, x) - (A * x + b)).norm(), 1e-10);
  EXPECT_LT((rbf.jacobian(coef_affine, x) - A).norm(), 1e-8);
  // The precomputed weights give the same interpolant.
  const Eigen::MatrixXd W = rbf.evaluationWeights({x, centres[3]});
  Eigen::MatrixXd V(30, 3);
  for (int i = 0; i < 30; ++i) V.row(i) = values[i].transpose();
  const Eigen::MatrixXd at = W * V;
  EXPECT_LT((at.row(0).transpose() - rbf.evaluate(coef, x)).norm(), 1e-10);
  EXPECT_LT((at.row(1).transpose() - values[3]).norm(), 1e-10);
}

TEST(FaceDeformer, RestsAtTheNeutralAndFollowsTheMarkers) {
  const auto skin = sim::skinBetweenMarkers(ictFace(), ictMarkers().layout);
  ASSERT_GT(skin.size(), 1000u);
  for (auto distance : {core::RbfDistance::Euclidean, core::RbfDistance::Geodesic}) {
    core::FaceDeformer& d = deformer(distance);
    EXPECT_EQ(d.numVertices(), 9409);
    EXPECT_EQ(d.numCentres(), static_cast<int>(ictMarkers().layout.markers.size()));
    EXPECT_LT(d.registrationRms(), 1e-4);
    EXPECT_LT(meshError(d, std::vector<double>(53, 0.0), skin).max, 1e-5) << core::rbfDistanceName(distance);
    // A smile and an open jaw: within a few millimetres between the markers, the surface-aware
    // distances nearer (the open lips).
    const auto w = weightsOf({{"jawOpen", 0.8}, {"mouthSmile_L", 0.7}, {"mouthSmile_R", 0.6}, {"browInnerUp_L", 0.5}});
    const sim::MeshError e = meshError(d, w, skin);
    std::printf("[ figures  ] %s, 200 markers, jaw open and smiling: RMS %.3f mm, p99 %.3f mm\n", core::rbfDistanceName(distance),
                1e3 * e.rms, 1e3 * e.p99);
    EXPECT_LT(e.rms, distance == core::RbfDistance::Geodesic ? 0.0025 : 0.005) << core::rbfDistanceName(distance);
  }
}

TEST(FaceDeformer, GeodesicKeepsTheLipsApart) {
  // The inner lip line: Euclidean distances mix upper- and lower-lip markers there.
  const auto& lips = ictFace().face.inner_lip_vertices;
  const auto w = weightsOf({{"jawOpen", 1.0}});
  const double euclidean = meshError(deformer(core::RbfDistance::Euclidean), w, lips).rms;
  const double geodesic = meshError(deformer(core::RbfDistance::Geodesic), w, lips).rms;
  EXPECT_LT(geodesic, 0.7 * euclidean) << "geodesic " << geodesic << " m, euclidean " << euclidean << " m";
}

TEST(FaceDeformer, SkinBeyondTheMarkersReachStaysStill) {
  // The jaw opens and a brow rises: the markers move by centimetres; skin 5 cm or farther from
  // every marker (the top of the head, the neck's base: several of the markers' spacings away)
  // must not follow them (the skin between them follows: RestsAtTheNeutralAndFollowsTheMarkers).
  const double far_distance = 0.05;  // m
  const auto w = weightsOf({{"jawOpen", 1.0}, {"browInnerUp_L", 0.8}});
  const core::MarkerFrame frame = sim::ictMarkerFrame(ictFace(), ictMarkers(), w);
  for (auto distance : {core::RbfDistance::Euclidean, core::RbfDistance::Geodesic}) {
    core::FaceDeformer& d = deformer(distance);
    core::MeshVertices displacements, moved;
    d.reset();
    d.centreDisplacements(frame, &displacements);
    d.deform(displacements, &moved);
    const double largest_marker = displacements.rowwise().norm().maxCoeff();
    ASSERT_GT(largest_marker, 0.005);
    int far = 0;
    double largest_far = 0.0;
    for (int v = 0; v < d.numVertices(); ++v) {
      const Eigen::Vector3d p = d.neutral().row(v).cast<double>().transpose();
      double nearest = std::numeric_limits<double>::infinity();
      for (const auto& c : d.centrePositions()) nearest = std::min(nearest, (p - c).norm());
      if (nearest < far_distance) continue;
      ++far;
      largest_far = std::max(largest_far, static_cast<double>((moved.row(v) - d.neutral().row(v)).norm()));
    }
    ASSERT_GT(far, 100) << core::rbfDistanceName(distance);
    EXPECT_LT(largest_far, 0.01 * largest_marker) << core::rbfDistanceName(distance) << ": " << far << " far vertices";
    for (int v = 0; v < d.numVertices(); ++v) {
      EXPECT_GE(d.falloff()[v], 0.0f);
      EXPECT_LE(d.falloff()[v], 1.0f);
    }
  }
}

TEST(FaceDeformer, LostMarkersHoldAndHeadMarkersStayPinned) {
  core::FaceDeformer& d = deformer(core::RbfDistance::Geodesic);
  d.reset();
  const auto w = weightsOf({{"jawOpen", 0.6}});
  core::MarkerFrame frame = sim::ictMarkerFrame(ictFace(), ictMarkers(), w);
  core::MeshVertices first, second, disp;
  d.deform(frame, &first);
  for (auto& m : frame.markers) {
    m.status = core::MarkerStatus::Lost;
    m.position.setConstant(std::nan(""));
  }
  d.deform(frame, &second);
  EXPECT_LT((first - second).cwiseAbs().maxCoeff(), 1e-9);
  d.centreDisplacements(frame, &disp);
  for (int c = 0; c < d.numCentres(); ++c) {
    if (d.layout().markers[d.centreMarkers()[c]].head_marker) {
      EXPECT_EQ(disp.row(c).norm(), 0.0f);
    }
  }
  d.reset();
}

TEST(FaceDeformer, BadMeshesAndLayoutsAreClearErrors) {
  const auto& mesh = ictFace().face.mesh;
  const auto& layout = ictMarkers().layout;
  auto message = [&](const std::vector<Eigen::Vector3d>& v, const std::vector<std::array<int, 3>>& t,
                     const core::MarkerLayout& l) -> std::string {
    try {
      core::FaceDeformerOptions o;
      o.distance = core::RbfDistance::Euclidean;
      core::FaceDeformer d(v, t, l, o);
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "";
  };
  EXPECT_NE(message(mesh.vertices, {}, layout).find("no faces"), std::string::npos);
  auto non_manifold = mesh.triangles;
  const auto t0 = non_manifold[0];
  non_manifold.push_back({t0[0], t0[1], 0 == t0[2] ? 1 : 0});
  non_manifold.push_back({t0[1], t0[0], 2 == t0[2] ? 3 : 2});
  EXPECT_NE(message(mesh.vertices, non_manifold, layout).find("not manifold"), std::string::npos);
  std::vector<Eigen::Vector3d> in_cm = mesh.vertices;
  for (auto& v : in_cm) v *= 100.0;
  EXPECT_NE(message(in_cm, mesh.triangles, layout).find("centimetres"), std::string::npos);
  // A layout that is no face: markers scattered through a box.
  core::MarkerLayout scattered = layout;
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-0.08, 0.08);
  for (auto& m : scattered.markers) m.neutral_position = Eigen::Vector3d(u(rng), u(rng), -0.05 + u(rng));
  const std::string why = message(mesh.vertices, mesh.triangles, scattered);
  EXPECT_NE(why.find("does not register"), std::string::npos) << why;
  EXPECT_NE(why.find("residual RMS"), std::string::npos) << why;
}

TEST(FaceRetarget, DrivesAnotherIdentityAndRefusesBadCorrespondences) {
  const sim::IctFace target = sim::loadIctFace(MIRROR_MOCAP_SOURCE_DIR "/data", 1.0, sim::randomIdentityWeights(11));
  const core::FaceDeformer& source = deformer(core::RbfDistance::Geodesic);
  std::vector<Eigen::Vector3d> source_neutral(source.numVertices());
  for (int v = 0; v < source.numVertices(); ++v) source_neutral[v] = source.neutral().row(v).cast<double>().transpose();
  const core::PointPairs pairs = core::vertexPairs(ictFace().landmarks_68, source_neutral, target.face.mesh.vertices);
  core::FaceRetargeter retarget(ictMarkers().layout, target.face.mesh.vertices, target.face.mesh.triangles, pairs);
  const auto w = weightsOf({{"jawOpen", 0.7}, {"mouthSmile_L", 0.8}, {"eyeBlink_R", 0.9}});
  std::vector<Eigen::Vector3d> truth;
  target.deform(w, &truth);
  core::MeshVertices out;
  retarget.deform(sim::ictMarkerFrame(ictFace(), ictMarkers(), w), &out);
  sim::MeshErrorAccumulator acc;
  acc.add(out, truth, sim::skinBetweenMarkers(target, retarget.target().layout()));
  EXPECT_LT(acc.summary().rms, 0.002);

  auto message = [&](const core::PointPairs& p) -> std::string {
    try {
      core::FaceRetargeter r(ictMarkers().layout, target.face.mesh.vertices, target.face.mesh.triangles, p);
    } catch (const std::invalid_argument& e) {
      return e.what();
    }
    return "";
  };
  core::PointPairs few;
  few.source.assign(pairs.source.begin(), pairs.source.begin() + 5);
  few.target.assign(pairs.target.begin(), pairs.target.begin() + 5);
  EXPECT_NE(message(few).find("5 correspondences"), std::string::npos);
  core::PointPairs shuffled = pairs;
  std::mt19937 rng(2);
  std::shuffle(shuffled.target.begin(), shuffled.target.end(), rng);
  const std::string why = message(shuffled);
  EXPECT_NE(why.find("do not register"), std::string::npos) << why;
  EXPECT_NE(why.find("residual RMS"), std::string::npos) << why;
}

TEST(FaceRetarget, ReadsPointPairsFromYaml) {
  const std::string path = tempPath("pairs.yaml");
  {
    std::ofstream f(path);
    f << "pairs:\n  - {source: [0.01, 0.02, -0.08], target: [0.011, 0.021, -0.081]}\n"
         "  - {source_vertex: 2, target_vertex: 1}\n";
  }
  const std::vector<Eigen::Vector3d> mesh = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  const core::PointPairs p = core::loadPointPairs(path, mesh, mesh);
  ASSERT_EQ(p.source.size(), 2u);
  EXPECT_EQ(p.source[1], mesh[2]);
  EXPECT_EQ(p.target[1], mesh[1]);
  EXPECT_THROW(core::loadPointPairs(path), std::runtime_error);  // vertex entries without meshes
  std::remove(path.c_str());
}

namespace {

// A 30-frame clip of the geodesic deformer (jaw and smile in turn) as a compact morph animation.
const core::MorphAnimation& clipAnimation() {
  static const core::MorphAnimation anim = [] {
    core::FaceDeformer& d = deformer(core::RbfDistance::Geodesic);
    d.reset();
    std::vector<core::MeshVertices> frames;
    std::vector<double> times;
    for (int f = 0; f < 30; ++f) {
      const double s = 0.5 + 0.5 * std::sin(0.3 * f);
      core::MeshVertices disp;
      d.centreDisplacements(sim::ictMarkerFrame(ictFace(), ictMarkers(), weightsOf({{"jawOpen", s}, {"mouthSmile_L", 1 - s}})),
                            &disp);
      frames.push_back(disp);
      times.push_back(1.0 + f / 30.0);
    }
    d.reset();
    return core::compactMorphAnimation(d, frames, times);
  }();
  return anim;
}

// The folder of an npm package that scripts/setup installs into the cache folder
// (~/.cache/mirror_mocap/node), or `override_variable`'s value; "" with *why_not set when node or
// the package is missing.
std::string nodePackage(const std::string& name, const char* override_variable, std::string* why_not) {
  const char* cache = std::getenv("XDG_CACHE_HOME");
  const char* home = std::getenv("HOME");
  const char* env = std::getenv(override_variable);
  const std::string dir =
      env ? env
          : (cache ? std::string(cache) : std::string(home ? home : "") + "/.cache") + "/mirror_mocap/node/node_modules/" + name;
  if (std::system("command -v node > /dev/null 2>&1") != 0) {
    *why_not = "node is not installed";
    return "";
  }
  if (!std::ifstream(dir + "/package.json").good()) {
    *why_not = name + " is not installed in " + dir + " (scripts/setup installs it with npm)";
    return "";
  }
  return dir;
}

// Runs `command` with its standard output into a file; returns the exit status and the output.
std::pair<int, std::string> runCapturing(const std::string& command, const std::string& output_file) {
  const int rc = std::system((command + " > '" + output_file + "'").c_str());
  std::ifstream in(output_file);
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::remove(output_file.c_str());
  return {rc, text};
}

}  // namespace

TEST(GltfExport, WritesAValidAnimatedGlbThatReadsBack) {
  core::FaceDeformer& d = deformer(core::RbfDistance::Geodesic);
  const core::MorphAnimation& anim = clipAnimation();
  ASSERT_GE(anim.targets.size(), 2u);
  ASSERT_LE(anim.targets.size(), 32u);
  // The compact set reproduces the frames.
  d.reset();
  for (int f = 0; f < 30; ++f) {
    core::MeshVertices disp;
    const double s = 0.5 + 0.5 * std::sin(0.3 * f);
    d.centreDisplacements(sim::ictMarkerFrame(ictFace(), ictMarkers(), weightsOf({{"jawOpen", s}, {"mouthSmile_L", 1 - s}})),
                          &disp);
    if (f != 0 && f != 7 && f != 29) continue;
    core::MeshVertices direct, compact = anim.base;
    d.deform(disp, &direct);
    for (size_t k = 0; k < anim.targets.size(); ++k) {
      EXPECT_GE(anim.weights[f][k], 0.0f);
      EXPECT_LE(anim.weights[f][k], 1.0f);
      compact += anim.weights[f][k] * anim.targets[k];
    }
    EXPECT_LT((direct - compact).rowwise().norm().maxCoeff(), 1e-4);
  }
  const std::string path = tempPath("anim.glb");
  core::writeGltfAnimation(anim, path);
  EXPECT_FALSE(std::ifstream(path + ".partial").good());

  tinygltf::Model model;
  tinygltf::TinyGLTF loader;
  std::string err, warn;
  ASSERT_TRUE(loader.LoadBinaryFromFile(&model, &err, &warn, path)) << err;
  ASSERT_EQ(model.meshes.size(), 1u);
  EXPECT_EQ(model.meshes[0].primitives[0].targets.size(), anim.targets.size());
  EXPECT_EQ(model.accessors[model.meshes[0].primitives[0].attributes.at("POSITION")].count, 9409u);
  ASSERT_EQ(model.animations.size(), 1u);
  EXPECT_EQ(model.animations[0].channels[0].target_path, "weights");
  EXPECT_EQ(model.accessors[model.animations[0].samplers[0].input].count, 30u);
  EXPECT_TRUE(model.meshes[0].extras.Has("targetNames"));

  // The Khronos validator (scripts/setup installs it into the cache folder).
  std::string why_not;
  const std::string validator = nodePackage("gltf-validator", "MIRROR_MOCAP_GLTF_VALIDATOR", &why_not);
  if (validator.empty()) {
    std::remove(path.c_str());
    GTEST_SKIP() << why_not << ": the glTF file was read back but not validated";
  }
  const auto [rc, text] = runCapturing(
      "node " MIRROR_MOCAP_SOURCE_DIR "/test/unit/validate_gltf.js '" + validator + "' '" + path + "'", tempPath("report.json"));
  EXPECT_EQ(rc, 0) << text;
  EXPECT_NE(text.find("\"numErrors\":0"), std::string::npos) << text;
  EXPECT_NE(text.find("\"numWarnings\":0"), std::string::npos) << text;
  std::remove(path.c_str());
}

// three.js plays the file as a web page would: GLTFLoader, an AnimationMixer advanced frame by
// frame, the mesh's morphTargetInfluences against the weights written for each frame.
TEST(GltfExport, PlaysInThreeJsWithTheWrittenWeights) {
  std::string why_not;
  const std::string three = nodePackage("three", "MIRROR_MOCAP_THREE", &why_not);
  if (three.empty()) GTEST_SKIP() << why_not << ": the glTF file was not played with three.js";
  const core::MorphAnimation& anim = clipAnimation();
  const std::string path = tempPath("three.glb");
  core::writeGltfAnimation(anim, path);
  // Every frame's time from the clip's start (the file's times start at 0).
  std::string times;
  for (double t : anim.times) times += " " + std::to_string(t - anim.times.front());
  const auto [rc, text] =
      runCapturing("node " MIRROR_MOCAP_SOURCE_DIR "/test/unit/play_gltf_three.mjs '" + three + "' '" + path + "'" + times,
                   tempPath("three.json"));
  std::remove(path.c_str());
  ASSERT_EQ(rc, 0) << text;
  int vertices = 0;
  double duration = 0.0;
  std::vector<std::string> names;
  std::vector<std::vector<double>> influences;  // [frame][target]
  std::istringstream lines(text);
  for (std::string line; std::getline(lines, line);) {
    std::istringstream words(line);
    std::string key;
    words >> key;
    if (key == "vertices") words >> vertices;
    if (key == "duration") words >> duration;
    for (std::string name; key == "names" && words >> name;) names.push_back(name);
    if (key == "frame") {
      double t = 0.0;
      words >> t;
      influences.emplace_back(std::istream_iterator<double>(words), std::istream_iterator<double>());
    }
  }
  EXPECT_EQ(vertices, 9409);
  EXPECT_NEAR(duration, anim.times.back() - anim.times.front(), 1e-5);
  EXPECT_EQ(names, anim.target_names);
  ASSERT_EQ(influences.size(), anim.weights.size());
  double largest_change = 0.0;
  for (size_t f = 0; f < influences.size(); ++f) {
    ASSERT_EQ(influences[f].size(), anim.targets.size());
    for (size_t k = 0; k < anim.targets.size(); ++k) {
      EXPECT_NEAR(influences[f][k], anim.weights[f][k], 1e-4) << "frame " << f << " target " << anim.target_names[k];
      largest_change = std::max(largest_change, std::abs(influences[f][k] - influences[0][k]));
    }
  }
  // The clip moves: some influence sweeps most of its 0..1 range.
  EXPECT_GT(largest_change, 0.5);
}

TEST(GltfExport, BadAnimationsAreRefusedWithoutAFile) {
  core::MorphAnimation anim;
  anim.base = core::MeshVertices::Zero(3, 3);
  anim.triangles = {{0, 1, 2}};
  anim.targets = {core::MeshVertices::Zero(3, 3)};
  anim.target_names = {"a"};
  anim.times = {0.0, 0.0};
  anim.weights = {{0.0f}, {1.0f}};
  const std::string path = tempPath("bad.glb");
  EXPECT_THROW(core::writeGltfAnimation(anim, path), std::invalid_argument);
  EXPECT_FALSE(std::ifstream(path).good());
  EXPECT_FALSE(std::ifstream(path + ".partial").good());
  EXPECT_THROW(core::writeGltfAnimation(anim, "/nonexistent-folder/x.glb"), std::invalid_argument);
  anim.times = {0.0, 0.1};
  EXPECT_THROW(core::writeGltfAnimation(anim, "/nonexistent-folder/x.glb"), std::runtime_error);
}
