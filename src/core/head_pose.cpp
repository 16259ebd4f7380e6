#include "mirror_mocap/core/head_pose.h"

#include "mirror_mocap/core/candidate_grid.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace mirror_mocap {
namespace core {

namespace {

// More head markers than this: a layout whose automatic head markers hold rigid skin (the search
// for them warns above this many), whose acquisition asks more of a hypothesis.
constexpr int kManyHeadMarkers = 16;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kDeg2 = (M_PI / 180.0) * (M_PI / 180.0);

Eigen::Isometry3d nanPose() {
  Eigen::Isometry3d T;
  T.matrix().setConstant(kNaN);
  return T;
}

void requirePositive(double v, const char* name) {
  if (!std::isfinite(v) || v <= 0.0)
    throw std::invalid_argument(std::string("HeadPoseParams.") + name + " must be finite and > 0, got " + std::to_string(v));
}
}  // namespace

const char* headPoseStatusName(HeadPoseStatus s) {
  switch (s) {
    case HeadPoseStatus::Measured: return "measured";
    case HeadPoseStatus::Predicted: return "predicted";
    case HeadPoseStatus::Lost: return "lost";
  }
  return "unknown";
}

const char* headFitRejectionName(HeadFitRejection r) {
  switch (r) {
    case HeadFitRejection::None: return "none";
    case HeadFitRejection::TooFewMarkers: return "too few head markers";
    case HeadFitRejection::NotSpread: return "head markers not spread";
    case HeadFitRejection::HighResidual: return "high residual";
    case HeadFitRejection::Gate: return "outside the prediction's gate";
    case HeadFitRejection::NoFacialSupport: return "no facial support";
  }
  return "unknown";
}

std::array<ConstantVelocityKalmanParams, kNumHeadPoseAxes> defaultHeadPoseFilters() {
  const double T = kPaperFramePeriod;
  const std::array<double, kNumHeadPoseAxes> meas{0.684 * kDeg2, 0.858 * kDeg2, 0.985 * kDeg2, 1.00e-6, 1.00e-6, 1.56e-6};
  const std::array<double, kNumHeadPoseAxes> vel_change{43.77 * kDeg2, 24.62 * kDeg2, 2.736 * kDeg2, 27.0e-6, 27.0e-6, 27.0e-6};
  std::array<ConstantVelocityKalmanParams, kNumHeadPoseAxes> f;
  for (int i = 0; i < kNumHeadPoseAxes; ++i) {
    auto& p = f[static_cast<std::size_t>(i)];
    p.measurement_variance = meas[static_cast<std::size_t>(i)];
    p.process_noise_density = processNoiseDensityFromVelocityChange(vel_change[static_cast<std::size_t>(i)], T);
    p.angular = i < 3;
    // A head at rest may start moving at ~1 rad/s, ~0.3 m/s.
    p.initial_velocity_variance = i < 3 ? 1.0 : 0.09;
    p.adaptive.enabled = true;
    p.adaptive.forgetting = 0.03;
    p.adaptive.warmup = 15;
    p.adaptive.min_scale = 1e-3;
    p.adaptive.max_scale = 1e2;
  }
  return f;
}

HeadPoseParams::HeadPoseParams() : filters(defaultHeadPoseFilters()) {}

HeadPoseEstimator::HeadPoseEstimator(const MarkerLayout& layout, const HeadPoseParams& params)
    : layout_(layout),
      params_(params), filters_{ConstantVelocityKalman(params.filters[0]), ConstantVelocityKalman(params.filters[1]),
                                ConstantVelocityKalman(params.filters[2]), ConstantVelocityKalman(params.filters[3]),
                                ConstantVelocityKalman(params.filters[4]), ConstantVelocityKalman(params.filters[5])} {
  requirePositive(params_.search_radius, "search_radius");
  requirePositive(params_.rigidity_tolerance, "rigidity_tolerance");
  requirePositive(params_.max_marker_residual, "max_marker_residual");
  requirePositive(params_.acquire_tolerance, "acquire_tolerance");
  requirePositive(params_.search_sigma, "search_sigma");
  requirePositive(params_.max_search_radius, "max_search_radius");
  if (params_.max_search_radius < params_.search_radius)
    throw std::invalid_argument("HeadPoseParams.max_search_radius must be >= search_radius");
  requirePositive(params_.min_spread, "min_spread");
  requirePositive(params_.max_fit_rms, "max_fit_rms");
  requirePositive(params_.gate_sigma, "gate_sigma");
  requirePositive(params_.support_radius, "support_radius");
  if (!(params_.min_support >= 0.0 && params_.min_support <= 1.0))
    throw std::invalid_argument("HeadPoseParams.min_support must be in 0..1, got " + std::to_string(params_.min_support));
  if (params_.trusted_markers < 3) throw std::invalid_argument("HeadPoseParams.trusted_markers must be >= 3");
  if (params_.max_unsupported_frames < 1) throw std::invalid_argument("HeadPoseParams.max_unsupported_frames must be >= 1");
  if (params_.min_markers < 3) throw std::invalid_argument("HeadPoseParams.min_markers must be >= 3");
  if (params_.min_markers_acquire < 3) throw std::invalid_argument("HeadPoseParams.min_markers_acquire must be >= 3");
  if (params_.max_frames_without_fit < 0) throw std::invalid_argument("HeadPoseParams.max_frames_without_fit must be >= 0");
  if (params_.acquire_after_misses < 0) throw std::invalid_argument("HeadPoseParams.acquire_after_misses must be >= 0");
  if (params_.max_acquire_triples < 1) throw std::invalid_argument("HeadPoseParams.max_acquire_triples must be >= 1");
  if (params_.max_ransac_markers < 3) throw std::invalid_argument("HeadPoseParams.max_ransac_markers must be >= 3");
  if (params_.max_acquire_tests < 1) throw std::invalid_argument("HeadPoseParams.max_acquire_tests must be >= 1");

  head_ = layout_.headMarkerIndices();
  const int n = static_cast<int>(head_.size());
  if (n < 3 || n < params_.min_markers) {
    throw std::invalid_argument("marker layout has " + std::to_string(n) + " head markers; head pose needs at least " +
                                std::to_string(std::max(3, params_.min_markers)));
  }
  for (int h : head_) {
    neutral_.push_back(layout_.markers[static_cast<std::size_t>(h)].neutral_position);
    colour_.push_back(layout_.markers[static_cast<std::size_t>(h)].colour_class);
    max_lever_ = std::max(max_lever_, neutral_.back().norm());
  }
  for (std::size_t i = 0; i < layout_.markers.size(); ++i) {
    if (layout_.markers[i].head_marker) continue;
    facial_.push_back(static_cast<int>(i));
    facial_colour_.push_back(layout_.markers[i].colour_class);
    facial_shape_.push_back(layout_.markers[i].neutral_position);
  }
  facial_index_ = FacialCandidateIndex(facial_colour_);
  neutral_distance_.resize(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      neutral_distance_(i, j) = (neutral_[static_cast<std::size_t>(i)] - neutral_[static_cast<std::size_t>(j)]).norm();

  // Acquisition triples, widest (largest triangle area) first: best conditioned hypotheses.
  std::vector<std::pair<double, std::array<int, 3>>> tri;
  for (int a = 0; a < n; ++a)
    for (int b = a + 1; b < n; ++b)
      for (int c = b + 1; c < n; ++c) {
        const Eigen::Vector3d& pa = neutral_[static_cast<std::size_t>(a)];
        const double area =
            0.5 * (neutral_[static_cast<std::size_t>(b)] - pa).cross(neutral_[static_cast<std::size_t>(c)] - pa).norm();
        if (area > 1e-6) tri.push_back({area, {a, b, c}});
      }
  std::vector<int> all_head(static_cast<std::size_t>(n));
  for (int h = 0; h < n; ++h) all_head[static_cast<std::size_t>(h)] = h;
  if (tri.empty() || spread(all_head) < params_.min_spread) {
    throw std::invalid_argument("marker layout: the " + std::to_string(n) +
                                " head markers are (nearly) collinear: their widest triangle is " +
                                std::to_string(spread(all_head) * 1e3) + " mm high, a head pose needs at least " +
                                std::to_string(params_.min_spread * 1e3) + " mm (HeadPoseParams.min_spread)");
  }
  std::sort(tri.begin(), tri.end(), [](const auto& x, const auto& y) { return x.first > y.first; });
  for (std::size_t i = 0; i < tri.size() && static_cast<int>(i) < params_.max_acquire_triples; ++i)
    triples_.push_back(tri[i].second);
  // The 3-view seeds try compact triangles first: central head markers (nasion, nose column,
  // forehead) are the ones seen in both mirrors, and short sides keep the pair test's shell small.
  // Thin triangles (height under 1 cm) would fix the rotation about their long side poorly.
  std::vector<std::pair<double, std::array<int, 3>>> compact;
  for (std::size_t i = 0; i < triples_.size(); ++i) {  // triples_ are the first of tri
    const double area = tri[i].first;
    const std::array<int, 3>& t = tri[i].second;
    const double longest =
        std::max({neutral_distance_(t[0], t[1]), neutral_distance_(t[0], t[2]), neutral_distance_(t[1], t[2])});
    if (2.0 * area / longest >= 0.01) compact.push_back({longest, t});
  }
  std::stable_sort(compact.begin(), compact.end(), [](const auto& x, const auto& y) { return x.first < y.first; });
  for (const auto& c : compact) compact_triples_.push_back(c.second);
  if (compact_triples_.empty()) compact_triples_ = triples_;
}

void HeadPoseEstimator::reset() {
  // Back to Table 2's noise as well: a new recording starts from nothing learnt.
  for (int i = 0; i < kNumHeadPoseAxes; ++i)
    filters_[static_cast<std::size_t>(i)] = ConstantVelocityKalman(params_.filters[static_cast<std::size_t>(i)]);
  tracking_ = false;
  has_stamp_ = false;
  frames_without_fit_ = 0;
  unsupported_frames_ = 0;
  for (std::size_t k = 0; k < facial_.size(); ++k)
    facial_shape_[k] = layout_.markers[static_cast<std::size_t>(facial_[k])].neutral_position;
}

int HeadPoseEstimator::nearestCandidate(const CandidateFrame& frame, int head, const Eigen::Vector3d& p, double radius,
                                        const std::vector<int>& taken, const CandidateGrid* grid) const {
  int best = -1;
  double best_d2 = radius * radius;
  const std::uint8_t colour = colour_[static_cast<std::size_t>(head)];
  auto consider = [&](std::size_t c) {
    const Candidate& cand = frame.candidates[c];
    if (cand.colour_class != colour) return;
    const double d2 = (cand.position - p).squaredNorm();
    // Ties go to the lower index, as a scan in candidate order gives them.
    if ((d2 < best_d2 || (d2 == best_d2 && best >= 0 && static_cast<int>(c) < best)) &&
        std::find(taken.begin(), taken.end(), static_cast<int>(c)) == taken.end()) {
      best_d2 = d2;
      best = static_cast<int>(c);
    }
  };
  if (grid) {
    grid->forEachNear(p, radius, colour, [&](std::uint32_t c) { consider(c); });
  } else {
    for (std::size_t c = 0; c < frame.candidates.size(); ++c) consider(c);
  }
  return best;
}

void HeadPoseEstimator::consolidate(const CandidateFrame& frame, Match& m, const CandidateGrid* grid,
                                    const Eigen::Isometry3d* predicted) const {
  const int n = static_cast<int>(head_.size());
  auto pos = [&](int h) -> const Eigen::Vector3d& {
    return frame.candidates[static_cast<std::size_t>(m.candidate[static_cast<std::size_t>(h)])].position;
  };
  std::vector<int> matched;
  for (int h = 0; h < n; ++h)
    if (m.candidate[static_cast<std::size_t>(h)] >= 0) matched.push_back(h);
  m.matched = static_cast<int>(matched.size());

  // Largest subset whose pairwise distances all match the neutral layout. Ties: nearest to the
  // prediction when there is one (decoys beside hidden head markers can agree with one another as
  // well as the true ones do), else the smallest total disagreement. Exhaustive up to 16 matched
  // markers, greedy beyond.
  const int k = static_cast<int>(matched.size());
  Eigen::MatrixXd err(k, k);
  for (int i = 0; i < k; ++i)
    for (int j = 0; j < k; ++j)
      err(i, j) = std::abs((pos(matched[static_cast<std::size_t>(i)]) - pos(matched[static_cast<std::size_t>(j)])).norm() -
                           neutral_distance_(matched[static_cast<std::size_t>(i)], matched[static_cast<std::size_t>(j)]));
  const double tol = params_.rigidity_tolerance;
  std::vector<double> off_prediction(static_cast<std::size_t>(k), 0.0);
  if (predicted) {
    for (int i = 0; i < k; ++i) {
      const int h = matched[static_cast<std::size_t>(i)];
      off_prediction[static_cast<std::size_t>(i)] = (pos(h) - *predicted * neutral_[static_cast<std::size_t>(h)]).norm();
    }
  }
  std::vector<int> keep;
  if (k <= 16) {
    int best_size = 0;
    double best_err = INFINITY;
    std::uint32_t best_mask = 0;
    for (std::uint32_t mask = 1; mask < (1u << k); ++mask) {
      const int size = __builtin_popcount(mask);
      if (size < best_size) continue;
      double total = 0.0;
      bool ok = true;
      for (int i = 0; i < k && ok; ++i) {
        if (!(mask & (1u << i))) continue;
        if (predicted) total += off_prediction[static_cast<std::size_t>(i)];
        for (int j = i + 1; j < k; ++j) {
          if (!(mask & (1u << j))) continue;
          if (err(i, j) > tol) {
            ok = false;
            break;
          }
          if (!predicted) total += err(i, j);
        }
      }
      if (ok && (size > best_size || total < best_err)) {
        best_size = size;
        best_err = total;
        best_mask = mask;
      }
    }
    for (int i = 0; i < k; ++i)
      if (best_mask & (1u << i)) keep.push_back(i);
  } else {
    for (int i = 0; i < k; ++i) keep.push_back(i);
    for (;;) {
      int worst = -1, worst_bad = 0;
      for (int i : keep) {
        int bad = 0;
        for (int j : keep) bad += (i != j && err(i, j) > tol);
        if (bad > worst_bad) {
          worst_bad = bad;
          worst = i;
        }
      }
      if (worst < 0) break;
      keep.erase(std::find(keep.begin(), keep.end(), worst));
    }
  }
  std::vector<int> valid;
  for (int i : keep) valid.push_back(matched[static_cast<std::size_t>(i)]);
  for (int h : matched)
    if (std::find(valid.begin(), valid.end(), h) == valid.end()) m.candidate[static_cast<std::size_t>(h)] = -1;

  auto fit = [&](const std::vector<int>& hs) {
    Eigen::Matrix3Xd from(3, static_cast<Eigen::Index>(hs.size())), to(3, static_cast<Eigen::Index>(hs.size()));
    for (std::size_t i = 0; i < hs.size(); ++i) {
      from.col(static_cast<Eigen::Index>(i)) = neutral_[static_cast<std::size_t>(hs[i])];
      to.col(static_cast<Eigen::Index>(i)) = pos(hs[i]);
    }
    return fitRigidTransform(from, to);
  };

  // Pruning by all-but-one subsets: fit every subset that leaves one head marker out; the subset
  // that fits best is the one without the worst candidate (a wrong candidate spoils every subset
  // it is in, and the pose fitted to a subset cannot bend towards the marker it leaves out).
  // From 6 head markers on, subsets leave two out, so that two wrong candidates (a frame without
  // a prediction has more ghosts) cannot shield each other. Returns the left-out marker furthest
  // from that subset's pose when it lies further than max_marker_residual. With min_markers
  // only, there is no redundancy: the marker furthest from the fit of all.
  auto worstMarker = [&](const std::vector<int>& hs, const RigidFit& all) {
    const int k = static_cast<int>(hs.size());
    if (k <= params_.min_markers) {
      int worst = -1;
      double worst_r = params_.max_marker_residual;
      for (int h : hs) {
        const double r = (all.isometry() * neutral_[static_cast<std::size_t>(h)] - pos(h)).norm();
        if (r > worst_r) {
          worst_r = r;
          worst = h;
        }
      }
      return worst;
    }
    const int leave = k >= 6 ? 2 : 1;
    int left_out = -1;
    double best_rms = INFINITY, left_out_r = 0.0;
    std::vector<int> others;
    for (int i = 0; i < k; ++i) {
      // Leaving one out: j == i only (a subset of k - 1); two: every j after i (subsets of k - 2).
      // Subsets of different sizes must not compete: a smaller one fits its few markers closer.
      const int j_end = leave == 2 ? k : i + 1;
      for (int j = leave == 2 ? i + 1 : i; j < j_end; ++j) {
        others.clear();
        for (int q = 0; q < k; ++q)
          if (q != i && q != j) others.push_back(hs[static_cast<std::size_t>(q)]);
        const RigidFit f = fit(others);
        if (!f.ok || !(f.rms < best_rms)) continue;
        best_rms = f.rms;
        left_out = -1;
        left_out_r = 0.0;
        for (int q : {i, j}) {
          const int h = hs[static_cast<std::size_t>(q)];
          const double r = (f.isometry() * neutral_[static_cast<std::size_t>(h)] - pos(h)).norm();
          if (r > left_out_r) {
            left_out_r = r;
            left_out = h;
          }
        }
      }
    }
    return left_out_r > params_.max_marker_residual ? left_out : -1;
  };

  m.fit = RigidFit();
  bool searched_again = false;
  while (static_cast<int>(valid.size()) >= params_.min_markers) {
    m.fit = fit(valid);
    if (!m.fit.ok) break;
    const int worst = worstMarker(valid, m.fit);
    if (worst >= 0) {  // drop the marker that disagrees most with the others, then refit
      m.candidate[static_cast<std::size_t>(worst)] = -1;
      valid.erase(std::find(valid.begin(), valid.end(), worst));
      m.fit.ok = false;
      continue;
    }
    if (searched_again) break;
    searched_again = true;
    // Look again for missing head markers next to the fitted pose.
    const Eigen::Isometry3d T = m.fit.isometry();
    std::vector<int> taken;
    for (int c : m.candidate)
      if (c >= 0) taken.push_back(c);
    bool added = false;
    for (int h = 0; h < n; ++h) {
      if (m.candidate[static_cast<std::size_t>(h)] >= 0) continue;
      const int c =
          nearestCandidate(frame, h, T * neutral_[static_cast<std::size_t>(h)], params_.max_marker_residual, taken, grid);
      if (c < 0) continue;
      m.candidate[static_cast<std::size_t>(h)] = c;
      taken.push_back(c);
      valid.push_back(h);
      added = true;
    }
    if (!added) break;
  }
  if (m.fit.ok && static_cast<int>(valid.size()) < params_.min_markers) m.fit.ok = false;
  if (!m.fit.ok) {
    m.why = HeadFitRejection::TooFewMarkers;
  } else if (spread(valid) < params_.min_spread) {  // a thin triangle leaves a rotation free
    m.fit.ok = false;
    m.why = HeadFitRejection::NotSpread;
  }
  m.valid = m.fit.ok ? static_cast<int>(valid.size()) : 0;
  if (!m.fit.ok) std::fill(m.candidate.begin(), m.candidate.end(), -1);
}

double HeadPoseEstimator::searchRadius(int h) const {
  // Position variance of the predicted head marker: each angle's variance times the marker's
  // lever arm about the head origin squared (a bound), plus the translation variances.
  const double lever2 = neutral_[static_cast<std::size_t>(h)].squaredNorm();
  double var = 0.0;
  for (int i = 0; i < kNumHeadPoseAxes; ++i)
    var += filters_[static_cast<std::size_t>(i)].positionVariance() * (i < 3 ? lever2 : 1.0);
  return std::clamp(params_.search_sigma * std::sqrt(var), params_.search_radius, params_.max_search_radius);
}

double HeadPoseEstimator::mahalanobis(const Eigen::Vector3d& angles, const Eigen::Vector3d& t) const {
  // S = P^- + R per axis, with R at least Table 2's: the filters adapt R to the fits of all head
  // markers, and a fit from three or four of them is noisier than those.
  double d2 = 0.0;
  for (int i = 0; i < kNumHeadPoseAxes; ++i) {
    const ConstantVelocityKalman& f = filters_[static_cast<std::size_t>(i)];
    const double z = i < 3 ? angles(i) : t(i - 3);
    const double nu = i < 3 ? wrapAngle(z - f.position()) : z - f.position();
    const double R = std::max(f.measurementVariance(), params_.filters[static_cast<std::size_t>(i)].measurement_variance);
    d2 += nu * nu / (f.positionVariance() + R);
  }
  return std::sqrt(d2);
}

double HeadPoseEstimator::spread(const std::vector<int>& hs) const {
  double best = 0.0;
  for (std::size_t a = 0; a < hs.size(); ++a)
    for (std::size_t b = a + 1; b < hs.size(); ++b)
      for (std::size_t c = b + 1; c < hs.size(); ++c) {
        const Eigen::Vector3d& pa = neutral_[static_cast<std::size_t>(hs[a])];
        const Eigen::Vector3d ab = neutral_[static_cast<std::size_t>(hs[b])] - pa;
        const Eigen::Vector3d ac = neutral_[static_cast<std::size_t>(hs[c])] - pa;
        const double longest = std::max({ab.norm(), ac.norm(), (ac - ab).norm()});
        if (longest > 0.0) best = std::max(best, ab.cross(ac).norm() / longest);  // 2 area / base
      }
  return best;
}

const FacialCandidateIndex& HeadPoseEstimator::facialIndex(const CandidateFrame& frame) const {
  if (!facial_index_built_) {
    facial_index_.build(frame, 2.0 * params_.support_radius);
    facial_index_built_ = true;
  }
  return facial_index_;
}

double HeadPoseEstimator::facialSupport(const CandidateFrame& frame, const Eigen::Isometry3d& pose) const {
  if (facial_.empty()) return kNaN;
  const FacialCandidateIndex& index = facialIndex(frame);
  int supported = 0;
  for (std::size_t k = 0; k < facial_.size(); ++k)
    supported += index.anyWithin(pose * facial_shape_[k], params_.support_radius, facial_colour_[k]);
  return static_cast<double>(supported) / static_cast<double>(facial_.size());
}

RigidFit HeadPoseEstimator::facialFit(const CandidateFrame& frame, const Eigen::Isometry3d& pose) const {
  RigidFit fit;
  if (facial_.empty()) return fit;
  const FacialCandidateIndex& index = facialIndex(frame);
  Eigen::Isometry3d current = pose;
  constexpr int kIterations = 3;
  for (int it = 0; it < kIterations; ++it) {
    // Pairs within support_radius of the prediction, then, from the fitted pose, only the nearer
    // half of that: facial markers moved by the expression drop out. (Not from where they were
    // last seen: that carries the last fit's error, which the neutral layout does not.)
    const double r = it == 0 ? params_.support_radius : 0.5 * params_.support_radius;
    std::vector<Eigen::Vector3d> from, to;
    for (std::size_t k = 0; k < facial_.size(); ++k) {
      const Eigen::Vector3d& neutral = layout_.markers[static_cast<std::size_t>(facial_[k])].neutral_position;
      const int nearest = index.nearest(current * neutral, r, facial_colour_[k]);
      if (nearest < 0) continue;
      from.push_back(neutral);
      to.push_back(frame.candidates[static_cast<std::size_t>(nearest)].position);
    }
    fit = fitRigidTransform(from, to);
    if (!fit.ok) return fit;
    current = fit.isometry();
  }
  return fit;
}

void HeadPoseEstimator::followFacialShape(const CandidateFrame& frame, const Eigen::Isometry3d& pose) {
  if (facial_.empty()) return;
  const FacialCandidateIndex& index = facialIndex(frame);
  const Eigen::Isometry3d head_from_camera = pose.inverse();
  for (std::size_t k = 0; k < facial_.size(); ++k) {
    const int nearest = index.nearest(pose * facial_shape_[k], params_.support_radius, facial_colour_[k]);
    // A marker not found keeps where it was last seen (hidden now, it is likely there when it
    // comes back).
    if (nearest >= 0) facial_shape_[k] = head_from_camera * frame.candidates[static_cast<std::size_t>(nearest)].position;
  }
}

void HeadPoseEstimator::ransac(const CandidateFrame& frame, const Eigen::Isometry3d& predicted, Match& m) const {
  std::vector<int> matched;
  for (std::size_t h = 0; h < head_.size(); ++h)
    if (m.candidate[h] >= 0) matched.push_back(static_cast<int>(h));
  const int k = static_cast<int>(matched.size());
  if (k <= 3) return;
  auto pos = [&](int h) -> const Eigen::Vector3d& {
    return frame.candidates[static_cast<std::size_t>(m.candidate[static_cast<std::size_t>(h)])].position;
  };
  const double tol = params_.max_marker_residual;
  struct Hypothesis {
    std::vector<int> inliers;
    double residual_sum = 0.0;
    double off_prediction = 0.0;  // mean distance of the inliers' candidates from the prediction
  };
  // With many head markers (a layout whose automatic head markers hold rigid skin) the triples grow
  // with the cube of their number: they are then drawn from the most spread of them (farthest
  // points in the layout, from the one farthest from their centroid), the inliers still counted
  // over all.
  std::vector<int> drawn = matched;
  if (k > params_.max_ransac_markers) {
    Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
    for (const int h : matched) centroid += neutral_[static_cast<std::size_t>(h)];
    centroid /= static_cast<double>(k);
    std::vector<double> nearest(matched.size(), std::numeric_limits<double>::infinity());
    for (std::size_t i = 0; i < matched.size(); ++i)
      nearest[i] = (neutral_[static_cast<std::size_t>(matched[i])] - centroid).squaredNorm();
    drawn.clear();
    while (static_cast<int>(drawn.size()) < params_.max_ransac_markers) {
      const std::size_t next = static_cast<std::size_t>(std::max_element(nearest.begin(), nearest.end()) - nearest.begin());
      drawn.push_back(matched[next]);
      for (std::size_t i = 0; i < matched.size(); ++i) {
        const double d2 =
            (neutral_[static_cast<std::size_t>(matched[i])] - neutral_[static_cast<std::size_t>(matched[next])]).squaredNorm();
        nearest[i] = drawn.size() == 1 ? d2 : std::min(nearest[i], d2);
      }
      nearest[next] = -1.0;
    }
  }
  const int drawn_count = static_cast<int>(drawn.size());
  std::vector<Hypothesis> hyps;
  int best_count = 0;
  for (int a = 0; a < drawn_count; ++a)
    for (int b = a + 1; b < drawn_count; ++b)
      for (int c = b + 1; c < drawn_count; ++c) {
        const std::vector<int> tri{drawn[static_cast<std::size_t>(a)], drawn[static_cast<std::size_t>(b)],
                                   drawn[static_cast<std::size_t>(c)]};
        if (spread(tri) < params_.min_spread) continue;
        Eigen::Matrix3d from, to;
        for (int q = 0; q < 3; ++q) {
          from.col(q) = neutral_[static_cast<std::size_t>(tri[static_cast<std::size_t>(q)])];
          to.col(q) = pos(tri[static_cast<std::size_t>(q)]);
        }
        const RigidFit hyp = fitRigidTransform(Eigen::Matrix3Xd(from), Eigen::Matrix3Xd(to));
        if (!hyp.ok) continue;
        const Eigen::Isometry3d T = hyp.isometry();
        Hypothesis hyp_out;
        for (int h : matched) {
          const double r = (T * neutral_[static_cast<std::size_t>(h)] - pos(h)).norm();
          if (r > tol) continue;
          hyp_out.inliers.push_back(h);
          hyp_out.residual_sum += r;
          hyp_out.off_prediction += (pos(h) - predicted * neutral_[static_cast<std::size_t>(h)]).norm();
        }
        hyp_out.off_prediction /= static_cast<double>(hyp_out.inliers.size());
        best_count = std::max(best_count, static_cast<int>(hyp_out.inliers.size()));
        hyps.push_back(std::move(hyp_out));
      }
  if (best_count < 3) return;  // no hypothesis: leave it to the consensus
  // The hypothesis explaining the most (then nearest to the prediction); but when its candidates
  // lie further than max_marker_residual from the prediction on average, one explaining one head
  // marker fewer and nearer to the prediction: a set of decoys can explain one head marker more
  // than the head does, never while also sitting where the head is predicted. A true marker left
  // out comes back in the search near the fit.
  const Hypothesis* best = nullptr;
  for (const Hypothesis& h : hyps) {
    if (static_cast<int>(h.inliers.size()) < best_count) continue;
    if (!best || h.off_prediction < best->off_prediction ||
        (h.off_prediction == best->off_prediction && h.residual_sum < best->residual_sum))
      best = &h;
  }
  if (best->off_prediction > tol) {
    for (const Hypothesis& h : hyps) {
      if (static_cast<int>(h.inliers.size()) < std::max(3, best_count - 1)) continue;
      if (h.off_prediction < best->off_prediction) best = &h;
    }
  }
  for (int h : matched)
    if (std::find(best->inliers.begin(), best->inliers.end(), h) == best->inliers.end())
      m.candidate[static_cast<std::size_t>(h)] = -1;
}

HeadPoseEstimator::Match HeadPoseEstimator::localSearch(const CandidateFrame& frame, const Eigen::Isometry3d& predicted,
                                                        double* widest_radius) const {
  Match m;
  m.candidate.assign(head_.size(), -1);
  std::vector<int> taken;
  *widest_radius = 0.0;
  for (std::size_t h = 0; h < head_.size(); ++h) {
    const double radius = searchRadius(static_cast<int>(h));
    *widest_radius = std::max(*widest_radius, radius);
    const int c = nearestCandidate(frame, static_cast<int>(h), predicted * neutral_[h], radius, taken);
    m.candidate[h] = c;
    if (c >= 0) taken.push_back(c);
  }
  ransac(frame, predicted, m);
  consolidate(frame, m, nullptr, &predicted);
  return m;
}

HeadPoseEstimator::Match HeadPoseEstimator::acquire(const CandidateFrame& frame) const {
  const int n = static_cast<int>(head_.size());
  // A layout with many head markers (an automatic one holding rigid skin) asks a hypothesis to
  // explain a third of them: a chance pattern of candidates explains min_markers_acquire of a
  // hundred easily, and ends the search on a wrong pose. Up to kManyHeadMarkers nothing changes.
  const bool many = n > kManyHeadMarkers;
  const int need = std::min(n, many ? std::max(params_.min_markers_acquire, n / 3) : params_.min_markers_acquire);
  // Neighbour queries of radius acquire_tolerance and max_marker_residual: cells twice that wide.
  CandidateGrid grid;
  grid.build(frame, 2.0 * std::max(params_.acquire_tolerance, params_.max_marker_residual));
  // Candidates per colour: first those seen in all three views (few are false: a chance match
  // must agree in two mirrors), then every candidate. The triple search grows with the cube of
  // the candidates per colour, and dense layouts have many false 2-view ones (far too many for
  // one search over all of them); the seeds of a head seen
  // from the front are 3-view, and the other head markers are looked up among all candidates.
  std::vector<std::vector<int>> three_view(256), all(256);
  std::size_t num_three_view = 0, num_all = 0;
  for (std::size_t c = 0; c < frame.candidates.size(); ++c) {
    const Candidate& cand = frame.candidates[c];
    if (!cand.position.allFinite()) continue;
    all[cand.colour_class].push_back(static_cast<int>(c));
    ++num_all;
    if (cand.mirrors == (kMirrorLeftBit | kMirrorRightBit)) {
      three_view[cand.colour_class].push_back(static_cast<int>(c));
      ++num_three_view;
    }
  }
  // Among 3-view seeds a hypothesis must explain all head markers but one to end the search
  // (one may be hidden): with thousands of candidates a chance pattern explains five of seven,
  // and the search over all candidates below may find better.
  Match best;
  best.candidate.assign(head_.size(), -1);
  long tests = 0;
  // (Of many head markers, a quarter may be hidden.)
  const int enough_three_view = std::max(need, n - (many ? n / 4 : 1));
  searchTriples(frame, grid, compact_triples_, three_view, need, enough_three_view, false, params_.max_acquire_tests, best,
                tests);
  // (Every candidate 3-view: the first pass has tried every hypothesis already.)
  if (best.valid < enough_three_view && num_three_view < num_all) {
    searchTriples(frame, grid, triples_, all, need, std::max(need, n - (many ? n / 4 : 2)), false, params_.max_acquire_tests,
                  best, tests);
  }
  // Fewer head markers in view than a full search asks for (a rig whose mirrors or image cut off
  // the head's sides, a head turned far): the hypotheses of min_markers or more are judged by the
  // face instead. A chance pattern of candidates that passes for a few head markers puts the
  // layout's facial markers where no candidates are; the head puts them on their candidates.
  if (best.valid < need && params_.min_markers < need) {
    Match supported;
    supported.candidate.assign(head_.size(), -1);
    searchTriples(frame, grid, compact_triples_, three_view, params_.min_markers, n, true, params_.max_acquire_tests, supported,
                  tests);
    if (supported.support < params_.min_support && num_three_view < num_all) {
      searchTriples(frame, grid, triples_, all, params_.min_markers, n, true, params_.max_acquire_tests, supported, tests);
    }
    if (supported.valid > 0 && supported.support >= params_.min_support) best = supported;
  }
  best.tests = tests;
  return best;
}

void HeadPoseEstimator::searchTriples(const CandidateFrame& frame, const CandidateGrid& grid,
                                      const std::vector<std::array<int, 3>>& triples,
                                      const std::vector<std::vector<int>>& by_colour, int need, int enough, bool by_support,
                                      long budget, Match& best, long& spent) const {
  const int n = static_cast<int>(head_.size());
  const double tol = params_.acquire_tolerance;
  auto better = [&](const Match& a, const Match& b) {
    if (by_support && a.support != b.support) return a.support > b.support;
    return a.valid > b.valid || (a.valid == b.valid && a.valid > 0 && a.fit.rms < b.fit.rms);
  };
  const long start = spent;
  for (const auto& tr : triples) {
    const int a = tr[0], b = tr[1], c = tr[2];
    const auto& ca = by_colour[colour_[static_cast<std::size_t>(a)]];
    const auto& cb = by_colour[colour_[static_cast<std::size_t>(b)]];
    const auto& cc = by_colour[colour_[static_cast<std::size_t>(c)]];
    const double dab = neutral_distance_(a, b), dac = neutral_distance_(a, c), dbc = neutral_distance_(b, c);
    for (int i : ca) {
      const Eigen::Vector3d& pi = frame.candidates[static_cast<std::size_t>(i)].position;
      spent += static_cast<long>(cb.size());
      if (spent - start > budget) return;  // give up this frame rather than stall the stream
      for (int j : cb) {
        if (j == i) continue;
        const Eigen::Vector3d& pj = frame.candidates[static_cast<std::size_t>(j)].position;
        if (std::abs((pi - pj).norm() - dab) > tol) continue;
        spent += static_cast<long>(cc.size());
        for (int k : cc) {
          if (k == i || k == j) continue;
          const Eigen::Vector3d& pk = frame.candidates[static_cast<std::size_t>(k)].position;
          if (std::abs((pi - pk).norm() - dac) > tol || std::abs((pj - pk).norm() - dbc) > tol) continue;
          Eigen::Matrix3d from, to;
          from << neutral_[static_cast<std::size_t>(a)], neutral_[static_cast<std::size_t>(b)],
              neutral_[static_cast<std::size_t>(c)];
          to << pi, pj, pk;
          const RigidFit hyp = fitRigidTransform(Eigen::Matrix3Xd(from), Eigen::Matrix3Xd(to));
          if (!hyp.ok) continue;
          // Count the head markers this hypothesis explains before the (costlier) consolidation.
          const Eigen::Isometry3d T = hyp.isometry();
          Match m;
          m.candidate.assign(head_.size(), -1);
          m.candidate[static_cast<std::size_t>(a)] = i;
          m.candidate[static_cast<std::size_t>(b)] = j;
          m.candidate[static_cast<std::size_t>(c)] = k;
          std::vector<int> taken{i, j, k};
          int explained = 3;
          for (int h = 0; h < n; ++h) {
            if (h == a || h == b || h == c) continue;
            const int found = nearestCandidate(frame, h, T * neutral_[static_cast<std::size_t>(h)], tol, taken, &grid);
            if (found < 0) continue;
            m.candidate[static_cast<std::size_t>(h)] = found;
            taken.push_back(found);
            ++explained;
          }
          if (explained < need || (!by_support && explained < best.valid)) continue;
          consolidate(frame, m, &grid);
          if (m.valid < need) continue;
          if (by_support) m.support = facialSupport(frame, m.fit.isometry());
          if (better(m, best)) best = m;
          if (!by_support && best.valid == n) return;  // every head marker explained: nothing can beat it
        }
      }
    }
    // Enough of the head is explained; more triples cost time without changing the answer.
    if (best.valid >= enough) return;
  }
}

void HeadPoseEstimator::restartFilters(const Eigen::Vector3d& angles, const Eigen::Vector3d& t) {
  for (int i = 0; i < kNumHeadPoseAxes; ++i) {
    const double z = i < 3 ? angles(i) : t(i - 3);
    auto& f = filters_[static_cast<std::size_t>(i)];
    // The first acquisition starts from Table 2's noise; a re-lock keeps what was learnt.
    if (f.acceptedUpdates() > 0 || f.initialised())
      f.restart(z);
    else
      f.reset(z);
  }
}

void HeadPoseEstimator::fillFilterOutputs(HeadPoseEstimate& out) const {
  for (int i = 0; i < kNumHeadPoseAxes; ++i) {
    out.measurement_variance[static_cast<std::size_t>(i)] = filters_[static_cast<std::size_t>(i)].measurementVariance();
    out.process_noise_density[static_cast<std::size_t>(i)] = filters_[static_cast<std::size_t>(i)].processNoiseDensity();
  }
  if (!tracking_) return;
  out.angles = Eigen::Vector3d(filters_[0].position(), filters_[1].position(), filters_[2].position());
  out.angular_rates = Eigen::Vector3d(filters_[0].velocity(), filters_[1].velocity(), filters_[2].velocity());
  const Eigen::Vector3d t(filters_[3].position(), filters_[4].position(), filters_[5].position());
  out.linear_velocity = Eigen::Vector3d(filters_[3].velocity(), filters_[4].velocity(), filters_[5].velocity());
  out.pose = poseFromEulerZYX(out.angles, t);
}

HeadFitRejection HeadPoseEstimator::review(const CandidateFrame& frame, const Match& m, const Eigen::Vector3d& angles,
                                           HeadPoseEstimate& out) const {
  if (m.fit.rms > params_.max_fit_rms) return HeadFitRejection::HighResidual;
  // So many head markers agreeing are the head, however far it moved from the prediction.
  if (m.valid >= std::min(params_.trusted_markers, static_cast<int>(head_.size()))) return HeadFitRejection::None;
  if (tracking_) {
    out.mahalanobis = mahalanobis(angles, m.fit.translation);
    if (out.mahalanobis > params_.gate_sigma) return HeadFitRejection::Gate;
  }
  // Few head markers: a wrong candidate among them may still fit; the face must agree as well.
  out.facial_support = facialSupport(frame, m.fit.isometry());
  if (out.facial_support < params_.min_support) return HeadFitRejection::NoFacialSupport;
  return HeadFitRejection::None;
}

HeadPoseEstimate HeadPoseEstimator::process(const CandidateFrame& frame) {
  HeadPoseEstimate out;
  out.stamp = frame.stamp;
  out.frame = frame.frame;
  out.pose = nanPose();
  out.measured_pose = nanPose();
  out.angles = out.angular_rates = out.linear_velocity = Eigen::Vector3d::Constant(kNaN);
  out.fit_rms = kNaN;
  out.mahalanobis = kNaN;
  out.facial_support = kNaN;
  out.num_head_markers = static_cast<int>(head_.size());
  out.marker_candidate.assign(head_.size(), -1);

  if (!std::isfinite(frame.stamp)) {
    throw std::invalid_argument("HeadPoseEstimator::process: stamp is not finite");
  }
  facial_index_built_ = false;  // (a new frame)
  if (has_stamp_ && !(frame.stamp > last_stamp_)) {
    reset();
    out.was_reset = true;
  }
  const double dt = has_stamp_ ? frame.stamp - last_stamp_ : 0.0;
  has_stamp_ = true;
  last_stamp_ = frame.stamp;

  Match m;
  Eigen::Vector3d hint = Eigen::Vector3d::Constant(kNaN);
  Eigen::Vector3d angles = hint;
  // A fit found but rejected: the first reason is reported (a full search may still find the head).
  auto reject = [&](HeadFitRejection why) {
    if (out.rejection == HeadFitRejection::None) out.rejection = why;
    out.fit_rejected = out.fit_rejected || (why != HeadFitRejection::TooFewMarkers && why != HeadFitRejection::NotSpread);
  };
  if (tracking_) {
    for (auto& f : filters_) f.predict(dt);
    hint = Eigen::Vector3d(filters_[0].position(), filters_[1].position(), filters_[2].position());
    const Eigen::Isometry3d predicted =
        poseFromEulerZYX(hint, Eigen::Vector3d(filters_[3].position(), filters_[4].position(), filters_[5].position()));
    m = localSearch(frame, predicted, &out.search_radius_used);
    out.num_matched = m.matched;
    if (m.fit.ok) {
      angles = eulerZYXFromRotation(m.fit.rotation, hint);
      const HeadFitRejection why = review(frame, m, angles, out);
      if (why != HeadFitRejection::None) {
        m.fit.ok = false;
        reject(why);
      }
    } else {
      reject(m.why);
    }
  }
  if (!m.fit.ok && (!tracking_ || frames_without_fit_ + 1 >= params_.acquire_after_misses)) {
    Match acquired = acquire(frame);
    out.acquire_tests = acquired.tests;
    if (acquired.fit.ok) {
      const Eigen::Vector3d acquired_angles = eulerZYXFromRotation(acquired.fit.rotation, hint);
      const HeadFitRejection why = review(frame, acquired, acquired_angles, out);
      if (why == HeadFitRejection::None) {
        m = acquired;
        angles = acquired_angles;
        out.acquired = true;
        out.num_matched = std::max(out.num_matched, m.matched);
      } else {
        reject(why);
      }
    }
  }

  if (m.fit.ok) {
    out.has_fit = true;
    out.fit_rejected = false;
    out.rejection = HeadFitRejection::None;
    out.measured_pose = m.fit.isometry();
    out.fit_rms = m.fit.rms;
    out.num_valid = m.valid;
    out.marker_candidate = m.candidate;
    for (std::size_t h = 0; h < head_.size(); ++h)
      if (m.candidate[h] >= 0) out.used_marker_ids.push_back(layout_.markers[static_cast<std::size_t>(head_[h])].id);
    if (!tracking_ || out.acquired) {
      restartFilters(angles, m.fit.translation);
    } else {
      for (int i = 0; i < kNumHeadPoseAxes; ++i) {
        const double z = i < 3 ? angles(i) : m.fit.translation(i - 3);
        if (filters_[static_cast<std::size_t>(i)].update(z) == KalmanUpdateResult::RejectedGate) {
          // A fit the motion model cannot explain: trust the markers, restart this axis.
          filters_[static_cast<std::size_t>(i)].restart(z);
        }
      }
    }
    tracking_ = true;
    frames_without_fit_ = 0;
    unsupported_frames_ = 0;
    out.status = HeadPoseStatus::Measured;
    followFacialShape(frame, out.measured_pose);
  } else if (tracking_) {
    ++frames_without_fit_;
    // The prediction must still explain the frame: the facial candidates must agree with it.
    Eigen::Isometry3d predicted =
        poseFromEulerZYX(hint, Eigen::Vector3d(filters_[3].position(), filters_[4].position(), filters_[5].position()));
    // A constant-velocity prediction carries the last velocity error on, frame after frame: the
    // facial candidates near the prediction pull it back onto the head.
    const RigidFit facial = facialFit(frame, predicted);
    if (facial.ok) {
      const Eigen::Vector3d facial_angles = eulerZYXFromRotation(facial.rotation, hint);
      for (int i = 0; i < kNumHeadPoseAxes; ++i)
        filters_[static_cast<std::size_t>(i)].update(i < 3 ? facial_angles(i) : facial.translation(i - 3));
      predicted = poseFromEulerZYX(Eigen::Vector3d(filters_[0].position(), filters_[1].position(), filters_[2].position()),
                                   Eigen::Vector3d(filters_[3].position(), filters_[4].position(), filters_[5].position()));
    }
    out.facial_support = facialSupport(frame, predicted);
    unsupported_frames_ = out.facial_support < params_.min_support ? unsupported_frames_ + 1 : 0;
    if (frames_without_fit_ > params_.max_frames_without_fit || unsupported_frames_ >= params_.max_unsupported_frames) {
      for (auto& f : filters_) f.clear();
      tracking_ = false;
      unsupported_frames_ = 0;
      out.status = HeadPoseStatus::Lost;
    } else {
      out.status = HeadPoseStatus::Predicted;
    }
  } else {
    ++frames_without_fit_;
    out.status = HeadPoseStatus::Lost;
  }
  // No fit and no rejected one: no consistent set of head markers was found at all.
  if (out.status != HeadPoseStatus::Measured && out.rejection == HeadFitRejection::None)
    out.rejection = HeadFitRejection::TooFewMarkers;
  out.frames_without_fit = frames_without_fit_;
  fillFilterOutputs(out);
  return out;
}

CandidateFrame toHeadFrame(const CandidateFrame& frame, const Eigen::Isometry3d& camera_from_head) {
  CandidateFrame out = frame;
  const Eigen::Isometry3d head_from_camera = camera_from_head.inverse();
  for (Candidate& c : out.candidates) c.position = head_from_camera * c.position;
  for (BlobRay& r : out.rays) {
    r.origin = head_from_camera * r.origin;
    r.direction = head_from_camera.linear() * r.direction;
  }
  return out;
}

}  // namespace core
}  // namespace mirror_mocap
