// Automatic initialisation of the marker layout from the first frames of a neutral face under slow
// head motion, when no layout file exists. In the head frame a real marker's candidate stays put,
// while a ghost (a wrong pairing of a frontal blob with another marker's mirror blob) moves as the
// head turns, because its position depends on where the two rays meet. So: cluster the same-colour
// candidates over the frames, keep the clusters seen in most frames with a small spread, suppress
// near-duplicates, and give them new ids. Head markers, which the head-pose stage needs before any
// of this (they define the head frame), come from a given head layout and keep their ids.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <vector>

#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/types.h"

namespace mirror_mocap {
namespace core {

struct AutoInitParams {
  int frames = 60;                   // frames to accumulate (2 s at 30 fps)
  double cluster_radius = 0.0015;    // a candidate joins a same-colour cluster this close, metres
  double min_support = 0.6;          // fraction of the frames a marker's cluster must be seen in
  double max_spread = 0.0006;        // RMS distance of a cluster's members from its mean, metres
  double min_separation = 0.004;     // two markers closer than this: only the better supported stays
  double head_match_radius = 0.004;  // a cluster this close to a given head marker is that marker
  std::uint32_t first_id = 100;      // ids of the new facial markers start here (after head ids)
};

// Throws std::invalid_argument naming the parameter.
void validateAutoInitParams(const AutoInitParams& params);

struct AutoInitStats {
  std::size_t frames = 0;
  std::size_t clusters = 0;            // all clusters formed
  std::size_t rejected_support = 0;    // seen in too few frames (mostly drifting ghosts)
  std::size_t rejected_spread = 0;     // too spread out
  std::size_t rejected_duplicate = 0;  // too close to a better-supported cluster
  std::size_t head_markers = 0;        // given head markers matched
  std::size_t facial_markers = 0;      // new facial markers
};

class AutoInitialiser {
 public:
  // `head_layout`: the rigid head markers (others in it are ignored); may be empty.
  explicit AutoInitialiser(const AutoInitParams& params, const MarkerLayout& head_layout = MarkerLayout());

  // Head-frame candidates of one frame.
  void addFrame(const CandidateFrame& frame);
  std::size_t frames() const { return frames_; }
  bool ready() const { return static_cast<int>(frames_) >= params_.frames; }

  // The layout found so far (head markers first, then facial markers ordered top to bottom, left
  // to right). Throws std::runtime_error when no marker qualifies.
  MarkerLayout layout(AutoInitStats* stats = nullptr) const;

 private:
  struct Cluster {
    std::uint8_t colour = 0;
    std::uint32_t count = 0;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    double sum_sq = 0.0;  // Σ ‖x‖²
    Eigen::Vector3d mean() const { return sum / count; }
    double spread() const;  // RMS distance from the mean
  };

  AutoInitParams params_;
  std::vector<MarkerSpec> head_markers_;
  std::vector<Cluster> clusters_;
  std::size_t frames_ = 0;
};

}  // namespace core
}  // namespace mirror_mocap
