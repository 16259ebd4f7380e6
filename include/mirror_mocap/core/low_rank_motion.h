// A low-rank model of the whole face's motion, learnt from the take itself (the gap filler of
// optical motion capture): the motions of the facial markers in recent frames where most of them
// were tracked, their mean and principal components (PCA), and the markers that are not seen read
// off the components fitted to the ones that are (ridge-regularised by each component's spread).
// A face moves in few independent ways (jaw, lips, cheeks, brows), so markers far from each other
// move together: the middle of a puffed cheek follows the rest of the face's puff even where its
// neighbours on the border of the puff move less than it.
// Causal and bounded: only frames already seen, a fixed number of them, the components computed
// again every few frames from an incrementally kept Gram matrix.
#pragma once

#include <Eigen/Core>

#include <cstdint>
#include <vector>

namespace mirror_mocap {
namespace core {

struct LowRankMotionParams {
  int modes = 8;                 // principal components kept (0: no model)
  int frames = 120;              // frames kept to learn them from (the most recent qualifying ones)
  int min_frames = 40;           // frames needed before the model is used
  int update_interval = 10;      // frames between two computations of the components
  double min_observed = 0.8;     // a frame is learnt from when this share of the markers is tracked
  double noise = 0.0005;         // metres: motion not explained by the components (the ridge's scale)
  double max_residual = 0.0015;  // metres: RMS misfit of the observed markers above which no read-off is given
  int min_observed_for_fit = 8;  // observed markers needed for a read-off
};

// Throws std::invalid_argument naming the parameter.
void validateLowRankMotionParams(const LowRankMotionParams& params);

class LowRankMotionModel {
 public:
  LowRankMotionModel() = default;
  // `num_markers` markers (the model's own indexing; the caller maps its markers to it).
  LowRankMotionModel(std::size_t num_markers, const LowRankMotionParams& params);

  // One frame's motions of every marker (observed or the caller's best estimate) and which were
  // observed. Learnt from when at least min_observed of them were.
  void addFrame(const std::vector<Eigen::Vector3d>& motions, const std::vector<std::uint8_t>& observed);
  // Whether components are available (enough frames were learnt from).
  bool ready() const { return basis_.cols() > 0; }
  std::size_t framesLearnt() const { return count_; }

  // Fits the components' weights to the observed markers' motions. Returns false when the model
  // is not ready, too few markers are observed or the fit leaves an RMS misfit above max_residual
  // (misfit() says how much).
  bool fit(const std::vector<Eigen::Vector3d>& motions, const std::vector<std::uint8_t>& observed);
  double misfit() const { return misfit_; }
  // After a successful fit(): the model's motion of marker i.
  Eigen::Vector3d readOff(std::size_t i) const;
  // The same for an observed marker (its motion `motion` this frame) from a fit without it: how
  // well the model would have read it off had it been hidden.
  Eigen::Vector3d readOffWithout(std::size_t i, const Eigen::Vector3d& motion) const;
  // fit(), then the read-off of every marker not observed into `motions`. Returns fit()'s verdict
  // (nothing written when false).
  bool fill(std::vector<Eigen::Vector3d>& motions, const std::vector<std::uint8_t>& observed);

 private:
  void computeComponents();

  LowRankMotionParams params_;
  std::size_t num_markers_ = 0;
  Eigen::MatrixXd frames_;  // frames x (3 num_markers), a ring
  Eigen::MatrixXd gram_;    // frames_ frames_ᵀ, kept row by row
  std::size_t count_ = 0;   // frames stored (at most params_.frames)
  std::size_t next_ = 0;    // ring slot of the next frame
  std::size_t since_update_ = 0;
  Eigen::VectorXd mean_;      // 3 num_markers
  Eigen::MatrixXd basis_;     // 3 num_markers x modes, orthonormal columns
  Eigen::VectorXd variance_;  // per component: the frames' variance along it
  // The last fit: its normal matrix and right-hand side (for the leave-one-out read-offs), weights.
  Eigen::MatrixXd normal_, normal_inverse_;
  Eigen::VectorXd rhs_, weights_;
  Eigen::MatrixXd subspace_;  // frames x a few more than modes: the last leading eigenvectors
  double misfit_ = -1.0;
};

}  // namespace core
}  // namespace mirror_mocap
