// Face animation as glTF 2.0 binary (.glb), written with tinygltf: one mesh (the neutral), its
// morph targets, and one animation of the morph weights over time (LINEAR), with the targets'
// names in mesh.extras.targetNames (as Blender's and three.js's importers read them).
//
// Axes: the head frame (x = the person's left, y down, z away from the camera, metres) maps to
// glTF's (x, -y, -z): y up, the face looking along +z, metres.
//
// Two sources of morph targets:
//   - a blendshape model: the ICT face's 53 ARKit-named shapes driven by the solved weights;
//   - a face driven by RBF (core/face_deformer.h): per clip, a compact set from the principal
//     components of the centres' displacements (the deformation is linear in them: target k =
//     W c_k). Each component's range over the clip is folded into the base mesh and the target,
//     so that every weight lies in 0..1.
#pragma once

#include <Eigen/Core>

#include <array>
#include <string>
#include <vector>

#include "mirror_mocap/core/face_deformer.h"

namespace mirror_mocap {
namespace core {

struct MorphAnimation {
  std::string name = "face";
  MeshVertices base;  // head frame, metres
  std::vector<std::array<int, 3>> triangles;
  std::vector<std::string> target_names;
  std::vector<MeshVertices> targets;        // per target: vertex offsets, head frame
  std::vector<double> times;                // seconds, strictly increasing
  std::vector<std::vector<float>> weights;  // [frame][target]
};

// Throws std::invalid_argument for inconsistent sizes or times, std::runtime_error when the file
// cannot be written (written to PATH.partial and renamed, so that no half file is left).
void writeGltfAnimation(const MorphAnimation& animation, const std::string& path);

struct CompactMorphOptions {
  int max_targets = 32;
  double kept_energy = 0.9999;  // of the centres' displacements (sum of squares)
};

// The RBF-driven clip as a compact morph animation: frames' centre displacements (each
// centres x 3) of `deformer`, with their stamps.
MorphAnimation compactMorphAnimation(const FaceDeformer& deformer, const std::vector<MeshVertices>& centre_displacements,
                                     const std::vector<double>& times,
                                     const CompactMorphOptions& options = CompactMorphOptions());

// Writes one OBJ (vertices in the head frame, metres; triangles) to `path`.
void writeObj(const MeshVertices& vertices, const std::vector<std::array<int, 3>>& triangles, const std::string& path);

}  // namespace core
}  // namespace mirror_mocap
