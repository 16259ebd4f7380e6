// Randomly drawn rigs: a camera and two mirrors placed as a user might set them up, for testing the
// pipeline on rigs other than the built-in one (simulate --random-rig SEED).
//
// Drawn per seed: the image size (720x480 or 1280x720), the focal length (500..800 px, square
// pixels, principal point at the image centre), a mild lens distortion, the head centre's distance
// from the camera (0.50..0.65 m) and per mirror its centre (x 0.14..0.20 m to the side, z
// 0.30..0.40 m) and width (0.18..0.26 m; 0.30 m high), the mirror turned so that it reflects the
// camera's ray onto the head, near its centre. The view borders and the face box follow from the
// face's markers swept over the simulated head motion's whole range: each border lies in the gap
// between a mirror's outline in the image and the frontal face, and the face box holds every
// marker position plus 3 cm. A draw where a mirror would hide the frontal face, a mirror shows
// too little of the face, or the face leaves the image is drawn again (from the same seed).
#pragma once

#include <array>
#include <cstdint>
#include <string>

#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/sim/simulator.h"

namespace mirror_mocap {
namespace sim {

struct RandomRig {
  core::RigConfig rig;
  double head_distance_m = 0.0;  // put into SimOptions::head_distance_m to simulate on the rig
  std::uint32_t seed = 0;
  int attempts = 0;  // draws until one held (1: the first)
  // Share of the facial markers each mirror shows (faces the mirror's virtual camera, inside the
  // mirror and the image) at the neutral pose; indexed left, right. Occlusion by the face itself
  // is not counted here.
  std::array<double, 2> mirror_coverage{{0.0, 0.0}};
  // Horizontal pixel gap between each mirror's outline and the frontal face over the head's whole
  // range of motion (left, right): where the view border lies, in its middle.
  std::array<double, 2> border_gap_px{{0.0, 0.0}};
};

// The least share of facial markers each mirror must show for a draw to hold.
constexpr double kMinMirrorCoverage = 0.3;

// Draws the rig of `seed` for the face, layout and head motion of `options` (face, identity,
// markers, seed of the layout, head rotation and translation amplitudes; its head distance is
// drawn, not read). Deterministic per seed and options. Throws std::runtime_error when no draw
// holds in 200 attempts (e.g. a head motion amplitude too large for any such rig).
RandomRig drawRandomRig(std::uint32_t seed, const SimOptions& options);

// One line of the drawn parameters: image, focal length, distortion, head distance, mirrors.
std::string describeRandomRig(const RandomRig& rig);

}  // namespace sim
}  // namespace mirror_mocap
