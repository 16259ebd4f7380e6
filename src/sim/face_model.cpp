#include "mirror_mocap/sim/face_model.h"

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include <cmath>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "mirror_mocap/sim/sim_data.h"

namespace mirror_mocap {
namespace sim {

TriangleMesh loadObj(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot open mesh file '" + path + "'");
  TriangleMesh mesh;
  std::string line;
  int line_no = 0;
  std::vector<std::array<int, 3>> raw;
  std::vector<int> raw_lines;
  while (std::getline(in, line)) {
    ++line_no;
    std::istringstream ls(line);
    std::string tag;
    ls >> tag;
    if (tag == "v") {
      Eigen::Vector3d v;
      if (!(ls >> v.x() >> v.y() >> v.z()) || !v.allFinite()) {
        throw std::runtime_error(path + ":" + std::to_string(line_no) + ": malformed vertex");
      }
      mesh.vertices.push_back(v);
    } else if (tag == "f") {
      std::vector<int> idx;
      std::string tok;
      while (ls >> tok) {
        try {
          idx.push_back(std::stoi(tok.substr(0, tok.find('/'))) - 1);
        } catch (const std::exception&) {
          throw std::runtime_error(path + ":" + std::to_string(line_no) + ": malformed face index '" + tok + "'");
        }
      }
      if (idx.size() < 3) throw std::runtime_error(path + ":" + std::to_string(line_no) + ": face with < 3 vertices");
      // Fan-triangulate polygons.
      for (size_t k = 1; k + 1 < idx.size(); ++k) {
        raw.push_back({idx[0], idx[k], idx[k + 1]});
        raw_lines.push_back(line_no);
      }
    }
  }
  const int n = static_cast<int>(mesh.vertices.size());
  for (size_t t = 0; t < raw.size(); ++t) {
    for (int v : raw[t]) {
      if (v < 0 || v >= n) {
        throw std::runtime_error(path + ":" + std::to_string(raw_lines[t]) + ": vertex index out of range");
      }
    }
  }
  mesh.triangles = std::move(raw);
  if (mesh.vertices.empty() || mesh.triangles.empty()) throw std::runtime_error("mesh file '" + path + "' is empty");
  return mesh;
}

void computeVertexNormals(const std::vector<Eigen::Vector3d>& vertices,
                          const std::vector<std::array<int, 3>>& triangles, std::vector<Eigen::Vector3d>* normals) {
  normals->assign(vertices.size(), Eigen::Vector3d::Zero());
  for (const auto& t : triangles) {
    // The cross product's length is twice the area: area weighting for free.
    const Eigen::Vector3d n = (vertices[t[1]] - vertices[t[0]]).cross(vertices[t[2]] - vertices[t[0]]);
    for (int v : t) (*normals)[v] += n;
  }
  for (auto& n : *normals) {
    const double len = n.norm();
    if (len > 0.0) n /= len;
  }
}

int FaceModel::anatomyVertex(const std::string& name) const {
  const auto it = anatomy.find(name);
  if (it == anatomy.end()) throw std::out_of_range("face model has no anatomical landmark '" + name + "'");
  return it->second;
}

namespace {

std::vector<int> readIntSeq(const cv::FileNode& node, const std::string& what, const std::string& file) {
  if (node.empty() || !node.isSeq()) throw std::runtime_error(file + ": missing list '" + what + "'");
  std::vector<int> out;
  for (const auto& v : node) out.push_back(static_cast<int>(v));
  return out;
}

}  // namespace

FaceModel loadFaceModel(const std::string& data_dir_in, double scale) {
  if (!(scale > 0.0) || !std::isfinite(scale)) throw std::runtime_error("face model scale must be positive");
  const std::string data_dir = data_dir_in.empty() ? dataDirectory() : data_dir_in;
  const std::string table_path = data_dir + "/face/landmarks.yaml";
  cv::FileStorage fs;
  try {
    fs.open(table_path, cv::FileStorage::READ);
  } catch (const cv::Exception& e) {
    throw std::runtime_error("cannot parse landmark table '" + table_path + "': " + e.what());
  }
  if (!fs.isOpened()) throw std::runtime_error("cannot open landmark table '" + table_path + "'");
  const cv::FileNode root = fs.root();
  const std::string mesh_file = static_cast<std::string>(root["mesh_file"]);
  if (mesh_file.empty()) throw std::runtime_error(table_path + ": missing 'mesh_file'");
  const double units = static_cast<double>(root["mesh_units_m"]);
  if (!(units > 0.0)) throw std::runtime_error(table_path + ": 'mesh_units_m' must be positive");
  const cv::FileNode centre_node = root["head_centre"];
  if (centre_node.empty() || centre_node.size() != 3) throw std::runtime_error(table_path + ": 'head_centre' needs 3 numbers");
  const Eigen::Vector3d centre(static_cast<double>(centre_node[0]), static_cast<double>(centre_node[1]),
                               static_cast<double>(centre_node[2]));

  FaceModel face;
  face.mesh = loadObj(data_dir + "/face/" + mesh_file);
  const int n = static_cast<int>(face.mesh.vertices.size());
  // Mesh axes (x = the person's left, y up, z out of the face) -> head frame (x right in the
  // image = the person's left, y down, z away from the camera): a rotation of 180 deg about x.
  for (auto& v : face.mesh.vertices) {
    const Eigen::Vector3d d = (v - centre) * units * scale;
    v = Eigen::Vector3d(d.x(), -d.y(), -d.z());
  }
  auto checkVertex = [&](int v, const std::string& what) {
    if (v < 0 || v >= n) throw std::runtime_error(table_path + ": vertex " + std::to_string(v) + " of '" + what + "' out of range");
    return v;
  };
  const cv::FileNode animface = root["animface"];
  if (animface.empty() || !animface.isMap()) throw std::runtime_error(table_path + ": missing map 'animface'");
  for (const auto& entry : animface) face.animface_landmarks[entry.name()] = checkVertex(static_cast<int>(entry), entry.name());
  const cv::FileNode anatomy = root["anatomy"];
  if (anatomy.empty() || !anatomy.isMap()) throw std::runtime_error(table_path + ": missing map 'anatomy'");
  for (const auto& entry : anatomy) face.anatomy[entry.name()] = checkVertex(static_cast<int>(entry), entry.name());
  const cv::FileNode heads = root["head_markers"];
  if (heads.empty() || !heads.isSeq()) throw std::runtime_error(table_path + ": missing list 'head_markers'");
  for (const auto& entry : heads) {
    const std::string name = static_cast<std::string>(entry["name"]);
    face.head_marker_vertices.emplace_back(name, checkVertex(static_cast<int>(entry["vertex"]), name));
  }
  for (int v : readIntSeq(root["eye_contours"], "eye_contours", table_path)) face.eye_contour_vertices.push_back(checkVertex(v, "eye_contours"));
  for (int v : readIntSeq(root["inner_lips"], "inner_lips", table_path)) face.inner_lip_vertices.push_back(checkVertex(v, "inner_lips"));

  // Triangles spanning an eye or the mouth opening (all corners on one contour) are not skin.
  std::vector<int> contour_id(n, 0);
  for (int v : face.eye_contour_vertices) contour_id[v] = 1;
  for (int v : face.inner_lip_vertices) contour_id[v] = 2;
  face.skin.resize(face.mesh.triangles.size());
  face.triangle_area.resize(face.mesh.triangles.size());
  for (size_t t = 0; t < face.mesh.triangles.size(); ++t) {
    const auto& tri = face.mesh.triangles[t];
    const int c = contour_id[tri[0]];
    // Eye contours of both eyes share id 1, but no triangle spans both eyes.
    face.skin[t] = !(c != 0 && contour_id[tri[1]] == c && contour_id[tri[2]] == c);
    const auto& v = face.mesh.vertices;
    face.triangle_area[t] = 0.5 * (v[tri[1]] - v[tri[0]]).cross(v[tri[2]] - v[tri[0]]).norm();
  }
  computeVertexNormals(face.mesh.vertices, face.mesh.triangles, &face.normals);
  return face;
}

}  // namespace sim
}  // namespace mirror_mocap
