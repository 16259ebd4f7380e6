#include "mirror_mocap/core/low_rank_motion.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/QR>

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace mirror_mocap {
namespace core {

namespace {
void require(bool ok, const std::string& name, const std::string& what) {
  if (!ok) throw std::invalid_argument("low-rank motion parameter '" + name + "' " + what);
}
// Components whose spread is below this (m², per frame) carry only rounding.
constexpr double kMinComponentVariance = 1e-14;
// Subspace iteration for the leading components: this many beyond those kept, until the Ritz
// values change by less than this share of the largest, at most this many rounds.
constexpr Eigen::Index kExtraSubspace = 4;
constexpr double kSubspaceTolerance = 1e-6;
constexpr int kMaxSubspaceIterations = 20;
}  // namespace

void validateLowRankMotionParams(const LowRankMotionParams& p) {
  require(p.modes >= 0 && p.modes <= 64, "low_rank_modes", "must be in 0..64");
  require(p.frames >= 2 && p.frames <= 10000, "frames", "must be in 2..10000");
  require(p.min_frames >= 2 && p.min_frames <= p.frames, "min_frames", "must be in 2..frames");
  require(p.update_interval >= 1, "update_interval", "must be >= 1");
  require(std::isfinite(p.min_observed) && p.min_observed > 0.0 && p.min_observed <= 1.0, "min_observed", "must be in (0, 1]");
  require(std::isfinite(p.noise) && p.noise > 0.0, "noise", "must be > 0 (metres)");
  require(std::isfinite(p.max_residual) && p.max_residual > 0.0, "max_residual", "must be > 0 (metres)");
  require(p.min_observed_for_fit >= 1, "min_observed_for_fit", "must be >= 1");
}

LowRankMotionModel::LowRankMotionModel(std::size_t num_markers, const LowRankMotionParams& params)
    : params_(params), num_markers_(num_markers) {
  validateLowRankMotionParams(params);
  if (params.modes == 0 || num_markers == 0) return;
  frames_.setZero(params.frames, static_cast<Eigen::Index>(3 * num_markers));
  gram_.setZero(params.frames, params.frames);
}

void LowRankMotionModel::addFrame(const std::vector<Eigen::Vector3d>& motions, const std::vector<std::uint8_t>& observed) {
  if (frames_.rows() == 0 || motions.size() != num_markers_ || observed.size() != num_markers_) return;
  std::size_t seen = 0;
  for (std::size_t i = 0; i < num_markers_; ++i) {
    if (!motions[i].allFinite()) return;
    seen += observed[i] != 0;
  }
  if (seen < params_.min_observed * num_markers_) return;
  const Eigen::Index slot = static_cast<Eigen::Index>(next_);
  for (std::size_t i = 0; i < num_markers_; ++i)
    frames_.block<1, 3>(slot, static_cast<Eigen::Index>(3 * i)) = motions[i].transpose();
  count_ = std::min<std::size_t>(count_ + 1, static_cast<std::size_t>(params_.frames));
  next_ = (next_ + 1) % static_cast<std::size_t>(params_.frames);
  // Only the new frame's row and column of the Gram matrix change.
  const Eigen::Index k = static_cast<Eigen::Index>(count_);
  const Eigen::VectorXd row = frames_.topRows(k) * frames_.row(slot).transpose();
  gram_.block(slot, 0, 1, k) = row.transpose();
  gram_.block(0, slot, k, 1) = row;
  if (++since_update_ >= static_cast<std::size_t>(params_.update_interval) &&
      count_ >= static_cast<std::size_t>(params_.min_frames)) {
    since_update_ = 0;
    computeComponents();
  }
}

void LowRankMotionModel::computeComponents() {
  // PCA by the frames' Gram matrix (frames x frames, far smaller than the markers' covariance):
  // centred, its leading eigenvectors e give the components X_cᵀ e / sqrt(λ).
  const Eigen::Index k = static_cast<Eigen::Index>(count_);
  const Eigen::MatrixXd g = gram_.topLeftCorner(k, k);
  const Eigen::VectorXd row_mean = g.rowwise().mean();
  const double all_mean = row_mean.mean();
  Eigen::MatrixXd centred = g;
  centred.colwise() -= row_mean;
  centred.rowwise() -= row_mean.transpose();
  centred.array() += all_mean;
  // Only the leading components are wanted: subspace iteration on a few more than those, started
  // from the last ones (the kept frames change by a few between two computations), then
  // Rayleigh-Ritz. A full eigendecomposition of the frames x frames matrix would cost tens of
  // times more.
  const Eigen::Index p = std::min<Eigen::Index>(k, params_.modes + kExtraSubspace);
  if (subspace_.rows() != k || subspace_.cols() != p) {
    subspace_ = centred.leftCols(p);
    subspace_.diagonal().array() += 1.0;  // not rank-deficient where the frames barely moved
  }
  Eigen::VectorXd ritz = Eigen::VectorXd::Zero(p);
  Eigen::MatrixXd small;
  for (int iteration = 0; iteration < kMaxSubspaceIterations; ++iteration) {
    const Eigen::HouseholderQR<Eigen::MatrixXd> qr(centred * subspace_);
    subspace_ = qr.householderQ() * Eigen::MatrixXd::Identity(k, p);
    small = subspace_.transpose() * centred * subspace_;
    const Eigen::VectorXd diagonal = small.diagonal();
    const bool converged = (diagonal - ritz).cwiseAbs().maxCoeff() <= kSubspaceTolerance * diagonal.cwiseAbs().maxCoeff();
    ritz = diagonal;
    if (converged) break;
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig_small(small);
  if (eig_small.info() != Eigen::Success) return;
  const Eigen::VectorXd& values = eig_small.eigenvalues();  // ascending
  subspace_ = subspace_ * eig_small.eigenvectors();
  mean_ = frames_.topRows(k).colwise().mean().transpose();
  const int wanted = std::min<int>(params_.modes, static_cast<int>(k) - 1);
  std::vector<Eigen::Index> kept;
  for (Eigen::Index c = p - 1; c >= 0 && static_cast<int>(kept.size()) < wanted; --c) {
    if (values(c) / static_cast<double>(k) < kMinComponentVariance) break;
    kept.push_back(c);
  }
  basis_.resize(mean_.size(), static_cast<Eigen::Index>(kept.size()));
  variance_.resize(static_cast<Eigen::Index>(kept.size()));
  for (std::size_t m = 0; m < kept.size(); ++m) {
    const Eigen::VectorXd e = subspace_.col(kept[m]);
    const double lambda = values(kept[m]);
    const Eigen::Index col = static_cast<Eigen::Index>(m);
    basis_.col(col) = (frames_.topRows(k).transpose() * e - mean_ * e.sum()) / std::sqrt(lambda);
    variance_(col) = lambda / static_cast<double>(k);
  }
}

bool LowRankMotionModel::fit(const std::vector<Eigen::Vector3d>& motions, const std::vector<std::uint8_t>& observed) {
  misfit_ = -1.0;
  if (!ready() || motions.size() != num_markers_ || observed.size() != num_markers_) return false;
  const Eigen::Index r = basis_.cols();
  // Ridge regression of the observed motions on the components: the prior on each component's
  // weight is its spread over the learnt frames, the noise what the components do not explain.
  normal_.setZero(r, r);
  rhs_.setZero(r);
  int used = 0;
  for (std::size_t i = 0; i < num_markers_; ++i) {
    if (!observed[i] || !motions[i].allFinite()) continue;
    const Eigen::Index row = static_cast<Eigen::Index>(3 * i);
    const auto block = basis_.middleRows(row, 3);
    // Coefficient-wise products: these are 3-row blocks, for which a general matrix product's
    // set-up costs more than the arithmetic.
    normal_.noalias() += block.transpose().lazyProduct(block);
    rhs_.noalias() += block.transpose().lazyProduct(motions[i] - mean_.segment<3>(row));
    ++used;
  }
  if (used < params_.min_observed_for_fit) return false;
  const double noise2 = params_.noise * params_.noise;
  for (Eigen::Index m = 0; m < r; ++m) normal_(m, m) += noise2 / variance_(m);
  const Eigen::LDLT<Eigen::MatrixXd> ldlt(normal_);
  if (ldlt.info() != Eigen::Success) return false;
  weights_ = ldlt.solve(rhs_);
  if (!weights_.allFinite()) return false;
  normal_inverse_ = ldlt.solve(Eigen::MatrixXd::Identity(r, r));
  double sq = 0.0;
  for (std::size_t i = 0; i < num_markers_; ++i) {
    if (!observed[i] || !motions[i].allFinite()) continue;
    sq += (readOff(i) - motions[i]).squaredNorm();
  }
  misfit_ = std::sqrt(sq / used);
  return misfit_ <= params_.max_residual;
}

Eigen::Vector3d LowRankMotionModel::readOff(std::size_t i) const {
  const Eigen::Index row = static_cast<Eigen::Index>(3 * i);
  return mean_.segment<3>(row) + basis_.middleRows(row, 3).lazyProduct(weights_);
}

Eigen::Vector3d LowRankMotionModel::readOffWithout(std::size_t i, const Eigen::Vector3d& motion) const {
  // Ridge regression's leave-one-out residual: the fit's residual at marker i divided by
  // (I - H_ii), H_ii = B_i N⁻¹ B_iᵀ its 3x3 block of the hat matrix; no refit.
  const Eigen::Index row = static_cast<Eigen::Index>(3 * i);
  const auto block = basis_.middleRows(row, 3);
  const Eigen::Matrix<double, 3, Eigen::Dynamic> spread = block.lazyProduct(normal_inverse_);
  const Eigen::Matrix3d leverage = spread.lazyProduct(block.transpose());
  const Eigen::Vector3d residual = motion - readOff(i);
  return motion - (Eigen::Matrix3d::Identity() - leverage).inverse() * residual;
}

bool LowRankMotionModel::fill(std::vector<Eigen::Vector3d>& motions, const std::vector<std::uint8_t>& observed) {
  if (!fit(motions, observed)) return false;
  for (std::size_t i = 0; i < num_markers_; ++i) {
    if (!observed[i]) motions[i] = readOff(i);
  }
  return true;
}

}  // namespace core
}  // namespace mirror_mocap
