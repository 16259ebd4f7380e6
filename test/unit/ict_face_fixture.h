// The package's ICT face (data/ict_face), loaded once, for the face deformer's tests and benchmark.
#pragma once

#include "mirror_mocap/sim/ict_face.h"
#include "mirror_mocap/sim/ict_markers.h"

namespace mirror_mocap {
namespace test {

inline const sim::IctFace& ictFace() {
  static const sim::IctFace face = sim::loadIctFace(MIRROR_MOCAP_SOURCE_DIR "/data");
  return face;
}

// Count facial markers placed on it (with its head markers), once per count and seed.
template <int Count, unsigned Seed>
const sim::IctMarkers& ictMarkers() {
  static const sim::IctMarkers markers = sim::placeIctMarkers(ictFace(), Count, Seed);
  return markers;
}

}  // namespace test
}  // namespace mirror_mocap
