// The ICT face model (data/ict_face: ICT Face Model Light, MIT) as a linear blendshape face:
// vertices = neutral + sum_k identity_k * identity_mode_k + sum_i w_i * expression_i, with its 53
// ARKit-named expression shapes. Loaded into the head frame (sim/face_model.h), metres.
//
// The simulator's "--face ict" moves it by known weights; the blendshape solver
// (core/blendshape_solver.h) uses it as its basis. ARKit "_L" shapes act on the subject's left,
// which is +x in the head frame (the image's right).
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <string>
#include <vector>

#include "mirror_mocap/core/blendshape_solver.h"
#include "mirror_mocap/sim/face_model.h"

namespace mirror_mocap {
namespace sim {

struct IctFace {
  // Neutral (identity applied), head frame, metres; skin = the narrow face area (markers go
  // there); head markers, eye and inner-lip contours from data/ict_face/landmarks.json.
  FaceModel face;
  std::vector<std::string> expression_names;                 // ICT order (browDown_L .. noseSneer_R)
  std::vector<std::vector<Eigen::Vector3d>> expressions;     // [shape][vertex] offsets, head frame, m
  std::vector<std::vector<Eigen::Vector3d>> identity_modes;  // [mode][vertex], head frame, m
  std::vector<int> landmarks_68;                             // iBUG 68-point landmark vertices

  int expressionIndex(const std::string& name) const;  // -1 when absent
  // Neutral + sum w_i expressions_i (weights per expression_names; missing trailing ones 0).
  void deform(const std::vector<double>& weights, std::vector<Eigen::Vector3d>* vertices) const;
  // The solver's basis: this neutral, its triangles and the expression offsets.
  core::BlendshapeBasis basis() const;
};

// Loads data/ict_face from data_dir (default: sim::dataDirectory()). `scale` multiplies the face
// about the head centre; identity_weights (up to 12, w_k ~ N(0, 1)) shape another person.
// Throws std::runtime_error naming the file and line on any problem.
IctFace loadIctFace(const std::string& data_dir = "", double scale = 1.0, const std::vector<double>& identity_weights = {});

// Identity weights drawn from N(0, 1) with this seed (as upstream's sample_random.py draws them).
std::vector<double> randomIdentityWeights(std::uint32_t seed, int count = 12);

// Gives another face model (the MediaPipe face) the identity `identity_weights` of the ICT face
// model: the ICT face's identity offsets sum_k w_k mode_k, carried over to each vertex of `face`
// from its nearest ICT vertices after a similarity fit of the ICT face onto `face` by their shared
// anatomical landmarks (nose tip, nasion, lips, chin, brows, ears). Landmark, head-marker and
// contour vertices keep their indices, so markers go on the new face as on the default one.
// Normals and triangle areas are recomputed. Throws std::runtime_error with fewer than 6 shared
// landmarks or more weights than identity modes.
void applyIctIdentity(const IctFace& generic, const std::vector<double>& identity_weights, FaceModel* face);

// Reads a sparse offset file ("shape NAME COUNT" then COUNT lines "vertex dx dy dz"; '#' comments)
// into dense per-vertex offsets in the file's units and axes.
void loadSparseOffsets(const std::string& path, int num_vertices, std::vector<std::string>* names,
                       std::vector<std::vector<Eigen::Vector3d>>* offsets);

}  // namespace sim
}  // namespace mirror_mocap
