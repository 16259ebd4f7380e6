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

#include "mirror_mocap/core/rigid_transform.h"

namespace mirror_mocap {
namespace core {

Eigen::Vector3d closestPointOnTriangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                                       const Eigen::Vector3d& c, Eigen::Vector3d* bary) {
  // Ericson, Real-Time Collision Detection, 5.1.5: the Voronoi region of p decides the feature.
  const Eigen::Vector3d ab = b - a, ac = c - a, ap = p - a;
  const double d1 = ab.dot(ap), d2 = ac.dot(ap);
  if (d1 <= 0.0 && d2 <= 0.0) {
    *bary = Eigen::Vector3d(1, 0, 0);
    return a;
  }
  const Eigen::Vector3d bp = p - b;
  const double d3 = ab.dot(bp), d4 = ac.dot(bp);
  if (d3 >= 0.0 && d4 <= d3) {
    *bary = Eigen::Vector3d(0, 1, 0);
    return b;
  }
  const double vc = d1 * d4 - d3 * d2;
  if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
    const double v = d1 / (d1 - d3);
    *bary = Eigen::Vector3d(1 - v, v, 0);
    return a + v * ab;
  }
  const Eigen::Vector3d cp = p - c;
  const double d5 = ab.dot(cp), d6 = ac.dot(cp);
  if (d6 >= 0.0 && d5 <= d6) {
    *bary = Eigen::Vector3d(0, 0, 1);
    return c;
  }
  const double vb = d5 * d2 - d1 * d6;
  if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
    const double w = d2 / (d2 - d6);
    *bary = Eigen::Vector3d(1 - w, 0, w);
    return a + w * ac;
  }
  const double va = d3 * d6 - d5 * d4;
  if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
    const double w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
    *bary = Eigen::Vector3d(0, 1 - w, w);
    return b + w * (c - b);
  }
  const double denom = va + vb + vc;
  if (!(std::abs(denom) > 0.0)) {  // degenerate triangle: its first corner
    *bary = Eigen::Vector3d(1, 0, 0);
    return a;
  }
  const double v = vb / denom, w = vc / denom;
  *bary = Eigen::Vector3d(1 - v - w, v, w);
  return a + ab * v + ac * w;
}

namespace {

// Closest surface points by way of the nearest vertices and their incident triangles (the mesh is
// dense compared with a marker's distance from it after the first registration steps).
class ClosestPointFinder {
 public:
  ClosestPointFinder(const std::vector<Eigen::Vector3d>& vertices, const std::vector<std::array<int, 3>>& triangles)
      : vertices_(vertices), triangles_(triangles), incident_(vertices.size()) {
    for (size_t t = 0; t < triangles.size(); ++t) {
      for (int v : triangles[t]) incident_[v].push_back(static_cast<int>(t));
    }
  }
  MeshPoint find(const Eigen::Vector3d& q) const {
    constexpr int kNearest = 8;
    std::array<std::pair<double, int>, kNearest> best;
    best.fill({std::numeric_limits<double>::infinity(), -1});
    for (size_t v = 0; v < vertices_.size(); ++v) {
      const double d = (vertices_[v] - q).squaredNorm();
      if (d < best.back().first) {
        best.back() = {d, static_cast<int>(v)};
        for (int k = kNearest - 1; k > 0 && best[k].first < best[k - 1].first; --k) std::swap(best[k], best[k - 1]);
      }
    }
    MeshPoint out;
    out.distance = std::numeric_limits<double>::infinity();
    for (const auto& [d, v] : best) {
      if (v < 0) continue;
      for (int t : incident_[v]) {
        const auto& tri = triangles_[t];
        Eigen::Vector3d bary;
        const Eigen::Vector3d p = closestPointOnTriangle(q, vertices_[tri[0]], vertices_[tri[1]], vertices_[tri[2]], &bary);
        const double dist = (p - q).norm();
        if (dist < out.distance) {
          out.distance = dist;
          out.triangle = t;
          out.barycentric = bary;
          out.position = p;
        }
      }
    }
    return out;
  }

 private:
  const std::vector<Eigen::Vector3d>& vertices_;
  const std::vector<std::array<int, 3>>& triangles_;
  std::vector<std::vector<int>> incident_;
};

struct SimilarityFit {
  bool ok = false;
  double scale = 1.0;
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
};

// to ~ s R from + t (Umeyama 1991): the rotation of the Kabsch fit of the centred points, then
// s = sum b_i . R a_i / sum |a_i|^2 over the centred points.
SimilarityFit fitUmeyama(const std::vector<Eigen::Vector3d>& from, const std::vector<Eigen::Vector3d>& to) {
  SimilarityFit out;
  const RigidFit rigid = fitRigidTransform(from, to);
  if (!rigid.ok) return out;
  Eigen::Vector3d ca = Eigen::Vector3d::Zero(), cb = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < from.size(); ++i) {
    ca += from[i];
    cb += to[i];
  }
  ca /= static_cast<double>(from.size());
  cb /= static_cast<double>(to.size());
  double num = 0.0, den = 0.0;
  for (size_t i = 0; i < from.size(); ++i) {
    const Eigen::Vector3d a = from[i] - ca, b = to[i] - cb;
    num += b.dot(rigid.rotation * a);
    den += a.squaredNorm();
  }
  if (!(den > 0.0) || !(num > 0.0)) return out;
  out.ok = true;
  out.R = rigid.rotation;
  out.scale = num / den;
  out.t = cb - out.scale * (out.R * ca);
  return out;
}

}  // namespace

BlendshapeSolver::BlendshapeSolver(const BlendshapeBasis& basis, const MarkerLayout& layout,
                                   const BlendshapeSolverOptions& options)
    : opt_(options), layout_(layout), names_(basis.names) {
  const size_t nv = basis.neutral.size();
  num_shapes_ = static_cast<int>(basis.offsets.size());
  if (nv < 3 || basis.triangles.empty() || num_shapes_ == 0) throw std::invalid_argument("BlendshapeSolver: empty basis");
  if (basis.names.size() != basis.offsets.size()) throw std::invalid_argument("BlendshapeSolver: names and offsets differ in number");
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
  if (!(opt_.estimated_weight >= 0.0 && opt_.estimated_weight <= 1.0)) throw std::invalid_argument("BlendshapeSolver: estimated_weight must be in 0..1");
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

  // ---- 1. Similarity by iterated closest points, from two starts: the axes and origin as they
  // are (model and layout both in head-frame axes about the head centre) at the power of ten that
  // matches their sizes (a model in other units), and centroids and spreads matched. The start
  // whose fit ends nearer the markers wins.
  Eigen::Vector3d cm = Eigen::Vector3d::Zero(), cl = Eigen::Vector3d::Zero();
  for (const auto& v : basis.neutral) cm += v;
  cm /= static_cast<double>(nv);
  for (const auto& p : marker_pos) cl += p;
  cl /= static_cast<double>(nm);
  double sm = 0.0, sl = 0.0;
  for (const auto& v : basis.neutral) sm += (v - cm).squaredNorm();
  for (const auto& p : marker_pos) sl += (p - cl).squaredNorm();
  sm = std::sqrt(sm / nv);
  sl = std::sqrt(sl / nm);
  if (!(sm > 0.0) || !(sl > 0.0)) throw std::invalid_argument("BlendshapeSolver: degenerate model or layout");
  std::vector<MeshPoint> attach(nm);
  const int num_modes = static_cast<int>(basis.identity_modes.size());
  // The model's neutral, with its identity modes fitted as the registration goes on.
  auto icp = [&](SimilarityFit sim, double* rms, std::vector<Eigen::Vector3d>* model) {
    *model = basis.neutral;
    for (int it = 0; it < opt_.registration_iterations; ++it) {
      const ClosestPointFinder model_finder(*model, basis.triangles);
      // Markers into the model's frame, their closest model points, then the model -> layout fit.
      std::vector<Eigen::Vector3d> from, to;
      std::vector<double> dist(nm);
      for (int i = 0; i < nm; ++i) {
        const Eigen::Vector3d q = sim.R.transpose() * (marker_pos[i] - sim.t) / sim.scale;
        attach[i] = model_finder.find(q);
        dist[i] = attach[i].distance * sim.scale;
      }
      // Later steps leave out markers off the model (a layout reaching beyond the model's surface).
      std::vector<double> sorted = dist;
      std::sort(sorted.begin(), sorted.end());
      const double median = sorted[sorted.size() / 2];
      const double cut = it < 3 ? std::numeric_limits<double>::infinity() : std::max(opt_.max_attach_distance, 3.0 * median);
      double sum2 = 0.0;
      std::vector<int> inliers;
      for (int i = 0; i < nm; ++i) {
        sum2 += dist[i] * dist[i];
        if (dist[i] > cut) continue;
        from.push_back(attach[i].position);
        to.push_back(marker_pos[i]);
        inliers.push_back(i);
      }
      *rms = std::sqrt(sum2 / nm);
      if (*rms < 1e-12 * sl) break;  // the layout lies on the model as it is
      const SimilarityFit next = fitUmeyama(from, to);
      if (!next.ok) {
        *rms = std::numeric_limits<double>::infinity();
        break;
      }
      double change = (next.R - sim.R).norm() + std::abs(next.scale / sim.scale - 1.0) + (next.t - sim.t).norm() / sl;
      sim = next;
      if (num_modes > 0 && it >= 2) {
        // Identity modes (weights ~ N(0, 1)): linear least squares on the same attachments,
        // x_i - (s R p_i + t) = s R sum_k a_k m_k(i), with the prior as a ridge of a 1 % of the
        // layout's size residual per unit weight.
        const Eigen::Matrix3d SR = sim.scale * sim.R;
        Eigen::MatrixXd J(3 * inliers.size(), num_modes);
        Eigen::VectorXd r(3 * inliers.size());
        for (size_t n = 0; n < inliers.size(); ++n) {
          const int i = inliers[n];
          const auto& tri = basis.triangles[attach[i].triangle];
          const Eigen::Vector3d& b = attach[i].barycentric;
          Eigen::Vector3d p0 = Eigen::Vector3d::Zero();
          for (int c = 0; c < 3; ++c) p0 += b[c] * basis.neutral[tri[c]];
          r.segment<3>(3 * n) = marker_pos[i] - (SR * p0 + sim.t);
          for (int k = 0; k < num_modes; ++k) {
            const auto& m = basis.identity_modes[k];
            J.block<3, 1>(3 * n, k) = SR * (b[0] * m[tri[0]] + b[1] * m[tri[1]] + b[2] * m[tri[2]]);
          }
        }
        const double prior = 0.01 * sl;
        Eigen::MatrixXd JtJ = J.transpose() * J;
        JtJ.diagonal().array() += prior * prior;
        const Eigen::VectorXd a = JtJ.ldlt().solve(J.transpose() * r);
        double moved = 0.0;
        for (size_t v = 0; v < nv; ++v) {
          Eigen::Vector3d p = basis.neutral[v];
          for (int k = 0; k < num_modes; ++k) p += a[k] * basis.identity_modes[k][v];
          moved = std::max(moved, (p - (*model)[v]).norm());
          (*model)[v] = p;
        }
        change += sim.scale * moved / sl;
      }
      if (change < 1e-10) break;
    }
    return sim;
  };
  SimilarityFit as_is;
  as_is.ok = true;
  as_is.scale = std::pow(10.0, std::round(std::log10(sl / sm)));
  SimilarityFit spread;
  spread.ok = true;
  spread.scale = sl / sm;
  spread.t = cl - spread.scale * cm;
  double rms_as_is = 0.0, rms_spread = 0.0;
  std::vector<Eigen::Vector3d> model_as_is, model_spread;
  const SimilarityFit fit_spread = icp(spread, &rms_spread, &model_spread);
  const SimilarityFit fit_as_is = icp(as_is, &rms_as_is, &model_as_is);
  if (!(std::min(rms_as_is, rms_spread) < std::numeric_limits<double>::infinity())) {
    throw std::invalid_argument("BlendshapeSolver: the layout cannot be registered to the model");
  }
  const bool take_as_is = rms_as_is <= rms_spread;
  const SimilarityFit sim = take_as_is ? fit_as_is : fit_spread;
  const std::vector<Eigen::Vector3d>& model = take_as_is ? model_as_is : model_spread;
  scale_ = sim.scale;
  {
    std::ostringstream note;
    // scale = layout units per model unit: 0.01 is a model in cm against a layout in m.
    if (scale_ > 1.0 / 300.0 && scale_ < 1.0 / 30.0) {
      note << "the face model's units are about 1/" << 1.0 / scale_
           << " of the layout's (model in cm, layout in m?): the registration scales it";
    } else if (scale_ > 1.0 / 3000.0 && scale_ < 1.0 / 300.0) {
      note << "the face model's units are about 1/" << 1.0 / scale_
           << " of the layout's (model in mm, layout in m?): the registration scales it";
    } else if (scale_ > 30.0 && scale_ < 300.0) {
      note << "the face model's units are about " << scale_
           << " times the layout's (model in m, layout in cm?): the registration scales it";
    } else if (!(scale_ > 0.5 && scale_ < 2.0)) {
      note << "the registration scaled the face model by " << scale_ << ": check the units of model and layout";
    }
    units_note_ = note.str();
  }

  // ---- 2. Attachment on the registered mesh and the RBF warp through the markers.
  std::vector<Eigen::Vector3d> registered(nv);
  for (size_t v = 0; v < nv; ++v) registered[v] = sim.scale * (sim.R * model[v]) + sim.t;
  const ClosestPointFinder finder(registered, basis.triangles);
  row_of_marker_.assign(nm, -1);
  std::vector<bool> attached(nm, false);
  double sum2 = 0.0;
  for (int i = 0; i < nm; ++i) {
    attach[i] = finder.find(marker_pos[i]);
    attached[i] = attach[i].distance <= opt_.max_attach_distance;
    if (!attached[i]) continue;
    ++num_attached_;
    sum2 += attach[i].distance * attach[i].distance;
    if (!layout.markers[i].head_marker) {
      row_of_marker_[i] = static_cast<int>(facial_.size());
      facial_.push_back(i);
    }
  }
  if (num_attached_ < 4) throw std::invalid_argument("BlendshapeSolver: fewer than 4 layout markers lie on the face model");
  registration_rms_ = std::sqrt(sum2 / num_attached_);
  {
    // phi(r) = r with an affine term: [Phi P; P^T 0] [w; a] = [r; 0], r = marker - closest point.
    std::vector<Eigen::Vector3d> centres;
    std::vector<Eigen::Vector3d> values;
    for (int i = 0; i < nm; ++i) {
      if (!attached[i]) continue;
      centres.push_back(attach[i].position);
      values.push_back(marker_pos[i] - attach[i].position);
    }
    const int c = static_cast<int>(centres.size());
    Eigen::MatrixXd M = Eigen::MatrixXd::Zero(c + 4, c + 4);
    Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(c + 4, 3);
    for (int a = 0; a < c; ++a) {
      for (int b = 0; b < c; ++b) M(a, b) = (centres[a] - centres[b]).norm();
      // A tiny diagonal keeps coincident closest points (two markers over one mesh point) solvable.
      M(a, a) += 1e-9 * sl;
      M(a, c) = M(c, a) = 1.0;
      for (int k = 0; k < 3; ++k) M(a, c + 1 + k) = M(c + 1 + k, a) = centres[a][k];
      rhs.row(a) = values[a].transpose();
    }
    const Eigen::MatrixXd coef = M.partialPivLu().solve(rhs);
    warped_neutral_.resize(nv);
    for (size_t v = 0; v < nv; ++v) {
      Eigen::Vector3d d = coef.row(c).transpose();
      for (int k = 0; k < 3; ++k) d += coef.row(c + 1 + k).transpose() * registered[v][k];
      for (int a = 0; a < c; ++a) d += coef.row(a).transpose() * (registered[v] - centres[a]).norm();
      warped_neutral_[v] = registered[v] + (d.allFinite() ? d : Eigen::Vector3d::Zero());
    }
  }

  // ---- 3. Shape offsets at the markers, carried into the layout by s R.
  const Eigen::Matrix3d SR = sim.scale * sim.R;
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
