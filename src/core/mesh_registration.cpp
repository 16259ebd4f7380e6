#include "mirror_mocap/core/mesh_registration.h"

#include <Eigen/Cholesky>
#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

#include "mirror_mocap/core/rbf.h"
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

ClosestPointFinder::ClosestPointFinder(const std::vector<Eigen::Vector3d>& vertices,
                                       const std::vector<std::array<int, 3>>& triangles)
    : vertices_(vertices), triangles_(triangles), incident_(vertices.size()) {
  for (size_t t = 0; t < triangles.size(); ++t) {
    for (int v : triangles[t]) incident_[v].push_back(static_cast<int>(t));
  }
}

MeshPoint ClosestPointFinder::find(const Eigen::Vector3d& q) const {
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

MeshRegistration registerMeshToMarkers(const std::vector<Eigen::Vector3d>& neutral,
                                       const std::vector<std::array<int, 3>>& triangles,
                                       const std::vector<std::vector<Eigen::Vector3d>>& identity_modes,
                                       const std::vector<Eigen::Vector3d>& marker_pos, const MeshRegistrationOptions& options,
                                       bool warp) {
  const size_t nv = neutral.size();
  const int nm = static_cast<int>(marker_pos.size());
  if (nv < 3 || triangles.empty()) throw std::invalid_argument("registerMeshToMarkers: empty mesh");
  if (nm < 1) throw std::invalid_argument("registerMeshToMarkers: no markers");
  for (const auto& t : triangles) {
    for (int v : t) {
      if (v < 0 || v >= static_cast<int>(nv)) throw std::invalid_argument("registerMeshToMarkers: triangle vertex out of range");
    }
  }
  for (const auto& m : identity_modes) {
    if (m.size() != nv) throw std::invalid_argument("registerMeshToMarkers: an identity mode does not match the mesh's vertices");
  }
  if (options.iterations < 1 || !(options.max_attach_distance > 0.0)) {
    throw std::invalid_argument("registerMeshToMarkers: iterations and max_attach_distance must be positive");
  }
  // ---- 1. Similarity by iterated closest points, from two starts: the axes and origin as they
  // are (model and layout both in head-frame axes about the head centre) at the power of ten that
  // matches their sizes (a model in other units), and centroids and spreads matched. The start
  // whose fit ends nearer the markers wins.
  Eigen::Vector3d cm = Eigen::Vector3d::Zero(), cl = Eigen::Vector3d::Zero();
  for (const auto& v : neutral) cm += v;
  cm /= static_cast<double>(nv);
  for (const auto& p : marker_pos) cl += p;
  cl /= static_cast<double>(nm);
  double sm = 0.0, sl = 0.0;
  for (const auto& v : neutral) sm += (v - cm).squaredNorm();
  for (const auto& p : marker_pos) sl += (p - cl).squaredNorm();
  sm = std::sqrt(sm / nv);
  sl = std::sqrt(sl / nm);
  if (!(sm > 0.0) || !(sl > 0.0)) throw std::invalid_argument("registerMeshToMarkers: degenerate mesh or markers");
  std::vector<MeshPoint> attach(nm);
  const int num_modes = static_cast<int>(identity_modes.size());
  // The model's neutral, with its identity modes fitted as the registration goes on.
  auto icp = [&](SimilarityFit sim, double* rms, std::vector<Eigen::Vector3d>* model, std::vector<double>* id_weights) {
    *model = neutral;
    id_weights->assign(num_modes, 0.0);
    for (int it = 0; it < options.iterations; ++it) {
      const ClosestPointFinder model_finder(*model, triangles);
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
      const double cut = it < 3 ? std::numeric_limits<double>::infinity() : std::max(options.max_attach_distance, 3.0 * median);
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
          const auto& tri = triangles[attach[i].triangle];
          const Eigen::Vector3d& b = attach[i].barycentric;
          Eigen::Vector3d p0 = Eigen::Vector3d::Zero();
          for (int c = 0; c < 3; ++c) p0 += b[c] * neutral[tri[c]];
          r.segment<3>(3 * n) = marker_pos[i] - (SR * p0 + sim.t);
          for (int k = 0; k < num_modes; ++k) {
            const auto& m = identity_modes[k];
            J.block<3, 1>(3 * n, k) = SR * (b[0] * m[tri[0]] + b[1] * m[tri[1]] + b[2] * m[tri[2]]);
          }
        }
        const double prior = 0.01 * sl;
        Eigen::MatrixXd JtJ = J.transpose() * J;
        JtJ.diagonal().array() += prior * prior;
        const Eigen::VectorXd a = JtJ.ldlt().solve(J.transpose() * r);
        id_weights->assign(a.data(), a.data() + num_modes);
        double moved = 0.0;
        for (size_t v = 0; v < nv; ++v) {
          Eigen::Vector3d p = neutral[v];
          for (int k = 0; k < num_modes; ++k) p += a[k] * identity_modes[k][v];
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
  std::vector<double> id_as_is, id_spread;
  const SimilarityFit fit_spread = icp(spread, &rms_spread, &model_spread, &id_spread);
  const SimilarityFit fit_as_is = icp(as_is, &rms_as_is, &model_as_is, &id_as_is);
  MeshRegistration out;
  if (!(std::min(rms_as_is, rms_spread) < std::numeric_limits<double>::infinity())) return out;  // ok = false
  const bool take_as_is = rms_as_is <= rms_spread;
  const SimilarityFit sim = take_as_is ? fit_as_is : fit_spread;
  const std::vector<Eigen::Vector3d>& model = take_as_is ? model_as_is : model_spread;
  out.ok = true;
  out.scale = sim.scale;
  out.rotation = sim.R;
  out.translation = sim.t;
  out.identity_weights = take_as_is ? id_as_is : id_spread;
  const double scale_ = sim.scale;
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
    out.units_note = note.str();
  }

  // ---- 2. Attachment on the registered mesh.
  out.registered.resize(nv);
  for (size_t v = 0; v < nv; ++v) out.registered[v] = sim.scale * (sim.R * model[v]) + sim.t;
  const ClosestPointFinder finder(out.registered, triangles);
  out.attached.assign(nm, false);
  double sum2 = 0.0;
  for (int i = 0; i < nm; ++i) {
    attach[i] = finder.find(marker_pos[i]);
    out.attached[i] = attach[i].distance <= options.max_attach_distance;
    if (!out.attached[i]) continue;
    ++out.num_attached;
    sum2 += attach[i].distance * attach[i].distance;
  }
  out.attachments = attach;
  out.rms = out.num_attached > 0 ? std::sqrt(sum2 / out.num_attached) : std::numeric_limits<double>::infinity();
  if (!warp || out.num_attached < 4) return out;

  // ---- 3. The RBF warp through the markers: r = marker - closest point at each attached marker.
  std::vector<Eigen::Vector3d> centres;
  std::vector<Eigen::Vector3d> values;
  for (int i = 0; i < nm; ++i) {
    if (!out.attached[i]) continue;
    centres.push_back(attach[i].position);
    values.push_back(marker_pos[i] - attach[i].position);
  }
  // A tiny diagonal keeps coincident closest points (two markers over one mesh point) solvable.
  const RbfInterpolator rbf(centres, 1e-9 * sl);
  const Eigen::MatrixXd coef = rbf.fit(values);
  out.warped.resize(nv);
  for (size_t v = 0; v < nv; ++v) {
    const Eigen::Vector3d d = rbf.evaluate(coef, out.registered[v]);
    out.warped[v] = out.registered[v] + (d.allFinite() ? d : Eigen::Vector3d::Zero());
  }
  return out;
}

}  // namespace core
}  // namespace mirror_mocap
