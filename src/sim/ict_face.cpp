#include "mirror_mocap/sim/ict_face.h"

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <random>
#include <sstream>
#include <stdexcept>

#include "mirror_mocap/sim/facial_motion.h"
#include "mirror_mocap/sim/sim_data.h"

namespace mirror_mocap {
namespace sim {

int IctFace::expressionIndex(const std::string& name) const {
  for (size_t k = 0; k < expression_names.size(); ++k) {
    if (expression_names[k] == name) return static_cast<int>(k);
  }
  return -1;
}

void IctFace::deform(const std::vector<double>& weights, std::vector<Eigen::Vector3d>* vertices) const {
  *vertices = face.mesh.vertices;
  for (size_t k = 0; k < weights.size() && k < expressions.size(); ++k) {
    const double w = weights[k];
    if (w == 0.0) continue;
    const auto& o = expressions[k];
    for (size_t v = 0; v < vertices->size(); ++v) (*vertices)[v] += w * o[v];
  }
}

core::BlendshapeBasis IctFace::basis() const {
  core::BlendshapeBasis b;
  b.neutral = face.mesh.vertices;
  b.triangles = face.mesh.triangles;
  b.names = expression_names;
  b.offsets = expressions;
  b.identity_modes = identity_modes;
  return b;
}

void loadSparseOffsets(const std::string& path, int num_vertices, std::vector<std::string>* names,
                       std::vector<std::vector<Eigen::Vector3d>>* offsets) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot open offset file '" + path + "'");
  names->clear();
  offsets->clear();
  std::string line;
  int line_no = 0;
  long remaining = 0;
  auto fail = [&](const std::string& why) { throw std::runtime_error(path + ":" + std::to_string(line_no) + ": " + why); };
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty() || line[0] == '#') continue;
    if (remaining == 0) {
      std::istringstream ls(line);
      std::string tag, name;
      long count = -1;
      if (!(ls >> tag >> name >> count) || tag != "shape" || count < 0) fail("expected 'shape NAME COUNT'");
      names->push_back(name);
      offsets->emplace_back(num_vertices, Eigen::Vector3d::Zero());
      remaining = count;
      continue;
    }
    const char* p = line.c_str();
    char* end = nullptr;
    const long v = std::strtol(p, &end, 10);
    if (end == p) fail("expected 'vertex dx dy dz'");
    Eigen::Vector3d d;
    for (int k = 0; k < 3; ++k) {
      p = end;
      d[k] = std::strtod(p, &end);
      if (end == p) fail("expected 'vertex dx dy dz'");
    }
    if (v < 0 || v >= num_vertices) fail("vertex " + std::to_string(v) + " out of range");
    if (!d.allFinite()) fail("offset not finite");
    offsets->back()[v] = d;
    --remaining;
  }
  if (remaining != 0) fail("the last shape has fewer rows than its count");
  if (names->empty()) throw std::runtime_error("offset file '" + path + "' holds no shape");
}

namespace {

std::vector<int> readInts(const cv::FileNode& node, const std::string& what, const std::string& file, int n) {
  if (node.empty() || !node.isSeq()) throw std::runtime_error(file + ": missing list '" + what + "'");
  std::vector<int> out;
  for (const auto& v : node) {
    const int i = static_cast<int>(v);
    if (i < 0 || i >= n) throw std::runtime_error(file + ": vertex " + std::to_string(i) + " of '" + what + "' out of range");
    out.push_back(i);
  }
  return out;
}

}  // namespace

IctFace loadIctFace(const std::string& data_dir_in, double scale, const std::vector<double>& identity_weights) {
  if (!(scale > 0.0) || !std::isfinite(scale)) throw std::runtime_error("ICT face scale must be positive");
  const std::string dir = (data_dir_in.empty() ? dataDirectory() : data_dir_in) + "/ict_face";
  const std::string table_path = dir + "/landmarks.json";
  cv::FileStorage fs;
  try {
    fs.open(table_path, cv::FileStorage::READ);
  } catch (const cv::Exception& e) {
    throw std::runtime_error("cannot parse ICT landmark table '" + table_path + "': " + e.what());
  }
  if (!fs.isOpened()) throw std::runtime_error("cannot open ICT landmark table '" + table_path + "'");
  const cv::FileNode root = fs.root();
  const double units = static_cast<double>(root["mesh_units_m"]);
  if (!(units > 0.0)) throw std::runtime_error(table_path + ": 'mesh_units_m' must be positive");
  const cv::FileNode centre_node = root["head_centre"];
  if (centre_node.empty() || centre_node.size() != 3) throw std::runtime_error(table_path + ": 'head_centre' needs 3 numbers");
  const Eigen::Vector3d centre(static_cast<double>(centre_node[0]), static_cast<double>(centre_node[1]),
                               static_cast<double>(centre_node[2]));
  const std::string mesh_file = static_cast<std::string>(root["mesh_file"]);
  const std::string expr_file = static_cast<std::string>(root["expressions_file"]);
  const std::string id_file = static_cast<std::string>(root["identities_file"]);
  if (mesh_file.empty() || expr_file.empty() || id_file.empty()) {
    throw std::runtime_error(table_path + ": needs 'mesh_file', 'expressions_file' and 'identities_file'");
  }

  IctFace ict;
  FaceModel& face = ict.face;
  face.mesh = loadObj(dir + "/" + mesh_file);
  const int n = static_cast<int>(face.mesh.vertices.size());
  loadSparseOffsets(dir + "/" + expr_file, n, &ict.expression_names, &ict.expressions);
  std::vector<std::string> id_names;
  loadSparseOffsets(dir + "/" + id_file, n, &id_names, &ict.identity_modes);
  if (identity_weights.size() > ict.identity_modes.size()) {
    throw std::runtime_error("the ICT face has " + std::to_string(ict.identity_modes.size()) + " identity modes, " +
                             std::to_string(identity_weights.size()) + " weights given");
  }
  // Mesh axes (x = the person's left, y up, z out of the face, cm) -> head frame (x = the person's
  // left = the image's right, y down, z away from the camera, m): 180 deg about x.
  const double s = units * scale;
  auto toHead = [&](const Eigen::Vector3d& d) { return Eigen::Vector3d(s * d.x(), -s * d.y(), -s * d.z()); };
  for (int v = 0; v < n; ++v) {
    Eigen::Vector3d p = face.mesh.vertices[v];
    for (size_t k = 0; k < identity_weights.size(); ++k) p += identity_weights[k] * ict.identity_modes[k][v];
    face.mesh.vertices[v] = toHead(p - centre);
  }
  for (auto* set : {&ict.expressions, &ict.identity_modes}) {
    for (auto& shape : *set) {
      for (auto& d : shape) d = toHead(d);
    }
  }

  ict.landmarks_68 = readInts(root["landmarks_68"], "landmarks_68", table_path, n);
  const cv::FileNode heads = root["head_markers"];
  if (heads.empty() || !heads.isSeq()) throw std::runtime_error(table_path + ": missing list 'head_markers'");
  for (const auto& entry : heads) {
    const std::string name = static_cast<std::string>(entry["name"]);
    const int v = static_cast<int>(entry["vertex"]);
    if (name.empty() || v < 0 || v >= n) throw std::runtime_error(table_path + ": bad head marker entry '" + name + "'");
    face.head_marker_vertices.emplace_back(name, v);
  }
  face.eye_contour_vertices = readInts(root["eye_contours"], "eye_contours", table_path, n);
  face.inner_lip_vertices = readInts(root["inner_lips"], "inner_lips", table_path, n);
  const int face_area = static_cast<int>(root["face_area_vertices"]);
  if (face_area < 3 || face_area > n) throw std::runtime_error(table_path + ": 'face_area_vertices' out of range");
  // Markers go on the narrow face area; the rest of the cut (sides of the head, neck) is rendered
  // but carries none.
  face.skin.resize(face.mesh.triangles.size());
  face.triangle_area.resize(face.mesh.triangles.size());
  const auto& V = face.mesh.vertices;
  for (size_t t = 0; t < face.mesh.triangles.size(); ++t) {
    const auto& tri = face.mesh.triangles[t];
    face.skin[t] = tri[0] < face_area && tri[1] < face_area && tri[2] < face_area;
    face.triangle_area[t] = 0.5 * (V[tri[1]] - V[tri[0]]).cross(V[tri[2]] - V[tri[0]]).norm();
  }
  computeVertexNormals(face.mesh.vertices, face.mesh.triangles, &face.normals);
  // Anatomical names used elsewhere in the simulator, from the 68 landmarks (iBUG order).
  const auto& L = ict.landmarks_68;
  if (L.size() == 68) {
    face.anatomy = {{"nose_tip", L[30]},  {"nasion", L[27]},    {"mouth_corner_left", L[54]}, {"mouth_corner_right", L[48]},
                    {"upper_lip", L[51]}, {"lower_lip", L[57]}, {"lip_inner_upper", L[62]},   {"lip_inner_lower", L[66]},
                    {"chin", L[8]},       {"brow_left", L[24]}, {"brow_right", L[19]},        {"ear_left", L[16]},
                    {"ear_right", L[0]}};
  }
  return ict;
}

void applyIctIdentity(const IctFace& generic, const std::vector<double>& identity_weights, FaceModel* face) {
  if (identity_weights.size() > generic.identity_modes.size()) {
    throw std::runtime_error("the ICT face has " + std::to_string(generic.identity_modes.size()) + " identity modes, " +
                             std::to_string(identity_weights.size()) + " weights given");
  }
  std::vector<Eigen::Vector3d> src, dst;
  for (const auto& [name, v] : generic.face.anatomy) {
    const auto it = face->anatomy.find(name);
    if (it == face->anatomy.end()) continue;
    src.push_back(generic.face.mesh.vertices[v]);
    dst.push_back(face->mesh.vertices[it->second]);
  }
  if (src.size() < 6) {
    throw std::runtime_error("the face shares only " + std::to_string(src.size()) +
                             " anatomical landmarks with the ICT face (need >= 6) to take its identity");
  }
  const Similarity to_face = fitSimilarity(src, dst, true);
  const Eigen::Matrix3d offset_map = to_face.scale * to_face.R;
  const std::vector<Eigen::Vector3d>& ict_vertices = generic.face.mesh.vertices;
  std::vector<Eigen::Vector3d> aligned(ict_vertices.size()), offsets(ict_vertices.size(), Eigen::Vector3d::Zero());
  for (size_t v = 0; v < ict_vertices.size(); ++v) {
    aligned[v] = to_face.apply(ict_vertices[v]);
    for (size_t k = 0; k < identity_weights.size(); ++k) offsets[v] += identity_weights[k] * generic.identity_modes[k][v];
    offsets[v] = offset_map * offsets[v];
  }
  // Inverse-distance blend of the nearest ICT vertices: smooth where the two meshes' vertices interleave.
  constexpr int kNearest = 4;
  constexpr double kSoftening = 0.001;  // m
  for (Eigen::Vector3d& p : face->mesh.vertices) {
    std::array<std::pair<double, int>, kNearest> best;
    best.fill({std::numeric_limits<double>::infinity(), -1});
    for (size_t v = 0; v < aligned.size(); ++v) {
      const double d2 = (aligned[v] - p).squaredNorm();
      if (d2 >= best.back().first) continue;
      best.back() = {d2, static_cast<int>(v)};
      std::sort(best.begin(), best.end());
    }
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    double weight = 0.0;
    for (const auto& [d2, v] : best) {
      if (v < 0) continue;
      const double w = 1.0 / (std::sqrt(d2) + kSoftening);
      sum += w * offsets[v];
      weight += w;
    }
    if (weight > 0.0) p += sum / weight;
  }
  const auto& V = face->mesh.vertices;
  face->triangle_area.resize(face->mesh.triangles.size());
  for (size_t t = 0; t < face->mesh.triangles.size(); ++t) {
    const auto& tri = face->mesh.triangles[t];
    face->triangle_area[t] = 0.5 * (V[tri[1]] - V[tri[0]]).cross(V[tri[2]] - V[tri[0]]).norm();
  }
  computeVertexNormals(face->mesh.vertices, face->mesh.triangles, &face->normals);
}

std::vector<double> randomIdentityWeights(std::uint32_t seed, int count) {
  std::mt19937 rng(seed);
  std::normal_distribution<double> gauss(0.0, 1.0);
  std::vector<double> w(count);
  for (auto& x : w) x = gauss(rng);
  return w;
}

}  // namespace sim
}  // namespace mirror_mocap
