#include "mirror_mocap/core/rbf.h"

#include <stdexcept>

namespace mirror_mocap {
namespace core {

Eigen::MatrixXd euclideanDistances(const std::vector<Eigen::Vector3d>& a, const std::vector<Eigen::Vector3d>& b) {
  Eigen::MatrixXd d(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) {
    for (size_t j = 0; j < b.size(); ++j) d(i, j) = (a[i] - b[j]).norm();
  }
  return d;
}

RbfInterpolator::RbfInterpolator(const std::vector<Eigen::Vector3d>& centres, double regularisation, double support)
    : centres_(centres), support_(support) {
  factorise(euclideanDistances(centres, centres), regularisation);
}

RbfInterpolator::RbfInterpolator(const std::vector<Eigen::Vector3d>& centres, const Eigen::MatrixXd& centre_distances,
                                 double regularisation, double support)
    : centres_(centres), support_(support) {
  factorise(centre_distances, regularisation);
}

double RbfInterpolator::kernel(double r) const {
  if (!(support_ > 0.0)) return r;
  const double q = r / support_;
  if (q >= 1.0) return 0.0;
  const double a = 1.0 - q;
  return a * a * a * a * (4.0 * q + 1.0);
}

double RbfInterpolator::kernelDerivative(double r) const {
  if (!(support_ > 0.0)) return 1.0;
  const double q = r / support_;
  if (q >= 1.0) return 0.0;
  const double a = 1.0 - q;
  return -20.0 * q * a * a * a / support_;
}

void RbfInterpolator::factorise(const Eigen::MatrixXd& distances, double regularisation) {
  const int c = numCentres();
  if (c < 1) throw std::invalid_argument("RbfInterpolator: no centres");
  if (distances.rows() != c || distances.cols() != c) throw std::invalid_argument("RbfInterpolator: distance matrix size");
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(c + 4, c + 4);
  for (int a = 0; a < c; ++a) {
    for (int b = 0; b < c; ++b) M(a, b) = kernel(distances(a, b));
    // A small diagonal keeps coincident centres solvable (and smooths when asked to).
    M(a, a) += regularisation;
    M(a, c) = M(c, a) = 1.0;
    for (int k = 0; k < 3; ++k) M(a, c + 1 + k) = M(c + 1 + k, a) = centres_[a][k];
  }
  lu_.compute(M);
}

Eigen::MatrixXd RbfInterpolator::fit(const std::vector<Eigen::Vector3d>& values) const {
  const int c = numCentres();
  if (static_cast<int>(values.size()) != c) throw std::invalid_argument("RbfInterpolator: one value per centre");
  Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(c + 4, 3);
  for (int a = 0; a < c; ++a) rhs.row(a) = values[a].transpose();
  return lu_.solve(rhs);
}

Eigen::Vector3d RbfInterpolator::evaluate(const Eigen::MatrixXd& coef, const Eigen::Vector3d& x) const {
  const int c = numCentres();
  Eigen::Vector3d d = coef.row(c).transpose();
  for (int k = 0; k < 3; ++k) d += coef.row(c + 1 + k).transpose() * x[k];
  for (int a = 0; a < c; ++a) d += coef.row(a).transpose() * kernel((x - centres_[a]).norm());
  return d;
}

Eigen::Matrix3d RbfInterpolator::jacobian(const Eigen::MatrixXd& coef, const Eigen::Vector3d& x) const {
  const int c = numCentres();
  // J(r, k) = A(r, k) + sum_a c_a(r) phi'(|x - x_a|) (x - x_a)_k / |x - x_a|
  Eigen::Matrix3d J = coef.middleRows<3>(c + 1).transpose();
  for (int a = 0; a < c; ++a) {
    const Eigen::Vector3d r = x - centres_[a];
    const double n = r.norm();
    if (n > 0.0) J += coef.row(a).transpose() * (kernelDerivative(n) * r / n).transpose();
  }
  return J;
}

Eigen::MatrixXd RbfInterpolator::coefficientMap() const {
  const int c = numCentres();
  Eigen::MatrixXd I = Eigen::MatrixXd::Zero(c + 4, c);
  I.topRows(c).setIdentity();
  return lu_.solve(I);
}

Eigen::MatrixXd RbfInterpolator::evaluationWeights(const std::vector<Eigen::Vector3d>& points,
                                                   const Eigen::MatrixXd& point_distances) const {
  const int c = numCentres();
  const int n = static_cast<int>(points.size());
  const bool euclidean = point_distances.size() == 0;
  if (!euclidean && (point_distances.rows() != n || point_distances.cols() != c)) {
    throw std::invalid_argument("RbfInterpolator: point distance matrix size");
  }
  // f(y) = [phi(d(y, x_i))_i, 1, y^T] M^-1 [v; 0]: the rows of E M^-1's first c columns.
  Eigen::MatrixXd E(n, c + 4);
  for (int j = 0; j < n; ++j) {
    for (int a = 0; a < c; ++a) E(j, a) = kernel(euclidean ? (points[j] - centres_[a]).norm() : point_distances(j, a));
    E(j, c) = 1.0;
    for (int k = 0; k < 3; ++k) E(j, c + 1 + k) = points[j][k];
  }
  // M is symmetric: E M^-1 = (M^-1 E^T)^T.
  const Eigen::MatrixXd Minv_Et = lu_.solve(E.transpose());
  return Minv_Et.topRows(c).transpose();
}

}  // namespace core
}  // namespace mirror_mocap
