// Spatial coherence of the face (paper §5.2-5.3): each marker's neighbours in the neutral face, the
// validity test JF(i,t) of a tracked motion against its most similar neighbours (eq. 7-8), and the
// estimation of a missing marker's motion from its neighbours (eq. 9, a linear field fitted to
// them, or RBF interpolation).
// Motions are v_i(t) = m_i(t) - m_i(1): displacements from the neutral position.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <vector>

#include "mirror_mocap/core/marker_layout.h"

namespace mirror_mocap {
namespace core {

// LinearField: eq. 9's neighbours fitted with a motion that varies linearly across the face (a
// weighted least-squares affine field, its gradient held back by a ridge), read at the marker.
enum class EstimationMethod { InverseDistance, RadialBasis, LinearField };

struct NeighbourParams {
  double radius = 0.02;              // ε: neighbours lie within this neutral distance, metres
  int max_neighbours = 16;           // the nearest ones within ε (bounds the cost per marker; <= 32)
  int jf_neighbours = 9;             // JF judges from the nearest this many usable ones (2..32): on dense
                                     // faces the farther ones cost more than they tell
  double alpha = 0.6667;             // fraction of the most similar neighbours forming the sample Ω
  double k = 0.0006;                 // eq. 8's k, metres: keeps JF finite where the neighbours agree
  double kc = 0.002;                 // eq. 9's kc, metres: caps the weight of very close neighbours
  double rbf_width = 0.012;          // Gaussian kernel width of the RBF estimate, metres
  double rbf_regularisation = 1e-3;  // ridge on the kernel matrix (noisy motions need no exact fit)
  double gradient_ridge = 0.001;     // LinearField: ridge on the motion's slope, as a neighbour spread (metres)
};

// Throws std::invalid_argument naming the parameter.
void validateNeighbourParams(const NeighbourParams& params);

struct Neighbour {
  std::uint32_t index = 0;  // layout index
  double distance = 0.0;    // neutral distance, metres
  double weight = 0.0;      // 1 / (distance + kc)
};

class NeighbourModel {
 public:
  NeighbourModel() = default;
  // Neighbours among the facial markers only: the rigid head markers move with the head, not with
  // the skin, and have no neighbours here. A marker with fewer than 4 within ε gets its 4 nearest.
  NeighbourModel(const MarkerLayout& layout, const NeighbourParams& params);

  const NeighbourParams& params() const { return params_; }
  std::size_t size() const { return neighbours_.size(); }
  const std::vector<Neighbour>& neighbours(std::size_t i) const { return neighbours_[i]; }
  // The same lists as flat arrays (for the loops that run for many markers every frame):
  // neighbourIndices(i)[b] and neighbourWeights(i)[b] are neighbours(i)[b]'s index and weight.
  std::size_t numNeighbours(std::size_t i) const { return count_[i]; }
  const std::uint32_t* neighbourIndices(std::size_t i) const { return &slot_index_[i * stride_]; }
  const double* neighbourWeights(std::size_t i) const { return &slot_weight_[i * stride_]; }

  // JF(i,t) of motion v against the motions of the nearest `jf_neighbours` usable neighbours (one
  // motion per layout marker; a neighbour whose `usable` flag is false is skipped). Writes the bit
  // mask (bit b = neighbours(i)[b]) of the neighbours in Ω when `omega` is given. Returns a
  // negative value when fewer than 2 neighbours are usable (no judgement possible).
  double judge(std::size_t i, const Eigen::Vector3d& v, const std::vector<Eigen::Vector3d>& motions,
               const std::vector<std::uint8_t>& usable, std::uint32_t* omega = nullptr) const;

  // Motion of marker i estimated from the neighbours whose `source` flag is set and, when
  // `preferred` is non-zero, only from those of its bits if any of them is a source (the neighbours
  // that moved like marker i when it was last tracked). Returns false when no neighbour is a source.
  // `support` receives the fraction of i's neighbour weight that took part.
  bool estimate(std::size_t i, EstimationMethod method, const std::vector<Eigen::Vector3d>& motions,
                const std::vector<std::uint8_t>& source, std::uint32_t preferred, Eigen::Vector3d* v, double* support) const;

 private:
  bool estimateLinear(std::size_t i, const std::uint32_t* used, int num_used, const std::vector<Eigen::Vector3d>& motions,
                      Eigen::Vector3d* v) const;
  bool estimateRbf(std::size_t i, const std::uint32_t* used, int num_used, const std::vector<Eigen::Vector3d>& motions,
                   Eigen::Vector3d* v) const;

  NeighbourParams params_;
  std::vector<Eigen::Vector3d> neutral_;
  std::vector<std::vector<Neighbour>> neighbours_;
  std::vector<double> total_weight_;
  std::size_t stride_ = 0;  // slots per marker in the flat arrays: max_neighbours
  std::vector<std::uint8_t> count_;
  std::vector<std::uint32_t> slot_index_;
  std::vector<double> slot_weight_;
};

}  // namespace core
}  // namespace mirror_mocap
