#include "mirror_mocap/core/blendshape_solver.h"

#include <Eigen/Cholesky>
#include <Eigen/Geometry>
#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <unordered_map>

#include "mirror_mocap/core/mesh_registration.h"

namespace mirror_mocap {
namespace core {

BlendshapeSolver::BlendshapeSolver(const BlendshapeBasis& basis, const MarkerLayout& layout,
                                   const BlendshapeSolverOptions& options)
    : opt_(options), layout_(layout), names_(basis.names) {
  const size_t nv = basis.neutral.size();
  num_shapes_ = static_cast<int>(basis.offsets.size());
  if (nv < 3 || basis.triangles.empty() || num_shapes_ == 0) throw std::invalid_argument("BlendshapeSolver: empty basis");
  if (basis.names.size() != basis.offsets.size())
    throw std::invalid_argument("BlendshapeSolver: names and offsets differ in number");
  for (const auto& o : basis.offsets) {
    if (o.size() != nv) throw std::invalid_argument("BlendshapeSolver: a shape's offsets do not match the neutral's vertices");
  }
  for (const auto& o : basis.identity_modes) {
    if (o.size() != nv) throw std::invalid_argument("BlendshapeSolver: an identity mode does not match the neutral's vertices");
  }
  for (const auto& t : basis.triangles) {
    for (int v : t) {
      if (v < 0 || v >= static_cast<int>(nv)) throw std::invalid_argument("BlendshapeSolver: triangle vertex out of range");
    }
  }
  if (!(opt_.estimated_weight >= 0.0 && opt_.estimated_weight <= 1.0))
    throw std::invalid_argument("BlendshapeSolver: estimated_weight must be in 0..1");
  if (!(opt_.temporal_weight >= 0.0) || !(opt_.sparsity >= 0.0) || !(opt_.ridge > 0.0)) {
    throw std::invalid_argument("BlendshapeSolver: temporal_weight and sparsity must be >= 0, ridge > 0");
  }
  if (opt_.registration_iterations < 1 || opt_.max_sweeps < 1 || !(opt_.max_attach_distance > 0.0)) {
    throw std::invalid_argument("BlendshapeSolver: registration_iterations, max_sweeps and max_attach_distance must be positive");
  }
  const int nm = static_cast<int>(layout.markers.size());
  if (nm < 4) throw std::invalid_argument("BlendshapeSolver: the layout has fewer than 4 markers");
  std::vector<Eigen::Vector3d> marker_pos(nm);
  for (int i = 0; i < nm; ++i) {
    marker_pos[i] = layout.markers[i].neutral_position;
    ids_.push_back(layout.markers[i].id);
    if (!marker_pos[i].allFinite()) throw std::invalid_argument("BlendshapeSolver: a layout position is not finite");
  }

  // ---- 1.-2. Registration (core/mesh_registration.h): similarity, identity, attachment, warp.
  MeshRegistrationOptions reg_options;
  reg_options.iterations = opt_.registration_iterations;
  reg_options.max_attach_distance = opt_.max_attach_distance;
  const MeshRegistration reg =
      registerMeshToMarkers(basis.neutral, basis.triangles, basis.identity_modes, marker_pos, reg_options);
  if (!reg.ok) throw std::invalid_argument("BlendshapeSolver: the layout cannot be registered to the model");
  const std::vector<MeshPoint>& attach = reg.attachments;
  const std::vector<bool>& attached = reg.attached;
  scale_ = reg.scale;
  units_note_ = reg.units_note;
  row_of_marker_.assign(nm, -1);
  num_attached_ = reg.num_attached;
  for (int i = 0; i < nm; ++i) {
    if (!attached[i] || layout.markers[i].head_marker) continue;
    row_of_marker_[i] = static_cast<int>(facial_.size());
    facial_.push_back(i);
  }
  if (num_attached_ < 4) throw std::invalid_argument("BlendshapeSolver: fewer than 4 layout markers lie on the face model");
  registration_rms_ = reg.rms;
  warped_neutral_ = reg.warped;

  // ---- 3. Shape offsets at the markers, carried into the layout by s R.
  const Eigen::Matrix3d SR = reg.scale * reg.rotation;
  offsets_all_ = Eigen::MatrixXd::Zero(3 * nm, num_shapes_);
  for (int i = 0; i < nm; ++i) {
    if (!attached[i] || layout.markers[i].head_marker) continue;  // head markers do not move with the face
    const auto& tri = basis.triangles[attach[i].triangle];
    const Eigen::Vector3d& w = attach[i].barycentric;
    for (int k = 0; k < num_shapes_; ++k) {
      const auto& o = basis.offsets[k];
      offsets_all_.block<3, 1>(3 * i, k) = SR * (w[0] * o[tri[0]] + w[1] * o[tri[1]] + w[2] * o[tri[2]]);
    }
  }
  const int nf = static_cast<int>(facial_.size());
  B_.resize(3 * nf, num_shapes_);
  for (int r = 0; r < nf; ++r) B_.middleRows<3>(3 * r) = offsets_all_.middleRows<3>(3 * facial_[r]);
  normal_full_ = B_.transpose() * B_;

  // ---- Shapes the layout cannot see.
  observable_.assign(num_shapes_, true);
  distinct_.assign(num_shapes_, 0.0);
  for (int k = 0; k < num_shapes_; ++k) {
    double largest = 0.0;
    for (int r = 0; r < nf; ++r) largest = std::max(largest, B_.block<3, 1>(3 * r, k).norm());
    if (largest < opt_.min_visible_offset) observable_[k] = false;
  }
  const double tiny = 1e-12 * std::max(normal_full_.diagonal().maxCoeff(), 1e-30);
  for (;;) {
    std::vector<int> idx;
    for (int k = 0; k < num_shapes_; ++k) {
      if (observable_[k]) idx.push_back(k);
    }
    if (idx.empty()) break;
    Eigen::MatrixXd G(idx.size(), idx.size());
    for (size_t a = 0; a < idx.size(); ++a) {
      for (size_t b = 0; b < idx.size(); ++b) G(a, b) = normal_full_(idx[a], idx[b]);
      G(a, a) += tiny;
    }
    const Eigen::MatrixXd Ginv = G.ldlt().solve(Eigen::MatrixXd::Identity(idx.size(), idx.size()));
    int worst = -1;
    double worst_distinct = opt_.min_distinct_offset;
    for (size_t a = 0; a < idx.size(); ++a) {
      const double distinct = Ginv(a, a) > 0.0 ? 1.0 / std::sqrt(Ginv(a, a)) : 0.0;
      distinct_[idx[a]] = distinct;
      if (distinct < worst_distinct) {
        worst_distinct = distinct;
        worst = static_cast<int>(a);
      }
    }
    if (worst < 0) break;
    observable_[idx[worst]] = false;  // drop the least distinct, then look again at the rest
  }
  for (int k = 0; k < num_shapes_; ++k) {
    if (!observable_[k]) unobservable_names_.push_back(names_[k]);
  }
  // Each shape's terms scale with its own diagonal, so that they shift every weight alike
  // (a weak shape is not pushed to 0 harder than a strong one).
  lambda_t_ = opt_.temporal_weight * normal_full_.diagonal();
  lambda_s_ = opt_.sparsity * normal_full_.diagonal();
  lambda_r_ = opt_.ridge * normal_full_.diagonal();
  const double floor = 1e-12 * std::max(normal_full_.diagonal().maxCoeff(), 1e-30);
  for (int k = 0; k < num_shapes_; ++k) lambda_r_[k] = std::max(lambda_r_[k], floor);
  last_ = Eigen::VectorXd::Zero(num_shapes_);
  fit_.weights.assign(num_shapes_, 0.0);
}

void BlendshapeSolver::reset() {
  last_.setZero();
  has_last_ = false;
}

Eigen::Vector3d BlendshapeSolver::markerOffset(int marker, int shape) const {
  return offsets_all_.block<3, 1>(3 * marker, shape);
}

std::vector<Eigen::Vector3d> BlendshapeSolver::predictMarkers(const std::vector<double>& weights) const {
  Eigen::VectorXd w = Eigen::VectorXd::Zero(num_shapes_);
  for (int k = 0; k < num_shapes_ && k < static_cast<int>(weights.size()); ++k) w[k] = weights[k];
  const Eigen::VectorXd d = offsets_all_ * w;
  std::vector<Eigen::Vector3d> out(layout_.markers.size());
  for (size_t i = 0; i < out.size(); ++i) out[i] = layout_.markers[i].neutral_position + d.segment<3>(3 * i);
  return out;
}

const BlendshapeFit& BlendshapeSolver::solve(const MarkerFrame& frame) {
  id_lookup_rows_.clear();
  id_lookup_weight_.clear();
  id_lookup_disp_.assign(layout_.markers.size(), Eigen::Vector3d::Zero());
  // Markers usually come in layout order; otherwise by id.
  std::unordered_map<std::uint32_t, int> by_id;
  auto layoutIndex = [&](size_t m) -> int {
    const std::uint32_t id = frame.markers[m].id;
    if (m < ids_.size() && ids_[m] == id) return static_cast<int>(m);
    if (by_id.empty()) {
      for (size_t i = 0; i < ids_.size(); ++i) by_id[ids_[i]] = static_cast<int>(i);
    }
    const auto it = by_id.find(id);
    return it == by_id.end() ? -1 : it->second;
  };
  for (size_t m = 0; m < frame.markers.size(); ++m) {
    const MarkerState& s = frame.markers[m];
    if (s.status == MarkerStatus::Lost || !s.position.allFinite()) continue;
    const int i = layoutIndex(m);
    if (i < 0 || row_of_marker_[i] < 0) continue;
    id_lookup_rows_.push_back(row_of_marker_[i]);
    id_lookup_weight_.push_back(s.status == MarkerStatus::Estimated ? opt_.estimated_weight : 1.0);
    id_lookup_disp_[i] = s.position - layout_.markers[i].neutral_position;
  }
  fit_.stamp = frame.stamp;
  fit_.frame = frame.frame;
  return solveRows(id_lookup_rows_, id_lookup_weight_, id_lookup_disp_);
}

const BlendshapeFit& BlendshapeSolver::solveDisplacements(const std::vector<Eigen::Vector3d>& displacements) {
  if (displacements.size() != layout_.markers.size()) {
    throw std::invalid_argument("BlendshapeSolver::solveDisplacements: one displacement per layout marker needed");
  }
  std::vector<int> rows;
  std::vector<double> weights;
  for (size_t r = 0; r < facial_.size(); ++r) {
    if (!displacements[facial_[r]].allFinite()) continue;
    rows.push_back(static_cast<int>(r));
    weights.push_back(1.0);
  }
  return solveRows(rows, weights, displacements);
}

const BlendshapeFit& BlendshapeSolver::solveRows(const std::vector<int>& rows, const std::vector<double>& row_weight,
                                                 const std::vector<Eigen::Vector3d>& displacements) {
  const int K = num_shapes_;
  fit_.num_markers = static_cast<int>(rows.size());
  if (rows.empty()) {
    fit_.ok = false;
    fit_.residual_rms = std::numeric_limits<double>::quiet_NaN();
    fit_.sweeps = 0;
    for (int k = 0; k < K; ++k) fit_.weights[k] = last_[k];
    return fit_;
  }
  // A = B^T C B from the full matrix: rows left out or down-weighted are rank-3 downdates.
  A_ = normal_full_;
  b_ = Eigen::VectorXd::Zero(K);
  std::vector<bool> used(facial_.size(), false);
  for (size_t n = 0; n < rows.size(); ++n) {
    const int r = rows[n];
    used[r] = true;
    const auto Bi = B_.middleRows<3>(3 * r);
    const Eigen::Vector3d& d = displacements[facial_[r]];
    b_.noalias() += row_weight[n] * (Bi.transpose() * d);
    if (row_weight[n] != 1.0) A_.noalias() -= (1.0 - row_weight[n]) * (Bi.transpose() * Bi);
  }
  for (size_t r = 0; r < facial_.size(); ++r) {
    if (used[r]) continue;
    const auto Bi = B_.middleRows<3>(3 * r);
    A_.noalias() -= Bi.transpose() * Bi;
  }
  for (int k = 0; k < K; ++k) {
    const double lt = has_last_ ? lambda_t_[k] : 0.0;
    A_(k, k) += lt + lambda_r_[k];
    b_[k] += lt * last_[k] - lambda_s_[k];
  }
  // Projected coordinate descent from the last frame's weights; g = b - A x kept up to date.
  Eigen::VectorXd x = Eigen::VectorXd::Zero(K);
  for (int k = 0; k < K; ++k) x[k] = observable_[k] ? std::clamp(last_[k], 0.0, 1.0) : 0.0;
  Eigen::VectorXd g = b_ - A_ * x;
  int sweep = 0;
  for (; sweep < opt_.max_sweeps; ++sweep) {
    double largest = 0.0;
    for (int k = 0; k < K; ++k) {
      if (!observable_[k]) continue;
      const double akk = A_(k, k);
      if (!(akk > 0.0)) continue;
      const double xn = std::clamp(x[k] + g[k] / akk, 0.0, 1.0);
      const double delta = xn - x[k];
      if (delta == 0.0) continue;
      x[k] = xn;
      g.noalias() -= delta * A_.col(k);
      largest = std::max(largest, std::abs(delta));
    }
    if (largest < opt_.tolerance) {
      ++sweep;
      break;
    }
  }
  fit_.sweeps = sweep;
  double sum2 = 0.0;
  for (int r : rows) {
    const Eigen::Vector3d e = B_.middleRows<3>(3 * r) * x - displacements[facial_[r]];
    sum2 += e.squaredNorm();
  }
  fit_.residual_rms = std::sqrt(sum2 / static_cast<double>(rows.size()));
  fit_.ok = true;
  for (int k = 0; k < K; ++k) fit_.weights[k] = x[k];
  last_ = x;
  has_last_ = true;
  return fit_;
}

}  // namespace core
}  // namespace mirror_mocap
