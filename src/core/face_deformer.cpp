#include "mirror_mocap/core/face_deformer.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <map>
#include <queue>
#include <sstream>
#include <stdexcept>

#include "mirror_mocap/core/mesh_registration.h"
#include "mirror_mocap/core/rbf.h"

namespace mirror_mocap {
namespace core {

RbfDistance rbfDistanceFromName(const std::string& name) {
  if (name == "euclidean") return RbfDistance::Euclidean;
  if (name == "geodesic") return RbfDistance::Geodesic;
  throw std::invalid_argument("RBF distance '" + name + "' is neither 'euclidean' nor 'geodesic'");
}

const char* rbfDistanceName(RbfDistance d) { return d == RbfDistance::Euclidean ? "euclidean" : "geodesic"; }

void validateFaceMesh(const std::vector<Eigen::Vector3d>& vertices, const std::vector<std::array<int, 3>>& triangles,
                      const std::string& what) {
  if (triangles.empty()) throw std::invalid_argument(what + ": the mesh has no faces");
  const int n = static_cast<int>(vertices.size());
  for (const auto& v : vertices) {
    if (!v.allFinite()) throw std::invalid_argument(what + ": a vertex is not finite");
  }
  std::map<std::pair<int, int>, int> edge_use;
  for (size_t t = 0; t < triangles.size(); ++t) {
    const auto& tri = triangles[t];
    for (int c = 0; c < 3; ++c) {
      if (tri[c] < 0 || tri[c] >= n) {
        throw std::invalid_argument(what + ": face " + std::to_string(t) + " names vertex " + std::to_string(tri[c]) + " of " +
                                    std::to_string(n));
      }
    }
    for (int c = 0; c < 3; ++c) {
      const int a = tri[c], b = tri[(c + 1) % 3];
      if (a == b) continue;
      if (++edge_use[{std::min(a, b), std::max(a, b)}] > 2) {
        throw std::invalid_argument(what + ": the mesh is not manifold: edge " + std::to_string(std::min(a, b)) + "-" +
                                    std::to_string(std::max(a, b)) + " lies on more than two faces");
      }
    }
  }
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  for (const auto& tri : triangles) {
    for (int v : tri) {
      lo = lo.cwiseMin(vertices[v]);
      hi = hi.cwiseMax(vertices[v]);
    }
  }
  const double size = (hi - lo).norm();
  if (!(size >= 0.05 && size <= 1.0)) {
    std::ostringstream msg;
    msg << what << ": the mesh is " << size << " units across, not a face in metres (0.05..1 m)";
    if (size > 5.0 && size < 100.0) msg << "; it looks like centimetres: scale it by 0.01";
    if (size >= 100.0 && size < 1000.0) msg << "; it looks like millimetres: scale it by 0.001";
    throw std::invalid_argument(msg.str());
  }
}

Eigen::MatrixXd surfaceDistances(const std::vector<Eigen::Vector3d>& vertices, const std::vector<std::array<int, 3>>& triangles,
                                 const std::vector<int>& point_triangles, const std::vector<Eigen::Vector3d>& points) {
  const int n = static_cast<int>(vertices.size());
  std::vector<std::vector<std::pair<int, double>>> edges(n);
  for (const auto& tri : triangles) {
    for (int c = 0; c < 3; ++c) {
      const int a = tri[c], b = tri[(c + 1) % 3];
      const double len = (vertices[a] - vertices[b]).norm();
      edges[a].emplace_back(b, len);
      edges[b].emplace_back(a, len);
    }
  }
  Eigen::MatrixXd out(points.size(), n);
  std::vector<double> dist(n);
  using Item = std::pair<double, int>;
  for (size_t p = 0; p < points.size(); ++p) {
    std::fill(dist.begin(), dist.end(), std::numeric_limits<double>::infinity());
    std::priority_queue<Item, std::vector<Item>, std::greater<Item>> queue;
    for (int v : triangles[point_triangles[p]]) {
      const double d = (vertices[v] - points[p]).norm();
      if (d < dist[v]) {
        dist[v] = d;
        queue.emplace(d, v);
      }
    }
    while (!queue.empty()) {
      const auto [d, v] = queue.top();
      queue.pop();
      if (d > dist[v]) continue;
      for (const auto& [w, len] : edges[v]) {
        if (d + len < dist[w]) {
          dist[w] = d + len;
          queue.emplace(dist[w], w);
        }
      }
    }
    for (int v = 0; v < n; ++v) out(p, v) = dist[v];
  }
  return out;
}

FaceDeformer::FaceDeformer(const std::vector<Eigen::Vector3d>& vertices, const std::vector<std::array<int, 3>>& triangles,
                           const MarkerLayout& layout, const FaceDeformerOptions& options)
    : opt_(options), layout_(layout), triangles_(triangles) {
  validateFaceMesh(vertices, triangles, "face mesh");
  if (opt_.registration_iterations < 1 || !(opt_.max_attach_distance > 0.0) || !(opt_.max_registration_rms > 0.0) ||
      !(opt_.regularisation >= 0.0) || !(opt_.support_spacings >= 0.0) || !(opt_.falloff_spacings >= 0.0)) {
    throw std::invalid_argument(
        "FaceDeformer: iterations, max_attach_distance and max_registration_rms must be positive, "
        "regularisation, support and falloff >= 0");
  }
  const int nm = static_cast<int>(layout.markers.size());
  if (nm < 4) throw std::invalid_argument("FaceDeformer: the layout has fewer than 4 markers");
  std::vector<Eigen::Vector3d> marker_pos(nm);
  for (int i = 0; i < nm; ++i) marker_pos[i] = layout.markers[i].neutral_position;

  std::vector<Eigen::Vector3d> rest;
  std::vector<MeshPoint> attach(nm);
  std::vector<bool> attached(nm, false);
  if (opt_.register_mesh) {
    MeshRegistrationOptions reg_options;
    reg_options.iterations = opt_.registration_iterations;
    reg_options.max_attach_distance = opt_.max_attach_distance;
    const MeshRegistration reg = registerMeshToMarkers(vertices, triangles, {}, marker_pos, reg_options);
    if (!reg.ok) throw std::invalid_argument("FaceDeformer: the layout does not register to the face mesh");
    scale_ = reg.scale;
    if (!(scale_ > 0.5 && scale_ < 2.0)) {
      std::ostringstream msg;
      msg << "FaceDeformer: the face mesh registers to the layout only scaled by " << scale_
          << ": mesh and layout are in other units (both must be metres)";
      throw std::invalid_argument(msg.str());
    }
    registration_rms_ = reg.rms;
    if (reg.num_attached < 4 || !(reg.rms <= opt_.max_registration_rms)) {
      std::ostringstream msg;
      msg << "FaceDeformer: the layout does not register to the face mesh: " << reg.num_attached << " of " << nm
          << " markers within " << 1e3 * opt_.max_attach_distance << " mm, residual RMS " << 1e3 * reg.rms << " mm (at most "
          << 1e3 * opt_.max_registration_rms << " mm)";
      throw std::invalid_argument(msg.str());
    }
    rest = reg.warped;
    attach = reg.attachments;
    attached = reg.attached;
  } else {
    rest = vertices;
    const ClosestPointFinder finder(rest, triangles_);
    double sum2 = 0.0;
    int count = 0;
    for (int i = 0; i < nm; ++i) {
      attach[i] = finder.find(marker_pos[i]);
      attached[i] = attach[i].distance <= opt_.max_attach_distance;
      if (!attached[i]) continue;
      ++count;
      sum2 += attach[i].distance * attach[i].distance;
    }
    registration_rms_ = count ? std::sqrt(sum2 / count) : std::numeric_limits<double>::infinity();
    if (count < 4) {
      throw std::invalid_argument("FaceDeformer: only " + std::to_string(count) + " of " + std::to_string(nm) +
                                  " markers lie on the face mesh (4 needed)");
    }
  }

  // Centres: the attached markers' surface points on the rest mesh (after the warp the markers
  // themselves lie there, at their closest points' triangles).
  centre_of_marker_.assign(nm, -1);
  for (int i = 0; i < nm; ++i) index_of_id_[layout.markers[i].id] = i;
  std::vector<int> centre_triangle;
  for (int i = 0; i < nm; ++i) {
    if (!attached[i]) continue;
    centre_of_marker_[i] = static_cast<int>(centre_marker_.size());
    centre_marker_.push_back(i);
    const auto& tri = triangles_[attach[i].triangle];
    const Eigen::Vector3d& b = attach[i].barycentric;
    centre_position_.push_back(b[0] * rest[tri[0]] + b[1] * rest[tri[1]] + b[2] * rest[tri[2]]);
    centre_triangle.push_back(attach[i].triangle);
  }
  const int nc = numCentres();
  const int nv = static_cast<int>(rest.size());
  {
    std::vector<double> nearest(nc, std::numeric_limits<double>::infinity());
    for (int a = 0; a < nc; ++a) {
      for (int b = 0; b < nc; ++b) {
        if (a != b) nearest[a] = std::min(nearest[a], (centre_position_[a] - centre_position_[b]).norm());
      }
    }
    std::nth_element(nearest.begin(), nearest.begin() + nc / 2, nearest.end());
    support_ = opt_.support_spacings * nearest[nc / 2];
    falloff_radius_ = opt_.falloff_spacings * nearest[nc / 2];
  }
  // Kernel distances: between the centres (nc x nc) and from every vertex to every centre (nv x nc).
  Eigen::MatrixXd between, to_vertices;
  if (opt_.distance == RbfDistance::Euclidean) {
    between = euclideanDistances(centre_position_, centre_position_);
    to_vertices = euclideanDistances(rest, centre_position_);
  } else {
    const Eigen::MatrixXd surface = surfaceDistances(rest, triangles_, centre_triangle, centre_position_);  // nc x nv
    // Between centres: through the other centre's triangle corners; symmetric by the mean.
    between.resize(nc, nc);
    for (int a = 0; a < nc; ++a) {
      for (int b = 0; b < nc; ++b) {
        double d = std::numeric_limits<double>::infinity();
        for (int v : triangles_[centre_triangle[b]]) d = std::min(d, surface(a, v) + (rest[v] - centre_position_[b]).norm());
        between(a, b) = a == b ? 0.0 : d;
      }
    }
    for (int a = 0; a < nc; ++a) {
      for (int b = 0; b < a; ++b) {
        double d = 0.5 * (between(a, b) + between(b, a));
        if (!std::isfinite(d)) d = (centre_position_[a] - centre_position_[b]).norm();
        between(a, b) = between(b, a) = d;
      }
    }
    to_vertices = surface.transpose();
    for (int v = 0; v < nv; ++v) {
      if (to_vertices.row(v).allFinite()) continue;
      for (int a = 0; a < nc; ++a) to_vertices(v, a) = (rest[v] - centre_position_[a]).norm();
    }
  }
  // The falloff of every vertex's displacement with its distance to the nearest centre: Wendland's
  // function, C2 where it leaves 1 and where it reaches 0.
  falloff_ = Eigen::VectorXf::Ones(nv);
  if (falloff_radius_ > 0.0) {
    const RbfInterpolator fade({Eigen::Vector3d::Zero()}, 0.0, falloff_radius_);
    for (int v = 0; v < nv; ++v) {
      const double beyond = to_vertices.row(v).minCoeff() - falloff_radius_;
      if (beyond > 0.0) falloff_[v] = static_cast<float>(fade.kernel(beyond));
    }
  }
  const RbfInterpolator rbf(centre_position_, between, opt_.regularisation, support_);
  if (support_ > 0.0) {
    coefficient_map_ = rbf.coefficientMap().cast<float>();
    std::vector<Eigen::Triplet<float>> entries;
    affine_rows_.resize(nv, 4);
    for (int v = 0; v < nv; ++v) {
      const float f = falloff_[v];
      for (int a = 0; a < nc; ++a) {
        if (f > 0.0f && to_vertices(v, a) < support_) {
          entries.emplace_back(v, a, f * static_cast<float>(rbf.kernel(to_vertices(v, a))));
        }
      }
      affine_rows_.row(v) << 1.0f, static_cast<float>(rest[v].x()), static_cast<float>(rest[v].y()),
          static_cast<float>(rest[v].z());
      affine_rows_.row(v) *= f;
    }
    kernel_rows_.resize(nv, nc);
    kernel_rows_.setFromTriplets(entries.begin(), entries.end());
  } else {
    weights_ = falloff_.asDiagonal() * rbf.evaluationWeights(rest, to_vertices).cast<float>();
  }
  neutral_.resize(nv, 3);
  for (int v = 0; v < nv; ++v) neutral_.row(v) = rest[v].cast<float>().transpose();
  held_ = MeshVertices::Zero(nc, 3);
}

void FaceDeformer::reset() { held_.setZero(); }

void FaceDeformer::centreDisplacements(const MarkerFrame& markers, MeshVertices* d) {
  for (const MarkerState& m : markers.markers) {
    const auto found = index_of_id_.find(m.id);
    if (found == index_of_id_.end()) continue;
    const int i = found->second;
    if (centre_of_marker_[i] < 0) continue;
    const int c = centre_of_marker_[i];
    if (layout_.markers[i].head_marker) continue;  // pinned (held_ stays zero)
    if (m.status == MarkerStatus::Lost || !m.position.allFinite()) continue;
    held_.row(c) = (m.position - layout_.markers[i].neutral_position).cast<float>().transpose();
  }
  *d = held_;
}

void FaceDeformer::interpolate(const MeshVertices& values, MeshVertices* out) const {
  if (values.rows() != numCentres()) throw std::invalid_argument("FaceDeformer: one value per centre");
  if (support_ > 0.0) {
    coefficients_.noalias() = coefficient_map_ * values;
    out->noalias() = kernel_rows_ * coefficients_.topRows(numCentres());
    out->noalias() += affine_rows_ * coefficients_.bottomRows<4>();
  } else {
    out->noalias() = weights_ * values;
  }
}

void FaceDeformer::deform(const MeshVertices& centre_displacements, MeshVertices* vertices) const {
  interpolate(centre_displacements, vertices);
  *vertices += neutral_;
}

void FaceDeformer::deform(const MarkerFrame& markers, MeshVertices* vertices) {
  MeshVertices d;
  centreDisplacements(markers, &d);
  deform(d, vertices);
}

}  // namespace core
}  // namespace mirror_mocap
