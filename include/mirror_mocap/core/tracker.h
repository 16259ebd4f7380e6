// Frame-to-frame marker tracking in the head frame (paper §5.2-5.3): a position-velocity Kalman
// filter per marker, association to the nearest free same-colour candidate near the prediction,
// detection of false tracking by the motion of the most similar neighbours (JF, eq. 7-8),
// resolution of tracking conflicts (one 2D blob, one marker), and estimation of invalid or missing
// markers from their neighbours' motion: through the linear relations each neighbour kept with the
// marker while both were tracked, else eq. 9's neighbours fitted with a linear motion field (or
// RBF). Every layout marker is output every frame.
// Crossed pairings (a 2D blob paired with another marker's blob in the other view, beside the true
// pairing whose rays meet far better) are taken by no marker. A marker's own-gate association is
// judged by JF only when at least four of its neighbours are usable (fewer: its gate decides).
//
// Only a marker tracked in the previous frame (of an unbroken sequence) is associated by its own
// prediction. A marker that was estimated or lost is re-acquired from the markers tracked in this
// frame: its position predicted from their motion, a candidate accepted only if it passes the JF
// test and no other missing marker of its colour (a neighbour or not) predicts it within 1.6 times
// the distance. Where fewer than two neighbours are tracked (after the whole face was hidden, after
// dropped frames, or a group of a sparse layout missing together) markers are re-seeded from a
// globally one-to-one assignment: mutually nearest pairs with no close rival, from the last
// position or, after a long loss, from the layout's neutral face; in an unbroken sequence a seed
// must also pass the JF test against tracked or seeded neighbours.
//
// Inside, the markers are kept in a spatial order of their own (a Morton curve of their neutral
// positions, ties by id): the greedy steps take markers in turn, and so the result does not depend
// on the order of the markers in the layout.
#pragma once

#include <Eigen/Core>

#include <array>
#include <cstdint>
#include <vector>

#include "mirror_mocap/core/candidate_grid.h"
#include "mirror_mocap/core/kalman.h"
#include "mirror_mocap/core/low_rank_motion.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/neighbour_model.h"
#include "mirror_mocap/core/types.h"

namespace mirror_mocap {
namespace core {

struct TrackerParams {
  NeighbourParams neighbours;    // ε, α, k, kc, RBF kernel
  double jf_threshold = 2.5;     // eq. 7: JF above it = invalid tracking
  double search_radius = 0.005;  // association gate around the prediction, metres
  EstimationMethod estimation = EstimationMethod::InverseDistance;
  // After a frame's estimation passes, every estimated marker is estimated again this many times
  // from all its known neighbours (tracked and estimated) at once, as in the passes. 0: off.
  int estimate_refinements = 2;
  // Off: plain nearest-candidate Kalman tracking (no JF test, no conflict resolution, missing
  // markers coast on their prediction) - the baseline that shows what rectification buys.
  bool rectification = true;
  double head_marker_tolerance = 0.003;  // head markers are rigid in the head frame: max offset, metres
  // Per-marker position-velocity Kalman filter (core/kalman.h): white-acceleration spectral
  // density (m²/s³) and measurement sigma (metres). Estimated positions steer it like measurements,
  // so that a marker missing for long follows the face instead of coasting away.
  double process_noise = 2.0;
  double measurement_sigma = 0.0003;
  double nominal_dt = 1.0 / 29.97;  // seconds, for the first frame after a reset
  double max_dt = 0.5;              // a longer gap resets the velocities (the face may have moved anyhow)
  // An estimated facial marker whose blob is in the image but in no candidate (seen in one view
  // only, or in both mirrors but not frontally) is moved onto that blob's ray (CandidateFrame::rays)
  // when the ray passes within ray_gate of its estimate and the pairing is unambiguous: the image
  // fixes two of its three coordinates, the neighbours only its depth along the ray. A marker
  // observed lately (tracked or so placed) also follows an unambiguous free candidate right at its
  // last observed position. It stays ESTIMATED. ray_gate scales with the layout like search_radius.
  bool blob_rays = true;
  double ray_gate = 0.005;  // metres
  // Layouts denser than the defaults were set for: search_radius and neighbours.radius shrink by
  // the layout's median nearest-neighbour distance (facial markers) over this spacing, never
  // grow. A gate that holds several markers' candidates only adds work and chances of a wrong
  // pick, and a neighbourhood of the nearest 16 stays local. 0: use the radii as given.
  double reference_spacing = 0.0075;  // metres (about a 300-marker face's spacing: those keep the radii)
  // A low-rank (PCA) model of the whole face's motion learnt from the frames where most markers
  // were tracked (LowRankMotionModel): once it has enough frames and explains the tracked markers,
  // each estimated marker's neighbour estimate is blended with its read-off. low_rank.modes 0: off.
  LowRankMotionParams low_rank;
};

// The factor (<= 1) MarkerTracker scales its gates by for `layout`: the facial markers' median
// nearest-neighbour distance over reference_spacing, at most 1 (1 with fewer than two facial
// markers or reference_spacing 0).
double layoutGateScale(const MarkerLayout& layout, double reference_spacing);

// Throws std::invalid_argument naming the offending parameter.
void validateTrackerParams(const TrackerParams& params);

// Work counters of the last process() call (for diagnostics and benchmarks): how much of the frame
// was settled by the markers' own gates and how much had to be re-acquired from neighbours.
struct TrackerStats {
  std::uint32_t gate_pairs = 0;            // (marker, candidate) pairs inside the association gates
  std::uint32_t reacquiring = 0;           // facial markers without a valid tracking after association
  std::uint32_t propagation_rounds = 0;    // rounds of re-acquisition from tracked neighbours
  std::uint32_t propagation_examined = 0;  // re-predictions from neighbours, over all rounds
  std::uint32_t propagated = 0;            // markers re-acquired from their neighbours' motion
  std::uint32_t seeded = 0;                // markers re-acquired by a one-to-one seed
  std::uint32_t estimation_passes = 0;     // passes that estimated untracked markers (a hole fills inwards)
};

class MarkerTracker {
 public:
  // Throws std::invalid_argument on bad parameters or an empty layout.
  MarkerTracker(const MarkerLayout& layout, const TrackerParams& params);

  // `candidates` in the head frame (head motion removed). Frames whose stamp goes backwards reset
  // the tracker to the layout first. Output positions are in the head frame.
  MarkerFrame process(const CandidateFrame& candidates);
  // Back to the layout's neutral face (e.g. after a jump in time).
  void reset();

  const MarkerLayout& layout() const { return layout_; }
  // The parameters in use: search_radius and neighbours.radius after the layout's gate scale.
  const TrackerParams& params() const { return params_; }
  double gateScale() const { return gate_scale_; }
  // Over the tracker's internal marker order: neighbourModel().neighbours(k) are those of layout
  // marker internalOrder()[k], and their indices are internal too.
  const NeighbourModel& neighbourModel() const { return model_; }
  const std::vector<std::uint32_t>& internalOrder() const { return layout_index_; }
  std::uint64_t framesSinceReset() const { return frames_; }
  std::uint64_t resets() const { return resets_; }
  // JF of each layout marker's association in the last frame (negative: no candidate or no
  // judgement).
  const std::vector<double>& lastJudgement() const { return jf_layout_; }
  const TrackerStats& lastStats() const { return stats_; }

 private:
  struct Pair {
    double distance;
    std::uint32_t marker;
    std::uint32_t candidate;
  };

  // The phases of process(), in order.
  // The step since the last frame (seconds, at most max_dt; a reset when time went back) and
  // whether frames were dropped (*gap).
  double advanceTime(double stamp, bool* gap);
  // Every marker's prediction for this frame, and whether it may use its own gate (reliable_).
  void predict(double dt, bool gap);
  // Each reliable marker's nearest candidate in its gate (assigned_), one-to-one.
  void associate(const CandidateFrame& frame);
  // The crossed pairings (dominated_): candidates sharing a 2D blob with one of at least as many
  // views whose rays meet far better. No marker takes them.
  void findDominated(const CandidateFrame& frame);
  // The same where a blob's candidates differ in colour (not from triangulation).
  void findDominatedByColour(const CandidateFrame& frame);
  // Rectification: the JF judgement of each association (valid_); returns the false ones.
  std::uint32_t judgeAssociations(const CandidateFrame& frame);
  // A falsely tracked marker gives its candidate back and takes the nearest other free one in its
  // gate that passes the judgement.
  void retryFalseTracks(const CandidateFrame& frame);
  // Rectification: the motions of the markers without a valid tracking, from their neighbours'.
  void estimateMissing(const CandidateFrame& frame);
  // After estimateMissing: each estimated facial marker that pairs unambiguously with a
  // same-colour unused blob's ray near its estimate is moved to the ray's point nearest to the
  // estimate (to the rays' meeting point when it has two or three); ray_views_ says which views.
  // A marker observed lately (tracked or placed) first looks around its last observed position:
  // for a free candidate there, else for rays.
  void placeOnRays(const CandidateFrame& frame);
  // Marker i's last observed position carried on to this frame by its step then.
  Eigen::Vector3d lastObservedNow(std::size_t i) const;
  // Step 7 for marker i: an unambiguous free candidate very near its last observed position
  // (lastObservedNow()), and nearer to it than its neighbours' estimate is.
  bool followCandidate(std::size_t i, const CandidateFrame& frame, const Eigen::Vector3d& estimate, Eigen::Vector3d* point,
                       std::uint8_t* views) const;
  // Step 7 for marker i around `reference`: the unambiguous rays near it (on a single ray, the
  // point nearest `depth_from`); the point and the views used.
  bool choosePlacement(std::size_t i, const CandidateFrame& frame, const Eigen::Vector3d& reference,
                       const Eigen::Vector3d& depth_from, Eigen::Vector3d* point, std::uint8_t* views) const;
  // Whether another marker with a position this frame lies within kRayRivalRatio of the distance
  // sqrt(d2) of `ray` (when given) or of `point`.
  bool rivalNear(std::size_t i, const CandidateFrame& frame, const BlobRay* ray, const Eigen::Vector3d& point, double d2) const;
  // Each tracked facial marker's linear model of its motion from its similar neighbours' (gains_),
  // updated with this frame's motions.
  void learnGains();
  // Marker i's motion from its neighbours' (NeighbourModel::estimate), through its learnt model
  // once it has one.
  bool estimateFromNeighbours(std::size_t i, EstimationMethod method, const std::vector<Eigen::Vector3d>& motions,
                              const std::vector<std::uint8_t>& known, std::uint32_t preferred, Eigen::Vector3d* v,
                              double* support) const;
  // Marker i's motion from the learnt relations (relations_) of its known neighbours; false when
  // fewer than kMinRelationSources of them have one.
  bool estimateFromRelations(std::size_t i, const std::vector<Eigen::Vector3d>& motions, const std::vector<std::uint8_t>& known,
                             Eigen::Vector3d* v, double* support) const;
  // The low-rank model fitted to this frame's tracked markers, and each tracked marker's running
  // error of both estimates as if it were hidden: its neighbours' (relations, else the linear
  // field) and the model's read-off from the others.
  void scoreEstimates(EstimationMethod fill_method);
  // Blends each estimated marker's neighbour estimate with the low-rank read-off, by the errors
  // the two had on it while it was tracked.
  void fillFromLowRank();
  // This frame's final motions into the low-rank model.
  void learnLowRank();
  // Marker i was observed at `position` this frame (tracked, or placed by placeOnRays()).
  void observe(std::size_t i, const Eigen::Vector3d& position);
  // The output, and the tracks updated with it.
  void writeMarkers(const CandidateFrame& frame, MarkerFrame& out);

  // The gate search: appends a pair (squared distance, i, candidate) for each candidate of marker
  // i's colour within search_radius of p (with free_only, the unused ones only).
  void gatePairs(const CandidateFrame& frame, std::uint32_t i, const Eigen::Vector3d& p, bool free_only,
                 std::vector<Pair>* pairs) const;
  // Calls visit(candidate index) for each candidate of the colour within `radius` (at most two
  // gates) of p per axis, once each.
  template <typename Visit>
  void forEachNear(const Eigen::Vector3d& p, double radius, std::uint8_t colour, Visit&& visit) const;
  bool isValid(std::size_t i, const Eigen::Vector3d& position, double* jf) const;
  void updateSimilarity();
  std::uint32_t similarNeighbours(std::size_t i) const;
  void resolveConflicts(const CandidateFrame& frame, std::uint32_t* num_conflicts);
  // A marker whose candidate another marker without one predicts about as well gives it up (step 5).
  void yieldToRivals(const CandidateFrame& frame, std::uint32_t* num_conflicts);
  bool blobsFree(const Candidate& c) const;
  void claimBlobs(const Candidate& c, std::size_t i);
  // Calls f(slot) with the blob_owner_ slot of each view's blob of c.
  template <typename F>
  void forEachBlobSlot(const Candidate& c, F&& f) const;
  // Marker i takes the candidate as a valid tracking with judgement jf.
  void take(std::size_t i, std::uint32_t candidate, double distance, double jf);
  // The same with the candidate's blobs, during re-acquisition.
  void accept(const CandidateFrame& frame, std::size_t i, std::uint32_t candidate, double distance, double jf);
  // Neighbours of i whose motion is usable this frame.
  std::size_t usableNeighbours(std::size_t i) const;
  // usable_ and motion_ from the valid facial markers; returns how many.
  std::size_t useValidMotions(const CandidateFrame& frame);
  // propagate() until a round adds no marker; returns how many were added.
  std::size_t propagateAll(const CandidateFrame& frame);
  // Re-acquisition of the markers without a valid tracking: from the tracked neighbours' motion,
  // then by seeding where fewer than two neighbours are tracked.
  void reacquire(const CandidateFrame& frame, bool gap);
  std::size_t propagate(const CandidateFrame& frame, bool all);
  // The predictions of the markers still without a valid tracking, for claimedByAnother().
  void buildRivalGrid();
  // Whether another untracked marker of i's colour predicts `position` nearly as well as i does
  // (i's squared distance d2): the candidate may as well be that marker's.
  bool claimedByAnother(std::size_t i, const Eigen::Vector3d& position, double d2) const;
  // Whether a crossed pairing (dominated_) sharing a blob with `candidate` lies nearer marker i's
  // prediction p than 1 / kRivalRatio of the candidate's distance sqrt(d2): the pairings of a
  // blob merged from two markers' images, of which the candidate may be the other marker's.
  bool crossingNearer(const CandidateFrame& frame, std::size_t i, std::uint32_t candidate, const Eigen::Vector3d& p,
                      double d2) const;
  std::size_t seed(const CandidateFrame& frame, bool gap, bool judged_only);

  MarkerLayout layout_;  // as given; everything else below is in the internal order
  TrackerParams params_;
  std::vector<std::uint32_t> layout_index_;  // internal index -> layout index
  NeighbourModel model_;
  std::vector<Eigen::Vector3d> neutral_;
  std::vector<std::uint8_t> is_head_;
  std::vector<std::uint8_t> colour_;

  // Per-marker state across frames.
  std::vector<IsotropicConstantVelocityKalman3> tracks_;
  std::vector<std::uint32_t> similarity_samples_;
  // Per neighbour pair (i, j): running mean ‖v_i - v_j‖², the same for both (one update per pair).
  std::vector<float> dissimilarity_;
  std::vector<std::array<std::uint32_t, 2>> similarity_pairs_;
  std::vector<std::uint32_t> slot_pair_;  // per marker and neighbour slot: its pair
  // Per marker: v_i ≈ gain m_i + offset, m_i the neighbour estimate of its motion (eq. 9 over its
  // similar neighbours), fitted by running means over the frames it was tracked in. A marker that
  // moves more than its neighbours' mean (the middle of a puffed cheek, a lip corner) keeps doing
  // so when it is estimated, instead of lagging at its neighbours' mean.
  struct NeighbourGain {
    Eigen::Vector3d mean_m = Eigen::Vector3d::Zero(), mean_v = Eigen::Vector3d::Zero();
    Eigen::Matrix3d cov_mm = Eigen::Matrix3d::Zero(), cov_vm = Eigen::Matrix3d::Zero();
    Eigen::Matrix3d gain = Eigen::Matrix3d::Identity();
    Eigen::Vector3d offset = Eigen::Vector3d::Zero();
    std::uint32_t samples = 0;
  };
  std::vector<NeighbourGain> gains_;
  // Per neighbour pair (a, b) = similarity_pairs_[k], over the frames both were tracked in: running
  // per-axis means, variances and covariance of their motions. Each of the two predicts the other
  // through the linear relation they kept (v_a ≈ mean_a + s (v_b - mean_b), s per axis), weighted
  // by how well it held, so that a marker hidden for long is estimated from the neighbours that
  // explained its motion, whichever of them are known now, and stretches between a moving and a
  // still neighbour instead of taking their mean.
  struct PairRelation {
    Eigen::Array3f mean_a = Eigen::Array3f::Zero(), mean_b = Eigen::Array3f::Zero();
    Eigen::Array3f var_a = Eigen::Array3f::Zero(), var_b = Eigen::Array3f::Zero(), cov = Eigen::Array3f::Zero();
    std::uint32_t samples = 0;
  };
  std::vector<PairRelation> relations_;
  LowRankMotionModel low_rank_;                 // over the facial markers, in facial_ order
  std::vector<std::uint32_t> facial_;           // internal indices of the facial markers
  std::vector<Eigen::Vector3d> facial_motion_;  // scratch: motions in facial_ order
  std::vector<std::uint8_t> facial_observed_;
  bool low_rank_fitted_ = false;  // this frame's fit to the tracked markers holds
  // Per marker (internal order): running mean squared errors of the neighbour estimate and of the
  // low-rank read-off over the frames it was tracked in, and how many such frames.
  std::vector<double> neighbour_error_, low_rank_error_;
  std::vector<std::uint32_t> error_samples_;
  std::vector<std::uint32_t> missing_for_;  // frames since the last valid tracking
  std::vector<std::uint32_t> lost_for_;     // consecutive frames without even an estimate

  // Per-frame scratch (kept to avoid allocations).
  std::vector<Eigen::Vector3d> predicted_;
  std::vector<int> assigned_;  // candidate index or -1
  std::vector<double> assigned_distance_;
  std::vector<std::uint8_t> valid_;
  std::vector<Eigen::Vector3d> motion_;
  std::vector<std::uint8_t> usable_;
  std::vector<double> jf_;
  std::vector<double> jf_layout_;  // jf_ in layout order, for lastJudgement()
  std::vector<std::uint8_t> candidate_used_;
  std::vector<std::uint8_t> dominated_;      // per candidate: a crossed pairing
  std::vector<double> slot_min_residual_;    // per blob and k: the least residual of k + 1 views or more
  std::vector<std::int16_t> slot_colour_;    // per blob: its candidates' colour, or -1
  std::vector<std::int32_t> slot_first_;     // per blob slot: its first entry in blob_entries_, or -1
  std::vector<std::uint32_t> blob_entries_;  // candidate of each (candidate, blob) entry
  std::vector<std::int32_t> blob_next_;      // the slot's next entry, or -1
  CandidateGrid grid_;                       // this frame's candidates, cells twice the search radius
  double gate_scale_ = 1.0;
  TrackerStats stats_;
  std::vector<Pair> pairs_;
  std::vector<Pair> retry_;
  std::vector<std::int32_t> blob_owner_;
  std::vector<std::uint32_t> order_;
  std::vector<double> estimate_support_;
  std::vector<std::uint8_t> estimated_;
  std::vector<std::uint8_t> ray_views_;  // per marker: viewBit()s of the rays placeOnRays() put it on
  struct RayChoice {
    double d1, d2;  // squared distances of the nearest and second-nearest ray of one view
    std::int32_t ray;
  };
  std::vector<Eigen::Vector3d> ray_point_;  // per marker: its point on the ray(s) or free candidate
  // Per marker: its last position tracked or placed by placeOnRays(), its mean step per frame
  // from the observation before, and the frames since (observe()).
  std::vector<Eigen::Vector3d> observed_position_;
  std::vector<Eigen::Vector3d> observed_step_;
  std::vector<std::uint32_t> observed_age_;
  std::vector<std::uint8_t> next_known_;
  std::vector<Eigen::Vector3d> refined_motion_;  // the motions a refinement round reads
  std::vector<std::uint8_t> reliable_;           // prediction from last frame's tracking: own gate
  std::vector<Eigen::Vector3d> reprediction_;    // from this frame's tracked neighbours
  std::vector<std::uint8_t> repredicted_;
  std::vector<std::uint8_t> accepted_now_;
  std::vector<std::uint32_t> preferred_;         // similar-neighbour mask of each pending marker
  std::vector<std::uint8_t> preferred_current_;  // its mask still holds (untracked since it was found)
  std::vector<std::uint32_t> pending_;           // facial markers without a valid tracking yet
  std::vector<std::uint32_t> examined_;
  std::vector<std::uint32_t> just_accepted_;
  std::vector<std::uint32_t> yielded_;       // markers giving up their candidate to a nearer rival
  CandidateFrame rival_points_;              // the untracked markers' predictions, as points
  std::vector<std::uint32_t> rival_marker_;  // rival_points_ index -> marker
  CandidateGrid rival_grid_;
  // The nearest (d1, index) and second-nearest (d2) squared distances offered so far.
  struct Best {
    double d1, d2;
    std::int32_t index;
    void offer(double d, std::int32_t i) {
      if (d < d1) {
        d2 = d1;
        d1 = d;
        index = i;
      } else if (d < d2) {
        d2 = d;
      }
    }
  };
  std::vector<Best> marker_best_;
  std::vector<Best> candidate_best_;
  std::size_t blob_stride_ = 0;

  double last_stamp_ = 0.0;
  double frame_period_ = 0.0;  // running typical step between stamps (gaps are steps well above it)
  std::uint64_t frames_ = 0;
  std::uint64_t resets_ = 0;
};

}  // namespace core
}  // namespace mirror_mocap
