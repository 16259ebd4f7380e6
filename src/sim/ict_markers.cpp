#include "mirror_mocap/sim/ict_markers.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>

namespace mirror_mocap {
namespace sim {

IctMarkers placeIctMarkers(const IctFace& ict, int count, std::uint32_t seed) {
  const FaceModel& face = ict.face;
  std::mt19937 rng(seed);
  std::vector<Eigen::Vector3d> heads;
  for (const auto& h : face.head_marker_vertices) heads.push_back(face.mesh.vertices[h.second]);
  IctMarkers out;
  out.points = placeFacialMarkers(face, count, heads, PlacementOptions(), rng);
  for (size_t i = 0; i < out.points.size(); ++i) {
    core::MarkerSpec m;
    m.id = static_cast<std::uint32_t>(i);
    m.name = "m" + std::to_string(i);
    m.neutral_position = out.points[i].position;
    out.layout.markers.push_back(m);
  }
  for (size_t h = 0; h < heads.size(); ++h) {
    core::MarkerSpec m;
    m.id = static_cast<std::uint32_t>(out.layout.markers.size());
    m.name = face.head_marker_vertices[h].first;
    m.head_marker = true;
    m.neutral_position = heads[h];
    out.layout.markers.push_back(m);
    // The head marker's vertex as a surface point: a corner of one of its triangles.
    SurfacePoint p;
    p.position = heads[h];
    const int v = face.head_marker_vertices[h].second;
    for (size_t t = 0; t < face.mesh.triangles.size() && p.triangle < 0; ++t) {
      for (int c = 0; c < 3; ++c) {
        if (face.mesh.triangles[t][c] != v) continue;
        p.triangle = static_cast<int>(t);
        p.barycentric = Eigen::Vector3d::Zero();
        p.barycentric[c] = 1.0;
        break;
      }
    }
    out.points.push_back(p);
  }
  return out;
}

core::MarkerFrame ictMarkerFrame(const IctFace& ict, const IctMarkers& markers, const std::vector<double>& weights) {
  core::MarkerFrame frame;
  for (size_t i = 0; i < markers.layout.markers.size(); ++i) {
    const core::MarkerSpec& spec = markers.layout.markers[i];
    core::MarkerState m;
    m.id = spec.id;
    m.name = spec.name;
    m.head_marker = spec.head_marker;
    m.status = core::MarkerStatus::Tracked;
    m.position = spec.neutral_position;
    const SurfacePoint& p = markers.points[i];
    if (!spec.head_marker && p.triangle >= 0) {
      const auto& tri = ict.face.mesh.triangles[p.triangle];
      for (size_t k = 0; k < weights.size() && k < ict.expressions.size(); ++k) {
        if (weights[k] == 0.0) continue;
        const auto& o = ict.expressions[k];
        m.position += weights[k] * (p.barycentric[0] * o[tri[0]] + p.barycentric[1] * o[tri[1]] + p.barycentric[2] * o[tri[2]]);
      }
    }
    frame.markers.push_back(m);
  }
  frame.num_tracked = static_cast<std::uint32_t>(frame.markers.size());
  return frame;
}

std::vector<int> skinBetweenMarkers(const IctFace& ict, const core::MarkerLayout& layout) {
  std::vector<Eigen::Vector3d> facial;
  for (const auto& m : layout.markers) {
    if (!m.head_marker) facial.push_back(m.neutral_position);
  }
  std::vector<double> nearest;
  for (size_t i = 0; i < facial.size(); ++i) {
    double best = std::numeric_limits<double>::infinity();
    for (size_t j = 0; j < facial.size(); ++j) {
      if (i != j) best = std::min(best, (facial[i] - facial[j]).squaredNorm());
    }
    nearest.push_back(std::sqrt(best));
  }
  if (nearest.empty()) return {};
  std::nth_element(nearest.begin(), nearest.begin() + nearest.size() / 2, nearest.end());
  const double reach2 = nearest[nearest.size() / 2] * nearest[nearest.size() / 2];
  const auto& V = ict.face.mesh.vertices;
  std::vector<bool> skin(V.size(), false);
  for (size_t t = 0; t < ict.face.mesh.triangles.size(); ++t) {
    if (!ict.face.skin[t]) continue;
    for (int v : ict.face.mesh.triangles[t]) skin[v] = true;
  }
  std::vector<int> out;
  for (size_t v = 0; v < V.size(); ++v) {
    if (!skin[v]) continue;
    for (const auto& p : facial) {
      if ((p - V[v]).squaredNorm() <= reach2) {
        out.push_back(static_cast<int>(v));
        break;
      }
    }
  }
  return out;
}

void MeshErrorAccumulator::add(const Eigen::Matrix<float, Eigen::Dynamic, 3, Eigen::RowMajor>& mesh,
                               const std::vector<Eigen::Vector3d>& truth, const std::vector<int>& vertices) {
  for (int v : vertices) distances_.push_back(static_cast<float>((mesh.row(v).cast<double>().transpose() - truth[v]).norm()));
}

MeshError MeshErrorAccumulator::summary() const {
  MeshError e;
  e.count = static_cast<long>(distances_.size());
  if (distances_.empty()) return e;
  double sum2 = 0.0;
  for (float d : distances_) sum2 += static_cast<double>(d) * d;
  e.rms = std::sqrt(sum2 / distances_.size());
  std::vector<float> sorted = distances_;
  const size_t k = std::min(sorted.size() - 1, static_cast<size_t>(0.99 * sorted.size()));
  std::nth_element(sorted.begin(), sorted.begin() + k, sorted.end());
  e.p99 = sorted[k];
  e.max = *std::max_element(distances_.begin(), distances_.end());
  return e;
}

}  // namespace sim
}  // namespace mirror_mocap
