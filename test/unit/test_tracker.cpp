// Marker tracking against ground truth: identity, error, rectification on/off.
#include <gtest/gtest.h>

#include <cstdio>

#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/tracker.h"
#include "test_tracker_clip.h"

using namespace mirror_mocap::core;
using namespace tracker_clip;

namespace {
const std::string kRig = std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/rig.yaml";

void print(const char* what, const ClipReport& r) {
  std::printf(
      "[%s] frames %zu markers %zu: candidates/marker %.2f ghosts/marker %.2f | swaps %zu missing %zu | "
      "tracked RMS %.3f mm (%zu) estimated RMS %.3f mm (%zu, max %.2f mm) | false tracking %.2f %% conflicts %.2f %% "
      "estimated %.2f %% per frame | derailed at 10/50/100 %%: %.1f / %.1f / %.1f %% | %.3f ms/frame\n",
      what, r.frames, r.markers, r.candidates_per_marker, r.ghosts_per_marker, r.identity_swaps, r.missing_outputs,
      r.tracked_rms * 1e3, r.tracked, r.estimated_rms * 1e3, r.estimated, r.max_estimated_error * 1e3,
      100 * r.false_tracking_rate, 100 * r.conflict_rate, 100 * r.estimated_rate, 100 * derailedAt(r, 0.1),
      100 * derailedAt(r, 0.5), 100 * derailedAt(r, 1.0), 1e3 * r.seconds / std::max<std::size_t>(1, r.frames));
  for (std::size_t k = 0; k < r.swaps.size() && k < 20; ++k) {
    const auto& e = r.swaps[k];
    std::printf("  swap: frame %u marker %zu (closer to %zu) status %d error %.2f mm\n", e.frame, e.marker, e.other, e.status, e.error * 1e3);
  }
}
}  // namespace

TEST(TrackerClip, SyntheticTalkingFace) {
  const RigConfig rig = loadRig(kRig);
  const SyntheticFace face(300, 3);
  std::printf("min spacing %.2f mm\n", face.minSpacing() * 1e3);
  TrackerParams params;
  const ClipReport on = runClip(face.layout(), [&](std::uint32_t f) { return face.truth(f); }, 2700, rig, params, CandidateOptions());
  print("rectification on", on);
  params.rectification = false;
  const ClipReport off = runClip(face.layout(), [&](std::uint32_t f) { return face.truth(f); }, 2700, rig, params, CandidateOptions());
  print("rectification off", off);
}
