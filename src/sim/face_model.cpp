#include "mirror_mocap/sim/face_model.h"

#include <Eigen/Geometry>

#include <cmath>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "mirror_mocap/core/yaml_io.h"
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

void computeVertexNormals(const std::vector<Eigen::Vector3d>& vertices, const std::vector<std::array<int, 3>>& triangles,
                          std::vector<Eigen::Vector3d>* normals) {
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

LandmarkTable loadLandmarkTable(const std::string& path) {
  const core::YamlFileReader r("landmark table", path);
  const YAML::Node& root = r.root();
  r.onlyKeys(root, "",
             {"mesh_file", "mesh_units_m", "head_centre", "head_markers", "anatomy", "animface", "eye_contours", "inner_lips"});
  const int max_vertex = std::numeric_limits<int>::max();
  LandmarkTable t;
  t.mesh_file = r.string(root["mesh_file"], "mesh_file");
  if (t.mesh_file.empty()) r.fail(root["mesh_file"], "mesh_file", "empty");
  t.mesh_units_m = r.number(root["mesh_units_m"], "mesh_units_m");
  if (!(t.mesh_units_m > 0.0)) r.fail(root["mesh_units_m"], "mesh_units_m", "must be positive");
  t.head_centre = r.vec3(root["head_centre"], "head_centre");
  const YAML::Node heads = root["head_markers"];
  r.sequence(heads, "head_markers");
  for (std::size_t i = 0; i < heads.size(); ++i) {
    const std::string key = "head_markers[" + std::to_string(i) + "]";
    r.onlyKeys(heads[i], key, {"name", "vertex"});
    t.head_markers.emplace_back(r.string(heads[i]["name"], key + ".name"),
                                static_cast<int>(r.integer(heads[i]["vertex"], key + ".vertex", 0, max_vertex)));
  }
  for (const auto& [name, table] : {std::pair<std::string, std::map<std::string, int>*>{"anatomy", &t.anatomy},
                                    std::pair<std::string, std::map<std::string, int>*>{"animface", &t.animface}}) {
    if (!r.has(root, name)) r.fail(name, "missing (a map of name: vertex)");
    const YAML::Node map = root[name];
    if (!map.IsMap()) r.fail(map, name, "not a map of name: vertex");
    for (const auto& kv : map) {
      const std::string& entry = kv.first.Scalar();
      (*table)[entry] = static_cast<int>(r.integer(kv.second, name + "." + entry, 0, max_vertex));
    }
  }
  for (const auto& [name, list] : {std::pair<std::string, std::vector<int>*>{"eye_contours", &t.eye_contours},
                                   std::pair<std::string, std::vector<int>*>{"inner_lips", &t.inner_lips}}) {
    const YAML::Node seq = root[name];
    r.sequence(seq, name);
    for (std::size_t i = 0; i < seq.size(); ++i)
      list->push_back(static_cast<int>(r.integer(seq[i], name + "[" + std::to_string(i) + "]", 0, max_vertex)));
  }
  return t;
}

FaceModel loadFaceModel(const std::string& data_dir_in, double scale) {
  if (!(scale > 0.0) || !std::isfinite(scale)) throw std::runtime_error("face model scale must be positive");
  const std::string data_dir = data_dir_in.empty() ? dataDirectory() : data_dir_in;
  const std::string table_path = data_dir + "/face/landmarks.yaml";
  const LandmarkTable table = loadLandmarkTable(table_path);
  const double units = table.mesh_units_m;
  const Eigen::Vector3d& centre = table.head_centre;
  const std::string& mesh_file = table.mesh_file;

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
    if (v < 0 || v >= n)
      throw std::runtime_error(table_path + ": vertex " + std::to_string(v) + " of '" + what + "' out of range");
    return v;
  };
  for (const auto& [name, v] : table.animface) face.animface_landmarks[name] = checkVertex(v, name);
  for (const auto& [name, v] : table.anatomy) face.anatomy[name] = checkVertex(v, name);
  for (const auto& [name, v] : table.head_markers) face.head_marker_vertices.emplace_back(name, checkVertex(v, name));
  for (int v : table.eye_contours) face.eye_contour_vertices.push_back(checkVertex(v, "eye_contours"));
  for (int v : table.inner_lips) face.inner_lip_vertices.push_back(checkVertex(v, "inner_lips"));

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
