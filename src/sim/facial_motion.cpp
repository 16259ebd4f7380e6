#include "mirror_mocap/sim/facial_motion.h"

#include <Eigen/LU>
#include <Eigen/SVD>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace mirror_mocap {
namespace sim {

int MarkerTrajectories::indexOf(const std::string& name) const {
  const auto it = std::find(names.begin(), names.end(), name);
  return it == names.end() ? -1 : static_cast<int>(it - names.begin());
}

void MarkerTrajectories::sample(double t, std::vector<Eigen::Vector3d>* out) const {
  const double abs_t = std::clamp(times.front() + t, times.front(), times.back());
  auto hi = std::upper_bound(times.begin(), times.end(), abs_t);
  size_t i1 = std::min<size_t>(static_cast<size_t>(hi - times.begin()), times.size() - 1);
  size_t i0 = i1 > 0 ? i1 - 1 : 0;
  const double span = times[i1] - times[i0];
  const double a = span > 0.0 ? std::clamp((abs_t - times[i0]) / span, 0.0, 1.0) : 0.0;
  out->resize(names.size());
  for (size_t m = 0; m < names.size(); ++m) (*out)[m] = (1.0 - a) * frames[i0][m] + a * frames[i1][m];
}

MarkerTrajectories loadAnimFaceCsv(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot open motion file '" + path + "'");
  MarkerTrajectories traj;
  std::string line;
  int line_no = 0;
  bool have_header = false;
  auto fail = [&](const std::string& why) { throw std::runtime_error(path + ":" + std::to_string(line_no) + ": " + why); };
  while (std::getline(in, line)) {
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty() || line[0] == '#') continue;
    std::vector<std::string> cells;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) cells.push_back(cell);
    if (!have_header) {
      if (cells.size() < 5 || cells[0] != "frame" || cells[1] != "time_s" || (cells.size() - 2) % 3 != 0) {
        fail("expected header 'frame,time_s,<M>_X,<M>_Y,<M>_Z,...'");
      }
      for (size_t c = 2; c < cells.size(); c += 3) {
        const std::string& x = cells[c];
        if (x.size() < 3 || x.substr(x.size() - 2) != "_X") fail("column '" + x + "' should end in _X");
        const std::string base = x.substr(0, x.size() - 2);
        if (cells[c + 1] != base + "_Y" || cells[c + 2] != base + "_Z") fail("columns of marker '" + base + "' are not _X,_Y,_Z");
        traj.names.push_back(base);
      }
      have_header = true;
      continue;
    }
    if (cells.size() != 2 + 3 * traj.names.size()) {
      fail("expected " + std::to_string(2 + 3 * traj.names.size()) + " values, found " + std::to_string(cells.size()));
    }
    std::vector<double> values(cells.size());
    for (size_t c = 0; c < cells.size(); ++c) {
      char* end = nullptr;
      values[c] = std::strtod(cells[c].c_str(), &end);
      if (end == cells[c].c_str() || *end != '\0' || !std::isfinite(values[c])) fail("bad number '" + cells[c] + "'");
    }
    if (!traj.times.empty() && !(values[1] > traj.times.back())) fail("time does not increase");
    traj.times.push_back(values[1]);
    std::vector<Eigen::Vector3d> row(traj.names.size());
    for (size_t m = 0; m < traj.names.size(); ++m) {
      row[m] = 0.01 * Eigen::Vector3d(values[2 + 3 * m], values[3 + 3 * m], values[4 + 3 * m]);  // cm -> m
    }
    traj.frames.push_back(std::move(row));
  }
  if (!have_header) throw std::runtime_error(path + ": no header line");
  if (traj.frames.size() < 2) throw std::runtime_error(path + ": fewer than 2 samples");
  return traj;
}

Similarity fitSimilarity(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst, bool with_scale) {
  if (src.size() != dst.size() || src.size() < 3) throw std::invalid_argument("fitSimilarity: need >= 3 point pairs");
  const double n = static_cast<double>(src.size());
  Eigen::Vector3d ms = Eigen::Vector3d::Zero(), md = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < src.size(); ++i) {
    ms += src[i];
    md += dst[i];
  }
  ms /= n;
  md /= n;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  double var_s = 0.0;
  for (size_t i = 0; i < src.size(); ++i) {
    cov += (dst[i] - md) * (src[i] - ms).transpose();
    var_s += (src[i] - ms).squaredNorm();
  }
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d S = Eigen::Matrix3d::Identity();
  if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0.0) S(2, 2) = -1.0;  // no reflection
  Similarity out;
  out.R = svd.matrixU() * S * svd.matrixV().transpose();
  out.scale = with_scale && var_s > 0.0 ? (svd.singularValues().asDiagonal() * S).trace() / var_s : 1.0;
  out.t = md - out.scale * out.R * ms;
  double ss = 0.0;
  for (size_t i = 0; i < src.size(); ++i) ss += (out.apply(src[i]) - dst[i]).squaredNorm();
  out.rms = std::sqrt(ss / n);
  return out;
}

RbfInterpolator::RbfInterpolator(const std::vector<Eigen::Vector3d>& centres) : centres_(centres) {
  const int c = static_cast<int>(centres.size());
  if (c < 4) throw std::invalid_argument("RbfInterpolator: need at least 4 centres");
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(c + 4, c + 4);
  for (int i = 0; i < c; ++i) {
    for (int j = 0; j < c; ++j) A(i, j) = (centres[i] - centres[j]).norm();
    for (int j = 0; j < i; ++j) {
      if ((centres[i] - centres[j]).norm() < 1e-9) throw std::invalid_argument("RbfInterpolator: coincident centres");
    }
    A(i, c) = A(c, i) = 1.0;
    for (int k = 0; k < 3; ++k) A(i, c + 1 + k) = A(c + 1 + k, i) = centres[i][k];
  }
  Eigen::FullPivLU<Eigen::MatrixXd> lu(A);
  if (!lu.isInvertible()) throw std::invalid_argument("RbfInterpolator: centres are degenerate (coplanar?)");
  inverse_ = lu.inverse();
}

Eigen::MatrixXd RbfInterpolator::weightsFor(const std::vector<Eigen::Vector3d>& queries) const {
  const int c = numCentres();
  Eigen::MatrixXd Q(static_cast<int>(queries.size()), c + 4);
  for (int q = 0; q < static_cast<int>(queries.size()); ++q) {
    for (int j = 0; j < c; ++j) Q(q, j) = (queries[q] - centres_[j]).norm();
    Q(q, c) = 1.0;
    for (int k = 0; k < 3; ++k) Q(q, c + 1 + k) = queries[q][k];
  }
  // The right-hand side is [values; 0], so only the first C columns of the inverse matter.
  return Q * inverse_.leftCols(c);
}

}  // namespace sim
}  // namespace mirror_mocap
