// The face mesh that the capture drives, as the tools and the face animation nodelet set it up:
// the subject's scan or the package's generic face (the ICT neutral, data/ict_face) registered to
// the layout and driven by RBF (core/face_deformer.h), optionally retargeted onto another face
// (core/face_retarget.h) with correspondences from a YAML file of point pairs or, for two meshes
// of the ICT face's topology, its 68 landmark vertices ("ict").
#pragma once

#include <memory>
#include <string>

#include "mirror_mocap/core/face_deformer.h"
#include "mirror_mocap/core/face_retarget.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/types.h"

namespace mirror_mocap {
namespace sim {

struct FaceAnimationSetup {
  std::string face_mesh;                 // OBJ (head frame, metres); empty: the ICT neutral
  std::string target_mesh;               // OBJ (metres) to retarget onto; empty: none
  std::string target_landmarks = "ict";  // "ict" or a YAML file of point pairs (core::loadPointPairs)
  core::RbfDistance distance = core::RbfDistance::Geodesic;
  std::string data_dir;  // the package's data folder (default: sim::dataDirectory())
};

class FaceAnimator {
 public:
  // Throws std::runtime_error naming the file and the problem (unreadable or bad meshes, units,
  // registration residuals, too few or unregistrable correspondences).
  FaceAnimator(const FaceAnimationSetup& setup, const core::MarkerLayout& layout);

  // The output mesh (the target when retargeting, else the face) in the head frame.
  void deform(const core::MarkerFrame& markers, core::MeshVertices* vertices);
  // The deformer of the output mesh and its centres' displacements of the last frame.
  const core::FaceDeformer& output() const;
  const core::MeshVertices& lastCentreDisplacements() const { return displacements_; }
  // One line: the meshes, their sizes, the distance, the registration figures.
  const std::string& description() const { return description_; }

 private:
  std::unique_ptr<core::FaceDeformer> face_;
  std::unique_ptr<core::FaceRetargeter> retarget_;
  core::MeshVertices displacements_;
  std::string description_;
};

}  // namespace sim
}  // namespace mirror_mocap
