// Head pose from the rigid head markers (Lin & Ouhyoung 2005, Sect. 5.1, steps 3-7), made robust so
// that no single wrong candidate moves the head.
//
// Per frame:
//   1. predict (rx, ry, rz, tx, ty, tz) with six adaptive position-velocity Kalman filters
//      (core/kalman.h) and build the predicted pose T^- = [Rz Ry Rx | t] (camera <- head);
//   2. predict each head marker ms_i^- = T^- ms_i(neutral) and take the nearest same-colour
//      candidate within its search radius: search_radius (d_srch), widened to search_sigma times
//      the predicted marker's standard deviation (from the filters' covariance) up to
//      max_search_radius, so that the search follows the prediction's uncertainty;
//   3. RANSAC over the matched head markers: fit every well-spread triple of them and keep the
//      inliers (within max_marker_residual) of the triple nearest to the prediction among those
//      explaining all but one of the most, so that wrong candidates that agree with one another
//      cannot outvote the head; then score them against the layout's rigid geometry: keep the largest subset
//      whose pairwise distances all agree with the neutral layout within rigidity_tolerance (a
//      false candidate disagrees with the others; of equally large subsets, the one nearest to
//      the prediction);
//   4. fit R, t on them (Kabsch/Arun) and prune by all-but-one subsets: fit every subset that
//      leaves one head marker out (two from 6 head markers on, so that two wrong candidates cannot
//      shield each other), take the subset that fits best (lowest RMS), and drop the left-out
//      marker furthest from that subset's pose when it lies further than max_marker_residual;
//      repeat; look again for missing head markers near the fitted pose (a ghost nearer to the
//      prediction may have hidden the true candidate). A head marker with no good candidate is
//      missing; the fit needs min_markers of them spanning a triangle at least min_spread high;
//   5. check the fit: its RMS (max_fit_rms), its Mahalanobis distance from the prediction with the
//      innovation covariance S = P^- + R of each axis, R at least Table 2's (gate_sigma; a fit from trusted_markers or
//      more passes whatever the prediction: so many agreeing head markers are the head, however
//      fast it moved), and, for a fit from fewer than trusted_markers, the support of the facial
//      candidates: the share of the layout's facial markers with a same-colour candidate within
//      support_radius of where the pose puts them (min_support) — where each was last seen (head
//      frame, followed after every accepted fit), since an expression moves them from the neutral
//      layout. A rejected fit is not given to
//      the filters: the pose is the prediction (Predicted, fit_rejected says why);
//   6. extract the angles (continuous with the prediction) and update the filters.
// Status: Measured (an accepted fit this frame); Predicted (no accepted fit: the pose is the
// filter's prediction, for at most max_frames_without_fit frames, pulled onto the face each frame:
// the filters are updated with facialFit() of the prediction, as a constant-velocity prediction
// would carry the last velocity error on while the head keeps turning); Lost (after that, when the
// predicted pose has too little facial support for max_unsupported_frames frames, or before the
// first fit: pose NaN, the filters are cleared, nothing stale is reported; the next frame runs the
// full search).
// Acquisition ("full search", no prediction): on the first frame, when lost, and when the local
// search has failed acquire_after_misses frames in a row. Hypotheses come from triples of head
// markers and triples of same-colour candidates whose pairwise distances match the layout; the
// hypothesis explaining the most head markers (then the lowest residual) wins, and it needs at
// least min_markers_acquire of them. Seeds are first the 3-view candidates, compact triangles
// first; only when no hypothesis explains all head markers but one, all candidates, widest
// triangles first. Each pass stops after max_acquire_tests distance tests (dense layouts: the search grows
// with the cube of the candidates per colour). When no hypothesis explains min_markers_acquire head
// markers (mirrors or image edges that cut off the sides of the head), those of min_markers or
// more are judged by the face: the one with the most facial support wins, with min_support at
// least. The filters restart at an acquired pose.
// A stamp that does not increase (a rosbag loop) resets the estimator.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <array>
#include <cstdint>
#include <vector>

#include "mirror_mocap/core/candidate_grid.h"
#include "mirror_mocap/core/head_pose_facial_index.h"
#include "mirror_mocap/core/kalman.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/rigid_transform.h"
#include "mirror_mocap/core/types.h"

namespace mirror_mocap {
namespace core {

enum class HeadPoseStatus : std::uint8_t { Measured = 0, Predicted = 1, Lost = 2 };
const char* headPoseStatusName(HeadPoseStatus s);

// Why a frame has no accepted fit (None: it has one, or no fit was attempted).
enum class HeadFitRejection : std::uint8_t {
  None = 0,
  TooFewMarkers = 1,    // fewer than min_markers consistent head markers near the prediction
  NotSpread = 2,        // the head markers left span too thin a triangle (min_spread)
  HighResidual = 3,     // fit RMS above max_fit_rms
  Gate = 4,             // too far from the prediction for its innovation covariance (gate_sigma)
  NoFacialSupport = 5,  // the facial candidates do not agree with the pose (min_support)
};
const char* headFitRejectionName(HeadFitRejection r);

// Order of the six filtered parameters.
enum HeadPoseAxis : int { kRx = 0, kRy = 1, kRz = 2, kTx = 3, kTy = 4, kTz = 5 };
constexpr int kNumHeadPoseAxes = 6;

struct HeadPoseParams {
  double search_radius = 0.010;         // d_srch, m: head marker to its predicted position (at least)
  double search_sigma = 4.0;            // the radius widens to this many predicted standard deviations
  double max_search_radius = 0.030;     // m: ... but no further
  double rigidity_tolerance = 0.002;    // m: |d_ij - d_ij(neutral)| allowed between valid head markers
  double max_marker_residual = 0.0015;  // m: a head marker further from the fitted pose is dropped
  int min_markers = 3;                  // valid head markers needed for a fit
  double min_spread = 0.01;             // m: the valid head markers must span a triangle this high
  double max_fit_rms = 0.001;           // m: a fit with a higher residual RMS is rejected
  double gate_sigma = 5.0;              // Mahalanobis gate of a fit against the prediction (6 dof)
  int trusted_markers = 5;              // a fit from this many head markers passes the gate and
                                        // needs no facial support
  double support_radius = 0.004;        // m: a facial marker supports a pose with a same-colour
                                        // candidate this close to where the pose puts it
  double min_support = 0.3;             // share of the facial markers that must support a pose
  int max_unsupported_frames = 3;       // predicted frames in a row without support before Lost
  int min_markers_acquire = 5;          // head markers a full-search hypothesis must explain (capped at
                                        // the number of head markers): with no prediction to go by,
                                        // fewer would let chance patterns of facial markers and
                                        // ghosts pass for the head
  double acquire_tolerance = 0.0015;    // m: distance and inlier tolerance of the full search
  int max_frames_without_fit = 15;      // Predicted for at most this many frames, then Lost
  int acquire_after_misses = 1;         // full search after this many frames without a local fit
  int max_acquire_triples = 35;         // head marker triples tried by a full search (all of 7)
  int max_ransac_markers = 12;          // the local fit's triples come from at most this many of the
                                        // matched head markers (the most spread): bounds a frame's
                                        // time with many head markers
  long max_acquire_tests = 50000000;    // distance tests each pass of a full search may spend (bounds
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
  double fit_rms = 0.0;   // m; NaN without a fit
  bool acquired = false;  // the fit came from a full search (the filters restarted)
  // A fit was found but not accepted (the filters predicted instead), and why.
  bool fit_rejected = false;
  HeadFitRejection rejection = HeadFitRejection::None;
  double mahalanobis = 0.0;         // sqrt(d^2) of the fit against the prediction; NaN without both
  double facial_support = 0.0;      // share of facial markers supporting the reported pose; NaN if not checked
  double search_radius_used = 0.0;  // m: the widest search radius of this frame's local search (0: none)
  long acquire_tests = 0;           // candidate distance tests of this frame's full search (0: none ran)
  bool was_reset = false;           // the stamp did not increase: everything restarted
  int num_head_markers = 0;
  int num_matched = 0;  // head markers with a candidate near the prediction
  int num_valid = 0;    // head markers used in the (accepted) fit
  int frames_without_fit = 0;
  // Per head marker (in MarkerLayout::headMarkerIndices() order): the candidate index used in the
  // accepted fit, or -1.
  std::vector<int> marker_candidate;
  // Layout ids of the head markers used in the accepted fit (empty without one).
  std::vector<std::uint32_t> used_marker_ids;
  // The filters' current (adapted) noise, per axis.
  std::array<double, kNumHeadPoseAxes> measurement_variance{};
  std::array<double, kNumHeadPoseAxes> process_noise_density{};
};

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
    long tests = 0;                                 // distance tests a full search spent
    HeadFitRejection why = HeadFitRejection::None;  // why there is no fit
    double support = -1.0;                          // facial support, when a full search judged by it
  };

  Match localSearch(const CandidateFrame& frame, const Eigen::Isometry3d& predicted, double* widest_radius) const;
  // The search radius of head marker h around the current (predicted) filter state.
  double searchRadius(int h) const;
  // Mahalanobis distance sqrt(sum nu_i^2 / S_i) of a measured pose against the prediction.
  double mahalanobis(const Eigen::Vector3d& angles, const Eigen::Vector3d& t) const;
  // Share of the layout's facial markers with a same-colour candidate within support_radius of
  // pose * where the marker was last seen (facial_shape_; NaN without facial markers).
  double facialSupport(const CandidateFrame& frame, const Eigen::Isometry3d& pose) const;
  // The pose that best explains the facial candidates near `pose`: each facial marker paired with
  // its nearest same-colour candidate within support_radius of where the pose puts it, a rigid
  // fit over the pairs, then twice again from the fitted pose with half that radius (markers the
  // expression moved drop out). Not ok with fewer than 3 pairs.
  RigidFit facialFit(const CandidateFrame& frame, const Eigen::Isometry3d& pose) const;
  // The index of this frame's candidates for the facial lookups: built on the frame's first
  // lookup, shared by every later one in the frame.
  const FacialCandidateIndex& facialIndex(const CandidateFrame& frame) const;
  // After an accepted fit: each facial marker with a same-colour candidate within support_radius
  // of pose * its last seen position is now seen there (head frame). The face's expression moves
  // its markers away from the neutral layout, and a rig that shows few head markers depends on
  // the facial support of every fit.
  void followFacialShape(const CandidateFrame& frame, const Eigen::Isometry3d& pose);
  // Height of the widest triangle of the given head markers (neutral positions), metres.
  double spread(const std::vector<int>& hs) const;
  Match acquire(const CandidateFrame& frame) const;
  // The triple search of acquire() over the given candidates per colour, until a hypothesis
  // explains every head marker, `enough` of them after a whole triple, or `budget` distance tests
  // are spent. Keeps the best hypothesis explaining at least `need` head markers in `best`: the
  // one explaining the most (then the lowest residual), or with `by_support` the one the facial
  // candidates support most.
  void searchTriples(const CandidateFrame& frame, const CandidateGrid& grid, const std::vector<std::array<int, 3>>& triples,
                     const std::vector<std::vector<int>>& by_colour, int need, int enough, bool by_support, long budget,
                     Match& best, long& spent) const;
  // Consensus, fit, residual pruning and re-search near the fit, starting from matched candidates.
  // RANSAC over the matched head markers: the pose of every well-spread triple, and the head
  // markers within max_marker_residual of it; unmatches those outside the chosen one's inliers
  // (of those explaining all but one of the most, the nearest to the prediction).
  void ransac(const CandidateFrame& frame, const Eigen::Isometry3d& predicted, Match& m) const;
  // Ties of the consensus go to the candidates nearest to `predicted` when given.
  void consolidate(const CandidateFrame& frame, Match& m, const CandidateGrid* grid = nullptr,
                   const Eigen::Isometry3d* predicted = nullptr) const;
  // The nearest candidate of the head marker's colour within radius of p, not taken; through the
  // grid of the frame's candidates when given.
  int nearestCandidate(const CandidateFrame& frame, int head, const Eigen::Vector3d& p, double radius,
                       const std::vector<int>& taken, const CandidateGrid* grid = nullptr) const;
  void restartFilters(const Eigen::Vector3d& angles, const Eigen::Vector3d& t);
  void fillFilterOutputs(HeadPoseEstimate& out) const;
  // Whether a fit may be given to the filters (None) or why not; records the gate's distance and
  // the facial support in `out`.
  HeadFitRejection review(const CandidateFrame& frame, const Match& m, const Eigen::Vector3d& angles,
                          HeadPoseEstimate& out) const;

  MarkerLayout layout_;
  HeadPoseParams params_;
  std::vector<int> head_;                            // layout indices
  std::vector<Eigen::Vector3d> neutral_;             // per head marker, head frame
  std::vector<std::uint8_t> colour_;                 // per head marker
  std::vector<int> facial_;                          // layout indices of the facial markers
  std::vector<std::uint8_t> facial_colour_;          // per facial marker
  std::vector<Eigen::Vector3d> facial_shape_;        // per facial marker: where it was last seen
                                                     // (head frame; the neutral layout at first)
  double max_lever_ = 0.0;                           // m: farthest head marker from the head origin
  mutable FacialCandidateIndex facial_index_;        // this frame's candidates, for the facial lookups
  mutable bool facial_index_built_ = false;          // ... for the frame in process() (false between frames)
  Eigen::MatrixXd neutral_distance_;                 // head marker pairwise distances
  std::vector<std::array<int, 3>> triples_;          // acquisition order: widest triangles first
  std::vector<std::array<int, 3>> compact_triples_;  // the 3-view seeds' order: shortest longest side first

  std::array<ConstantVelocityKalman, kNumHeadPoseAxes> filters_;
  bool tracking_ = false;
  bool has_stamp_ = false;
  double last_stamp_ = 0.0;
  int frames_without_fit_ = 0;
  int unsupported_frames_ = 0;
};

// The candidates re-expressed in the head frame, p_head = T^-1 p_camera (head motion removed);
// blob indices, colours and residuals are kept.
CandidateFrame toHeadFrame(const CandidateFrame& frame, const Eigen::Isometry3d& camera_from_head);

}  // namespace core
}  // namespace mirror_mocap
