#include "mirror_mocap/sim/marker_placement.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>

namespace mirror_mocap {
namespace sim {

namespace {

double pointSegmentDistance(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const Eigen::Vector3d ab = b - a;
  const double t = std::clamp((p - a).dot(ab) / std::max(ab.squaredNorm(), 1e-18), 0.0, 1.0);
  return (a + t * ab - p).norm();
}

// Distance from p to the polyline edges between consecutive contour vertices of the mesh's
// contour triangles (edges whose both ends lie on the contour).
double distanceToContour(const Eigen::Vector3d& p, const std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>>& edges) {
  double best = std::numeric_limits<double>::infinity();
  for (const auto& e : edges) best = std::min(best, pointSegmentDistance(p, e.first, e.second));
  return best;
}

std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> contourEdges(const FaceModel& face, const std::vector<int>& contour) {
  std::vector<bool> on(face.mesh.vertices.size(), false);
  for (int v : contour) on[v] = true;
  std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> edges;
  for (const auto& t : face.mesh.triangles) {
    for (int k = 0; k < 3; ++k) {
      const int a = t[k], b = t[(k + 1) % 3];
      if (on[a] && on[b] && a < b) edges.emplace_back(face.mesh.vertices[a], face.mesh.vertices[b]);
    }
  }
  return edges;
}

}  // namespace

std::vector<SurfacePoint> placeFacialMarkers(const FaceModel& face, int count, const std::vector<Eigen::Vector3d>& fixed_points,
                                             const PlacementOptions& options, std::mt19937& rng) {
  if (count < 0) throw std::invalid_argument("placeFacialMarkers: negative count");
  const auto& V = face.mesh.vertices;
  const auto& T = face.mesh.triangles;
  std::vector<double> cumulative(T.size(), 0.0);
  double total = 0.0;
  for (size_t t = 0; t < T.size(); ++t) {
    if (face.skin[t]) total += face.triangle_area[t];
    cumulative[t] = total;
  }
  const auto eye_edges = contourEdges(face, face.eye_contour_vertices);
  const auto lip_edges = contourEdges(face, face.inner_lip_vertices);
  std::uniform_real_distribution<double> uni(0.0, 1.0);
  std::vector<SurfacePoint> samples;
  samples.reserve(options.candidates);
  for (int attempts = 0; static_cast<int>(samples.size()) < options.candidates && attempts < 20 * options.candidates;
       ++attempts) {
    const double r = uni(rng) * total;
    const int t = static_cast<int>(std::lower_bound(cumulative.begin(), cumulative.end(), r) - cumulative.begin());
    if (t >= static_cast<int>(T.size()) || !face.skin[t]) continue;
    double u = uni(rng), v = uni(rng);
    if (u + v > 1.0) {
      u = 1.0 - u;
      v = 1.0 - v;
    }
    SurfacePoint s;
    s.triangle = t;
    s.barycentric = Eigen::Vector3d(1.0 - u - v, u, v);
    s.position = s.barycentric[0] * V[T[t][0]] + s.barycentric[1] * V[T[t][1]] + s.barycentric[2] * V[T[t][2]];
    if (distanceToContour(s.position, eye_edges) < options.eye_clearance_m) continue;
    if (distanceToContour(s.position, lip_edges) < options.lip_clearance_m) continue;
    samples.push_back(s);
  }
  if (static_cast<int>(samples.size()) < count) throw std::runtime_error("placeFacialMarkers: not enough skin samples");

  // Farthest-point sampling: each new marker is the sample farthest from all chosen points.
  std::vector<double> nearest(samples.size(), std::numeric_limits<double>::infinity());
  auto absorb = [&](const Eigen::Vector3d& p) {
    for (size_t i = 0; i < samples.size(); ++i) nearest[i] = std::min(nearest[i], (samples[i].position - p).squaredNorm());
  };
  for (const auto& p : fixed_points) absorb(p);
  // Head-marker clearance: samples too close to a fixed point are never chosen.
  const double clearance2 = options.head_marker_clearance_m * options.head_marker_clearance_m;
  std::vector<bool> banned(samples.size(), false);
  for (size_t i = 0; i < samples.size(); ++i) banned[i] = !fixed_points.empty() && nearest[i] < clearance2;
  std::vector<SurfacePoint> chosen;
  chosen.reserve(count);
  if (fixed_points.empty() && count > 0) {
    chosen.push_back(samples[0]);
    absorb(samples[0].position);
  }
  while (static_cast<int>(chosen.size()) < count) {
    size_t best = 0;
    double best_d = -1.0;
    for (size_t i = 0; i < samples.size(); ++i) {
      if (!banned[i] && nearest[i] > best_d) {
        best_d = nearest[i];
        best = i;
      }
    }
    chosen.push_back(samples[best]);
    absorb(samples[best].position);
  }
  return chosen;
}

std::vector<std::uint8_t> assignColourClasses(const std::vector<Eigen::Vector3d>& positions, int num_classes) {
  const int n = static_cast<int>(positions.size());
  if (num_classes < 1) throw std::invalid_argument("assignColourClasses: need at least one class");
  std::vector<std::uint8_t> cls(n, 0);
  if (n == 0) return cls;
  const double inf = std::numeric_limits<double>::infinity();
  std::vector<int> size(num_classes, 0);
  const int max_size = static_cast<int>(std::ceil(1.1 * n / num_classes));
  const int min_size = static_cast<int>(std::floor(0.9 * n / num_classes));
  // Squared distance of marker i to the nearest marker of class c (excluding i).
  auto classDistance = [&](int i, int c, int limit) {
    double best = inf;
    for (int j = 0; j < limit; ++j) {
      if (j != i && cls[j] == c) best = std::min(best, (positions[i] - positions[j]).squaredNorm());
    }
    return best;
  };
  // Greedy: every marker takes the class whose nearest member is farthest (ties: smaller class).
  for (int i = 0; i < n; ++i) {
    int best_c = 0;
    double best_d = -1.0;
    for (int c = 0; c < num_classes; ++c) {
      if (size[c] >= max_size) continue;
      const double d = classDistance(i, c, i);
      if (d > best_d || (d == best_d && size[c] < size[best_c])) {
        best_d = d;
        best_c = c;
      }
    }
    cls[i] = static_cast<std::uint8_t>(best_c);
    ++size[best_c];
  }
  // Local improvement over each marker's nearest neighbours: repeatedly take the marker whose
  // nearest same-class neighbour is closest and recolour it (or swap it with a neighbour of
  // another class) when that raises the smaller of the affected nearest same-class distances.
  const int k_nn = std::min(n - 1, 24);
  std::vector<std::vector<int>> nn(n);
  for (int i = 0; i < n; ++i) {
    std::vector<std::pair<double, int>> d;
    d.reserve(n);
    for (int j = 0; j < n; ++j) {
      if (j != i) d.emplace_back((positions[i] - positions[j]).squaredNorm(), j);
    }
    std::partial_sort(d.begin(), d.begin() + k_nn, d.end());
    for (int k = 0; k < k_nn; ++k) nn[i].push_back(d[k].second);
  }
  auto localDistance = [&](int i, int c) {  // to the nearest class-c neighbour (inf beyond the K)
    for (int j : nn[i]) {
      if (cls[j] == c) return (positions[i] - positions[j]).squaredNorm();
    }
    return inf;
  };
  std::vector<double> own(n);
  for (int i = 0; i < n; ++i) own[i] = localDistance(i, cls[i]);
  auto refresh = [&](int i) {
    own[i] = localDistance(i, cls[i]);
    for (int j : nn[i]) own[j] = localDistance(j, cls[j]);
  };
  for (int iter = 0; iter < 30 * n; ++iter) {
    // The worst marker, skipping those that could not be improved since their last change.
    int worst = -1;
    for (int i = 0; i < n; ++i) {
      if (own[i] >= 0.0 && (worst < 0 || own[i] < own[worst])) worst = i;
    }
    if (worst < 0) break;
    const double before = own[worst];
    int partner = -1;
    for (int j : nn[worst]) {
      if (cls[j] == cls[worst]) {
        partner = j;
        break;
      }
    }
    bool improved = false;
    for (int i : {worst, partner}) {
      if (i < 0 || improved) continue;
      const int ci = cls[i];
      // Recolour.
      for (int c = 0; c < num_classes && !improved; ++c) {
        if (c == ci || size[c] >= max_size || size[ci] <= min_size) continue;
        if (localDistance(i, c) > before * 1.0001) {
          // Check that the new class's members near i stay above `before` too.
          cls[i] = static_cast<std::uint8_t>(c);
          bool ok = true;
          for (int j : nn[i]) {
            if (cls[j] == c && localDistance(j, c) <= before) ok = false;
          }
          if (ok) {
            --size[ci];
            ++size[c];
            refresh(i);
            improved = true;
          } else {
            cls[i] = static_cast<std::uint8_t>(ci);
          }
        }
      }
      // Swap with a neighbour of another class (keeps the class sizes).
      for (int j : nn[i]) {
        if (improved) break;
        const int cj = cls[j];
        if (cj == ci) continue;
        const double pair_before = std::min(before, own[j]);
        if (j == worst || j == partner) continue;
        std::swap(cls[i], cls[j]);
        double worst_after = std::min(localDistance(i, cls[i]), localDistance(j, cls[j]));
        for (int m : nn[i]) worst_after = std::min(worst_after, localDistance(m, cls[m]));
        for (int m : nn[j]) worst_after = std::min(worst_after, localDistance(m, cls[m]));
        if (worst_after > pair_before * 1.0001 && worst_after > before * 1.0001) {
          refresh(i);
          refresh(j);
          improved = true;
        } else {
          std::swap(cls[i], cls[j]);
        }
      }
    }
    // Stuck at the global worst pair: the minimum cannot rise further by these local moves.
    if (!improved) break;
  }
  return cls;
}

double minSameClassDistance(const std::vector<Eigen::Vector3d>& positions, const std::vector<std::uint8_t>& classes) {
  double best = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < positions.size(); ++i) {
    for (size_t j = i + 1; j < positions.size(); ++j) {
      if (classes[i] == classes[j]) best = std::min(best, (positions[i] - positions[j]).norm());
    }
  }
  return best;
}

double minPairDistance(const std::vector<Eigen::Vector3d>& positions) {
  double best = std::numeric_limits<double>::infinity();
  for (size_t i = 0; i < positions.size(); ++i) {
    for (size_t j = i + 1; j < positions.size(); ++j) best = std::min(best, (positions[i] - positions[j]).norm());
  }
  return best;
}

}  // namespace sim
}  // namespace mirror_mocap
