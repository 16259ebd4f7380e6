#include "mirror_mocap/core/gltf_export.h"

#include <Eigen/Eigenvalues>
#include <tiny_gltf.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <stdexcept>

namespace mirror_mocap {
namespace core {
namespace {

// Appends `bytes` to the buffer (4-byte aligned) and returns its view index.
int addView(tinygltf::Model& model, const void* bytes, std::size_t length, int target) {
  std::vector<unsigned char>& data = model.buffers[0].data;
  while (data.size() % 4 != 0) data.push_back(0);
  tinygltf::BufferView view;
  view.buffer = 0;
  view.byteOffset = data.size();
  view.byteLength = length;
  view.target = target;
  const auto* p = static_cast<const unsigned char*>(bytes);
  data.insert(data.end(), p, p + length);
  model.bufferViews.push_back(view);
  return static_cast<int>(model.bufferViews.size()) - 1;
}

// glTF axes: (x, -y, -z) of the head frame.
std::vector<float> toGltf(const MeshVertices& v) {
  std::vector<float> out(3 * v.rows());
  for (Eigen::Index i = 0; i < v.rows(); ++i) {
    out[3 * i] = v(i, 0);
    out[3 * i + 1] = -v(i, 1);
    out[3 * i + 2] = -v(i, 2);
  }
  return out;
}

int addVec3Accessor(tinygltf::Model& model, const std::vector<float>& xyz, int target) {
  tinygltf::Accessor a;
  a.bufferView = addView(model, xyz.data(), xyz.size() * sizeof(float), target);
  a.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
  a.type = TINYGLTF_TYPE_VEC3;
  a.count = xyz.size() / 3;
  a.minValues.assign(3, std::numeric_limits<double>::infinity());
  a.maxValues.assign(3, -std::numeric_limits<double>::infinity());
  for (std::size_t i = 0; i < a.count; ++i) {
    for (int k = 0; k < 3; ++k) {
      a.minValues[k] = std::min(a.minValues[k], static_cast<double>(xyz[3 * i + k]));
      a.maxValues[k] = std::max(a.maxValues[k], static_cast<double>(xyz[3 * i + k]));
    }
  }
  model.accessors.push_back(a);
  return static_cast<int>(model.accessors.size()) - 1;
}

void renameOver(const std::string& from, const std::string& to) {
  if (std::rename(from.c_str(), to.c_str()) != 0) {
    std::remove(from.c_str());
    throw std::runtime_error("cannot write '" + to + "': " + std::strerror(errno));
  }
}

}  // namespace

void writeGltfAnimation(const MorphAnimation& anim, const std::string& path) {
  const Eigen::Index nv = anim.base.rows();
  if (nv == 0 || anim.triangles.empty()) throw std::invalid_argument("glTF export: empty mesh");
  if (anim.target_names.size() != anim.targets.size()) throw std::invalid_argument("glTF export: one name per target");
  for (const auto& t : anim.targets) {
    if (t.rows() != nv) throw std::invalid_argument("glTF export: a morph target does not match the mesh");
  }
  for (const auto& tri : anim.triangles) {
    for (int v : tri) {
      if (v < 0 || v >= nv) throw std::invalid_argument("glTF export: triangle vertex out of range");
    }
  }
  if (anim.times.size() != anim.weights.size()) throw std::invalid_argument("glTF export: one weight set per time");
  for (std::size_t f = 0; f < anim.times.size(); ++f) {
    if (anim.weights[f].size() != anim.targets.size()) throw std::invalid_argument("glTF export: one weight per target");
    if (!std::isfinite(anim.times[f]) || (f > 0 && !(anim.times[f] > anim.times[f - 1]))) {
      throw std::invalid_argument("glTF export: times must be finite and increasing");
    }
  }

  tinygltf::Model model;
  model.asset.version = "2.0";
  model.asset.generator = "mirror_mocap";
  model.buffers.resize(1);

  tinygltf::Primitive prim;
  prim.mode = TINYGLTF_MODE_TRIANGLES;
  prim.attributes["POSITION"] = addVec3Accessor(model, toGltf(anim.base), TINYGLTF_TARGET_ARRAY_BUFFER);
  {
    std::vector<std::uint32_t> indices;
    indices.reserve(3 * anim.triangles.size());
    for (const auto& tri : anim.triangles) indices.insert(indices.end(), tri.begin(), tri.end());
    tinygltf::Accessor a;
    a.bufferView = addView(model, indices.data(), indices.size() * sizeof(std::uint32_t), TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
    a.componentType = TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT;
    a.type = TINYGLTF_TYPE_SCALAR;
    a.count = indices.size();
    model.accessors.push_back(a);
    prim.indices = static_cast<int>(model.accessors.size()) - 1;
  }
  for (const auto& t : anim.targets) {
    prim.targets.push_back({{"POSITION", addVec3Accessor(model, toGltf(t), TINYGLTF_TARGET_ARRAY_BUFFER)}});
  }
  tinygltf::Mesh mesh;
  mesh.name = anim.name;
  mesh.primitives.push_back(prim);
  mesh.weights.assign(anim.targets.size(), 0.0);
  if (!anim.target_names.empty()) {
    tinygltf::Value::Array names;
    for (const auto& n : anim.target_names) names.emplace_back(n);
    tinygltf::Value::Object extras;
    extras["targetNames"] = tinygltf::Value(names);
    mesh.extras = tinygltf::Value(extras);
  }
  model.meshes.push_back(mesh);
  tinygltf::Node node;
  node.name = anim.name;
  node.mesh = 0;
  model.nodes.push_back(node);
  tinygltf::Scene scene;
  scene.nodes.push_back(0);
  model.scenes.push_back(scene);
  model.defaultScene = 0;

  if (!anim.times.empty() && !anim.targets.empty()) {
    std::vector<float> times(anim.times.size());
    for (std::size_t f = 0; f < times.size(); ++f) times[f] = static_cast<float>(anim.times[f] - anim.times.front());
    for (std::size_t f = 1; f < times.size(); ++f) {
      if (!(times[f] > times[f - 1])) throw std::invalid_argument("glTF export: times too close for single precision");
    }
    tinygltf::Accessor input;
    input.bufferView = addView(model, times.data(), times.size() * sizeof(float), 0);
    input.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
    input.type = TINYGLTF_TYPE_SCALAR;
    input.count = times.size();
    input.minValues = {times.front()};
    input.maxValues = {times.back()};
    model.accessors.push_back(input);
    std::vector<float> weights;
    weights.reserve(anim.weights.size() * anim.targets.size());
    for (const auto& w : anim.weights) weights.insert(weights.end(), w.begin(), w.end());
    tinygltf::Accessor output;
    output.bufferView = addView(model, weights.data(), weights.size() * sizeof(float), 0);
    output.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
    output.type = TINYGLTF_TYPE_SCALAR;
    output.count = weights.size();
    model.accessors.push_back(output);
    tinygltf::Animation animation;
    animation.name = anim.name;
    tinygltf::AnimationSampler sampler;
    sampler.input = static_cast<int>(model.accessors.size()) - 2;
    sampler.output = static_cast<int>(model.accessors.size()) - 1;
    sampler.interpolation = "LINEAR";
    animation.samplers.push_back(sampler);
    tinygltf::AnimationChannel channel;
    channel.sampler = 0;
    channel.target_node = 0;
    channel.target_path = "weights";
    animation.channels.push_back(channel);
    model.animations.push_back(animation);
  }

  const std::string partial = path + ".partial";
  {
    std::ofstream out(partial, std::ios::binary);
    if (!out) throw std::runtime_error("cannot write glTF file '" + path + "': " + std::strerror(errno));
    tinygltf::TinyGLTF writer;
    const bool written = writer.WriteGltfSceneToStream(&model, out, false, true);  // not pretty, binary
    out.close();
    if (!written || !out) {
      std::remove(partial.c_str());
      throw std::runtime_error("cannot write glTF file '" + path + "'");
    }
  }
  renameOver(partial, path);
}

MorphAnimation compactMorphAnimation(const FaceDeformer& deformer, const std::vector<MeshVertices>& frames,
                                     const std::vector<double>& times, const CompactMorphOptions& options) {
  if (frames.size() != times.size()) throw std::invalid_argument("compactMorphAnimation: one time per frame");
  if (options.max_targets < 1 || !(options.kept_energy > 0.0 && options.kept_energy <= 1.0)) {
    throw std::invalid_argument("compactMorphAnimation: max_targets >= 1, kept_energy in (0, 1]");
  }
  const int nc = deformer.numCentres();
  const int dim = 3 * nc;
  // X: frames x (3 centres), the displacements flattened centre by centre.
  Eigen::MatrixXd X(frames.size(), dim);
  for (std::size_t f = 0; f < frames.size(); ++f) {
    if (frames[f].rows() != nc) throw std::invalid_argument("compactMorphAnimation: one displacement per centre");
    for (int c = 0; c < nc; ++c) {
      for (int k = 0; k < 3; ++k) X(f, 3 * c + k) = frames[f](c, k);
    }
  }
  MorphAnimation out;
  out.base = deformer.neutral();
  out.triangles = deformer.triangles();
  out.times = times;
  out.weights.assign(frames.size(), {});
  if (frames.empty()) return out;
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(X.transpose() * X);
  const Eigen::VectorXd values = eig.eigenvalues().reverse().cwiseMax(0.0);
  const double total = values.sum();
  int k = 0;
  double kept = 0.0;
  while (k < std::min(options.max_targets, dim) && (k == 0 || kept < options.kept_energy * total)) kept += values[k++];
  if (!(total > 0.0)) k = 0;                                                         // a clip that never moves
  const Eigen::MatrixXd basis = eig.eigenvectors().rowwise().reverse().leftCols(k);  // dim x k
  const Eigen::MatrixXd coef = X * basis;                                            // frames x k
  for (int j = 0; j < k; ++j) {
    const double lo = coef.col(j).minCoeff(), hi = coef.col(j).maxCoeff();
    const double range = hi - lo > 0.0 ? hi - lo : 1.0;
    MeshVertices component(nc, 3);
    for (int c = 0; c < nc; ++c) {
      for (int a = 0; a < 3; ++a) component(c, a) = static_cast<float>(basis(3 * c + a, j));
    }
    MeshVertices field;  // vertex offsets per unit coefficient
    deformer.interpolate(component, &field);
    out.base += static_cast<float>(lo) * field;
    out.targets.push_back(static_cast<float>(range) * field);
    out.target_names.push_back("component" + std::to_string(j));
    for (std::size_t f = 0; f < frames.size(); ++f) out.weights[f].push_back(static_cast<float>((coef(f, j) - lo) / range));
  }
  return out;
}

void writeObj(const MeshVertices& v, const std::vector<std::array<int, 3>>& triangles, const std::string& path) {
  const std::string partial = path + ".partial";
  {
    std::ofstream out(partial);
    if (!out) throw std::runtime_error("cannot write OBJ file '" + path + "'");
    char line[96];
    for (Eigen::Index i = 0; i < v.rows(); ++i) {
      std::snprintf(line, sizeof line, "v %.6f %.6f %.6f\n", v(i, 0), v(i, 1), v(i, 2));
      out << line;
    }
    for (const auto& t : triangles) out << "f " << t[0] + 1 << ' ' << t[1] + 1 << ' ' << t[2] + 1 << '\n';
    if (!out) {
      std::remove(partial.c_str());
      throw std::runtime_error("cannot write OBJ file '" + path + "'");
    }
  }
  renameOver(partial, path);
}

}  // namespace core
}  // namespace mirror_mocap
