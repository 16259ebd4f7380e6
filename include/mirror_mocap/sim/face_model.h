// The simulator's face: the MediaPipe canonical face mesh (data/face, Apache-2.0) in the head
// frame, with its named landmarks (data/face/landmarks.yaml).
//
// Head frame: metres, camera axes at the neutral pose (x towards the image's right = the
// person's left, y down, z away from the camera), origin at the head centre (between the ears,
// behind the tragus), so the face looks towards -z.
#pragma once

#include <Eigen/Core>

#include <array>
#include <map>
#include <string>
#include <vector>

namespace mirror_mocap {
namespace sim {

struct TriangleMesh {
  std::vector<Eigen::Vector3d> vertices;
  std::vector<std::array<int, 3>> triangles;  // counter-clockwise seen from outside (normals point out)
};

// Reads the vertices ("v x y z") and triangles ("f a b c", 1-based, v/vt allowed) of an OBJ file.
// Throws std::runtime_error naming the file and line on a malformed entry or an index out of range.
TriangleMesh loadObj(const std::string& path);

// Area-weighted unit vertex normals.
void computeVertexNormals(const std::vector<Eigen::Vector3d>& vertices, const std::vector<std::array<int, 3>>& triangles,
                          std::vector<Eigen::Vector3d>* normals);

struct FaceModel {
  TriangleMesh mesh;                     // head frame, metres
  std::vector<Eigen::Vector3d> normals;  // neutral vertex normals (outward)
  std::vector<bool> skin;                // per triangle: facial skin (false: eye or mouth opening)
  std::vector<double> triangle_area;     // m^2
  // AnimFace marker name -> mesh vertex (the landmark table).
  std::map<std::string, int> animface_landmarks;
  // Rigid head-marker name -> mesh vertex (ears/temples, nasion, nose column, forehead edges).
  std::vector<std::pair<std::string, int>> head_marker_vertices;
  // Named anatomical vertices the expression fields are built from (mouth corners, brows, ...).
  std::map<std::string, int> anatomy;
  // Vertices on the eye and inner-lip contours (markers keep clear of them).
  std::vector<int> eye_contour_vertices;
  std::vector<int> inner_lip_vertices;

  // Vertex index of a named anatomical landmark; throws std::out_of_range naming it.
  int anatomyVertex(const std::string& name) const;
  const Eigen::Vector3d& anatomyPoint(const std::string& name) const { return mesh.vertices[anatomyVertex(name)]; }
};

// The landmark table (data/face/landmarks.yaml) as written: vertex numbers are 0-based mesh
// vertex indices, positions in mesh coordinates and units.
struct LandmarkTable {
  std::string mesh_file;                                  // beside the table
  double mesh_units_m = 0.0;                              // metres per mesh unit
  Eigen::Vector3d head_centre = Eigen::Vector3d::Zero();  // mesh coordinates
  std::vector<std::pair<std::string, int>> head_markers;  // name -> vertex, in file order
  std::map<std::string, int> anatomy;
  std::map<std::string, int> animface;
  std::vector<int> eye_contours;
  std::vector<int> inner_lips;
};
// Reads a landmark table; throws std::runtime_error naming the file and the key on any problem
// (vertex numbers are checked against the mesh by loadFaceModel).
LandmarkTable loadLandmarkTable(const std::string& path);

// Loads data/face (mesh + landmarks.yaml) from `data_dir` (default: sim::dataDirectory()).
// `scale` multiplies the mesh (1.0 = the canonical mesh's own, adult-sized dimensions).
// Throws std::runtime_error naming the file on any problem.
FaceModel loadFaceModel(const std::string& data_dir = "", double scale = 1.0);

}  // namespace sim
}  // namespace mirror_mocap
