#include "mirror_mocap/core/mirror_calibration.h"

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <opencv2/calib3d.hpp>
#include <opencv2/core/eigen.hpp>
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <functional>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>

namespace mirror_mocap {
namespace core {

namespace {
const Eigen::Matrix3d kFlipX = Eigen::Vector3d(-1.0, 1.0, 1.0).asDiagonal();

Eigen::Vector3d reflect(const Eigen::Vector3d& n, double d, const Eigen::Vector3d& X) { return X - 2.0 * (n.dot(X) + d) * n; }

Eigen::Matrix3d rotationFromVector(const Eigen::Vector3d& w) {
  const double angle = w.norm();
  if (angle < 1e-15) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, w / angle).toRotationMatrix();
}

// A unit vector's two tangent directions (for a 2-parameter update of a normal).
void tangents(const Eigen::Vector3d& n, Eigen::Vector3d* a, Eigen::Vector3d* b) {
  const Eigen::Vector3d helper = std::abs(n.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  *a = n.cross(helper).normalized();
  *b = n.cross(*a).normalized();
}

// Levenberg-Marquardt with a forward-difference Jacobian; small dense problems only.
Eigen::VectorXd levenbergMarquardt(const std::function<Eigen::VectorXd(const Eigen::VectorXd&)>& residual, Eigen::VectorXd x,
                                   int max_iterations = 50) {
  Eigen::VectorXd r = residual(x);
  double cost = r.squaredNorm();
  double lambda = 1e-3;
  for (int iter = 0; iter < max_iterations; ++iter) {
    Eigen::MatrixXd J(r.size(), x.size());
    for (int k = 0; k < x.size(); ++k) {
      const double h = 1e-7 * std::max(1.0, std::abs(x[k]));
      Eigen::VectorXd xh = x;
      xh[k] += h;
      J.col(k) = (residual(xh) - r) / h;
    }
    const Eigen::MatrixXd JtJ = J.transpose() * J;
    const Eigen::VectorXd g = J.transpose() * r;
    bool improved = false;
    for (int attempt = 0; attempt < 10; ++attempt) {
      Eigen::MatrixXd A = JtJ;
      A.diagonal() += lambda * JtJ.diagonal().cwiseMax(1e-12);
      const Eigen::VectorXd step = A.ldlt().solve(-g);
      const Eigen::VectorXd candidate = x + step;
      const Eigen::VectorXd rc = residual(candidate);
      const double c = rc.squaredNorm();
      if (std::isfinite(c) && c < cost) {
        const double gain = (cost - c) / std::max(cost, 1e-300);
        x = candidate;
        r = rc;
        cost = c;
        lambda = std::max(1e-9, lambda * 0.3);
        improved = true;
        if (gain < 1e-12 || step.norm() < 1e-12) return x;
        break;
      }
      lambda *= 10.0;
    }
    if (!improved) break;
  }
  return x;
}

void reprojection(const std::vector<Eigen::Vector3d>& points, const std::vector<Eigen::Vector2d>& pixels,
                  const CameraModel& camera, double* sum_sq, double* worst, int* count) {
  for (std::size_t i = 0; i < points.size(); ++i) {
    const double e = (camera.project(points[i]) - pixels[i]).norm();
    *sum_sq += e * e;
    *worst = std::max(*worst, e);
    ++*count;
  }
}
}  // namespace

std::vector<Eigen::Vector3d> BoardPose::corners(const std::vector<Eigen::Vector3d>& model) const {
  std::vector<Eigen::Vector3d> out;
  out.reserve(model.size());
  for (const Eigen::Vector3d& m : model) out.push_back(rotation * (mirrored ? Eigen::Vector3d(kFlipX * m) : m) + translation);
  return out;
}

BoardPose solveBoardPose(const std::vector<Eigen::Vector3d>& model, const std::vector<Eigen::Vector2d>& pixels,
                         const CameraModel& camera, bool mirrored) {
  if (model.size() != pixels.size()) {
    throw std::invalid_argument("board pose: " + std::to_string(model.size()) + " model points but " +
                                std::to_string(pixels.size()) + " image points");
  }
  if (model.size() < 4) throw std::invalid_argument("board pose: need at least 4 corners");
  std::vector<cv::Point3d> object;
  std::vector<cv::Point2d> image;
  for (std::size_t i = 0; i < model.size(); ++i) {
    const Eigen::Vector3d m = mirrored ? Eigen::Vector3d(kFlipX * model[i]) : model[i];
    object.emplace_back(m.x(), m.y(), m.z());
    image.emplace_back(pixels[i].x(), pixels[i].y());
  }
  cv::Mat K(3, 3, CV_64F), D(1, 5, CV_64F);
  for (int i = 0; i < 9; ++i) K.at<double>(i / 3, i % 3) = camera.K()[i];
  for (int i = 0; i < 5; ++i) D.at<double>(0, i) = camera.D()[i];
  cv::Mat rvec, tvec;
  if (!cv::solvePnP(object, image, K, D, rvec, tvec, false, cv::SOLVEPNP_ITERATIVE)) {
    throw std::runtime_error("board pose: solvePnP failed");
  }
  cv::solvePnPRefineLM(object, image, K, D, rvec, tvec);
  cv::Mat R;
  cv::Rodrigues(rvec, R);
  BoardPose pose;
  cv::cv2eigen(R, pose.rotation);
  pose.translation = Eigen::Vector3d(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2));
  pose.mirrored = mirrored;
  double sum = 0.0, worst = 0.0;
  int count = 0;
  reprojection(pose.corners(model), pixels, camera, &sum, &worst, &count);
  pose.rms_px = std::sqrt(sum / count);
  pose.max_px = worst;
  return pose;
}

PlaneFit bisectorPlane(const std::vector<Eigen::Vector3d>& real, const std::vector<Eigen::Vector3d>& virt) {
  if (real.empty() || real.size() != virt.size()) {
    throw std::invalid_argument("bisector plane: need equally many (>= 1) real and virtual points");
  }
  // Normal: the dominant direction of X - X' (all parallel to n for a perfect mirror), facing X.
  Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < real.size(); ++i) {
    const Eigen::Vector3d v = real[i] - virt[i];
    S += v * v.transpose();
    sum += v;
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(S);
  Eigen::Vector3d n = eig.eigenvectors().col(2);
  if (n.dot(sum) < 0.0) n = -n;
  // Distance: the midpoints lie on the plane.
  double d = 0.0;
  for (std::size_t i = 0; i < real.size(); ++i) d -= n.dot(0.5 * (real[i] + virt[i]));
  d /= static_cast<double>(real.size());
  PlaneFit fit;
  fit.normal = n;
  fit.distance = d;
  double sq = 0.0;
  for (std::size_t i = 0; i < real.size(); ++i) sq += (reflect(n, d, real[i]) - virt[i]).squaredNorm();
  fit.rms_m = std::sqrt(sq / real.size());
  return fit;
}

std::vector<Eigen::Vector3d> chessboardModel(int cols, int rows, double square_m) {
  if (cols < 2 || rows < 2 || !(square_m > 0.0))
    throw std::invalid_argument("chessboard: need >= 2x2 corners and a positive square");
  std::vector<Eigen::Vector3d> model;
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) model.emplace_back(c * square_m, r * square_m, 0.0);
  }
  return model;
}

bool detectMirrorBoardView(const cv::Mat& image, int cols, int rows, const ImageRegion& direct_region,
                           const ImageRegion& mirror_region, MirrorBoardView* view) {
  cv::Mat grey;
  if (image.channels() == 3) {
    cv::cvtColor(image, grey, cv::COLOR_BGR2GRAY);
  } else {
    grey = image;
  }
  auto detect = [&](const ImageRegion& region, std::vector<Eigen::Vector2d>* out) {
    // Only this region: the other board would confuse the detector.
    const cv::Rect rect = cv::Rect(static_cast<int>(std::floor(region.x_min)), static_cast<int>(std::floor(region.y_min)),
                                   static_cast<int>(std::ceil(region.x_max - region.x_min)),
                                   static_cast<int>(std::ceil(region.y_max - region.y_min))) &
                          cv::Rect(0, 0, grey.cols, grey.rows);
    if (rect.empty()) return false;
    const cv::Mat crop = grey(rect).clone();
    std::vector<cv::Point2f> corners;
    if (!cv::findChessboardCorners(crop, cv::Size(cols, rows), corners,
                                   cv::CALIB_CB_ADAPTIVE_THRESH | cv::CALIB_CB_NORMALIZE_IMAGE)) {
      return false;
    }
    cv::cornerSubPix(crop, corners, cv::Size(5, 5), cv::Size(-1, -1),
                     cv::TermCriteria(cv::TermCriteria::EPS + cv::TermCriteria::COUNT, 50, 1e-3));
    out->clear();
    for (const cv::Point2f& c : corners) out->emplace_back(c.x + rect.x, c.y + rect.y);
    return true;
  };
  view->pattern_cols = cols;
  view->pattern_rows = rows;
  return detect(direct_region, &view->direct) && detect(mirror_region, &view->mirrored);
}

MirrorCalibration calibrateMirrorFromBoard(const std::vector<Eigen::Vector3d>& model, const std::vector<MirrorBoardView>& views,
                                           const CameraModel& camera) {
  if (views.empty()) throw std::invalid_argument("mirror calibration: no views");
  std::vector<Eigen::Vector3d> real_all, virt_all;
  std::vector<BoardPose> poses;
  std::vector<std::vector<Eigen::Vector2d>> mirrored_pixels(views.size());
  for (std::size_t v = 0; v < views.size(); ++v) {
    if (views[v].direct.size() != model.size() || views[v].mirrored.size() != model.size()) {
      throw std::invalid_argument(
          "mirror calibration: view " + std::to_string(v) + " has " + std::to_string(views[v].direct.size()) + " direct and " +
          std::to_string(views[v].mirrored.size()) + " mirrored corners, model has " + std::to_string(model.size()));
    }
    const BoardPose real = solveBoardPose(model, views[v].direct, camera, false);
    const auto rc = real.corners(model);
    // The mirrored corners' order: of the grid's re-orderings, the one whose virtual board is the
    // mirror image of the real one (smallest bisector residual).
    std::vector<std::vector<int>> orders;
    const int cols = views[v].pattern_cols, rows = views[v].pattern_rows;
    if (cols > 0 && rows > 0 && cols * rows == static_cast<int>(model.size())) {
      for (int flip = 0; flip < 4; ++flip) {
        std::vector<int> order;
        for (int r = 0; r < rows; ++r) {
          for (int c = 0; c < cols; ++c) {
            const int rr = (flip & 1) ? rows - 1 - r : r, cc = (flip & 2) ? cols - 1 - c : c;
            order.push_back(rr * cols + cc);
          }
        }
        orders.push_back(order);
      }
    } else {
      std::vector<int> identity(model.size());
      for (std::size_t i = 0; i < identity.size(); ++i) identity[i] = static_cast<int>(i);
      orders.push_back(identity);
    }
    double best = std::numeric_limits<double>::infinity();
    std::vector<Eigen::Vector3d> vc;
    std::vector<Eigen::Vector2d> best_mirrored;
    for (const std::vector<int>& order : orders) {
      std::vector<Eigen::Vector2d> reordered;
      for (int i : order) reordered.push_back(views[v].mirrored[i]);
      const BoardPose virt = solveBoardPose(model, reordered, camera, true);
      const auto corners = virt.corners(model);
      const PlaneFit fit = bisectorPlane(rc, corners);
      if (fit.rms_m < best) {
        best = fit.rms_m;
        vc = corners;
        best_mirrored = reordered;
      }
    }
    mirrored_pixels[v] = best_mirrored;
    real_all.insert(real_all.end(), rc.begin(), rc.end());
    virt_all.insert(virt_all.end(), vc.begin(), vc.end());
    poses.push_back(real);
  }
  const PlaneFit initial = bisectorPlane(real_all, virt_all);

  // Joint refinement: plane (2 tangent + d) and every real board pose (rotation vector, translation),
  // against the pixels of both the direct and the mirrored corners.
  Eigen::Vector3d ta, tb;
  tangents(initial.normal, &ta, &tb);
  const int n_params = 3 + 6 * static_cast<int>(views.size());
  auto unpack = [&](const Eigen::VectorXd& x, Eigen::Vector3d* n, double* d, std::vector<BoardPose>* out) {
    *n = (initial.normal + x[0] * ta + x[1] * tb).normalized();
    *d = initial.distance + x[2];
    out->resize(views.size());
    for (std::size_t v = 0; v < views.size(); ++v) {
      BoardPose& p = (*out)[v];
      p.rotation = rotationFromVector(x.segment<3>(3 + 6 * v)) * poses[v].rotation;
      p.translation = poses[v].translation + x.segment<3>(6 + 6 * v);
      p.mirrored = false;
    }
  };
  const int per_view = static_cast<int>(model.size()) * 4;
  auto residual = [&](const Eigen::VectorXd& x) {
    Eigen::Vector3d n;
    double d = 0.0;
    std::vector<BoardPose> ps;
    unpack(x, &n, &d, &ps);
    Eigen::VectorXd r(per_view * views.size());
    for (std::size_t v = 0; v < views.size(); ++v) {
      const auto corners = ps[v].corners(model);
      for (std::size_t i = 0; i < model.size(); ++i) {
        r.segment<2>(per_view * v + 4 * i) = camera.project(corners[i]) - views[v].direct[i];
        r.segment<2>(per_view * v + 4 * i + 2) = camera.project(reflect(n, d, corners[i])) - mirrored_pixels[v][i];
      }
    }
    return r;
  };
  const Eigen::VectorXd x0 = Eigen::VectorXd::Zero(n_params);
  MirrorCalibration out;
  out.initial_rms_px = std::sqrt(residual(x0).squaredNorm() / (per_view * views.size() / 2));
  const Eigen::VectorXd x = levenbergMarquardt(residual, x0);
  unpack(x, &out.normal, &out.distance, &out.real_poses);
  double sum_d = 0.0, sum_m = 0.0, worst = 0.0;
  int count_d = 0, count_m = 0;
  for (std::size_t v = 0; v < views.size(); ++v) {
    const auto corners = out.real_poses[v].corners(model);
    std::vector<Eigen::Vector3d> images;
    for (const auto& c : corners) images.push_back(reflect(out.normal, out.distance, c));
    reprojection(corners, views[v].direct, camera, &sum_d, &worst, &count_d);
    reprojection(images, mirrored_pixels[v], camera, &sum_m, &worst, &count_m);
    double s = 0.0, w = 0.0;
    int c = 0;
    reprojection(corners, views[v].direct, camera, &s, &w, &c);
    out.real_poses[v].rms_px = std::sqrt(s / c);
    out.real_poses[v].max_px = w;
  }
  out.direct_rms_px = std::sqrt(sum_d / count_d);
  out.mirrored_rms_px = std::sqrt(sum_m / count_m);
  out.rms_px = std::sqrt((sum_d + sum_m) / (count_d + count_m));
  out.max_px = worst;
  return out;
}

PointPairCalibration calibrateMirrorFromPointPairs(const std::vector<Eigen::Vector2d>& direct,
                                                   const std::vector<Eigen::Vector2d>& mirrored, int known_i, int known_j,
                                                   double known_length_m) {
  const int n = static_cast<int>(direct.size());
  if (n < 2 || static_cast<int>(mirrored.size()) != n) {
    throw std::invalid_argument("point pairs: need >= 2 pairs with equally many direct and mirrored points");
  }
  if (known_i < 0 || known_j < 0 || known_i >= n || known_j >= n || known_i == known_j) {
    throw std::invalid_argument("point pairs: known length indices out of range or equal");
  }
  if (!(known_length_m > 0.0) || !std::isfinite(known_length_m)) {
    throw std::invalid_argument("point pairs: known length must be positive and finite");
  }
  // u · (p x p') = 0 for every pair: u is the null vector of the stacked cross products.
  Eigen::MatrixXd A(n, 3);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d p(direct[i].x(), direct[i].y(), 1.0), q(mirrored[i].x(), mirrored[i].y(), 1.0);
    A.row(i) = p.cross(q).normalized().transpose();
  }
  const Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeFullV);
  const Eigen::Vector3d u = svd.matrixV().col(2).normalized();

  // The sign: the one for which both rays meet in front of their origins (d = 1 first; every
  // reconstruction scales with d).
  auto reconstruct = [&](const Eigen::Vector3d& normal, std::vector<Eigen::Vector3d>* points) {
    int good = 0;
    points->assign(n, Eigen::Vector3d::Zero());
    const Eigen::Vector3d origin = -2.0 * normal;
    for (int i = 0; i < n; ++i) {
      const Eigen::Vector3d d1 = Eigen::Vector3d(direct[i].x(), direct[i].y(), 1.0).normalized();
      Eigen::Vector3d d2(mirrored[i].x(), mirrored[i].y(), 1.0);
      d2 = (d2 - 2.0 * normal.dot(d2) * normal).normalized();
      const Eigen::Vector3d w0 = -origin;
      const double b = d1.dot(d2), denom = 1.0 - b * b;
      if (denom < 1e-12) continue;
      const double t1 = (b * d2.dot(w0) - d1.dot(w0)) / denom, t2 = (d2.dot(w0) - b * d1.dot(w0)) / denom;
      (*points)[i] = 0.5 * (t1 * d1 + origin + t2 * d2);
      if (t1 > 0.0 && t2 > 0.0) ++good;
    }
    return good;
  };
  std::vector<Eigen::Vector3d> plus, minus;
  const int good_plus = reconstruct(u, &plus), good_minus = reconstruct(-u, &minus);
  PointPairCalibration out;
  out.normal = good_plus >= good_minus ? u : Eigen::Vector3d(-u);
  const std::vector<Eigen::Vector3d>& unit = good_plus >= good_minus ? plus : minus;
  const double unit_length = (unit[known_i] - unit[known_j]).norm();
  if (!(unit_length > 1e-12)) throw std::invalid_argument("point pairs: the two known points coincide");
  out.distance = known_length_m / unit_length;
  for (const Eigen::Vector3d& p : unit) out.points.push_back(out.distance * p);
  // Distance of each p' from p's mirrored epipolar line, normalised units.
  double sq = 0.0;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d p(direct[i].x(), direct[i].y(), 1.0), q(mirrored[i].x(), mirrored[i].y(), 1.0);
    const Eigen::Vector3d line = out.normal.cross(p);  // U p with U = [n]x
    const double r = q.dot(line) / line.head<2>().norm();
    sq += r * r;
  }
  out.epipolar_rms = std::sqrt(sq / n);
  return out;
}

MirrorsFromVirtualBoards recoverMirrorsFromVirtualBoards(const std::vector<Eigen::Vector3d>& model,
                                                         const std::vector<BoardPose>& virt,
                                                         const std::vector<std::vector<Eigen::Vector2d>>& pixels,
                                                         const CameraModel& camera) {
  const int n = static_cast<int>(virt.size());
  if (n < 3 || static_cast<int>(pixels.size()) != n) {
    throw std::invalid_argument("mirrors from virtual boards: need >= 3 mirror poses (with their corners)");
  }
  for (const BoardPose& v : virt) {
    if (!v.mirrored) throw std::invalid_argument("mirrors from virtual boards: poses must be of mirrored models");
  }
  // Rotation axes of R_i R_jᵀ = H_i H_j: orthogonal to n_i and n_j.
  std::vector<std::vector<Eigen::Vector3d>> axes(n);
  for (int i = 0; i < n; ++i) {
    for (int j = i + 1; j < n; ++j) {
      const Eigen::AngleAxisd aa(virt[i].rotation * virt[j].rotation.transpose());
      axes[i].push_back(aa.axis());
      axes[j].push_back(aa.axis());
    }
  }
  MirrorsFromVirtualBoards out;
  std::vector<Eigen::Matrix3d> H(n);
  for (int i = 0; i < n; ++i) {
    Eigen::Matrix3d S = Eigen::Matrix3d::Zero();
    for (const Eigen::Vector3d& m : axes[i]) S += m * m.transpose();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(S);
    Eigen::Vector3d normal = eig.eigenvectors().col(0);  // least aligned with the axes
    // Facing the camera: the virtual board lies behind the mirror, so n points from it to the camera.
    if (normal.dot(-virt[i].translation) < 0.0) normal = -normal;
    out.normals.push_back(normal);
    H[i] = Eigen::Matrix3d::Identity() - 2.0 * normal * normal.transpose();
  }
  // R = H_i R_i F for every i: their chordal mean.
  Eigen::Matrix3d sum = Eigen::Matrix3d::Zero();
  for (int i = 0; i < n; ++i) sum += H[i] * virt[i].rotation * kFlipX;
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(sum, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d R = svd.matrixU() * svd.matrixV().transpose();
  if (R.determinant() < 0.0) {
    Eigen::Matrix3d U = svd.matrixU();
    U.col(2) *= -1.0;
    R = U * svd.matrixV().transpose();
  }
  // t_i = H_i t - 2 d_i n_i: linear in (t, d_1..d_n).
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(3 * n, 3 + n);
  Eigen::VectorXd b(3 * n);
  for (int i = 0; i < n; ++i) {
    A.block<3, 3>(3 * i, 0) = H[i];
    A.block<3, 1>(3 * i, 3 + i) = -2.0 * out.normals[i];
    b.segment<3>(3 * i) = virt[i].translation;
  }
  const Eigen::VectorXd x = A.colPivHouseholderQr().solve(b);
  out.real.rotation = R;
  out.real.translation = x.head<3>();
  out.real.mirrored = false;
  for (int i = 0; i < n; ++i) out.distances.push_back(x[3 + i]);

  // The closed form is sensitive to noise: refine the real pose and every plane on the pixels.
  std::vector<Eigen::Vector3d> ta(n), tb(n);
  for (int i = 0; i < n; ++i) tangents(out.normals[i], &ta[i], &tb[i]);
  const BoardPose start = out.real;
  const std::vector<Eigen::Vector3d> start_normals = out.normals;
  const std::vector<double> start_distances = out.distances;
  auto unpack = [&](const Eigen::VectorXd& p, MirrorsFromVirtualBoards* m) {
    m->real.rotation = rotationFromVector(p.segment<3>(0)) * start.rotation;
    m->real.translation = start.translation + p.segment<3>(3);
    m->real.mirrored = false;
    m->normals.resize(n);
    m->distances.resize(n);
    for (int i = 0; i < n; ++i) {
      m->normals[i] = (start_normals[i] + p[6 + 3 * i] * ta[i] + p[7 + 3 * i] * tb[i]).normalized();
      m->distances[i] = start_distances[i] + p[8 + 3 * i];
    }
  };
  const int corners_n = static_cast<int>(model.size());
  auto residual = [&](const Eigen::VectorXd& p) {
    MirrorsFromVirtualBoards m;
    unpack(p, &m);
    const auto corners = m.real.corners(model);
    Eigen::VectorXd r(2 * corners_n * n);
    for (int i = 0; i < n; ++i) {
      for (int k = 0; k < corners_n; ++k) {
        r.segment<2>(2 * (corners_n * i + k)) = camera.project(reflect(m.normals[i], m.distances[i], corners[k])) - pixels[i][k];
      }
    }
    return r;
  };
  const Eigen::VectorXd p = levenbergMarquardt(residual, Eigen::VectorXd::Zero(6 + 3 * n), 100);
  unpack(p, &out);
  const auto real_corners = out.real.corners(model);
  for (int i = 0; i < n; ++i) {
    std::vector<Eigen::Vector3d> images;
    for (const Eigen::Vector3d& c : real_corners) images.push_back(reflect(out.normals[i], out.distances[i], c));
    double sq = 0.0, worst = 0.0;
    int count = 0;
    reprojection(images, pixels[i], camera, &sq, &worst, &count);
    out.reprojection_rms_px.push_back(std::sqrt(sq / count));
  }
  return out;
}

double normalAngle(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::atan2(a.normalized().cross(b.normalized()).norm(), a.normalized().dot(b.normalized()));
}

std::vector<std::vector<double>> readNumberRows(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::runtime_error("cannot open '" + path + "'");
  std::vector<std::vector<double>> rows;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    const auto hash = line.find('#');
    if (hash != std::string::npos) line.erase(hash);
    for (char& c : line) {
      if (c == ',') c = ' ';
    }
    std::istringstream ss(line);
    std::vector<double> row;
    // Every word a finite number, whole (strtod would read "0.0.27" as 0.0 and stop).
    for (std::string word; ss >> word;) {
      char* end = nullptr;
      const double v = std::strtod(word.c_str(), &end);
      if (end == word.c_str() || *end != '\0' || !std::isfinite(v)) {
        throw std::runtime_error(path + ":" + std::to_string(number) + ": '" + word + "' is not a finite number");
      }
      row.push_back(v);
    }
    if (!row.empty()) rows.push_back(row);
  }
  return rows;
}

}  // namespace core
}  // namespace mirror_mocap
