#include "mirror_mocap/sim/face_animation.h"

#include <cstdio>
#include <sstream>
#include <stdexcept>

#include "mirror_mocap/sim/face_model.h"
#include "mirror_mocap/sim/ict_face.h"

namespace mirror_mocap {
namespace sim {

FaceAnimator::FaceAnimator(const FaceAnimationSetup& setup, const core::MarkerLayout& layout) {
  std::ostringstream what;
  TriangleMesh face;
  std::vector<int> ict_landmarks;
  int ict_vertices = 0;
  {
    // The ICT face's landmarks (and, without a face mesh, its neutral).
    const IctFace ict = loadIctFace(setup.data_dir);
    ict_landmarks = ict.landmarks_68;
    ict_vertices = static_cast<int>(ict.face.mesh.vertices.size());
    face = setup.face_mesh.empty() ? ict.face.mesh : loadObj(setup.face_mesh);
  }
  const std::string face_name = setup.face_mesh.empty() ? std::string("the ICT face") : "'" + setup.face_mesh + "'";
  core::FaceDeformerOptions options;
  options.distance = setup.distance;
  try {
    face_ = std::make_unique<core::FaceDeformer>(face.vertices, face.triangles, layout, options);
  } catch (const std::invalid_argument& e) {
    throw std::runtime_error("face mesh " + face_name + ": " + e.what());
  }
  char line[256];
  std::snprintf(line, sizeof line, "%s (%zu vertices) on %d of %zu markers, %s distances, registration RMS %.2f mm",
                face_name.c_str(), face.vertices.size(), face_->numCentres(), layout.markers.size(),
                core::rbfDistanceName(setup.distance), 1e3 * face_->registrationRms());
  what << line;
  if (!setup.target_mesh.empty()) {
    const TriangleMesh target = loadObj(setup.target_mesh);
    std::vector<Eigen::Vector3d> source_vertices(face_->numVertices());
    for (int v = 0; v < face_->numVertices(); ++v) source_vertices[v] = face_->neutral().row(v).cast<double>().transpose();
    core::PointPairs pairs;
    if (setup.target_landmarks == "ict") {
      if (static_cast<int>(face.vertices.size()) != ict_vertices || static_cast<int>(target.vertices.size()) != ict_vertices) {
        throw std::runtime_error("target landmarks 'ict' need two meshes of the ICT face's topology (" +
                                 std::to_string(ict_vertices) + " vertices; face " + std::to_string(face.vertices.size()) +
                                 ", target '" + setup.target_mesh + "' " + std::to_string(target.vertices.size()) +
                                 "): give point pairs in a YAML file instead");
      }
      pairs = core::vertexPairs(ict_landmarks, source_vertices, target.vertices);
    } else {
      pairs = core::loadPointPairs(setup.target_landmarks, source_vertices, target.vertices);
    }
    core::FaceRetargetOptions retarget_options;
    retarget_options.target.distance = setup.distance;
    try {
      retarget_ = std::make_unique<core::FaceRetargeter>(layout, target.vertices, target.triangles, pairs, retarget_options);
    } catch (const std::invalid_argument& e) {
      throw std::runtime_error("target mesh '" + setup.target_mesh + "' with correspondences '" + setup.target_landmarks +
                               "': " + e.what());
    }
    std::snprintf(line, sizeof line, "; retargeted onto '%s' (%zu vertices, %zu correspondences, residual %.2f mm)",
                  setup.target_mesh.c_str(), target.vertices.size(), pairs.source.size(), 1e3 * retarget_->pairResidualRms());
    what << line;
  }
  description_ = what.str();
}

const core::FaceDeformer& FaceAnimator::output() const { return retarget_ ? retarget_->target() : *face_; }

void FaceAnimator::deform(const core::MarkerFrame& markers, core::MeshVertices* vertices) {
  if (retarget_) {
    core::FaceDeformer& target = retarget_->target();
    target.centreDisplacements(retarget_->carry(markers), &displacements_);
    target.deform(displacements_, vertices);
  } else {
    face_->centreDisplacements(markers, &displacements_);
    face_->deform(displacements_, vertices);
  }
}

}  // namespace sim
}  // namespace mirror_mocap
