// Even marker placement on the facial skin and colour-class assignment.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <random>
#include <vector>

#include "mirror_mocap/sim/face_model.h"

namespace mirror_mocap {
namespace sim {

// A point on the mesh surface: triangle and barycentric weights of its corners.
struct SurfacePoint {
  int triangle = -1;
  Eigen::Vector3d barycentric = Eigen::Vector3d(1.0, 0.0, 0.0);
  Eigen::Vector3d position = Eigen::Vector3d::Zero();  // neutral, head frame
};

struct PlacementOptions {
  int candidates = 12000;                  // dense random samples the markers are chosen from
  double eye_clearance_m = 0.004;          // keep off the eye openings
  double lip_clearance_m = 0.0015;         // keep off the inner lip line
  double head_marker_clearance_m = 0.008;  // facial markers keep this far from head markers
};

// Chooses `count` facial markers spread evenly over the skin triangles: farthest-point sampling
// over area-weighted random surface samples, seeded with the fixed points (the head markers) so
// that facial markers keep clear of them. Deterministic for a given rng state.
std::vector<SurfacePoint> placeFacialMarkers(const FaceModel& face, int count, const std::vector<Eigen::Vector3d>& fixed_points,
                                             const PlacementOptions& options, std::mt19937& rng);

// Colour classes so that markers of one class are as far apart as possible: greedy max-min
// assignment in the given order, then local moves that raise a marker's nearest same-class
// distance while class sizes stay within 10 % of count/num_classes.
std::vector<std::uint8_t> assignColourClasses(const std::vector<Eigen::Vector3d>& positions, int num_classes);

// Smallest distance between two markers of the same class (infinity when no class has two).
double minSameClassDistance(const std::vector<Eigen::Vector3d>& positions, const std::vector<std::uint8_t>& classes);
// Smallest distance between any two markers.
double minPairDistance(const std::vector<Eigen::Vector3d>& positions);

}  // namespace sim
}  // namespace mirror_mocap
