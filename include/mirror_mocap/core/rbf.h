// Radial basis function interpolation of 3-vectors with a linear polynomial term (the warp of the
// blendshape solver's registration, the face deformer and retargeting all use this one), with the
// biharmonic kernel phi(r) = r (support 0) or Wendland's compactly supported
// phi(r) = (1 - r/h)^4 (4 r/h + 1) for r < h (support h; positive definite, and local):
//   f(x) = sum_i c_i phi(d(x, x_i)) + a_0 + A x,
//   [Phi + lambda I   P] [c]   [v]
//   [P^T              0] [a] = [0],   Phi_ij = phi(d(x_i, x_j)), P_i = [1 x_i^T],
// so f passes through every value v_i at its centre x_i (lambda = 0) and reproduces affine fields
// exactly. The distance d is Euclidean by default; a caller may give any other (geodesic on a
// mesh) as distance matrices between the centres and from evaluation points to the centres.
#pragma once

#include <Eigen/Core>
#include <Eigen/LU>

#include <vector>

namespace mirror_mocap {
namespace core {

class RbfInterpolator {
 public:
  RbfInterpolator() = default;
  // Euclidean distances between the centres.
  RbfInterpolator(const std::vector<Eigen::Vector3d>& centres, double regularisation, double support = 0.0);
  // centre_distances: centres x centres (symmetric, zero diagonal).
  RbfInterpolator(const std::vector<Eigen::Vector3d>& centres, const Eigen::MatrixXd& centre_distances, double regularisation,
                  double support = 0.0);

  double kernel(double r) const;
  double kernelDerivative(double r) const;

  int numCentres() const { return static_cast<int>(centres_.size()); }
  const std::vector<Eigen::Vector3d>& centres() const { return centres_; }

  // Coefficients [c; a0; A^T] ((centres + 4) x 3) of the interpolant of values (one per centre).
  Eigen::MatrixXd fit(const std::vector<Eigen::Vector3d>& values) const;
  // The interpolant at x with Euclidean distances to the centres.
  Eigen::Vector3d evaluate(const Eigen::MatrixXd& coefficients, const Eigen::Vector3d& x) const;
  // Its Jacobian df/dx at x (Euclidean distances).
  Eigen::Matrix3d jacobian(const Eigen::MatrixXd& coefficients, const Eigen::Vector3d& x) const;

  // The map from values at the centres (centres x 3) to the coefficients [c; a0; A^T] ((centres +
  // 4) x centres): the first columns of the inverse kernel matrix.
  Eigen::MatrixXd coefficientMap() const;

  // The linear map from values at the centres to the interpolant at the points:
  // f(points_j) = sum_i W(j, i) v_i. point_distances: points x centres, or empty for Euclidean.
  Eigen::MatrixXd evaluationWeights(const std::vector<Eigen::Vector3d>& points,
                                    const Eigen::MatrixXd& point_distances = Eigen::MatrixXd()) const;

 private:
  void factorise(const Eigen::MatrixXd& centre_distances, double regularisation);

  std::vector<Eigen::Vector3d> centres_;
  double support_ = 0.0;
  Eigen::PartialPivLU<Eigen::MatrixXd> lu_;
};

// Euclidean distances between two point sets (rows: a, columns: b).
Eigen::MatrixXd euclideanDistances(const std::vector<Eigen::Vector3d>& a, const std::vector<Eigen::Vector3d>& b);

}  // namespace core
}  // namespace mirror_mocap
