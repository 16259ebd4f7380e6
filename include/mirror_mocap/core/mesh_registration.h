// A face mesh registered to a marker layout (the blendshape solver's basis, the face deformer's
// mesh):
//   1. similarity by iterated closest points, each step an Umeyama fit of the mesh's closest
//      surface points to the layout markers (mesh -> layout: p' = s R p + t), from two starts (the
//      axes and origin as they are at the power of ten that matches the sizes, and centroids and
//      spreads matched; the start that ends nearer the markers wins); with identity modes, their
//      weights are fitted by least squares on the same correspondences;
//   2. every marker attached to its closest point on the registered mesh (triangle + barycentric
//      weights) when within max_attach_distance;
//   3. a biharmonic RBF warp (core/rbf.h) carries each attached closest point onto its marker, so
//      that the warped mesh passes through every attached marker.
#pragma once

#include <Eigen/Core>

#include <array>
#include <string>
#include <vector>

#include "mirror_mocap/core/blendshape_solver.h"  // MeshPoint, closestPointOnTriangle

namespace mirror_mocap {
namespace core {

// Closest surface points by way of the nearest vertices and their incident triangles (the mesh is
// dense compared with a marker's distance from it after the first registration steps). Keeps
// references to the vertices and triangles.
class ClosestPointFinder {
 public:
  ClosestPointFinder(const std::vector<Eigen::Vector3d>& vertices, const std::vector<std::array<int, 3>>& triangles);
  MeshPoint find(const Eigen::Vector3d& q) const;

 private:
  const std::vector<Eigen::Vector3d>& vertices_;
  const std::vector<std::array<int, 3>>& triangles_;
  std::vector<std::vector<int>> incident_;
};

// to ~ s R from + t (Umeyama 1991): the rotation of the Kabsch fit of the centred points, then
// s = sum b_i . R a_i / sum |a_i|^2 over the centred points. ok = false for degenerate points.
struct SimilarityFit {
  bool ok = false;
  double scale = 1.0;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
};
SimilarityFit fitUmeyama(const std::vector<Eigen::Vector3d>& from, const std::vector<Eigen::Vector3d>& to);

struct MeshRegistrationOptions {
  int iterations = 30;
  double max_attach_distance = 0.015;  // layout units: farther markers are not on the mesh
};

struct MeshRegistration {
  bool ok = false;     // false: no start of the closest-point iteration converged to a finite fit
  double scale = 1.0;  // layout units per mesh unit
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  std::vector<double> identity_weights;     // per identity mode
  std::vector<Eigen::Vector3d> registered;  // s R (neutral + identity) + t, layout frame
  std::vector<MeshPoint> attachments;       // per marker, on `registered`
  std::vector<bool> attached;               // per marker
  int num_attached = 0;
  double rms = 0.0;                     // attached markers to the registered mesh
  std::vector<Eigen::Vector3d> warped;  // `registered` warped through the attached markers
  std::string units_note;               // non-empty when the scale says other units
};

// Throws std::invalid_argument for an empty or inconsistent mesh or markers, or degenerate sizes.
// warp = false leaves `warped` empty.
MeshRegistration registerMeshToMarkers(const std::vector<Eigen::Vector3d>& neutral,
                                       const std::vector<std::array<int, 3>>& triangles,
                                       const std::vector<std::vector<Eigen::Vector3d>>& identity_modes,
                                       const std::vector<Eigen::Vector3d>& markers, const MeshRegistrationOptions& options,
                                       bool warp = true);

}  // namespace core
}  // namespace mirror_mocap
