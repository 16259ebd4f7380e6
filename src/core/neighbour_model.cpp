#include "mirror_mocap/core/neighbour_model.h"

#include <Eigen/Dense>

#include <algorithm>
#include <array>
#include <cmath>
#include <stdexcept>
#include <string>

#if defined(__SSE2__) && defined(__x86_64__)
#include <emmintrin.h>
#endif

namespace mirror_mocap {
namespace core {

namespace {
constexpr int kMaxNeighbours = 32;
constexpr std::size_t kMinNeighbours = 4;

void require(bool ok, const std::string& name, const std::string& what) {
  if (!ok) throw std::invalid_argument("neighbour parameter '" + name + "' " + what);
}
}  // namespace

void validateNeighbourParams(const NeighbourParams& p) {
  require(std::isfinite(p.radius) && p.radius > 0.0, "neighbour_radius", "must be > 0 (metres)");
  require(p.max_neighbours >= 2 && p.max_neighbours <= kMaxNeighbours, "max_neighbours", "must be in 2..32");
  require(p.jf_neighbours >= 2 && p.jf_neighbours <= kMaxNeighbours, "jf_neighbours", "must be in 2..32");
  require(std::isfinite(p.alpha) && p.alpha > 0.0 && p.alpha <= 1.0, "alpha", "must be in (0, 1]");
  require(std::isfinite(p.k) && p.k > 0.0, "jf_k", "must be > 0 (metres)");
  require(std::isfinite(p.kc) && p.kc > 0.0, "kc", "must be > 0 (metres)");
  require(std::isfinite(p.rbf_width) && p.rbf_width > 0.0, "rbf_width", "must be > 0 (metres)");
  require(std::isfinite(p.rbf_regularisation) && p.rbf_regularisation >= 0.0, "rbf_regularisation", "must be >= 0");
  require(std::isfinite(p.gradient_ridge) && p.gradient_ridge >= 0.0, "gradient_ridge", "must be >= 0 (metres)");
}

NeighbourModel::NeighbourModel(const MarkerLayout& layout, const NeighbourParams& params) : params_(params) {
  validateNeighbourParams(params);
  const std::size_t n = layout.markers.size();
  neutral_.resize(n);
  neighbours_.assign(n, {});
  total_weight_.assign(n, 0.0);
  for (std::size_t i = 0; i < n; ++i) neutral_[i] = layout.markers[i].neutral_position;
  const double r2 = params.radius * params.radius;
  // O(n²) once at start: 3000 markers take a few tens of milliseconds.
  for (std::size_t i = 0; i < n; ++i) {
    if (layout.markers[i].head_marker) continue;
    std::vector<Neighbour>& list = neighbours_[i];
    for (std::size_t j = 0; j < n; ++j) {
      if (j == i || layout.markers[j].head_marker) continue;
      const double d2 = (neutral_[j] - neutral_[i]).squaredNorm();
      if (d2 > r2) continue;
      const double d = std::sqrt(d2);
      list.push_back({static_cast<std::uint32_t>(j), d, 1.0 / (d + params.kc)});
    }
    if (list.size() < kMinNeighbours) {
      // An isolated marker (nothing within ε) still needs neighbours to be judged and estimated
      // from: its nearest facial markers, however far.
      list.clear();
      for (std::size_t j = 0; j < n; ++j) {
        if (j == i || layout.markers[j].head_marker) continue;
        const double d = (neutral_[j] - neutral_[i]).norm();
        list.push_back({static_cast<std::uint32_t>(j), d, 1.0 / (d + params.kc)});
      }
      std::sort(list.begin(), list.end(), [](const Neighbour& a, const Neighbour& b) { return a.distance < b.distance; });
      if (list.size() > kMinNeighbours) list.resize(kMinNeighbours);
    }
    std::sort(list.begin(), list.end(), [](const Neighbour& a, const Neighbour& b) { return a.distance < b.distance; });
    if (static_cast<int>(list.size()) > params.max_neighbours) list.resize(params.max_neighbours);
    for (const Neighbour& nb : list) total_weight_[i] += nb.weight;
  }
  stride_ = static_cast<std::size_t>(params.max_neighbours);
  count_.assign(n, 0);
  slot_index_.assign(n * stride_, 0u);
  slot_weight_.assign(n * stride_, 0.0);
  for (std::size_t i = 0; i < n; ++i) {
    const std::vector<Neighbour>& list = neighbours_[i];
    count_[i] = static_cast<std::uint8_t>(list.size());
    for (std::size_t b = 0; b < list.size(); ++b) {
      slot_index_[i * stride_ + b] = list[b].index;
      slot_weight_[i * stride_ + b] = list[b].weight;
    }
  }
}

double NeighbourModel::judge(std::size_t i, const Eigen::Vector3d& v, const std::vector<Eigen::Vector3d>& motions,
                             const std::vector<std::uint8_t>& usable, std::uint32_t* omega) const {
  const std::size_t num = count_[i];
  const std::uint32_t* neighbour = neighbourIndices(i);
  // The nearest usable neighbours, in slot order (nearest first). Uninitialised on purpose: filled
  // up to `count` (this runs for every association). The ranking below costs count², and on a
  // dense face the farther neighbours cost more than they tell.
  double distance2[kMaxNeighbours];
  std::uint32_t index[kMaxNeighbours];
  std::uint8_t slot[kMaxNeighbours];
  int count = 0;
  const int cap = params_.jf_neighbours;
  for (std::size_t b = 0; b < num && count < cap; ++b) {
    const std::uint32_t j = neighbour[b];
    if (!usable[j]) continue;
    distance2[count] = (motions[j] - v).squaredNorm();
    index[count] = j;
    slot[count] = static_cast<std::uint8_t>(b);
    ++count;
  }
  if (omega) *omega = 0;
  if (count < 2) return -1.0;
  // Ω: the α most similar neighbours, so that a neighbour's own tracking error or a motion
  // discontinuity (upper vs lower lip) does not contaminate the sample. A neighbour is in Ω when
  // fewer than `kept` others are more similar (ties to the earlier slot). Counting comparisons
  // takes more instructions than a selection (nth_element) but no unpredictable branches, and
  // less time.
  const int m = std::max(2, static_cast<int>(params_.alpha * count + 0.5));
  const int kept = std::min(m, count);
  // rank[u]: how many neighbours are more similar than neighbour u, the earlier one on a tie
  // (those before u at most as far from v, those after it nearer). Each count is a reduction of
  // its own, two comparisons at a time with SSE2, and all are counted before any is used, so that
  // they do not wait on the branch below. Counting both sides of each comparison at once chained
  // every count through memory.
  int rank[kMaxNeighbours];
  for (int u = 0; u < count; ++u) {
    const double du = distance2[u];
    int r = 0;
    int w = 0;
#if defined(__SSE2__) && defined(__x86_64__)
    const __m128d vu = _mm_set1_pd(du);
    __m128i lanes = _mm_setzero_si128();  // a compare's true lane is -1
    for (; w + 2 <= u; w += 2) lanes = _mm_sub_epi64(lanes, _mm_castpd_si128(_mm_cmple_pd(_mm_loadu_pd(distance2 + w), vu)));
#endif
    for (; w < u; ++w) r += distance2[w] <= du;
    w = u + 1;
#if defined(__SSE2__) && defined(__x86_64__)
    for (; w + 2 <= count; w += 2) lanes = _mm_sub_epi64(lanes, _mm_castpd_si128(_mm_cmplt_pd(_mm_loadu_pd(distance2 + w), vu)));
    r += static_cast<int>(_mm_cvtsi128_si64(lanes) + _mm_cvtsi128_si64(_mm_unpackhi_epi64(lanes, lanes)));
#endif
    for (; w < count; ++w) r += distance2[w] < du;
    rank[u] = r;
  }
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  Eigen::Vector3d sum_sq = Eigen::Vector3d::Zero();
  std::uint32_t mask = 0;
  for (int u = 0; u < count; ++u) {
    if (rank[u] >= kept) continue;
    const Eigen::Vector3d& motion = motions[index[u]];
    sum += motion;
    sum_sq += motion.cwiseProduct(motion);
    mask |= 1u << slot[u];
  }
  const Eigen::Vector3d mean = sum / kept;
  const Eigen::Vector3d var = (sum_sq / kept - mean.cwiseProduct(mean)).cwiseMax(0.0);
  const Eigen::Vector3d sigma = var.cwiseSqrt();
  if (omega) *omega = mask;
  // Eq. 8: per-axis divergence from Ω's distribution.
  const Eigen::Vector3d s = (v - mean).cwiseQuotient(sigma + Eigen::Vector3d::Constant(params_.k));
  return s.norm();
}

bool NeighbourModel::estimate(std::size_t i, EstimationMethod method, const std::vector<Eigen::Vector3d>& motions,
                              const std::vector<std::uint8_t>& source, std::uint32_t preferred, Eigen::Vector3d* v,
                              double* support) const {
  const std::size_t num = count_[i];
  const std::uint32_t* neighbour = neighbourIndices(i);
  const double* neighbour_weight = neighbourWeights(i);
  // The sources among the preferred neighbours, else among all, in slot order. Each slot is
  // written and counted only if it is a source: no branch on the flags.
  std::array<std::uint32_t, kMaxNeighbours> used;
  int num_used = 0;
  const std::uint32_t slots = num < 32 ? (1u << num) - 1u : ~0u;
  for (std::uint32_t bits = preferred & slots; bits != 0; bits &= bits - 1u) {
    const std::uint32_t b = static_cast<std::uint32_t>(__builtin_ctz(bits));
    used[num_used] = b;
    num_used += source[neighbour[b]] != 0;
  }
  if (num_used == 0) {
    for (std::uint32_t b = 0; b < num; ++b) {
      used[num_used] = b;
      num_used += source[neighbour[b]] != 0;
    }
  }
  if (num_used == 0) return false;
  // Eq. 9 with normalised weights 1 / (d_ij + kc).
  double weight = 0.0;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (int u = 0; u < num_used; ++u) {
    const double w = neighbour_weight[used[u]];
    sum += w * motions[neighbour[used[u]]];
    weight += w;
  }
  *v = sum / weight;
  if (support) *support = total_weight_[i] > 0.0 ? weight / total_weight_[i] : 0.0;
  if (method == EstimationMethod::LinearField && num_used >= 4) {
    Eigen::Vector3d linear;
    if (estimateLinear(i, used.data(), num_used, motions, &linear)) *v = linear;
  }
  if (method == EstimationMethod::RadialBasis && num_used >= 3) {
    Eigen::Vector3d rbf;
    if (estimateRbf(i, used.data(), num_used, motions, &rbf)) *v = rbf;
  }
  return true;
}

bool NeighbourModel::estimateLinear(std::size_t i, const std::uint32_t* used, int num_used,
                                    const std::vector<Eigen::Vector3d>& motions, Eigen::Vector3d* v) const {
  // v(p) = v_i + G (p - p_i) fitted to the neighbours with eq. 9's weights: a marker between a
  // moving and a still region, or beyond its neighbours (the chin below the tracked lip), takes
  // the motion's slope into account, which a weighted mean cannot. The ridge keeps G near 0 where
  // the neighbours do not span the face around i (a row of them, one side only).
  const std::uint32_t* neighbour = neighbourIndices(i);
  const double* neighbour_weight = neighbourWeights(i);
  Eigen::Matrix4d normal = Eigen::Matrix4d::Zero();
  Eigen::Matrix<double, 4, 3> rhs = Eigen::Matrix<double, 4, 3>::Zero();
  double weight = 0.0;
  for (int u = 0; u < num_used; ++u) {
    const std::uint32_t j = neighbour[used[u]];
    const double w = neighbour_weight[used[u]];
    Eigen::Vector4d x;
    x << 1.0, neutral_[j] - neutral_[i];
    normal.noalias() += w * x * x.transpose();
    rhs.noalias() += w * x * motions[j].transpose();
    weight += w;
  }
  const double ridge = weight * params_.gradient_ridge * params_.gradient_ridge;
  for (int k = 1; k < 4; ++k) normal(k, k) += ridge;
  const Eigen::LDLT<Eigen::Matrix4d> ldlt(normal);
  if (ldlt.info() != Eigen::Success) return false;
  const Eigen::Matrix<double, 4, 3> coefficients = ldlt.solve(rhs);
  *v = coefficients.row(0).transpose();
  return v->allFinite();
}

bool NeighbourModel::estimateRbf(std::size_t i, const std::uint32_t* used, int num_used,
                                 const std::vector<Eigen::Vector3d>& motions, Eigen::Vector3d* v) const {
  // Gaussian RBF on the neutral positions of the neighbours, interpolating their motions about
  // the mean motion (so that far from every neighbour the estimate falls back to the mean).
  const std::uint32_t* neighbour = neighbourIndices(i);
  const double inv_w2 = 1.0 / (params_.rbf_width * params_.rbf_width);
  Eigen::MatrixXd phi(num_used, num_used);
  Eigen::MatrixXd values(num_used, 3);
  Eigen::VectorXd phi_i(num_used);
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (int a = 0; a < num_used; ++a) mean += motions[neighbour[used[a]]];
  mean /= num_used;
  for (int a = 0; a < num_used; ++a) {
    const std::uint32_t ja = neighbour[used[a]];
    values.row(a) = (motions[ja] - mean).transpose();
    phi_i(a) = std::exp(-(neutral_[ja] - neutral_[i]).squaredNorm() * inv_w2);
    for (int b = a; b < num_used; ++b) {
      const std::uint32_t jb = neighbour[used[b]];
      const double value = std::exp(-(neutral_[ja] - neutral_[jb]).squaredNorm() * inv_w2);
      phi(a, b) = value;
      phi(b, a) = value;
    }
    phi(a, a) += params_.rbf_regularisation;
  }
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(phi);
  if (ldlt.info() != Eigen::Success) return false;
  const Eigen::MatrixXd coefficients = ldlt.solve(values);
  if (!coefficients.allFinite()) return false;
  *v = mean + (phi_i.transpose() * coefficients).transpose();
  return v->allFinite();
}

}  // namespace core
}  // namespace mirror_mocap
