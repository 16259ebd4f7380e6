// Initialisation from a 3D scan of the face (Lin & Ouhyoung 2005, Sect. 3.2, first approach):
//   1. n >= 4 pairs, each a frontal-view pixel of a marker in the first frame and the same point on
//      the scan, register the scan to the camera by Arun's least squares (the marker's 3D position is
//      its triangulated candidate; where its frontal blob has several, the combination with the
//      smallest residual is taken);
//   2. each frontal blob's ray is cast onto the registered scan; the hit is mirrored into each
//      mirror and projected, and the nearest blob of the same colour in that view within a
//      tolerance is its correspondence (only blobs in the frontal blob's mirrored epipolar band,
//      i.e. of its candidates, are considered; none where the scan hides the point from the
//      mirror); the candidate of that frontal/mirror pair gives the
//      marker's first-frame position.
// File of pairs (YAML, pixels and the scan's own units, metres):
//   pairs:
//     - {pixel: [312.5, 240.0], vertex: 1043}         # a vertex of the scan (as its file lists them)
//     - {pixel: [355.0, 241.5], point: [0.031, -0.012, 0.054]}  # or a point in the scan's frame
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <array>
#include <string>
#include <vector>

#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/types.h"

namespace mirror_mocap {
namespace core {

struct ScanMesh {
  std::vector<Eigen::Vector3d> vertices;  // the scan's own frame
  std::vector<std::array<int, 3>> triangles;
};

struct ScanPair {
  Eigen::Vector2d pixel = Eigen::Vector2d::Zero();  // frontal view of the first frame
  int vertex = -1;                                  // >= 0: this vertex of the scan
  Eigen::Vector3d point = Eigen::Vector3d::Zero();  // otherwise: this point, scan frame
};

// Throws std::runtime_error naming the file and key.
std::vector<ScanPair> loadScanPairs(const std::string& path);
void saveScanPairs(const std::vector<ScanPair>& pairs, const std::string& path, const std::string& comment = "");

// Throws InitialisationError unless the scan's extent is a face's in metres (0.05..0.6): one 100
// or 1000 times larger is named as centimetres or millimetres, with the factor to scale it by.
void checkScanUnits(const ScanMesh& scan, const std::string& source);

struct ScanOptions {
  double pair_pixel_tolerance = 6.0;    // px: a pair's pixel to its marker's frontal blob
  double max_registration_rms = 0.004;  // m: pairs registering worse are refused
  double match_tolerance = 4.0;         // px: the mirrored scan point to its mirror blob
  double edge_gap = 0.005;              // m: a frontal ray that misses the scan (past its edge, where
                                        // head markers sit) but passes this close to one of its
                                        // vertices is taken at that vertex's depth
  double occlusion_tolerance = 0.003;   // m: a scan point whose mirror ray meets the scan farther
                                        // from it than this is hidden in that mirror
};

struct ScanResult {
  Eigen::Isometry3d camera_from_scan = Eigen::Isometry3d::Identity();
  double registration_rms = 0.0;            // m
  std::vector<double> pair_residuals;       // m, per pair
  std::size_t frontal_blobs = 0, cast = 0;  // frontal blobs; of those, whose ray met the scan
  std::size_t matched = 0;                  // of those, with a mirror blob and its candidate
  MarkerLayout markers;                     // first-frame camera coordinates, ids from 0
  // Per marker: the frontal, left and right blob of the first frame (-1: none).
  std::vector<std::array<int, 3>> blobs;
};

// Throws InitialisationError (pairs that do not name a marker, do not register, a scan no ray meets).
ScanResult markersFromScan(const ScanMesh& scan, const std::vector<ScanPair>& pairs, const RigConfig& rig, const BlobFrame& blobs,
                           const CandidateFrame& candidates, const ScanOptions& options = {});

// Where the ray origin + s·direction (s > 0) first meets the mesh; false if nowhere.
bool castRay(const std::vector<Eigen::Vector3d>& vertices, const std::vector<std::array<int, 3>>& triangles,
             const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, Eigen::Vector3d* hit);

// The point of the ray origin + s·direction (s > 0) at the depth of the vertex nearest to it, when
// that vertex is within `gap` of it; false otherwise.
bool nearestOnRay(const std::vector<Eigen::Vector3d>& vertices, const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                  double gap, Eigen::Vector3d* point);

}  // namespace core
}  // namespace mirror_mocap
