// The simulated face as a 3D scanner would give it (Lin & Ouhyoung 2005, Sect. 3.2, first
// approach): the neutral mesh in a frame of its own, with Gaussian noise on every vertex, and the
// true pairs (a marker's frontal pixel in the first frame and its point on the scan) for tests.
#pragma once

#include <Eigen/Geometry>

#include <cstdint>
#include <string>
#include <vector>

#include "mirror_mocap/core/scan_registration.h"
#include "mirror_mocap/sim/simulator.h"

namespace mirror_mocap {
namespace sim {

struct FaceScanOptions {
  double noise_sigma = 0.001;  // m, per vertex coordinate
  int num_pairs = 6;           // markers seen directly and in a mirror in the first frame, spread out
  std::uint32_t seed = 1;      // noise and the scan's frame
};

struct FaceScan {
  core::ScanMesh mesh;                // scan frame, metres
  Eigen::Isometry3d scan_from_head;   // the scan's frame (truth)
  std::vector<core::ScanPair> pairs;  // points (scan frame, without noise)
  std::vector<std::uint32_t> pair_marker_ids;
};

// Throws std::invalid_argument for bad options or too few markers seen in the first frame.
FaceScan makeFaceScan(const Simulator& simulator, const FaceScanOptions& options);
// Writes the mesh as Wavefront OBJ (v / f lines, metres).
void writeObj(const core::ScanMesh& mesh, const std::string& path);

}  // namespace sim
}  // namespace mirror_mocap
