#include "mirror_mocap/core/tracker.h"

#include <Eigen/LU>

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <numeric>
#include <stdexcept>
#include <string>

namespace mirror_mocap {
namespace core {

namespace {
void require(bool ok, const std::string& name, const std::string& what) {
  if (!ok) throw std::invalid_argument("tracker parameter '" + name + "' " + what);
}

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInitialVelocitySigma = 0.05;       // m/s
constexpr double kCoastVelocityDecay = 0.5;          // per frame without a measurement
constexpr float kSimilarityRate = 0.02f;             // per tracked frame (a ~2 s memory)
constexpr std::uint32_t kMinSimilaritySamples = 30;  // frames tracked together before it is trusted
constexpr double kMaxGateScale = 2.0;                // widest gate (re-seeding), in search radii
// A step between stamps this many typical frame periods long is a gap (dropped frames).
constexpr double kGapSteps = 2.5;
// Across a gap the prediction extrapolates the velocity for this many frame periods at most:
// facial motion turns within a fraction of a second, so beyond that the last position is nearer.
constexpr double kMaxExtrapolationSteps = 2.0;
// A marker without even an estimate for this long is predicted at its neutral (layout) position.
constexpr std::uint32_t kRelockFrames = 15;
// Seeding accepts a marker-candidate pair only if each is the other's nearest and the next nearest
// rival (candidate or marker) is at least this many times farther; propagation leaves a candidate
// alone when another untracked marker's prediction is less than this many times farther from it.
constexpr double kRivalRatio = 1.6;
// A marker tracked in the previous frame keeps the candidate its own gate gave it unless at least
// this many of its neighbours are usable to judge it. From fewer, Ω is two motions: their spread
// says nothing of how far the neighbourhood's motion spreads (two neighbours that agree give none
// at all), and such a verdict would overrule the marker's own track on no evidence.
// Re-acquisition, which has no track of the marker's to go by, judges from two.
constexpr std::size_t kMinTrackJudges = 4;
constexpr int kMaxPropagationRounds = 12;
// Two markers close together in one view give up to four pairings with the other view's blobs:
// the two true ones, whose rays meet, and two crossed ones, whose rays miss each other. A
// candidate sharing a blob with one of at least as many views whose ray residual is this many
// times smaller, and smaller by at least kDominanceMargin, is such a crossed pairing (a ghost
// that follows a real marker) and is taken by no marker.
constexpr double kDominanceRatio = 3.0;
constexpr double kDominanceMargin = 0.00005;  // metres
// The learnt neighbour model (NeighbourGain): running means at this rate per tracked frame, used
// after this many frames; the gain is pulled towards 1 by a motion variance of kGainPrior² (so
// a marker that hardly moved keeps eq. 9), and departs from 1 by at most kMaxGainDeparture
// (Frobenius norm), its offset at most kMaxGainOffset.
constexpr double kGainRate = 0.05;
constexpr std::uint32_t kMinGainSamples = 30;
constexpr double kGainPrior = 0.002;  // metres
constexpr double kMaxGainDeparture = 1.5;
constexpr double kMaxGainOffset = 0.003;  // metres
// The learnt pair relations (PairRelation): running moments at this rate per frame both markers
// were tracked in (faster while young), used after this many such frames and from at least
// kMinRelationSources known neighbours. The per-axis gain is pulled towards 1 by a motion variance
// of kRelationPrior² on both sides and kept within [kMinRelationGain, kMaxRelationGain]; a
// relation's weight is its neighbour's distance weight over its residual variance plus
// kRelationFloor² (relations that held better than that count alike: their in-sample residual
// says little about a motion they have not seen), and a neighbour that is itself estimated counts
// kEstimatedSourceWeight as much.
constexpr float kRelationRate = 0.02f;
constexpr std::uint32_t kMinRelationSamples = 30;
constexpr int kMinRelationSources = 2;
constexpr float kRelationPrior = 0.001f;  // metres
constexpr float kMinRelationGain = 0.0f;
constexpr float kMaxRelationGain = 2.0f;
constexpr double kRelationFloor = 0.001;  // metres
constexpr double kEstimatedSourceWeight = 0.5;
// A marker's step per frame between two observations (tracked or placed on rays or a candidate)
// at most this many frames apart; farther apart, none.
constexpr std::uint32_t kObservedStepFrames = 3;
// The errors of the neighbour estimate and of the low-rank read-off on each tracked marker: running
// means at this rate per sample (faster while young), trusted after this many samples; each is
// taken at least kEstimateErrorFloor² (errors below it, measured with the marker's whole
// neighbourhood in view, say little of a hidden marker's). Sampled every kEstimateScoringPeriod
// frames: the errors change over many frames, and scoring every tracked marker costs about as much
// as estimating them all.
constexpr double kEstimateErrorRate = 0.05;
constexpr std::uint32_t kMinEstimateErrorSamples = 10;
constexpr double kEstimateErrorFloor = 0.001;  // metres
constexpr std::uint32_t kEstimateScoringPeriod = 4;

std::uint8_t viewsOf(const Candidate& c) {
  std::uint8_t views = 0;
  if (c.frontal_blob >= 0) views |= viewBit(View::Frontal);
  if (c.left_blob >= 0 || (c.mirrors & kMirrorLeftBit)) views |= viewBit(View::LeftMirror);
  if (c.right_blob >= 0 || (c.mirrors & kMirrorRightBit)) views |= viewBit(View::RightMirror);
  return views;
}
// Bits 0, 3, 6, ... of the result are bits 0, 1, 2, ... of v (21 bits): one axis of a Morton key.
std::uint64_t spreadBits(std::uint64_t v) {
  std::uint64_t r = 0;
  for (int b = 0; b < 21; ++b) r |= ((v >> b) & 1u) << (3 * b);
  return r;
}

// Layout indices in the tracker's internal order: along a Morton curve of the neutral positions
// over their bounding box, ties (and markers without a finite position, last) by id, so that any
// order of the same layout gives the same internal order.
std::vector<std::uint32_t> spatialOrder(const MarkerLayout& layout) {
  const std::size_t n = layout.markers.size();
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector3d hi = -lo;
  for (const MarkerSpec& m : layout.markers) {
    if (!m.neutral_position.allFinite()) continue;
    lo = lo.cwiseMin(m.neutral_position);
    hi = hi.cwiseMax(m.neutral_position);
  }
  const double cells = static_cast<double>((1u << 21) - 1);
  std::vector<std::uint64_t> key(n, std::numeric_limits<std::uint64_t>::max());
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d& p = layout.markers[i].neutral_position;
    if (!p.allFinite()) continue;
    std::uint64_t k = 0;
    for (int a = 0; a < 3; ++a) {
      const double extent = hi[a] - lo[a];
      const double q = extent > 0.0 ? (p[a] - lo[a]) / extent * cells : 0.0;
      k |= spreadBits(static_cast<std::uint64_t>(std::clamp(q, 0.0, cells))) << a;
    }
    key[i] = k;
  }
  std::vector<std::uint32_t> order(n);
  std::iota(order.begin(), order.end(), 0u);
  std::sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) {
    return key[a] != key[b] ? key[a] < key[b] : layout.markers[a].id < layout.markers[b].id;
  });
  return order;
}
}  // namespace

void validateTrackerParams(const TrackerParams& p) {
  validateNeighbourParams(p.neighbours);
  validateLowRankMotionParams(p.low_rank);
  require(std::isfinite(p.jf_threshold) && p.jf_threshold > 0.0, "jf_threshold", "must be > 0");
  require(std::isfinite(p.search_radius) && p.search_radius > 0.0, "search_radius", "must be > 0 (metres)");
  require(std::isfinite(p.head_marker_tolerance) && p.head_marker_tolerance > 0.0, "head_marker_tolerance",
          "must be > 0 (metres)");
  require(std::isfinite(p.process_noise) && p.process_noise > 0.0, "process_noise", "must be > 0 (m^2/s^3)");
  require(std::isfinite(p.measurement_sigma) && p.measurement_sigma > 0.0, "measurement_sigma", "must be > 0 (metres)");
  require(std::isfinite(p.nominal_dt) && p.nominal_dt > 0.0, "nominal_dt", "must be > 0 (seconds)");
  require(std::isfinite(p.max_dt) && p.max_dt > 0.0, "max_dt", "must be > 0 (seconds)");
  require(p.estimate_refinements >= 0 && p.estimate_refinements <= 10, "estimate_refinements", "must be in 0..10");
  require(std::isfinite(p.reference_spacing) && p.reference_spacing >= 0.0, "reference_spacing",
          "must be >= 0 (metres; 0: radii as given)");
  require(std::isfinite(p.ray_gate) && p.ray_gate > 0.0, "ray_gate", "must be > 0 (metres)");
}

double layoutGateScale(const MarkerLayout& layout, double reference_spacing) {
  if (!(reference_spacing > 0.0)) return 1.0;
  std::vector<Eigen::Vector3d> facial;
  for (const MarkerSpec& m : layout.markers) {
    if (!m.head_marker && m.neutral_position.allFinite()) facial.push_back(m.neutral_position);
  }
  if (facial.size() < 2) return 1.0;
  // Once per layout: all pairs (3000 markers: a few tens of milliseconds).
  std::vector<double> nearest(facial.size(), std::numeric_limits<double>::infinity());
  for (std::size_t i = 0; i < facial.size(); ++i) {
    for (std::size_t j = i + 1; j < facial.size(); ++j) {
      const double d2 = (facial[i] - facial[j]).squaredNorm();
      nearest[i] = std::min(nearest[i], d2);
      nearest[j] = std::min(nearest[j], d2);
    }
  }
  std::nth_element(nearest.begin(), nearest.begin() + nearest.size() / 2, nearest.end());
  const double median = std::sqrt(nearest[nearest.size() / 2]);
  return std::isfinite(median) ? std::min(1.0, median / reference_spacing) : 1.0;
}

// ---- MarkerTracker ---------------------------------------------------------------------------
MarkerTracker::MarkerTracker(const MarkerLayout& layout, const TrackerParams& params) : layout_(layout), params_(params) {
  validateTrackerParams(params);
  if (layout.markers.empty()) throw std::invalid_argument("tracker: the marker layout has no markers");
  gate_scale_ = layoutGateScale(layout, params.reference_spacing);
  params_.search_radius *= gate_scale_;
  params_.neighbours.radius *= gate_scale_;
  params_.ray_gate *= gate_scale_;
  const std::size_t n = layout.markers.size();
  layout_index_ = spatialOrder(layout);
  MarkerLayout internal;
  internal.markers.reserve(n);
  for (const std::uint32_t li : layout_index_) internal.markers.push_back(layout.markers[li]);
  model_ = NeighbourModel(internal, params_.neighbours);
  neutral_.resize(n);
  is_head_.resize(n);
  colour_.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    neutral_[i] = internal.markers[i].neutral_position;
    is_head_[i] = internal.markers[i].head_marker ? 1 : 0;
    colour_[i] = internal.markers[i].colour_class;
  }
  ConstantVelocityKalmanParams filter;
  filter.measurement_variance = params.measurement_sigma * params.measurement_sigma;
  filter.process_noise_density = params.process_noise;
  filter.initial_velocity_variance = kInitialVelocitySigma * kInitialVelocitySigma;
  tracks_.assign(n, IsotropicConstantVelocityKalman3(filter));
  // Each unordered neighbour pair once: slot_pair_[i * stride + b] is the pair of marker i and its
  // neighbour b.
  const std::size_t stride = static_cast<std::size_t>(params.neighbours.max_neighbours);
  std::vector<std::array<std::uint32_t, 3>> slots;  // lower index, higher index, i * stride + b
  for (std::size_t i = 0; i < n; ++i) {
    const std::vector<Neighbour>& list = model_.neighbours(i);
    for (std::size_t b = 0; b < list.size(); ++b) {
      const std::uint32_t j = list[b].index;
      slots.push_back({std::min(static_cast<std::uint32_t>(i), j), std::max(static_cast<std::uint32_t>(i), j),
                       static_cast<std::uint32_t>(i * stride + b)});
    }
  }
  std::sort(slots.begin(), slots.end());
  slot_pair_.assign(n * stride, 0u);
  for (std::size_t k = 0; k < slots.size(); ++k) {
    if (k == 0 || slots[k][0] != slots[k - 1][0] || slots[k][1] != slots[k - 1][1]) {
      similarity_pairs_.push_back({slots[k][0], slots[k][1]});
    }
    slot_pair_[slots[k][2]] = static_cast<std::uint32_t>(similarity_pairs_.size() - 1);
  }
  dissimilarity_.assign(similarity_pairs_.size(), 0.0f);
  relations_.resize(similarity_pairs_.size());
  similarity_samples_.assign(n, 0u);
  missing_for_.assign(n, 0);
  lost_for_.assign(n, 0);
  reliable_.assign(n, 0);
  reprediction_.resize(n);
  repredicted_.assign(n, 0);
  accepted_now_.assign(n, 0);
  preferred_.assign(n, 0u);
  preferred_current_.assign(n, 0);
  marker_best_.resize(n);
  predicted_.resize(n);
  assigned_.resize(n);
  assigned_distance_.resize(n);
  valid_.resize(n);
  motion_.resize(n);
  usable_.resize(n);
  jf_.resize(n);
  jf_layout_.assign(n, -1.0);
  for (std::size_t i = 0; i < n; ++i) {
    if (!is_head_[i]) facial_.push_back(static_cast<std::uint32_t>(i));
  }
  facial_motion_.resize(facial_.size());
  facial_observed_.resize(facial_.size());
  reset();
  resets_ = 0;
}

void MarkerTracker::reset() {
  for (std::size_t i = 0; i < tracks_.size(); ++i) {
    tracks_[i].reset(neutral_[i]);
  }
  std::fill(dissimilarity_.begin(), dissimilarity_.end(), 0.0f);
  std::fill(relations_.begin(), relations_.end(), PairRelation());
  std::fill(similarity_samples_.begin(), similarity_samples_.end(), 0u);
  std::fill(preferred_current_.begin(), preferred_current_.end(), 0);
  std::fill(missing_for_.begin(), missing_for_.end(), 0u);
  std::fill(lost_for_.begin(), lost_for_.end(), 0u);
  observed_position_.assign(tracks_.size(), Eigen::Vector3d::Zero());
  observed_step_.assign(tracks_.size(), Eigen::Vector3d::Zero());
  observed_age_.assign(tracks_.size(), std::numeric_limits<std::uint32_t>::max());
  gains_.assign(tracks_.size(), NeighbourGain());
  neighbour_error_.assign(tracks_.size(), 0.0);
  low_rank_error_.assign(tracks_.size(), 0.0);
  error_samples_.assign(tracks_.size(), 0u);
  low_rank_fitted_ = false;
  low_rank_ = LowRankMotionModel(facial_.size(), params_.low_rank);
  frames_ = 0;
  last_stamp_ = 0.0;
  frame_period_ = params_.nominal_dt;
  ++resets_;
}

template <typename Visit>
void MarkerTracker::forEachNear(const Eigen::Vector3d& p, double radius, std::uint8_t colour, Visit&& visit) const {
  // Cells are twice the gate, so a cube [p - r, p + r] with r <= 2 gates meets at most 3 cells per
  // axis (2 for r <= 1 gate).
  grid_.forEachNear(p, std::min(radius, kMaxGateScale * params_.search_radius), colour, visit);
}

template <typename F>
void MarkerTracker::forEachBlobSlot(const Candidate& c, F&& f) const {
  const std::int32_t blobs[kNumViews] = {c.frontal_blob, c.left_blob, c.right_blob};
  for (int v = 0; v < kNumViews; ++v) {
    if (blobs[v] >= 0) f(static_cast<std::size_t>(v) * blob_stride_ + static_cast<std::size_t>(blobs[v]));
  }
}

void MarkerTracker::gatePairs(const CandidateFrame& frame, std::uint32_t i, const Eigen::Vector3d& p, bool free_only,
                              std::vector<Pair>* pairs) const {
  const double r2 = params_.search_radius * params_.search_radius;
  forEachNear(p, params_.search_radius, colour_[i], [&](std::uint32_t c) {
    if ((free_only && candidate_used_[c]) || dominated_[c]) return;
    const double d2 = (frame.candidates[c].position - p).squaredNorm();
    if (d2 <= r2) pairs->push_back({d2, i, c});
  });
}

namespace {
int blobViews(const Candidate& c) { return (c.frontal_blob >= 0) + (c.left_blob >= 0) + (c.right_blob >= 0); }
// Whether a candidate of residual `own` is a crossed pairing beside one of residual `best`.
bool dominates(double best, double own) { return kDominanceRatio * best < own && own - best > kDominanceMargin; }
}  // namespace

void MarkerTracker::findDominated(const CandidateFrame& frame) {
  const std::size_t m = frame.candidates.size();
  dominated_.assign(m, 0);
  // Blob indices of each view, for blob_stride_ (shared by all views) and a compact slot table
  // (each view's range of indices only).
  std::array<int, kNumViews> lo, hi;
  lo.fill(std::numeric_limits<int>::max());
  hi.fill(-1);
  for (const Candidate& c : frame.candidates) {
    const int blobs[kNumViews] = {c.frontal_blob, c.left_blob, c.right_blob};
    for (int v = 0; v < kNumViews; ++v) {
      if (blobs[v] < 0) continue;
      lo[v] = std::min(lo[v], blobs[v]);
      hi[v] = std::max(hi[v], blobs[v]);
    }
  }
  blob_stride_ = static_cast<std::size_t>(std::max({hi[0], hi[1], hi[2]}) + 1);
  if (!params_.rectification) return;  // the plain baseline takes any candidate
  std::array<int, kNumViews> base;
  int slots = 0;
  for (int v = 0; v < kNumViews; ++v) {
    base[v] = slots - lo[v];
    if (hi[v] >= 0) slots += hi[v] - lo[v] + 1;
  }
  auto forEachSlot = [&](const Candidate& c, auto&& f) {
    const int blobs[kNumViews] = {c.frontal_blob, c.left_blob, c.right_blob};
    for (int v = 0; v < kNumViews; ++v) {
      if (blobs[v] >= 0) f(static_cast<std::size_t>(base[v] + blobs[v]));
    }
  };
  // Both conditions of dominates() hold for a residual if they hold for any larger one, so a
  // candidate is dominated in a blob exactly when the smallest residual there among the candidates
  // of its colour with at least as many views dominates it (its own residual never does). One pass
  // gathers each blob's smallest residual over the candidates of at least 1, 2 and 3 views; a
  // second reads them, without visiting the other candidates of a blob.
  const std::size_t table = static_cast<std::size_t>(slots);
  slot_min_residual_.assign(table * kNumViews, std::numeric_limits<double>::infinity());
  slot_colour_.assign(table, -1);
  bool one_colour = true;  // every blob's candidates have its colour (as triangulation makes them)
  for (const Candidate& c : frame.candidates) {
    const int views = blobViews(c);
    forEachSlot(c, [&](std::size_t s) {
      double* best = &slot_min_residual_[s * kNumViews];
      for (int k = 0; k < views; ++k) {
        if (c.residual < best[k]) best[k] = c.residual;  // a NaN residual dominates nothing
      }
      if (slot_colour_[s] < 0) slot_colour_[s] = c.colour_class;
      one_colour = one_colour && slot_colour_[s] == c.colour_class;
    });
  }
  if (!one_colour) {
    findDominatedByColour(frame);
    return;
  }
  for (std::size_t c = 0; c < m; ++c) {
    const Candidate& ca = frame.candidates[c];
    const int views = blobViews(ca);
    if (views == 0) continue;
    const std::size_t k = static_cast<std::size_t>(views - 1);
    std::uint8_t dominated = 0;
    forEachSlot(ca, [&](std::size_t s) { dominated |= dominates(slot_min_residual_[s * kNumViews + k], ca.residual) ? 1 : 0; });
    dominated_[c] = dominated;
  }
}

void MarkerTracker::findDominatedByColour(const CandidateFrame& frame) {
  // Blobs shared by candidates of several colours: each candidate against the others of its
  // colour in each of its blobs, through per-slot linked lists (slot_first_, then blob_next_).
  const std::size_t m = frame.candidates.size();
  slot_first_.assign(blob_stride_ * kNumViews, -1);
  blob_entries_.clear();
  blob_next_.clear();
  for (std::size_t c = 0; c < m; ++c) {
    forEachBlobSlot(frame.candidates[c], [&](std::size_t b) {
      blob_entries_.push_back(static_cast<std::uint32_t>(c));
      blob_next_.push_back(slot_first_[b]);
      slot_first_[b] = static_cast<std::int32_t>(blob_entries_.size() - 1);
    });
  }
  for (std::size_t c = 0; c < m; ++c) {
    const Candidate& ca = frame.candidates[c];
    forEachBlobSlot(ca, [&](std::size_t b) {
      for (std::int32_t e = slot_first_[b]; e >= 0 && !dominated_[c]; e = blob_next_[e]) {
        const Candidate& cb = frame.candidates[blob_entries_[e]];
        if (cb.colour_class != ca.colour_class || blobViews(cb) < blobViews(ca)) continue;
        if (dominates(cb.residual, ca.residual)) dominated_[c] = 1;
      }
    });
  }
}

void MarkerTracker::associate(const CandidateFrame& frame) {
  std::fill(assigned_.begin(), assigned_.end(), -1);
  std::fill(valid_.begin(), valid_.end(), 0);
  std::fill(jf_.begin(), jf_.end(), -1.0);
  candidate_used_.assign(frame.candidates.size(), 0);
  grid_.build(frame, 2.0 * params_.search_radius);
  findDominated(frame);
  // All (marker, candidate) pairs inside the gate, then greedy by distance: each marker and each
  // candidate is used at most once, and the closest pairs are settled first.
  pairs_.clear();
  for (std::size_t i = 0; i < predicted_.size(); ++i) {
    if (reliable_[i]) gatePairs(frame, static_cast<std::uint32_t>(i), predicted_[i], false, &pairs_);
  }
  stats_.gate_pairs = static_cast<std::uint32_t>(pairs_.size());
  auto assign = [&](const Pair& pr) {
    assigned_[pr.marker] = static_cast<int>(pr.candidate);
    assigned_distance_[pr.marker] = std::sqrt(pr.distance);
    candidate_used_[pr.candidate] = 1;
  };
  // A pair that is both its marker's and its candidate's strictly nearest is settled at once: the
  // greedy order takes it before any other pair of either side. Only the rest are sorted (most
  // markers have such a pair, and the sort is the part of the work that grows faster than the
  // markers).
  constexpr double kInf = std::numeric_limits<double>::infinity();
  marker_best_.assign(predicted_.size(), {kInf, kInf, -1});
  candidate_best_.assign(frame.candidates.size(), {kInf, kInf, -1});
  for (const Pair& pr : pairs_) {
    marker_best_[pr.marker].offer(pr.distance, static_cast<std::int32_t>(pr.candidate));
    candidate_best_[pr.candidate].offer(pr.distance, static_cast<std::int32_t>(pr.marker));
  }
  std::size_t rest = 0;
  for (const Pair& pr : pairs_) {
    const Best& mb = marker_best_[pr.marker];
    const Best& cb = candidate_best_[pr.candidate];
    if (mb.index == static_cast<std::int32_t>(pr.candidate) && cb.index == static_cast<std::int32_t>(pr.marker) &&
        mb.d1 < mb.d2 && cb.d1 < cb.d2) {
      assign(pr);
    }
  }
  for (const Pair& pr : pairs_) {
    if (assigned_[pr.marker] < 0 && !candidate_used_[pr.candidate]) pairs_[rest++] = pr;
  }
  pairs_.resize(rest);
  std::sort(pairs_.begin(), pairs_.end(), [](const Pair& a, const Pair& b) { return a.distance < b.distance; });
  for (const Pair& pr : pairs_) {
    if (assigned_[pr.marker] >= 0 || candidate_used_[pr.candidate]) continue;
    assign(pr);
  }
}

bool MarkerTracker::isValid(std::size_t i, const Eigen::Vector3d& position, double* jf) const {
  if (is_head_[i]) {
    // Rigid in the head frame: a valid head marker stays at its neutral position.
    const double offset = (position - neutral_[i]).norm();
    *jf = offset / params_.head_marker_tolerance * params_.jf_threshold;
    return offset <= params_.head_marker_tolerance;
  }
  *jf = model_.judge(i, position - neutral_[i], motion_, usable_);
  return *jf < 0.0 || *jf <= params_.jf_threshold;  // too few neighbours: the gate alone decides
}

void MarkerTracker::updateSimilarity() {
  // Running mean of each neighbour pair's squared motion difference, over the frames where both
  // are tracked: the neighbours that move like marker i, to estimate it from when it goes missing.
  for (std::size_t i = 0; i < valid_.size(); ++i) {
    if (valid_[i] && !is_head_[i]) ++similarity_samples_[i];
    if (valid_[i]) preferred_current_[i] = 0;  // its pairs change now
  }
  for (std::size_t k = 0; k < similarity_pairs_.size(); ++k) {
    const std::array<std::uint32_t, 2>& pair = similarity_pairs_[k];
    if (!valid_[pair[0]] || !valid_[pair[1]]) continue;
    const float d2 = static_cast<float>((motion_[pair[0]] - motion_[pair[1]]).squaredNorm());
    dissimilarity_[k] += kSimilarityRate * (d2 - dissimilarity_[k]);
    PairRelation& rel = relations_[k];
    const float r = std::max(kRelationRate, 1.0f / static_cast<float>(rel.samples + 1));
    const Eigen::Array3f da = motion_[pair[0]].cast<float>().array() - rel.mean_a;
    const Eigen::Array3f db = motion_[pair[1]].cast<float>().array() - rel.mean_b;
    rel.mean_a += r * da;
    rel.mean_b += r * db;
    // Exponentially weighted moments (West's update: the new sample about the new mean).
    rel.var_a = (1.0f - r) * (rel.var_a + r * da * da);
    rel.var_b = (1.0f - r) * (rel.var_b + r * db * db);
    rel.cov = (1.0f - r) * (rel.cov + r * da * db);
    ++rel.samples;
  }
}

std::uint32_t MarkerTracker::similarNeighbours(std::size_t i) const {
  const std::size_t count = model_.neighbours(i).size();
  if (count == 0) return 0;
  const std::uint32_t* pair = &slot_pair_[i * static_cast<std::size_t>(params_.neighbours.max_neighbours)];
  float d[32];
  for (std::size_t b = 0; b < count; ++b) d[b] = dissimilarity_[pair[b]];
  const int kept = std::max(1, static_cast<int>(std::lround(params_.neighbours.alpha * count)));
  // The `kept` least dissimilar neighbours, ties to the earlier slot: neighbour u is one when fewer
  // than `kept` others come before it in that order. Counting takes no unpredictable branches (a
  // selection does, on every tracked marker every frame).
  std::uint32_t mask = 0;
  for (std::size_t u = 0; u < count; ++u) {
    const float du = d[u];
    int before = 0;
    for (std::size_t w = 0; w < u; ++w) before += d[w] <= du;
    for (std::size_t w = u + 1; w < count; ++w) before += d[w] < du;
    mask |= static_cast<std::uint32_t>(before < kept) << u;
  }
  return mask;
}

void MarkerTracker::resolveConflicts(const CandidateFrame& frame, std::uint32_t* num_conflicts) {
  // Tracking conflicts: two valid motions sharing a 2D blob in any view. Settle them in order of
  // closeness to the prediction; a motion whose blob is already taken is dropped.
  // blob_stride_ is this frame's, from findDominated().
  blob_owner_.assign(blob_stride_ * kNumViews, -1);
  // A motion whose blobs no other valid motion uses can neither lose nor win a conflict: it claims
  // them at once, and only the motions sharing a blob are ordered. blob_owner_ counts the claims
  // first (-1 - count); an unshared motion's blobs are no other motion's, so claiming them does
  // not change what the others read.
  for (std::size_t i = 0; i < valid_.size(); ++i) {
    if (valid_[i]) forEachBlobSlot(frame.candidates[assigned_[i]], [&](std::size_t b) { --blob_owner_[b]; });
  }
  order_.clear();
  for (std::size_t i = 0; i < valid_.size(); ++i) {
    if (!valid_[i]) continue;
    const Candidate& c = frame.candidates[assigned_[i]];
    bool shared = false;
    forEachBlobSlot(c, [&](std::size_t b) { shared = shared || blob_owner_[b] < -2; });
    if (shared) {
      order_.push_back(static_cast<std::uint32_t>(i));
    } else {
      claimBlobs(c, i);
    }
  }
  // The shared motions' blobs are freed for the ordered pass.
  for (const std::uint32_t i : order_)
    forEachBlobSlot(frame.candidates[assigned_[i]], [&](std::size_t b) { blob_owner_[b] = -1; });
  std::sort(order_.begin(), order_.end(),
            [&](std::uint32_t a, std::uint32_t b) { return assigned_distance_[a] < assigned_distance_[b]; });
  for (const std::uint32_t i : order_) {
    const Candidate& c = frame.candidates[assigned_[i]];
    if (!blobsFree(c)) {
      valid_[i] = 0;
      ++*num_conflicts;
      continue;
    }
    claimBlobs(c, i);
  }
}

void MarkerTracker::yieldToRivals(const CandidateFrame& frame, std::uint32_t* num_conflicts) {
  // Two markers that come within a marker diameter of each other share their blobs, in every view
  // at worst: one candidate between them, which the marker still tracked takes while the other is
  // estimated beside it. As they part, the tracked one's prediction has followed that common
  // centroid, and the nearest candidate in its gate may be the other's. A candidate that a marker
  // without a candidate this frame predicts within kRivalRatio of the holder's distance is as
  // likely that one's: the holder gives it up, and re-acquisition, which leaves a candidate that
  // two markers predict alike alone, settles it for both. The decisions are made on this frame's
  // associations and applied together, so the order of the markers does not matter. The rivals
  // are re-acquisition's, at their own predictions: no marker is predicted again yet this frame.
  pending_.clear();
  for (std::size_t j = 0; j < valid_.size(); ++j) {
    if (valid_[j] || is_head_[j]) continue;
    pending_.push_back(static_cast<std::uint32_t>(j));
    repredicted_[j] = 0;
  }
  yielded_.clear();
  if (pending_.empty()) return;
  buildRivalGrid();
  for (std::size_t i = 0; i < valid_.size(); ++i) {
    if (!valid_[i] || is_head_[i]) continue;
    const Eigen::Vector3d& position = frame.candidates[assigned_[i]].position;
    if (claimedByAnother(i, position, (position - predicted_[i]).squaredNorm()))
      yielded_.push_back(static_cast<std::uint32_t>(i));
  }
  for (const std::uint32_t i : yielded_) {
    forEachBlobSlot(frame.candidates[assigned_[i]], [&](std::size_t b) {
      if (blob_owner_[b] == static_cast<std::int32_t>(i)) blob_owner_[b] = -1;
    });
    candidate_used_[assigned_[i]] = 0;
    valid_[i] = 0;
    ++*num_conflicts;
  }
}

bool MarkerTracker::crossingNearer(const CandidateFrame& frame, std::size_t i, std::uint32_t candidate, const Eigen::Vector3d& p,
                                   double d2) const {
  // A blob merged from two markers' images lies between them, and of its pairings with each
  // marker's own blob in another view the one whose rays meet worse is set aside as crossed
  // (step 2), although it is a true one: the marker whose pairing it is would take the other
  // marker's. A crossed pairing of the candidate's blobs that lies clearly nearer the marker's
  // prediction than the candidate, and whose other blobs no other valid marker uses (else it is
  // that marker's ghost), makes the candidate as likely another marker's.
  const Candidate& taken = frame.candidates[candidate];
  const double reach2 = d2 / (kRivalRatio * kRivalRatio);
  const std::int32_t self = static_cast<std::int32_t>(i);
  bool nearer = false;
  forEachNear(p, std::sqrt(reach2), colour_[i], [&](std::uint32_t k) {
    if (nearer || !dominated_[k] || (frame.candidates[k].position - p).squaredNorm() >= reach2) return;
    const Candidate& crossed = frame.candidates[k];
    const bool shares = (crossed.frontal_blob >= 0 && crossed.frontal_blob == taken.frontal_blob) ||
                        (crossed.left_blob >= 0 && crossed.left_blob == taken.left_blob) ||
                        (crossed.right_blob >= 0 && crossed.right_blob == taken.right_blob);
    bool unexplained = true;
    forEachBlobSlot(crossed, [&](std::size_t b) { unexplained = unexplained && (blob_owner_[b] < 0 || blob_owner_[b] == self); });
    nearer = shares && unexplained;
  });
  return nearer;
}

bool MarkerTracker::blobsFree(const Candidate& c) const {
  bool free = true;
  forEachBlobSlot(c, [&](std::size_t b) { free = free && blob_owner_[b] < 0; });
  return free;
}

void MarkerTracker::claimBlobs(const Candidate& c, std::size_t i) {
  forEachBlobSlot(c, [&](std::size_t b) { blob_owner_[b] = static_cast<std::int32_t>(i); });
}

void MarkerTracker::take(std::size_t i, std::uint32_t candidate, double distance, double jf) {
  assigned_[i] = static_cast<int>(candidate);
  assigned_distance_[i] = distance;
  candidate_used_[candidate] = 1;
  valid_[i] = 1;
  jf_[i] = jf;
}

void MarkerTracker::accept(const CandidateFrame& frame, std::size_t i, std::uint32_t candidate, double distance, double jf) {
  claimBlobs(frame.candidates[candidate], i);
  take(i, candidate, distance, jf);
  accepted_now_[i] = 1;
}

void MarkerTracker::buildRivalGrid() {
  rival_points_.candidates.clear();
  rival_marker_.clear();
  for (const std::uint32_t j : pending_) {
    if (valid_[j]) continue;
    Candidate c;
    c.position = repredicted_[j] ? reprediction_[j] : predicted_[j];
    c.colour_class = colour_[j];
    rival_points_.candidates.push_back(c);
    rival_marker_.push_back(j);
  }
  rival_grid_.build(rival_points_, 2.0 * params_.search_radius);
}

bool MarkerTracker::claimedByAnother(std::size_t i, const Eigen::Vector3d& position, double d2) const {
  // Every untracked marker of the colour, not only i's neighbours: under a large expression skin
  // folds together, and a marker far from i on the neutral face may lie beside it now. Both
  // predictions are estimates from neighbours, millimetres off under such motion, so a rival
  // within kRivalRatio of i's distance leaves the candidate ambiguous, and it is left alone.
  const double reach2 = kRivalRatio * kRivalRatio * d2;
  bool claimed = false;
  rival_grid_.forEachNear(position, std::sqrt(reach2), colour_[i], [&](std::uint32_t k) {
    const std::uint32_t j = rival_marker_[k];
    if (claimed || j == i || valid_[j]) return;
    claimed = (rival_points_.candidates[k].position - position).squaredNorm() < reach2;
  });
  return claimed;
}

std::size_t MarkerTracker::propagate(const CandidateFrame& frame, bool all) {
  // One round: every facial marker without a valid tracking but with tracked neighbours is
  // predicted from their motion (eq. 9 on this frame's measurements only), and takes the nearest
  // free candidate in its gate that passes the JF test, unless another such marker's prediction
  // is nearer to that candidate (it is then more likely that marker's). The motions of this
  // round's acceptances serve the next round, so a region re-enters from its border inwards;
  // after the first round only the markers next to a new acceptance are looked at again.
  examined_.clear();
  for (const std::uint32_t i : pending_) {
    if (valid_[i]) continue;
    const std::vector<Neighbour>& list = model_.neighbours(i);
    if (!all) {
      bool dirty = false;
      for (const Neighbour& nb : list) dirty = dirty || accepted_now_[nb.index];
      if (!dirty) continue;
    }
    repredicted_[i] = 0;
    if (usableNeighbours(i) < 2) continue;
    Eigen::Vector3d v;
    if (!estimateFromNeighbours(i, EstimationMethod::InverseDistance, motion_, usable_, preferred_[i], &v, nullptr)) continue;
    reprediction_[i] = neutral_[i] + v;
    repredicted_[i] = 1;
    examined_.push_back(i);
  }
  for (const std::uint32_t i : just_accepted_) accepted_now_[i] = 0;
  just_accepted_.clear();
  if (!examined_.empty()) buildRivalGrid();
  ++stats_.propagation_rounds;
  stats_.propagation_examined += static_cast<std::uint32_t>(examined_.size());
  for (const std::uint32_t i : examined_) {
    retry_.clear();
    gatePairs(frame, i, reprediction_[i], true, &retry_);
    std::sort(retry_.begin(), retry_.end(), [](const Pair& a, const Pair& b) { return a.distance < b.distance; });
    for (const Pair& pr : retry_) {
      const Candidate& cand = frame.candidates[pr.candidate];
      if (!blobsFree(cand)) continue;
      if (claimedByAnother(i, cand.position, pr.distance)) continue;
      if (crossingNearer(frame, i, pr.candidate, reprediction_[i], pr.distance)) continue;
      double jf = -1.0;
      if (!isValid(i, cand.position, &jf) || jf < 0.0) continue;
      accept(frame, i, pr.candidate, std::sqrt(pr.distance), jf);
      just_accepted_.push_back(i);
      break;
    }
  }
  for (const std::uint32_t i : just_accepted_) {
    motion_[i] = frame.candidates[assigned_[i]].position - neutral_[i];
    usable_[i] = 1;
  }
  return just_accepted_.size();
}

std::size_t MarkerTracker::seed(const CandidateFrame& frame, bool gap, bool judged_only) {
  // Markers with fewer than two tracked neighbours to be predicted from (the face was hidden,
  // frames were dropped, or a group of a sparse layout whose neighbours are each other and ghosts
  // went missing together): a one-to-one assignment of the pairs that are each other's nearest
  // with no close rival on either side, around the marker's own prediction (a wider gate after a
  // gap or a long loss).
  const std::size_t n = valid_.size();
  const std::size_t m = frame.candidates.size();
  candidate_best_.assign(m, {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(), -1});
  pairs_.clear();
  for (std::size_t i = 0; i < n; ++i) {
    marker_best_[i] = {std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(), -1};
    if (valid_[i] || is_head_[i]) continue;
    if (usableNeighbours(i) >= 2) continue;  // propagation's business
    const double gate = (gap || lost_for_[i] >= kRelockFrames ? kMaxGateScale : 1.0) * params_.search_radius;
    const double g2 = gate * gate;
    const std::uint8_t colour = colour_[i];
    const Eigen::Vector3d& p = predicted_[i];
    forEachNear(p, gate, colour, [&](std::uint32_t c) {
      const double d2 = (frame.candidates[c].position - p).squaredNorm();
      if (d2 > g2) return;
      // Used candidates count as rivals too: a candidate near a tracked marker is not this one's.
      marker_best_[i].offer(d2, static_cast<std::int32_t>(c));
      candidate_best_[c].offer(d2, static_cast<std::int32_t>(i));
    });
  }
  const double ratio2 = kRivalRatio * kRivalRatio;
  std::fill(usable_.begin(), usable_.end(), 0);
  for (std::size_t i = 0; i < n; ++i) {
    if (valid_[i]) {
      usable_[i] = is_head_[i] ? 0 : 1;
      continue;
    }
    const Best& mb = marker_best_[i];
    if (mb.index < 0 || candidate_used_[mb.index] || dominated_[mb.index]) continue;
    const Best& cb = candidate_best_[mb.index];
    if (cb.index != static_cast<std::int32_t>(i)) continue;
    if (mb.d2 < ratio2 * mb.d1 || cb.d2 < ratio2 * cb.d1) continue;
    if (!blobsFree(frame.candidates[mb.index])) continue;
    pairs_.push_back({mb.d1, static_cast<std::uint32_t>(i), static_cast<std::uint32_t>(mb.index)});
    motion_[i] = frame.candidates[mb.index].position - neutral_[i];
    usable_[i] = 1;
  }
  // The seeds are judged by JF against the tracked markers and each other; with `judged_only` a
  // seed that JF cannot judge (fewer than two such neighbours) is not taken on its gate alone.
  std::size_t accepted = 0;
  for (const Pair& pr : pairs_) {
    const Candidate& cand = frame.candidates[pr.candidate];
    double jf = -1.0;
    if (!isValid(pr.marker, cand.position, &jf) || (judged_only && jf < 0.0) || !blobsFree(cand)) continue;
    accept(frame, pr.marker, pr.candidate, std::sqrt(pr.distance), jf);
    ++accepted;
  }
  std::fill(accepted_now_.begin(), accepted_now_.end(), 0);
  useValidMotions(frame);
  return accepted;
}

std::size_t MarkerTracker::usableNeighbours(std::size_t i) const {
  std::size_t count = 0;
  for (const Neighbour& nb : model_.neighbours(i)) count += usable_[nb.index];
  return count;
}

std::size_t MarkerTracker::useValidMotions(const CandidateFrame& frame) {
  std::size_t usable = 0;
  for (std::size_t i = 0; i < valid_.size(); ++i) {
    usable_[i] = valid_[i] && !is_head_[i] ? 1 : 0;
    usable += usable_[i];
    if (valid_[i]) motion_[i] = frame.candidates[assigned_[i]].position - neutral_[i];
  }
  return usable;
}

std::size_t MarkerTracker::propagateAll(const CandidateFrame& frame) {
  std::size_t accepted = 0;
  if (pending_.empty()) return 0;  // every facial marker is tracked
  for (int round = 0; round < kMaxPropagationRounds; ++round) {
    const std::size_t now = propagate(frame, round == 0);
    accepted += now;
    stats_.propagated += static_cast<std::uint32_t>(now);
    if (now == 0) break;
  }
  for (const std::uint32_t i : just_accepted_) accepted_now_[i] = 0;
  just_accepted_.clear();
  return accepted;
}

void MarkerTracker::reacquire(const CandidateFrame& frame, bool gap) {
  const std::size_t n = valid_.size();
  pending_.clear();
  std::size_t tracked = useValidMotions(frame);
  for (std::size_t i = 0; i < n; ++i) {
    if (valid_[i] || is_head_[i]) continue;
    pending_.push_back(static_cast<std::uint32_t>(i));
    repredicted_[i] = 0;
    // A marker untracked since its mask was found has the same pairs' history: the same mask.
    if (!preferred_current_[i]) {
      preferred_[i] = similarity_samples_[i] >= kMinSimilaritySamples ? similarNeighbours(i) : 0u;
      preferred_current_[i] = 1;
    }
  }
  just_accepted_.clear();
  stats_.reacquiring = static_cast<std::uint32_t>(pending_.size());
  tracked += propagateAll(frame);
  // Markers that propagation cannot reach are seeded. In an unbroken sequence with most of the face
  // tracked a seed must pass a JF judgement: a region out of view re-enters from its border, where
  // propagation judges every candidate, and a lone seed beside it would be judged by its gate only
  // (which a ghost passes too). Such judged seeds re-acquire a group of markers that has no
  // tracked neighbour of its own (holes of a sparse layout), which propagation never could. After
  // the face as a whole was lost (hidden, frames dropped) the gate may decide alone.
  const bool face_lost = gap || 2 * tracked < pending_.size() + tracked;
  stats_.seeded = static_cast<std::uint32_t>(seed(frame, gap, !face_lost));
  if (stats_.seeded > 0) propagateAll(frame);
}

double MarkerTracker::advanceTime(double stamp, bool* gap) {
  if (frames_ > 0 && stamp < last_stamp_) reset();
  double dt = frames_ == 0 ? params_.nominal_dt : stamp - last_stamp_;
  // Dropped frames: a step well above the typical one. The typical step follows the stamps (a
  // camera slower than nominal_dt is not a gap every frame) but a single gap hardly moves it.
  *gap = params_.rectification && frames_ > 0 && (dt > kGapSteps * frame_period_ || dt > params_.max_dt);
  if (frames_ > 0) frame_period_ += 0.1 * (std::min(dt, 4.0 * frame_period_) - frame_period_);
  if (dt > params_.max_dt) {
    for (std::size_t i = 0; i < tracks_.size(); ++i) tracks_[i].reset(tracks_[i].position());
    dt = params_.max_dt;
  }
  last_stamp_ = stamp;
  ++frames_;
  return dt;
}

void MarkerTracker::predict(double dt, bool gap) {
  for (std::size_t i = 0; i < tracks_.size(); ++i) {
    if (!params_.rectification) {
      tracks_[i].predict(std::max(0.0, dt));
      predicted_[i] = tracks_[i].position();
      reliable_[i] = 1;
      continue;
    }
    // Long without even an estimate: the face may have done anything meanwhile; its neutral
    // position is the best guess left.
    if (!is_head_[i] && lost_for_[i] >= kRelockFrames) tracks_[i].reset(neutral_[i]);
    if (gap && missing_for_[i] == 0) {
      const Eigen::Vector3d p =
          tracks_[i].position() + std::min(dt, kMaxExtrapolationSteps * frame_period_) * tracks_[i].velocity();
      tracks_[i].reset(p);
    } else {
      tracks_[i].predict(std::max(0.0, dt));
    }
    predicted_[i] = tracks_[i].position();
    // Only last frame's tracking makes a prediction good enough for the marker's own gate; the
    // others are re-acquired from this frame's tracked neighbours (reacquire()).
    reliable_[i] = is_head_[i] || (!gap && missing_for_[i] == 0) ? 1 : 0;
  }
}

std::uint32_t MarkerTracker::judgeAssociations(const CandidateFrame& frame) {
  const std::size_t n = tracks_.size();
  // Tentative motions of this frame: the associated candidate, else the prediction.
  for (std::size_t i = 0; i < n; ++i) {
    motion_[i] = (assigned_[i] >= 0 ? frame.candidates[assigned_[i]].position : predicted_[i]) - neutral_[i];
    usable_[i] = reliable_[i] && !is_head_[i] ? 1 : 0;
  }
  std::uint32_t false_tracking = 0;
  for (std::size_t i = 0; i < n; ++i) {
    if (assigned_[i] < 0) continue;
    double jf = -1.0;
    valid_[i] = isValid(i, frame.candidates[assigned_[i]].position, &jf) ? 1 : 0;
    if (!valid_[i] && !is_head_[i] && usableNeighbours(i) < kMinTrackJudges) {
      valid_[i] = 1;  // too few neighbours to judge the marker's own track: the gate decides
      jf = -1.0;
    }
    jf_[i] = jf;
    if (!valid_[i]) ++false_tracking;
  }
  return false_tracking;
}

void MarkerTracker::retryFalseTracks(const CandidateFrame& frame) {
  // The true candidate may lie just behind a ghost: the others are tried nearest first.
  const std::size_t n = tracks_.size();
  for (std::size_t i = 0; i < n; ++i) {
    if (assigned_[i] < 0 || valid_[i]) continue;
    candidate_used_[assigned_[i]] = 0;
    assigned_[i] = -1;
    motion_[i] = predicted_[i] - neutral_[i];
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (assigned_[i] >= 0 || jf_[i] < 0.0) continue;
    retry_.clear();
    gatePairs(frame, static_cast<std::uint32_t>(i), predicted_[i], true, &retry_);
    std::sort(retry_.begin(), retry_.end(), [](const Pair& a, const Pair& b) { return a.distance < b.distance; });
    for (const Pair& pr : retry_) {
      double jf = -1.0;
      if (!isValid(i, frame.candidates[pr.candidate].position, &jf)) continue;
      take(i, pr.candidate, std::sqrt(pr.distance), jf);
      break;
    }
  }
}

void MarkerTracker::estimateMissing(const CandidateFrame& frame) {
  // Final motions: tracked markers measured; the others estimated from their neighbours, in
  // passes so that an estimate can lean on a neighbour estimated in the previous pass.
  const std::size_t n = tracks_.size();
  std::vector<std::uint8_t>& known = usable_;
  std::vector<double>& support = estimate_support_;
  support.assign(n, 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    known[i] = (valid_[i] && !is_head_[i]) ? 1 : 0;
    if (valid_[i]) motion_[i] = frame.candidates[assigned_[i]].position - neutral_[i];
  }
  estimated_.assign(n, 0);
  if (!params_.rectification) return;
  updateSimilarity();
  learnGains();
  // Eq. 9's neighbours with the motion's slope across them (LinearField) where no learnt relations
  // speak for the marker; re-acquisition keeps eq. 9 itself (its predictions only open a gate).
  const EstimationMethod fill_method =
      params_.estimation == EstimationMethod::InverseDistance ? EstimationMethod::LinearField : params_.estimation;
  scoreEstimates(fill_method);
  // Until nothing changes: a region seen in no view is filled from its border inwards.
  bool relaxed = false;
  for (std::size_t pass = 0; pass < 2 * n; ++pass) {
    bool any = false, waiting = false;
    next_known_ = known;
    for (std::size_t i = 0; i < n; ++i) {
      if (valid_[i] || estimated_[i] || is_head_[i]) continue;
      Eigen::Vector3d v;
      double s = 0.0;
      // The similarity history speaks of tracked neighbours only: later passes use them all.
      // reacquire() found each untracked marker's similar neighbours, and updateSimilarity()
      // changed nothing of an untracked marker.
      const std::uint32_t preferred = pass == 0 ? preferred_[i] : 0u;
      if (pass > 0 && !relaxed) {
        int sources = 0;
        for (const Neighbour& nb : model_.neighbours(i)) sources += known[nb.index];
        if (sources < 2) {
          waiting = true;
          continue;
        }
      }
      if (!estimateFromRelations(i, motion_, known, &v, &s) &&
          !estimateFromNeighbours(i, fill_method, motion_, known, preferred, &v, &s)) {
        continue;
      }
      motion_[i] = v;
      support[i] = pass == 0 ? s : 0.5 * s;
      estimated_[i] = 1;
      next_known_[i] = 1;
      any = true;
    }
    if (any) ++stats_.estimation_passes;
    known.swap(next_known_);
    if (!any && (relaxed || !waiting)) break;
    // Where nothing could be estimated from two known neighbours, one will do.
    relaxed = !any;
  }
  // A marker filled in an early pass leant on the neighbours known then, on its region's border
  // side; estimated again from all its known neighbours at once (eq. 9, similar ones first), it
  // hears those filled after it too. Few rounds: converged, a hole that moves more than its
  // border (the chin of an opening jaw) would be flattened to the border's motion.
  const int refinements = stats_.estimation_passes > 0 ? params_.estimate_refinements : 0;
  for (int round = 0; round < refinements; ++round) {
    refined_motion_ = motion_;
    for (std::size_t i = 0; i < n; ++i) {
      if (!estimated_[i]) continue;
      Eigen::Vector3d v;
      if (estimateFromRelations(i, refined_motion_, known, &v, nullptr) ||
          estimateFromNeighbours(i, EstimationMethod::LinearField, refined_motion_, known, preferred_[i], &v, nullptr)) {
        motion_[i] = v;
      }
    }
  }
  if (stats_.estimation_passes > 0) fillFromLowRank();
}

void MarkerTracker::scoreEstimates(EstimationMethod fill_method) {
  // known (usable_) holds this frame's tracked facial markers, motion_ their motions.
  low_rank_fitted_ = false;
  if (!low_rank_.ready()) return;
  for (std::size_t f = 0; f < facial_.size(); ++f) {
    const std::uint32_t i = facial_[f];
    facial_motion_[f] = motion_[i];
    facial_observed_[f] = valid_[i];
  }
  low_rank_fitted_ = low_rank_.fit(facial_motion_, facial_observed_);
  if (!low_rank_fitted_ || frames_ % kEstimateScoringPeriod != 0) return;
  const std::vector<std::uint8_t>& tracked = usable_;
  for (std::size_t f = 0; f < facial_.size(); ++f) {
    const std::uint32_t i = facial_[f];
    if (!tracked[i]) continue;
    Eigen::Vector3d v;
    if (!estimateFromRelations(i, motion_, tracked, &v, nullptr) &&
        !estimateFromNeighbours(i, fill_method, motion_, tracked, 0u, &v, nullptr)) {
      continue;
    }
    const double neighbour = (v - motion_[i]).squaredNorm();
    const double low_rank = (low_rank_.readOffWithout(f, motion_[i]) - motion_[i]).squaredNorm();
    const double r = std::max(kEstimateErrorRate, 1.0 / (error_samples_[i] + 1.0));
    neighbour_error_[i] += r * (neighbour - neighbour_error_[i]);
    low_rank_error_[i] += r * (low_rank - low_rank_error_[i]);
    ++error_samples_[i];
  }
}

void MarkerTracker::fillFromLowRank() {
  if (!low_rank_fitted_) return;
  const double floor = kEstimateErrorFloor * kEstimateErrorFloor;
  for (std::size_t f = 0; f < facial_.size(); ++f) {
    const std::uint32_t i = facial_[f];
    if (!estimated_[i]) continue;
    // Each estimate weighted by the other's error on this marker: the one that explained it better
    // while it was seen speaks for it. A marker scored too little keeps its neighbours' estimate:
    // the model knows of it only the estimates it was given.
    if (error_samples_[i] < kMinEstimateErrorSamples) continue;
    const double neighbour = neighbour_error_[i] + floor, low_rank = low_rank_error_[i] + floor;
    const double share = neighbour / (neighbour + low_rank);
    motion_[i] = share * low_rank_.readOff(f) + (1.0 - share) * motion_[i];
  }
}

void MarkerTracker::learnLowRank() {
  if (!params_.rectification || params_.low_rank.modes == 0) return;
  for (std::size_t f = 0; f < facial_.size(); ++f) {
    const std::uint32_t i = facial_[f];
    // A frame with a lost marker has no motion for it: not learnt from.
    facial_motion_[f] = valid_[i] || estimated_[i] ? motion_[i] : Eigen::Vector3d::Constant(kNaN);
    facial_observed_[f] = valid_[i];
  }
  low_rank_.addFrame(facial_motion_, facial_observed_);
}

void MarkerTracker::learnGains() {
  // known (usable_) holds this frame's tracked facial markers, motion_ their motions.
  const std::vector<std::uint8_t>& tracked = usable_;
  const Eigen::Matrix3d prior = kGainPrior * kGainPrior * Eigen::Matrix3d::Identity();
  for (std::size_t i = 0; i < tracks_.size(); ++i) {
    if (!tracked[i]) continue;
    const std::uint32_t similar = similarity_samples_[i] >= kMinSimilaritySamples ? similarNeighbours(i) : 0u;
    Eigen::Vector3d m;
    if (!model_.estimate(i, EstimationMethod::InverseDistance, motion_, tracked, similar, &m, nullptr)) continue;
    NeighbourGain& g = gains_[i];
    const Eigen::Vector3d& v = motion_[i];
    const double r = g.samples == 0 ? 1.0 : std::max(kGainRate, 1.0 / (g.samples + 1));
    const Eigen::Vector3d dm = m - g.mean_m, dv = v - g.mean_v;
    g.mean_m += r * dm;
    g.mean_v += r * dv;
    // Exponentially weighted covariances (West's update: the new sample about the new mean).
    g.cov_mm = (1.0 - r) * (g.cov_mm + r * dm * dm.transpose());
    g.cov_vm = (1.0 - r) * (g.cov_vm + r * dv * dm.transpose());
    ++g.samples;
    Eigen::Matrix3d gain = (g.cov_vm + prior) * (g.cov_mm + prior).inverse();
    Eigen::Matrix3d departure = gain - Eigen::Matrix3d::Identity();
    const double size = departure.norm();
    if (size > kMaxGainDeparture) departure *= kMaxGainDeparture / size;
    g.gain = Eigen::Matrix3d::Identity() + departure;
    g.offset = g.mean_v - g.gain * g.mean_m;
    const double offset = g.offset.norm();
    if (offset > kMaxGainOffset) g.offset *= kMaxGainOffset / offset;
  }
}

bool MarkerTracker::estimateFromNeighbours(std::size_t i, EstimationMethod method, const std::vector<Eigen::Vector3d>& motions,
                                           const std::vector<std::uint8_t>& known, std::uint32_t preferred, Eigen::Vector3d* v,
                                           double* support) const {
  if (!model_.estimate(i, method, motions, known, preferred, v, support)) return false;
  const NeighbourGain& g = gains_[i];
  if (g.samples >= kMinGainSamples) *v = g.gain * *v + g.offset;
  return true;
}

bool MarkerTracker::estimateFromRelations(std::size_t i, const std::vector<Eigen::Vector3d>& motions,
                                          const std::vector<std::uint8_t>& known, Eigen::Vector3d* v, double* support) const {
  const std::size_t count = model_.numNeighbours(i);
  const std::uint32_t* neighbour = model_.neighbourIndices(i);
  const double* neighbour_weight = model_.neighbourWeights(i);
  const std::uint32_t* pair = &slot_pair_[i * static_cast<std::size_t>(params_.neighbours.max_neighbours)];
  const float prior = kRelationPrior * kRelationPrior;
  const double floor = kRelationFloor * kRelationFloor;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  double weight = 0.0, used_distance_weight = 0.0, total_distance_weight = 0.0;
  int sources = 0;
  for (std::size_t b = 0; b < count; ++b) {
    const std::uint32_t j = neighbour[b];
    total_distance_weight += neighbour_weight[b];
    if (!known[j]) continue;
    const PairRelation& rel = relations_[pair[b]];
    if (rel.samples < kMinRelationSamples) continue;
    const bool i_first = similarity_pairs_[pair[b]][0] == i;
    const Eigen::Array3f& mean_i = i_first ? rel.mean_a : rel.mean_b;
    const Eigen::Array3f& mean_j = i_first ? rel.mean_b : rel.mean_a;
    const Eigen::Array3f& var_i = i_first ? rel.var_a : rel.var_b;
    const Eigen::Array3f& var_j = i_first ? rel.var_b : rel.var_a;
    // The ratio of the two motions' spreads (a reduced major axis), not the regression slope
    // cov / var_j: a neighbour's own independent motion lowers that slope, and a relation is used
    // most where it is extrapolated (a marker hidden while the expression grows). None where the
    // two moved against each other.
    const Eigen::Array3f gain = (rel.cov + prior > 0.0f)
                                    .select(((var_i + prior) / (var_j + prior)).sqrt(), Eigen::Array3f::Zero())
                                    .cwiseMax(kMinRelationGain)
                                    .cwiseMin(kMaxRelationGain);
    // The residual variance of v_i about the relation, over the frames it was learnt from.
    const double residual = (var_i - 2.0f * gain * rel.cov + gain * gain * var_j).max(0.0f).sum();
    const Eigen::Array3f predicted = mean_i + gain * (motions[j].cast<float>().array() - mean_j);
    double w = neighbour_weight[b] / (residual + floor);
    if (estimated_[j]) w *= kEstimatedSourceWeight;
    sum += w * predicted.cast<double>().matrix();
    weight += w;
    used_distance_weight += neighbour_weight[b];
    ++sources;
  }
  if (sources < kMinRelationSources) return false;
  *v = sum / weight;
  if (support) *support = total_distance_weight > 0.0 ? used_distance_weight / total_distance_weight : 0.0;
  return true;
}

void MarkerTracker::observe(std::size_t i, const Eigen::Vector3d& position) {
  // The mean step per frame since the previous observation, when that one is recent.
  const std::uint32_t age = observed_age_[i];
  observed_step_[i] =
      age < kObservedStepFrames ? Eigen::Vector3d((position - observed_position_[i]) / (age + 1.0)) : Eigen::Vector3d::Zero();
  observed_position_[i] = position;
  observed_age_[i] = 0;
}

void MarkerTracker::writeMarkers(const CandidateFrame& frame, MarkerFrame& out) {
  const std::vector<double>& support = estimate_support_;
  for (std::size_t i = 0; i < tracks_.size(); ++i) {
    const std::size_t li = layout_index_[i];
    const MarkerSpec& spec = layout_.markers[li];
    MarkerState& s = out.markers[li];
    jf_layout_[li] = jf_[i];
    s.id = spec.id;
    s.name = spec.name;
    s.colour_class = spec.colour_class;
    s.head_marker = spec.head_marker;
    if (valid_[i]) {
      const Candidate& c = frame.candidates[assigned_[i]];
      s.position = c.position;
      s.status = MarkerStatus::Tracked;
      s.views = viewsOf(c);
      s.candidate = assigned_[i];
      s.quality = jf_[i] < 0.0 ? 0.75f : static_cast<float>(1.0 - 0.5 * std::min(1.0, jf_[i] / params_.jf_threshold));
      tracks_[i].update(c.position);
      missing_for_[i] = 0;
      lost_for_[i] = 0;
      observe(i, c.position);
      ++out.num_tracked;
      continue;
    }
    // (A marker placed on rays or a candidate is observed below.)
    if (!ray_views_[i] && observed_age_[i] < std::numeric_limits<std::uint32_t>::max()) ++observed_age_[i];
    ++missing_for_[i];
    // Quality of an estimate falls with the time since the marker was last measured.
    const double age = 1.0 / (1.0 + missing_for_[i] / 30.0);
    if (!params_.rectification) {
      // Plain Kalman tracking: a marker without a candidate coasts on its prediction, slowing
      // down (constant-velocity coasting would fly off the face within a second).
      s.position = predicted_[i];
      tracks_[i].reset(predicted_[i], kCoastVelocityDecay * tracks_[i].velocity());
      s.status = MarkerStatus::Estimated;
      s.quality = static_cast<float>(0.25 * age);
      ++out.num_estimated;
      continue;
    }
    if (is_head_[i]) {
      s.position = neutral_[i];
      s.status = MarkerStatus::Estimated;
      s.quality = 0.4f;
      tracks_[i].update(neutral_[i]);
      ++out.num_estimated;
      continue;
    }
    if (estimated_[i]) {
      s.position = neutral_[i] + motion_[i];
      s.status = MarkerStatus::Estimated;
      s.quality = static_cast<float>(0.5 * support[i] * age);
      s.views = ray_views_[i];
      if (ray_views_[i]) observe(i, s.position);
      // The estimate holds the track without a velocity of its own: an estimate's error must not
      // integrate into a drift of the prediction.
      tracks_[i].reset(s.position);
      lost_for_[i] = 0;
      ++out.num_estimated;
      continue;
    }
    s.position = Eigen::Vector3d::Constant(kNaN);
    s.status = MarkerStatus::Lost;
    s.quality = 0.0f;
    tracks_[i].reset(tracks_[i].position());
    ++lost_for_[i];
    ++out.num_lost;
  }
}

MarkerFrame MarkerTracker::process(const CandidateFrame& frame) {
  bool gap = false;
  const double dt = advanceTime(frame.stamp, &gap);
  stats_ = TrackerStats();
  predict(dt, gap);
  associate(frame);

  MarkerFrame out;
  out.stamp = frame.stamp;
  out.frame = frame.frame;
  out.markers.resize(tracks_.size());
  if (params_.rectification) {
    out.num_false_tracking = judgeAssociations(frame);
    retryFalseTracks(frame);
    resolveConflicts(frame, &out.num_conflicts);
    yieldToRivals(frame, &out.num_conflicts);
    reacquire(frame, gap);
  } else {
    for (std::size_t i = 0; i < valid_.size(); ++i) valid_[i] = assigned_[i] >= 0 ? 1 : 0;
  }
  estimateMissing(frame);
  placeOnRays(frame);
  learnLowRank();
  writeMarkers(frame, out);
  return out;
}

}  // namespace core
}  // namespace mirror_mocap
