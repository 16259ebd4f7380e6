#include "mirror_mocap/core/auto_init.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>
#include <unordered_map>

namespace mirror_mocap {
namespace core {

namespace {
void require(bool ok, const std::string& name, const std::string& what) {
  if (!ok) throw std::invalid_argument("auto-initialisation parameter '" + name + "' " + what);
}

std::int64_t cellKey(const Eigen::Vector3d& p, double inv_cell) {
  const std::int64_t x = static_cast<std::int64_t>(std::floor(p.x() * inv_cell)) & 0x1fffff;
  const std::int64_t y = static_cast<std::int64_t>(std::floor(p.y() * inv_cell)) & 0x1fffff;
  const std::int64_t z = static_cast<std::int64_t>(std::floor(p.z() * inv_cell)) & 0x1fffff;
  return (x << 42) | (y << 21) | z;
}
}  // namespace

void validateAutoInitParams(const AutoInitParams& p) {
  require(p.frames >= 2, "frames", "must be >= 2");
  require(std::isfinite(p.cluster_radius) && p.cluster_radius > 0.0, "cluster_radius", "must be > 0 (metres)");
  require(std::isfinite(p.min_support) && p.min_support > 0.0 && p.min_support <= 1.0, "min_support", "must be in (0, 1]");
  require(std::isfinite(p.max_spread) && p.max_spread > 0.0, "max_spread", "must be > 0 (metres)");
  require(std::isfinite(p.min_separation) && p.min_separation >= 0.0, "min_separation", "must be >= 0 (metres)");
  require(std::isfinite(p.head_match_radius) && p.head_match_radius > 0.0, "head_match_radius", "must be > 0 (metres)");
}

double AutoInitialiser::Cluster::spread() const {
  const Eigen::Vector3d m = mean();
  return std::sqrt(std::max(0.0, sum_sq / count - m.squaredNorm()));
}

AutoInitialiser::AutoInitialiser(const AutoInitParams& params, const MarkerLayout& head_layout) : params_(params) {
  validateAutoInitParams(params);
  for (const MarkerSpec& s : head_layout.markers) {
    if (s.head_marker) head_markers_.push_back(s);
  }
}

void AutoInitialiser::addFrame(const CandidateFrame& frame) {
  // Each cluster takes at most one candidate a frame, the closest pairs first; the candidates
  // left over start new clusters. Candidates of one frontal blob this close together are one
  // marker seen through one mirror or both: once one of them is taken or starts a cluster, the
  // others are done too. (Left over, they would start clusters of their own next to the marker's,
  // which then share its candidates, frame by frame, and none of them has the support.)
  const double r = params_.cluster_radius;
  const double inv_cell = 1.0 / r;
  std::unordered_map<std::int64_t, std::vector<std::uint32_t>> grid;
  grid.reserve(clusters_.size() * 2 + 16);
  for (std::size_t k = 0; k < clusters_.size(); ++k)
    grid[cellKey(clusters_[k].mean(), inv_cell)].push_back(static_cast<std::uint32_t>(k));
  struct Pair {
    double d2;
    std::uint32_t candidate, cluster;
  };
  std::vector<Pair> pairs;
  for (std::size_t c = 0; c < frame.candidates.size(); ++c) {
    const Candidate& cand = frame.candidates[c];
    if (!cand.position.allFinite()) continue;
    for (int dx = -1; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dz = -1; dz <= 1; ++dz) {
          const auto it = grid.find(cellKey(cand.position + r * Eigen::Vector3d(dx, dy, dz), inv_cell));
          if (it == grid.end()) continue;
          for (const std::uint32_t k : it->second) {
            if (clusters_[k].colour != cand.colour_class) continue;
            const double d2 = (clusters_[k].mean() - cand.position).squaredNorm();
            if (d2 <= r * r) pairs.push_back({d2, static_cast<std::uint32_t>(c), k});
          }
        }
      }
    }
  }
  std::sort(pairs.begin(), pairs.end(), [](const Pair& a, const Pair& b) { return a.d2 < b.d2; });
  std::vector<std::uint8_t> candidate_done(frame.candidates.size(), 0), cluster_done(clusters_.size(), 0);
  std::unordered_map<std::int32_t, std::vector<std::uint32_t>> of_frontal_blob;
  for (std::size_t c = 0; c < frame.candidates.size(); ++c) {
    if (frame.candidates[c].frontal_blob >= 0)
      of_frontal_blob[frame.candidates[c].frontal_blob].push_back(static_cast<std::uint32_t>(c));
  }
  const auto done = [&](std::size_t c) {
    candidate_done[c] = 1;
    const Candidate& cand = frame.candidates[c];
    if (cand.frontal_blob < 0) return;
    for (const std::uint32_t other : of_frontal_blob[cand.frontal_blob]) {
      if ((frame.candidates[other].position - cand.position).squaredNorm() <= r * r) candidate_done[other] = 1;
    }
  };
  for (const Pair& p : pairs) {
    if (candidate_done[p.candidate] || cluster_done[p.cluster]) continue;
    done(p.candidate);
    cluster_done[p.cluster] = 1;
    Cluster& cl = clusters_[p.cluster];
    const Eigen::Vector3d& x = frame.candidates[p.candidate].position;
    ++cl.count;
    cl.sum += x;
    cl.sum_sq += x.squaredNorm();
  }
  for (std::size_t c = 0; c < frame.candidates.size(); ++c) {
    const Candidate& cand = frame.candidates[c];
    if (candidate_done[c] || !cand.position.allFinite()) continue;
    done(c);
    Cluster cl;
    cl.colour = cand.colour_class;
    cl.count = 1;
    cl.sum = cand.position;
    cl.sum_sq = cand.position.squaredNorm();
    clusters_.push_back(cl);
  }
  ++frames_;
}

MarkerLayout AutoInitialiser::layout(AutoInitStats* stats) const {
  AutoInitStats st;
  st.frames = frames_;
  st.clusters = clusters_.size();
  const double min_count = params_.min_support * static_cast<double>(frames_);
  std::vector<std::uint32_t> good;
  for (std::size_t k = 0; k < clusters_.size(); ++k) {
    const Cluster& cl = clusters_[k];
    if (cl.count < min_count) {
      ++st.rejected_support;
    } else if (cl.spread() > params_.max_spread) {
      ++st.rejected_spread;
    } else {
      good.push_back(static_cast<std::uint32_t>(k));
    }
  }
  // Best supported (then tightest) first; a cluster too close to a kept one is a duplicate.
  std::sort(good.begin(), good.end(), [&](std::uint32_t a, std::uint32_t b) {
    if (clusters_[a].count != clusters_[b].count) return clusters_[a].count > clusters_[b].count;
    return clusters_[a].spread() < clusters_[b].spread();
  });
  std::vector<std::uint32_t> kept;
  for (const std::uint32_t k : good) {
    const Eigen::Vector3d m = clusters_[k].mean();
    bool duplicate = false;
    for (const std::uint32_t j : kept) duplicate = duplicate || (clusters_[j].mean() - m).norm() < params_.min_separation;
    if (duplicate) {
      ++st.rejected_duplicate;
    } else {
      kept.push_back(k);
    }
  }

  MarkerLayout out;
  std::vector<std::uint8_t> taken(kept.size(), 0);
  for (const MarkerSpec& head : head_markers_) {
    // The given head marker, at the position measured now if its cluster is found.
    MarkerSpec s = head;
    double best = params_.head_match_radius;
    int match = -1;
    for (std::size_t q = 0; q < kept.size(); ++q) {
      const Cluster& cl = clusters_[kept[q]];
      const double d = (cl.mean() - head.neutral_position).norm();
      if (!taken[q] && cl.colour == head.colour_class && d <= best) {
        best = d;
        match = static_cast<int>(q);
      }
    }
    if (match >= 0) {
      taken[match] = 1;
      s.neutral_position = clusters_[kept[match]].mean();
      ++st.head_markers;
    }
    out.markers.push_back(s);
  }
  std::vector<std::uint32_t> facial;
  for (std::size_t q = 0; q < kept.size(); ++q) {
    if (!taken[q]) facial.push_back(kept[q]);
  }
  // Reading order (rows of 1 cm, then left to right) gives ids a person can find on the face.
  std::sort(facial.begin(), facial.end(), [&](std::uint32_t a, std::uint32_t b) {
    const Eigen::Vector3d pa = clusters_[a].mean(), pb = clusters_[b].mean();
    const long ra = std::lround(std::floor(pa.y() / 0.01)), rb = std::lround(std::floor(pb.y() / 0.01));
    if (ra != rb) return ra < rb;
    return pa.x() < pb.x();
  });
  std::uint32_t next_id = params_.first_id;
  for (const MarkerSpec& h : out.markers) next_id = std::max(next_id, h.id + 1);
  for (const std::uint32_t k : facial) {
    MarkerSpec s;
    s.id = next_id++;
    char name[32];
    std::snprintf(name, sizeof(name), "m%03u", static_cast<unsigned>(s.id - params_.first_id));
    s.name = name;
    s.colour_class = clusters_[k].colour;
    s.neutral_position = clusters_[k].mean();
    out.markers.push_back(s);
  }
  st.facial_markers = facial.size();
  if (stats) *stats = st;
  if (facial.empty()) {
    throw std::runtime_error("automatic initialisation: no candidate stayed consistent over " + std::to_string(frames_) +
                             " frames (" + std::to_string(st.clusters) + " clusters)");
  }
  return out;
}

}  // namespace core
}  // namespace mirror_mocap
