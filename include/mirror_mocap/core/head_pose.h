// Head pose from the rigid head markers (Lin & Ouhyoung 2005, Sect. 5.1, steps 3-7).
//
// Per frame:
//   1. predict (rx, ry, rz, tx, ty, tz) with six adaptive position-velocity Kalman filters
//      (core/kalman.h) and build the predicted pose T^- = [Rz Ry Rx | t] (camera <- head);
//   2. predict each head marker ms_i^- = T^- ms_i(neutral) and take the nearest same-colour
//      candidate within search_radius (d_srch);
//   3. keep the largest subset of matched head markers whose pairwise distances all agree with the
//      neutral layout within rigidity_tolerance (a majority consensus: a false candidate disagrees
//      with the others);
//   4. fit R, t on the valid ones (Kabsch/Arun, >= min_markers); drop the marker whose
//      leave-one-out residual (distance from the pose fitted to the others) exceeds
//      max_marker_residual, refit, repeat; look again for missing head markers near the
//      fitted pose (a ghost nearer to the prediction may have hidden the true candidate);
//   5. extract the angles (continuous with the prediction) and update the filters.
// Status: Measured (a fit this frame); Predicted (no fit: the pose is the filter's prediction, for
// at most max_frames_without_fit frames); Lost (after that, or before the first fit: pose NaN, the
// filters are cleared, nothing stale is reported).
// Acquisition ("full search", no prediction): on the first frame, when lost, and when the local
// search has failed acquire_after_misses frames in a row. Hypotheses come from triples of head
// markers and triples of same-colour candidates whose pairwise distances match the layout; the
// hypothesis explaining the most head markers (then the lowest residual) wins, and it needs at
// least min_markers_acquire of them. Seeds are first the 3-view candidates, compact triangles
// first; only when no hypothesis explains all head markers but one, all candidates, widest
// triangles first. Each pass stops after max_acquire_tests distance tests (dense layouts: the search grows
// with the cube of the candidates per colour). The filters restart at an acquired pose.
// A stamp that does not increase (a rosbag loop) resets the estimator.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <array>
#include <cstdint>
#include <vector>

#include "mirror_mocap/core/kalman.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rigid_transform.h"
#include "mirror_mocap/core/types.h"

namespace mirror_mocap {
namespace core {

enum class HeadPoseStatus : std::uint8_t { Measured = 0, Predicted = 1, Lost = 2 };
const char* headPoseStatusName(HeadPoseStatus s);

// Order of the six filtered parameters.
enum HeadPoseAxis : int { kRx = 0, kRy = 1, kRz = 2, kTx = 3, kTy = 4, kTz = 5 };
constexpr int kNumHeadPoseAxes = 6;

struct HeadPoseParams {
  double search_radius = 0.010;        // d_srch, m: head marker to its predicted position
  double rigidity_tolerance = 0.002;   // m: |d_ij - d_ij(neutral)| allowed between valid head markers
  double max_marker_residual = 0.0015;  // m: a head marker further from the fitted pose is dropped
  int min_markers = 3;                 // valid head markers needed for a fit
  int min_markers_acquire = 5;         // head markers a full-search hypothesis must explain (capped at
                                       // the number of head markers): with no prediction to go by,
                                       // fewer would let chance patterns of facial markers and
                                       // ghosts pass for the head
  double acquire_tolerance = 0.0015;   // m: distance and inlier tolerance of the full search
  int max_frames_without_fit = 15;     // Predicted for at most this many frames, then Lost
  int acquire_after_misses = 1;        // full search after this many frames without a local fit
  int max_acquire_triples = 35;        // head marker triples tried by a full search (all of 7)
  long max_acquire_tests = 50000000;   // distance tests each pass of a full search may spend (bounds
                                       // a frame's time): past them it gives up until the next frame

  // Filters: one per axis, radians for rx..rz, metres for tx..tz. Defaults: the paper's Table 2 in
  // SI (see defaultHeadPoseFilters()).
  std::array<ConstantVelocityKalmanParams, kNumHeadPoseAxes> filters;
  HeadPoseParams();
};

// Table 2 (1 frame = 1/29.97 s): measurement noise variances 0.684, 0.858, 0.985 degree^2 and
// 1.00, 1.00, 1.56 mm^2; variances of velocity change per frame 43.77, 24.62, 2.736
// (degree/frame)^2 and 27 (mm/frame)^2 on each translation axis. Converted to rad^2, m^2 and the
// spectral density q (processNoiseDensityFromVelocityChange). Adaptive noise on, gate off.
std::array<ConstantVelocityKalmanParams, kNumHeadPoseAxes> defaultHeadPoseFilters();

struct HeadPoseEstimate {
  double stamp = 0.0;
  std::uint32_t frame = 0;
  HeadPoseStatus status = HeadPoseStatus::Lost;
  // Filtered pose, camera <- head (p_camera = R p_head + t). NaN when Lost.
  Eigen::Isometry3d pose;
  Eigen::Vector3d angles;           // (rx, ry, rz), radians, R = Rz Ry Rx; NaN when Lost
  Eigen::Vector3d angular_rates;    // d/dt of the angles, rad/s; NaN when Lost
  Eigen::Vector3d linear_velocity;  // m/s; NaN when Lost
  // This frame's raw rigid fit (NaN pose when there was none): what the filters were given.
  bool has_fit = false;
  Eigen::Isometry3d measured_pose;
  double fit_rms = 0.0;  // m; NaN without a fit
  bool acquired = false;      // the fit came from a full search (the filters restarted)
  long acquire_tests = 0;     // candidate distance tests of this frame's full search (0: none ran)
  bool was_reset = false;     // the stamp did not increase: everything restarted
  int num_head_markers = 0;
  int num_matched = 0;        // head markers with a candidate near the prediction
  int num_valid = 0;          // head markers used in the fit
  int frames_without_fit = 0;
  // Per head marker (in MarkerLayout::headMarkerIndices() order): the candidate index used in the
  // fit, or -1.
  std::vector<int> marker_candidate;
  // The filters' current (adapted) noise, per axis.
  std::array<double, kNumHeadPoseAxes> measurement_variance{};
  std::array<double, kNumHeadPoseAxes> process_noise_density{};
};

class CandidateGrid;

class HeadPoseEstimator {
 public:
  // Throws std::invalid_argument naming the field for bad parameters, or when the layout has fewer
  // than 3 head markers (or fewer than min_markers).
  explicit HeadPoseEstimator(const MarkerLayout& layout, const HeadPoseParams& params = HeadPoseParams());

  HeadPoseEstimate process(const CandidateFrame& frame);
  // Forget everything: the next frame acquires from scratch.
  void reset();

  bool tracking() const { return tracking_; }
  const HeadPoseParams& params() const { return params_; }
  // Layout indices of the head markers.
  const std::vector<int>& headMarkerIndices() const { return head_; }

 private:
  struct Match {
    std::vector<int> candidate;  // per head marker, -1 if none
    RigidFit fit;
    int valid = 0;
    int matched = 0;
    long tests = 0;  // distance tests a full search spent
  };

  Match localSearch(const CandidateFrame& frame, const Eigen::Isometry3d& predicted) const;
  Match acquire(const CandidateFrame& frame) const;
  // The triple search of acquire() over the given candidates per colour, until a hypothesis
  // explains every head marker, `enough` of them after a whole triple, or `budget` distance tests
  // are spent. Keeps the best hypothesis in `best`.
  void searchTriples(const CandidateFrame& frame, const CandidateGrid& grid, const std::vector<std::array<int, 3>>& triples,
                     const std::vector<std::vector<int>>& by_colour, int enough, long budget, Match& best,
                     long& spent) const;
  // Consensus, fit, residual pruning and re-search near the fit, starting from matched candidates.
  void consolidate(const CandidateFrame& frame, Match& m, const CandidateGrid* grid = nullptr) const;
  // The nearest candidate of the head marker's colour within radius of p, not taken; through the
  // grid of the frame's candidates when given.
  int nearestCandidate(const CandidateFrame& frame, int head, const Eigen::Vector3d& p, double radius,
                       const std::vector<int>& taken, const CandidateGrid* grid = nullptr) const;
  void restartFilters(const Eigen::Vector3d& angles, const Eigen::Vector3d& t);
  void fillFilterOutputs(HeadPoseEstimate& out) const;

  MarkerLayout layout_;
  HeadPoseParams params_;
  std::vector<int> head_;                 // layout indices
  std::vector<Eigen::Vector3d> neutral_;  // per head marker, head frame
  std::vector<std::uint8_t> colour_;      // per head marker
  Eigen::MatrixXd neutral_distance_;      // head marker pairwise distances
  std::vector<std::array<int, 3>> triples_;  // acquisition order: widest triangles first
  std::vector<std::array<int, 3>> compact_triples_;  // the 3-view seeds' order: shortest longest side first

  std::array<ConstantVelocityKalman, kNumHeadPoseAxes> filters_;
  bool tracking_ = false;
  bool has_stamp_ = false;
  double last_stamp_ = 0.0;
  int frames_without_fit_ = 0;
};

// The candidates re-expressed in the head frame, p_head = T^-1 p_camera (head motion removed);
// blob indices, colours and residuals are kept.
CandidateFrame toHeadFrame(const CandidateFrame& frame, const Eigen::Isometry3d& camera_from_head);

}  // namespace core
}  // namespace mirror_mocap
