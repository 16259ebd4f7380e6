#include "mirror_mocap/core/tracker.h"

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
constexpr double kInitialVelocitySigma = 0.05;   // m/s
constexpr double kCoastVelocityDecay = 0.5;        // per frame without a measurement
constexpr float kSimilarityRate = 0.02f;            // per tracked frame (a ~2 s memory)
constexpr std::uint32_t kMinSimilaritySamples = 30;   // frames tracked together before it is trusted

std::uint32_t hashCell(std::int64_t x, std::int64_t y, std::int64_t z, std::uint32_t mask) {
  const std::uint64_t h = static_cast<std::uint64_t>(x) * 73856093ull ^ static_cast<std::uint64_t>(y) * 19349663ull ^
                          static_cast<std::uint64_t>(z) * 83492791ull;
  return static_cast<std::uint32_t>(h ^ (h >> 29)) & mask;
}

std::uint8_t viewsOf(const Candidate& c) {
  std::uint8_t views = 0;
  if (c.frontal_blob >= 0) views |= viewBit(View::Frontal);
  if (c.left_blob >= 0 || (c.mirrors & kMirrorLeftBit)) views |= viewBit(View::LeftMirror);
  if (c.right_blob >= 0 || (c.mirrors & kMirrorRightBit)) views |= viewBit(View::RightMirror);
  return views;
}
}  // namespace

void validateTrackerParams(const TrackerParams& p) {
  validateNeighbourParams(p.neighbours);
  require(std::isfinite(p.jf_threshold) && p.jf_threshold > 0.0, "jf_threshold", "must be > 0");
  require(std::isfinite(p.search_radius) && p.search_radius > 0.0, "search_radius", "must be > 0 (metres)");
  require(std::isfinite(p.head_marker_tolerance) && p.head_marker_tolerance > 0.0, "head_marker_tolerance",
          "must be > 0 (metres)");
  require(std::isfinite(p.process_noise) && p.process_noise > 0.0, "process_noise", "must be > 0 (m^2/s^3)");
  require(std::isfinite(p.measurement_sigma) && p.measurement_sigma > 0.0, "measurement_sigma", "must be > 0 (metres)");
  require(std::isfinite(p.nominal_dt) && p.nominal_dt > 0.0, "nominal_dt", "must be > 0 (seconds)");
  require(std::isfinite(p.max_dt) && p.max_dt > 0.0, "max_dt", "must be > 0 (seconds)");
}

// ---- MarkerTracker ---------------------------------------------------------------------------
MarkerTracker::MarkerTracker(const MarkerLayout& layout, const TrackerParams& params)
    : layout_(layout), params_(params) {
  validateTrackerParams(params);
  if (layout.markers.empty()) throw std::invalid_argument("tracker: the marker layout has no markers");
  model_ = NeighbourModel(layout, params.neighbours);
  const std::size_t n = layout.markers.size();
  neutral_.resize(n);
  is_head_.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    neutral_[i] = layout.markers[i].neutral_position;
    is_head_[i] = layout.markers[i].head_marker ? 1 : 0;
  }
  ConstantVelocityKalmanParams filter;
  filter.measurement_variance = params.measurement_sigma * params.measurement_sigma;
  filter.process_noise_density = params.process_noise;
  filter.initial_velocity_variance = kInitialVelocitySigma * kInitialVelocitySigma;
  tracks_.assign(n, ConstantVelocityKalman3(filter));
  dissimilarity_.assign(n * static_cast<std::size_t>(params.neighbours.max_neighbours), 0.0f);
  similarity_samples_.assign(n, 0u);
  missing_for_.assign(n, 0);
  predicted_.resize(n);
  assigned_.resize(n);
  assigned_distance_.resize(n);
  valid_.resize(n);
  motion_.resize(n);
  usable_.resize(n);
  jf_.resize(n);
  reset();
  resets_ = 0;
}

void MarkerTracker::reset() {
  for (std::size_t i = 0; i < tracks_.size(); ++i) {
    tracks_[i].reset(neutral_[i]);
  }
  std::fill(dissimilarity_.begin(), dissimilarity_.end(), 0.0f);
  std::fill(similarity_samples_.begin(), similarity_samples_.end(), 0u);
  std::fill(missing_for_.begin(), missing_for_.end(), 0u);
  frames_ = 0;
  last_stamp_ = 0.0;
  ++resets_;
}

void MarkerTracker::buildCandidateGrid(const CandidateFrame& frame) {
  const std::size_t m = frame.candidates.size();
  std::uint32_t table = 64;
  while (table < 2 * m) table <<= 1;
  const std::uint32_t mask = table - 1;
  cell_start_.assign(table + 1, 0);
  candidate_cell_.resize(m);
  const double inv_cell = 0.5 / params_.search_radius;
  for (std::size_t c = 0; c < m; ++c) {
    const Eigen::Vector3d& p = frame.candidates[c].position;
    if (!p.allFinite()) {
      candidate_cell_[c] = table;  // never found
      continue;
    }
    const std::uint32_t cell = hashCell(static_cast<std::int64_t>(std::floor(p.x() * inv_cell)),
                                        static_cast<std::int64_t>(std::floor(p.y() * inv_cell)),
                                        static_cast<std::int64_t>(std::floor(p.z() * inv_cell)), mask);
    candidate_cell_[c] = cell;
    ++cell_start_[cell + 1];
  }
  std::partial_sum(cell_start_.begin(), cell_start_.end(), cell_start_.begin());
  cell_items_.resize(cell_start_[table]);
  std::vector<std::uint32_t>& fill = blob_scratch_;
  fill.assign(cell_start_.begin(), cell_start_.end() - 1);
  for (std::size_t c = 0; c < m; ++c) {
    if (candidate_cell_[c] < table) cell_items_[fill[candidate_cell_[c]]++] = static_cast<std::uint32_t>(c);
  }
  grid_mask_ = mask;
}

template <typename Visit>
void MarkerTracker::forEachNear(const Eigen::Vector3d& p, Visit&& visit) const {
  // Cells are twice the gate, so the gate's cube [p - r, p + r] meets at most 2 cells per axis.
  const double inv_cell = 0.5 / params_.search_radius;
  const double r = params_.search_radius;
  const std::int64_t cx = static_cast<std::int64_t>(std::floor((p.x() - r) * inv_cell));
  const std::int64_t cy = static_cast<std::int64_t>(std::floor((p.y() - r) * inv_cell));
  const std::int64_t cz = static_cast<std::int64_t>(std::floor((p.z() - r) * inv_cell));
  // Distinct cells may hash alike; a bucket visited twice would list its candidates twice.
  std::uint32_t seen[8];
  int num_seen = 0;
  for (std::int64_t dx = 0; dx <= 1; ++dx) {
    for (std::int64_t dy = 0; dy <= 1; ++dy) {
      for (std::int64_t dz = 0; dz <= 1; ++dz) {
        const std::uint32_t cell = hashCell(cx + dx, cy + dy, cz + dz, grid_mask_);
        bool again = false;
        for (int s = 0; s < num_seen; ++s) again = again || seen[s] == cell;
        if (again) continue;
        seen[num_seen++] = cell;
        for (std::uint32_t k = cell_start_[cell]; k < cell_start_[cell + 1]; ++k) visit(cell_items_[k]);
      }
    }
  }
}

void MarkerTracker::associate(const CandidateFrame& frame) {
  // All (marker, candidate) pairs inside the gate, then greedy by distance: each marker and each
  // candidate is used at most once, and the closest pairs are settled first.
  pairs_.clear();
  const double r2 = params_.search_radius * params_.search_radius;
  for (std::size_t i = 0; i < predicted_.size(); ++i) {
    const std::uint8_t colour = layout_.markers[i].colour_class;
    const Eigen::Vector3d& p = predicted_[i];
    forEachNear(p, [&](std::uint32_t c) {
      const Candidate& cand = frame.candidates[c];
      if (cand.colour_class != colour) return;
      const double d2 = (cand.position - p).squaredNorm();
      if (d2 <= r2) pairs_.push_back({d2, static_cast<std::uint32_t>(i), c});
    });
  }
  std::sort(pairs_.begin(), pairs_.end(), [](const Pair& a, const Pair& b) { return a.distance < b.distance; });
  for (const Pair& pr : pairs_) {
    if (assigned_[pr.marker] >= 0 || candidate_used_[pr.candidate]) continue;
    assigned_[pr.marker] = static_cast<int>(pr.candidate);
    assigned_distance_[pr.marker] = std::sqrt(pr.distance);
    candidate_used_[pr.candidate] = 1;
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
  // Running mean of each neighbour's squared motion difference, over the frames where both are
  // tracked: the neighbours that move like marker i, to estimate it from when it goes missing.
  const std::size_t stride = static_cast<std::size_t>(params_.neighbours.max_neighbours);
  for (std::size_t i = 0; i < valid_.size(); ++i) {
    if (!valid_[i] || is_head_[i]) continue;
    const std::vector<Neighbour>& list = model_.neighbours(i);
    float* d = &dissimilarity_[i * stride];
    ++similarity_samples_[i];
    for (std::size_t b = 0; b < list.size(); ++b) {
      const std::uint32_t j = list[b].index;
      if (!valid_[j]) continue;
      const float d2 = static_cast<float>((motion_[i] - motion_[j]).squaredNorm());
      d[b] += kSimilarityRate * (d2 - d[b]);
    }
  }
}

std::uint32_t MarkerTracker::similarNeighbours(std::size_t i) const {
  const std::vector<Neighbour>& list = model_.neighbours(i);
  const std::size_t count = list.size();
  if (count == 0) return 0;
  const float* d = &dissimilarity_[i * static_cast<std::size_t>(params_.neighbours.max_neighbours)];
  std::array<std::pair<float, int>, 32> order;
  for (std::size_t b = 0; b < count; ++b) order[b] = {d[b], static_cast<int>(b)};
  const std::size_t kept = std::max<std::size_t>(1, static_cast<std::size_t>(std::lround(params_.neighbours.alpha * count)));
  std::nth_element(order.begin(), order.begin() + (kept - 1), order.begin() + count);
  std::uint32_t mask = 0;
  for (std::size_t k = 0; k < kept; ++k) mask |= 1u << order[k].second;
  return mask;
}

void MarkerTracker::resolveConflicts(const CandidateFrame& frame, std::uint32_t* num_conflicts) {
  // Tracking conflicts: two valid motions sharing a 2D blob in any view. Settle them in order of
  // closeness to the prediction; a motion whose blob is already taken is dropped.
  int max_blob = -1;
  for (const Candidate& c : frame.candidates) max_blob = std::max({max_blob, c.frontal_blob, c.left_blob, c.right_blob});
  const std::size_t stride = static_cast<std::size_t>(max_blob + 1);
  blob_owner_.assign(stride * kNumViews, -1);
  order_.clear();
  for (std::size_t i = 0; i < valid_.size(); ++i) {
    if (valid_[i]) order_.push_back(static_cast<std::uint32_t>(i));
  }
  std::sort(order_.begin(), order_.end(),
            [&](std::uint32_t a, std::uint32_t b) { return assigned_distance_[a] < assigned_distance_[b]; });
  for (const std::uint32_t i : order_) {
    const Candidate& c = frame.candidates[assigned_[i]];
    const std::int32_t blobs[kNumViews] = {c.frontal_blob, c.left_blob, c.right_blob};
    bool taken = false;
    for (int v = 0; v < kNumViews; ++v) {
      if (blobs[v] >= 0 && blob_owner_[v * stride + blobs[v]] >= 0) taken = true;
    }
    if (taken) {
      valid_[i] = 0;
      ++*num_conflicts;
      continue;
    }
    for (int v = 0; v < kNumViews; ++v) {
      if (blobs[v] >= 0) blob_owner_[v * stride + blobs[v]] = static_cast<std::int32_t>(i);
    }
  }
}

MarkerFrame MarkerTracker::process(const CandidateFrame& frame) {
  if (frames_ > 0 && frame.stamp < last_stamp_) reset();
  double dt = frames_ == 0 ? params_.nominal_dt : frame.stamp - last_stamp_;
  if (dt > params_.max_dt) {
    for (std::size_t i = 0; i < tracks_.size(); ++i) tracks_[i].reset(tracks_[i].position());
    dt = params_.max_dt;
  }
  last_stamp_ = frame.stamp;
  ++frames_;

  const std::size_t n = tracks_.size();
  const std::size_t m = frame.candidates.size();
  for (std::size_t i = 0; i < n; ++i) {
    tracks_[i].predict(std::max(0.0, dt));
    predicted_[i] = tracks_[i].position();
  }
  std::fill(assigned_.begin(), assigned_.end(), -1);
  std::fill(valid_.begin(), valid_.end(), 0);
  std::fill(jf_.begin(), jf_.end(), -1.0);
  candidate_used_.assign(m, 0);
  buildCandidateGrid(frame);
  associate(frame);

  MarkerFrame out;
  out.stamp = frame.stamp;
  out.frame = frame.frame;
  out.markers.resize(n);

  if (params_.rectification) {
    // Tentative motions of this frame: the associated candidate, else the prediction.
    for (std::size_t i = 0; i < n; ++i) {
      motion_[i] = (assigned_[i] >= 0 ? frame.candidates[assigned_[i]].position : predicted_[i]) - neutral_[i];
      usable_[i] = is_head_[i] ? 0 : 1;
    }
    for (std::size_t i = 0; i < n; ++i) {
      if (assigned_[i] < 0) continue;
      double jf = -1.0;
      valid_[i] = isValid(i, frame.candidates[assigned_[i]].position, &jf) ? 1 : 0;
      jf_[i] = jf;
      if (!valid_[i]) ++out.num_false_tracking;
    }
    // A falsely tracked marker gives its candidate back and tries the other free candidates in
    // its gate, nearest first (the true one may lie just behind a ghost).
    const double r2 = params_.search_radius * params_.search_radius;
    for (std::size_t i = 0; i < n; ++i) {
      if (assigned_[i] < 0 || valid_[i]) continue;
      candidate_used_[assigned_[i]] = 0;
      assigned_[i] = -1;
      motion_[i] = predicted_[i] - neutral_[i];
    }
    for (std::size_t i = 0; i < n; ++i) {
      if (assigned_[i] >= 0 || jf_[i] < 0.0) continue;
      retry_.clear();
      const std::uint8_t colour = layout_.markers[i].colour_class;
      forEachNear(predicted_[i], [&](std::uint32_t c) {
        const Candidate& cand = frame.candidates[c];
        if (candidate_used_[c] || cand.colour_class != colour) return;
        const double d2 = (cand.position - predicted_[i]).squaredNorm();
        if (d2 <= r2) retry_.push_back({d2, static_cast<std::uint32_t>(i), c});
      });
      std::sort(retry_.begin(), retry_.end(), [](const Pair& a, const Pair& b) { return a.distance < b.distance; });
      for (const Pair& pr : retry_) {
        double jf = -1.0;
        if (!isValid(i, frame.candidates[pr.candidate].position, &jf)) continue;
        assigned_[i] = static_cast<int>(pr.candidate);
        assigned_distance_[i] = std::sqrt(pr.distance);
        candidate_used_[pr.candidate] = 1;
        valid_[i] = 1;
        jf_[i] = jf;
        break;
      }
    }
    resolveConflicts(frame, &out.num_conflicts);
  } else {
    for (std::size_t i = 0; i < n; ++i) valid_[i] = assigned_[i] >= 0 ? 1 : 0;
  }

  // Final motions: tracked markers measured; the others estimated from their neighbours, in
  // passes so that an estimate can lean on a neighbour estimated in the previous pass.
  std::vector<std::uint8_t>& known = usable_;
  std::vector<double>& support = estimate_support_;
  support.assign(n, 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    known[i] = (valid_[i] && !is_head_[i]) ? 1 : 0;
    if (valid_[i]) motion_[i] = frame.candidates[assigned_[i]].position - neutral_[i];
  }
  estimated_.assign(n, 0);
  if (params_.rectification) {
    updateSimilarity();
    // Until nothing changes: a region seen in no view is filled from its border inwards.
    for (std::size_t pass = 0; pass < n; ++pass) {
      bool any = false;
      next_known_ = known;
      for (std::size_t i = 0; i < n; ++i) {
        if (valid_[i] || estimated_[i] || is_head_[i]) continue;
        Eigen::Vector3d v;
        double s = 0.0;
        // The similarity history speaks of tracked neighbours only: later passes use them all.
        const std::uint32_t preferred = pass == 0 && similarity_samples_[i] >= kMinSimilaritySamples ? similarNeighbours(i) : 0u;
        if (!model_.estimate(i, params_.estimation, motion_, known, preferred, &v, &s)) continue;
        motion_[i] = v;
        support[i] = pass == 0 ? s : 0.5 * s;
        estimated_[i] = 1;
        next_known_[i] = 1;
        any = true;
      }
      known.swap(next_known_);
      if (!any) break;
    }
  }

  for (std::size_t i = 0; i < n; ++i) {
    const MarkerSpec& spec = layout_.markers[i];
    MarkerState& s = out.markers[i];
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
      s.quality = jf_[i] < 0.0 ? 0.75f
                               : static_cast<float>(1.0 - 0.5 * std::min(1.0, jf_[i] / params_.jf_threshold));
      tracks_[i].update(c.position);
      missing_for_[i] = 0;
      ++out.num_tracked;
      continue;
    }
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
      tracks_[i].update(s.position);
      ++out.num_estimated;
      continue;
    }
    s.position = Eigen::Vector3d::Constant(kNaN);
    s.status = MarkerStatus::Lost;
    s.quality = 0.0f;
    ++out.num_lost;
  }
  return out;
}

}  // namespace core
}  // namespace mirror_mocap
