#include "mirror_mocap/core/triangulation.h"

#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace mirror_mocap {
namespace core {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();

// Clips the finite interval [lo, hi] to the s satisfying g·s + h <= 0. A linear constraint that
// holds at both ends holds throughout and needs no division (most do not bind).
inline void clipLinear(double g, double h, double* lo, double* hi) {
  const bool ok_lo = g * *lo + h <= 0.0, ok_hi = g * *hi + h <= 0.0;
  if (ok_lo && ok_hi) return;
  if (!ok_lo && !ok_hi) {
    *hi = -kInf;
    return;
  }
  const double s = -h / g;
  if (ok_lo) {
    *hi = s;
  } else {
    *lo = s;
  }
}

inline Eigen::Vector2d perp(const Eigen::Vector2d& v) { return {-v.y(), v.x()}; }

// v / |v| with one division instead of three (per blob, on its critical path).
inline Eigen::Vector3d unit(const Eigen::Vector3d& v) { return v * (1.0 / v.norm()); }

// The two closest points of two rays (unit directions) and their ranges along the rays; false when
// nearly parallel.
inline bool closestPoints(const Ray& r1, const Ray& r2, Eigen::Vector3d* p1, Eigen::Vector3d* p2, double* t1, double* t2) {
  const Eigen::Vector3d w0 = r1.origin - r2.origin;
  const double b = r1.direction.dot(r2.direction);
  const double denom = 1.0 - b * b;
  if (denom < 1e-12) return false;
  const double d = r1.direction.dot(w0);
  const double e = r2.direction.dot(w0);
  *t1 = (b * e - d) / denom;
  *t2 = (e - b * d) / denom;
  *p1 = r1.origin + *t1 * r1.direction;
  *p2 = r2.origin + *t2 * r2.direction;
  return true;
}

// Two rays, weights 1/range² (equal angular noise): the optimum lies on the common perpendicular,
// dividing it in the ratio of the squared ranges.
inline bool triangulateTwo(const Ray& r1, const Ray& r2, Eigen::Vector3d* point, double* rms, double* max_angle) {
  Eigen::Vector3d p1, p2;
  double t1 = 0.0, t2 = 0.0;
  if (!closestPoints(r1, r2, &p1, &p2, &t1, &t2)) return false;
  if (!(t1 > 0.0) || !(t2 > 0.0)) return false;
  const double f = t1 * t1 / (t1 * t1 + t2 * t2);
  const Eigen::Vector3d gap = p2 - p1;
  *point = p1 + f * gap;
  const double D = gap.norm();
  const double d1 = f * D, d2 = (1.0 - f) * D;
  *rms = std::sqrt(0.5 * (d1 * d1 + d2 * d2));
  if (max_angle) *max_angle = std::max(d1 / t1, d2 / t2);
  return true;
}

// triangulateTwo for the frontal ray (origin 0, unit d1) and a mirror ray (origin o, unit d2), with
// d1·o and d2·o given (per blob, computed once a frame).
inline bool triangulateFrontMirror(const Eigen::Vector3d& d1, double d1o, const Eigen::Vector3d& d2, double d2o,
                                   const Eigen::Vector3d& o, Eigen::Vector3d* point, double* rms) {
  const double b = d1.dot(d2);
  const double denom = 1.0 - b * b;
  if (denom < 1e-12) return false;
  // w0 = -o: d = d1·w0 = -d1o, e = d2·w0 = -d2o.
  const double inv = 1.0 / denom;
  const double t1 = (d1o - b * d2o) * inv;
  const double t2 = (b * d1o - d2o) * inv;
  if (!(t1 > 0.0) || !(t2 > 0.0)) return false;
  const Eigen::Vector3d p1 = t1 * d1;
  const Eigen::Vector3d gap = o + t2 * d2 - p1;
  const double f = t1 * t1 / (t1 * t1 + t2 * t2);
  *point = p1 + f * gap;
  // Distances f·D and (1-f)·D from the two rays.
  *rms = std::sqrt(0.5 * gap.squaredNorm() * (f * f + (1.0 - f) * (1.0 - f)));
  return true;
}

// Symmetric positive semi-definite 3x3 solve by the adjugate (fast for the hot path); false when
// nearly singular (parallel rays).
inline bool solveSymmetric3(const Eigen::Matrix3d& A, const Eigen::Vector3d& b, Eigen::Vector3d* x) {
  const double c00 = A(1, 1) * A(2, 2) - A(1, 2) * A(1, 2);
  const double c01 = A(0, 2) * A(1, 2) - A(0, 1) * A(2, 2);
  const double c02 = A(0, 1) * A(1, 2) - A(0, 2) * A(1, 1);
  const double c11 = A(0, 0) * A(2, 2) - A(0, 2) * A(0, 2);
  const double c12 = A(0, 1) * A(0, 2) - A(0, 0) * A(1, 2);
  const double c22 = A(0, 0) * A(1, 1) - A(0, 1) * A(0, 1);
  const double det = A(0, 0) * c00 + A(0, 1) * c01 + A(0, 2) * c02;
  const double scale = A.trace();
  if (!(std::abs(det) > 1e-10 * scale * scale * scale)) return false;
  const double inv = 1.0 / det;
  *x = Eigen::Vector3d(c00 * b.x() + c01 * b.y() + c02 * b.z(), c01 * b.x() + c11 * b.y() + c12 * b.z(),
                       c02 * b.x() + c12 * b.y() + c22 * b.z()) *
       inv;
  return x->allFinite();
}

// Weighted least squares over n rays with weights 1/range² taken at `guess`.
inline bool solveWeighted(const Ray* rays, int n, const Eigen::Vector3d& guess, Eigen::Vector3d* point) {
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
  for (int i = 0; i < n; ++i) {
    const double range = rays[i].direction.dot(guess - rays[i].origin);
    const double w = range > 1e-9 ? 1.0 / (range * range) : 1.0;
    const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - rays[i].direction * rays[i].direction.transpose();
    A += w * P;
    rhs += w * (P * rays[i].origin);
  }
  return solveSymmetric3(A, rhs, point);
}

// solveWeighted for three rays, the normal equations' six distinct entries accumulated directly
// (P·o = o − d (d·o)).
inline bool solveWeighted3(const Ray* rays, const Eigen::Vector3d& guess, Eigen::Vector3d* point) {
  double a00 = 0.0, a01 = 0.0, a02 = 0.0, a11 = 0.0, a12 = 0.0, a22 = 0.0;
  Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
  // Weights 1/range² with one division: w_i = Π_{j≠i} range_j² / Π_j range_j².
  double r2[3];
  for (int i = 0; i < 3; ++i) {
    const double range = rays[i].direction.dot(guess - rays[i].origin);
    r2[i] = range > 1e-9 ? range * range : 1.0;
  }
  const double inv = 1.0 / (r2[0] * r2[1] * r2[2]);
  const double weights[3] = {r2[1] * r2[2] * inv, r2[0] * r2[2] * inv, r2[0] * r2[1] * inv};
  for (int i = 0; i < 3; ++i) {
    const Eigen::Vector3d& d = rays[i].direction;
    const Eigen::Vector3d& o = rays[i].origin;
    const double w = weights[i];
    const double wx = w * d.x(), wy = w * d.y(), wz = w * d.z();
    a00 += w - wx * d.x();
    a01 -= wx * d.y();
    a02 -= wx * d.z();
    a11 += w - wy * d.y();
    a12 -= wy * d.z();
    a22 += w - wz * d.z();
    rhs += w * (o - d.dot(o) * d);
  }
  Eigen::Matrix3d A;
  A << a00, a01, a02, a01, a11, a12, a02, a12, a22;
  return solveSymmetric3(A, rhs, point);
}

inline void residuals(const Ray* rays, int n, const Eigen::Vector3d& point, double* rms, double* max_angle, bool* in_front) {
  double sum = 0.0, worst = 0.0;
  *in_front = true;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d v = point - rays[i].origin;
    const double range = rays[i].direction.dot(v);
    const double dist = (v - range * rays[i].direction).norm();
    if (!(range > 0.0)) *in_front = false;
    sum += dist * dist;
    worst = std::max(worst, range > 0.0 ? dist / range : kInf);
  }
  *rms = std::sqrt(sum / n);
  if (max_angle) *max_angle = worst;
}
}  // namespace

void validateTriangulationOptions(const TriangulationOptions& o) {
  if (!std::isfinite(o.band_px) || !(o.band_px > 0.0)) {
    throw std::invalid_argument("band_px must be positive and finite, got " + std::to_string(o.band_px));
  }
  if (!std::isfinite(o.three_view_max_px)) {
    throw std::invalid_argument("three_view_max_px must be finite, got " + std::to_string(o.three_view_max_px));
  }
  if (!std::isfinite(o.face_box_margin) || o.face_box_margin < 0.0) {
    throw std::invalid_argument("face_box_margin must be non-negative and finite, got " + std::to_string(o.face_box_margin));
  }
  if (!std::isfinite(o.depth_gate_margin) || o.depth_gate_margin < 0.0) {
    throw std::invalid_argument("depth_gate_margin must be non-negative and finite (0: off), got " +
                                std::to_string(o.depth_gate_margin));
  }
  if (!std::isfinite(o.depth_gate_face_speed) || o.depth_gate_face_speed < 0.0) {
    throw std::invalid_argument("depth_gate_face_speed must be non-negative and finite, got " +
                                std::to_string(o.depth_gate_face_speed));
  }
  if (!std::isfinite(o.depth_gate_cell_px) || !(o.depth_gate_cell_px >= 1.0)) {
    throw std::invalid_argument("depth_gate_cell_px must be finite and at least 1, got " + std::to_string(o.depth_gate_cell_px));
  }
  if (!std::isfinite(o.depth_gate_max_age) || !(o.depth_gate_max_age > 0.0)) {
    throw std::invalid_argument("depth_gate_max_age must be positive and finite, got " + std::to_string(o.depth_gate_max_age));
  }
}

namespace {
// Calls visit(marker) for the markers of the gate's prior, the facial markers first; returns how
// many of them are facial.
template <typename Visit>
std::size_t forEachPriorMarker(const MarkerFrame& markers, Visit&& visit) {
  std::size_t facial = 0;
  for (const bool head : {false, true}) {
    for (const MarkerState& m : markers.markers) {
      if (m.head_marker != head || m.status == MarkerStatus::Lost || !m.position.allFinite()) continue;
      visit(m);
      facial += head ? 0 : 1;
    }
  }
  return facial;
}
}  // namespace

std::size_t depthPriorPoints(const MarkerFrame& markers, const Eigen::Isometry3d& camera_from_markers,
                             std::vector<Eigen::Vector3d>* points) {
  points->clear();
  return forEachPriorMarker(markers, [&](const MarkerState& m) { points->push_back(camera_from_markers * m.position); });
}

std::size_t depthPriorPoints(const MarkerFrame& markers, const Eigen::Isometry3d& camera_from_markers,
                             const Eigen::Isometry3d& previous_camera_from_markers, double dt,
                             std::vector<Eigen::Vector3d>* points, std::vector<Eigen::Vector3d>* velocities) {
  const std::size_t facial = depthPriorPoints(markers, camera_from_markers, points);
  velocities->assign(points->size(), Eigen::Vector3d::Zero());
  if (!(std::isfinite(dt) && dt > 0.0)) return facial;
  // v = (P_now m - P_prev m) / dt = (R_now - R_prev) m / dt + (t_now - t_prev) / dt.
  const Eigen::Matrix3d dR = (camera_from_markers.linear() - previous_camera_from_markers.linear()) / dt;
  const Eigen::Vector3d dt_t = (camera_from_markers.translation() - previous_camera_from_markers.translation()) / dt;
  std::size_t k = 0;
  forEachPriorMarker(markers, [&](const MarkerState& m) { (*velocities)[k++] = dR * m.position + dt_t; });
  return facial;
}

Ray frontalRay(const Eigen::Vector2d& n) {
  Ray r;
  r.direction = unit(Eigen::Vector3d(n.x(), n.y(), 1.0));
  return r;
}

Ray mirrorRay(const MirrorPlane& mirror, const Eigen::Vector2d& n) {
  // The camera ray towards the virtual image, reflected: it passes through the reflection of the
  // camera centre with the reflected direction.
  Ray r;
  r.origin = -2.0 * mirror.distance() * mirror.normal();
  r.direction = unit(mirror.reflectDirection(Eigen::Vector3d(n.x(), n.y(), 1.0)));
  return r;
}

bool triangulateRays(const Ray* rays, int count, Eigen::Vector3d* point, double* rms_distance, double* max_angle) {
  if (count < 2) return false;
  if (count == 2) return triangulateTwo(rays[0], rays[1], point, rms_distance, max_angle);
  // Unweighted first, then re-weighted by the ranges it gives.
  Eigen::Matrix3d A = Eigen::Matrix3d::Zero();
  Eigen::Vector3d rhs = Eigen::Vector3d::Zero();
  for (int i = 0; i < count; ++i) {
    const Eigen::Matrix3d P = Eigen::Matrix3d::Identity() - rays[i].direction * rays[i].direction.transpose();
    A += P;
    rhs += P * rays[i].origin;
  }
  Eigen::Vector3d guess;
  if (!solveSymmetric3(A, rhs, &guess)) return false;
  if (!solveWeighted(rays, count, guess, point)) return false;
  bool in_front = true;
  residuals(rays, count, *point, rms_distance, max_angle, &in_front);
  return in_front;
}

CandidateTriangulator::CandidateTriangulator(const RigConfig& rig, const TriangulationOptions& options)
    : CandidateTriangulator(rig.camera, rig.left_mirror, rig.right_mirror, rig.face_box, options) {}

CandidateTriangulator::CandidateTriangulator(const CameraModel& camera, const MirrorPlane& left, const MirrorPlane& right,
                                             const Box3& face_box, const TriangulationOptions& options)
    : camera_(camera), left_(left), right_(right), face_box_(face_box), options_(options) {
  validateTriangulationOptions(options_);
  init();
}

void CandidateTriangulator::init() {
  const Eigen::Vector3d margin = Eigen::Vector3d::Constant(options_.face_box_margin);
  search_box_.min = face_box_.min - margin;
  search_box_.max = face_box_.max + margin;
  focal_ = 0.5 * (camera_.fx() + camera_.fy());
  const double f_x = camera_.fx(), f_y = camera_.fy(), sk = camera_.K()[1];
  k2_ << f_x, sk, 0.0, f_y;
  k2_inv_ << 1.0 / f_x, -sk / (f_x * f_y), 0.0, 1.0 / f_y;

  // Bound on ideal pixels per distorted pixel (1 / smallest singular value of the distortion
  // Jacobian) over the image, with a margin: it sizes the conservative search window only.
  double worst = 1.0;
  const int steps = 16;
  for (int iy = 0; iy <= steps; ++iy) {
    for (int ix = 0; ix <= steps; ++ix) {
      const Eigen::Vector2d px(camera_.width() * ix / double(steps), camera_.height() * iy / double(steps));
      Eigen::Matrix2d J;
      undistort(px, &J);
      const Eigen::Matrix2d JtJ = J.transpose() * J;
      const double tr = JtJ.trace(), det = JtJ.determinant();
      const double smallest = std::sqrt(std::max(1e-12, 0.5 * (tr - std::sqrt(std::max(0.0, tr * tr - 4 * det)))));
      worst = std::max(worst, 1.0 / smallest);
    }
  }
  ideal_per_distorted_max_ = 1.05 * worst;

  distorted_ = camera_.hasDistortion();
  if (distorted_) {
    // Grid nodes from one step outside the image to one beyond: exact (full Newton) values.
    grid_cols_ = camera_.width() / kGridStep + 3;
    grid_rows_ = camera_.height() / kGridStep + 3;
    grid_x_end_ = grid_cols_ - 1;
    grid_y_end_ = grid_rows_ - 1;
    std::vector<Eigen::Vector2f> grid(static_cast<std::size_t>(grid_cols_) * grid_rows_);
    for (int r = 0; r < grid_rows_; ++r) {
      for (int c = 0; c < grid_cols_; ++c) {
        const Eigen::Vector2d node((c - 1.0) * kGridStep, (r - 1.0) * kGridStep);
        grid[r * grid_cols_ + c] = (undistort(node) - linearNormalised(node)).cast<float>();
      }
    }
    grid_.swap(grid);
    // The bilinear grid alone is used per blob when it is this close to the exact inverse
    // everywhere (checked on a finer lattice of off-node pixels): far below centroid noise.
    constexpr double kGridTolerancePx = 1e-3;
    double grid_error = 0.0;
    for (double y = 0.37; y < camera_.height() && grid_error <= kGridTolerancePx; y += 2.9) {
      for (double x = 0.61; x < camera_.width(); x += 2.9) {
        const Eigen::Vector2d start = gridStart({x, y});
        const Eigen::Vector2d exact = undistort({x, y});
        grid_error = std::max(grid_error, (camera_.normalisedToIdealPixel(start) - camera_.normalisedToIdealPixel(exact)).norm());
      }
    }
    grid_only_ = grid_error <= kGridTolerancePx;
  }

  for (int side = 0; side < 2; ++side) {
    const MirrorPlane& m = mirror(side);
    MirrorGeometry& g = geometry_[side];
    g.normal = m.normal();
    g.distance = m.distance();
    g.virtual_centre = -2.0 * m.distance() * m.normal();
    g.centre = m.centre();
    g.axis_u = m.axisU();
    g.axis_v = m.axisV();
    g.half_width = std::isfinite(m.width()) ? 0.5 * m.width() : kInf;
    g.half_height = std::isfinite(m.height()) ? 0.5 * m.height() : kInf;
    // Epipole: the image of the virtual camera centre, through which every mirrored epipolar line
    // passes.
    const Eigen::Vector3d& o = g.virtual_centre;
    const Eigen::Vector3d e_h(camera_.fx() * o.x() + camera_.K()[1] * o.y() + camera_.cx() * o.z(),
                              camera_.fy() * o.y() + camera_.cy() * o.z(), o.z());
    const double e_xy = e_h.head<2>().norm();
    // Where the mirror appears: the image of its centre (or of a point on the plane for an
    // unbounded one), seen from the camera.
    const Eigen::Vector3d look = m.centre().z() > 1e-6 ? m.centre() : Eigen::Vector3d(0.0, 0.0, 1.0);
    const Eigen::Vector2d view_centre = idealOf(look);
    if (std::abs(e_h.z()) * 1e7 > e_xy) {
      g.epipole_finite = true;
      g.epipole = e_h.head<2>() / e_h.z();
      Eigen::Vector2d axis = view_centre - g.epipole;
      if (axis.norm() < 1e-9) axis = Eigen::Vector2d::UnitX();
      g.axis = axis.normalized();
    } else {
      // Epipole at infinity: the lines are parallel to e_h's direction.
      g.epipole_finite = false;
      g.epipole = e_h.head<2>().normalized();
      g.axis = g.epipole;
    }
    g.axis_perp = perp(g.axis);
  }

  // The gate grid covers the image and one cell around it (ideal pixels of a distorted image
  // reach a little beyond it).
  gate_inv_cell_ = 1.0 / options_.depth_gate_cell_px;
  gate_cols_ = static_cast<int>(std::ceil(camera_.width() * gate_inv_cell_)) + 2;
  gate_rows_ = static_cast<int>(std::ceil(camera_.height() * gate_inv_cell_)) + 2;
  gate_min_.assign(static_cast<std::size_t>(gate_cols_) * gate_rows_, std::numeric_limits<float>::infinity());
  gate_max_.assign(gate_min_.size(), -std::numeric_limits<float>::infinity());
  gate_touched_.clear();
  prior_points_ = 0;
}

void CandidateTriangulator::clearGate() {
  for (const std::int32_t c : gate_touched_) {
    gate_min_[c] = std::numeric_limits<float>::infinity();
    gate_max_[c] = -std::numeric_limits<float>::infinity();
  }
  gate_touched_.clear();
}

void CandidateTriangulator::clearDepthPrior() {
  clearGate();
  prior_position_.clear();
  prior_velocity_.clear();
  prior_moving_ = false;
  prior_bounding_ = 0;
  prior_points_ = 0;
}

inline bool CandidateTriangulator::gateCell(const Eigen::Vector2d& u, int* cx, int* cy) const {
  // Cell (1, 1) holds pixel (0, 0).
  const double gx = u.x() * gate_inv_cell_ + 1.0, gy = u.y() * gate_inv_cell_ + 1.0;
  if (!(gx >= 0.0 && gy >= 0.0 && gx < gate_cols_ && gy < gate_rows_)) return false;
  *cx = static_cast<int>(gx);
  *cy = static_cast<int>(gy);
  return true;
}

void CandidateTriangulator::setDepthPrior(const std::vector<Eigen::Vector3d>& points, double stamp) {
  setDepthPrior(points, {}, stamp);
}

void CandidateTriangulator::setDepthPrior(const std::vector<Eigen::Vector3d>& points,
                                          const std::vector<Eigen::Vector3d>& velocities, double stamp, std::size_t bounding) {
  if (!velocities.empty() && velocities.size() != points.size()) {
    throw std::invalid_argument("setDepthPrior: " + std::to_string(velocities.size()) + " velocities for " +
                                std::to_string(points.size()) + " points");
  }
  clearDepthPrior();
  prior_stamp_ = stamp;
  if (options_.depth_gate_margin <= 0.0 || !std::isfinite(stamp)) return;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3d& p = points[i];
    if (!p.allFinite() || !(p.z() > 1e-6)) continue;
    Eigen::Vector3d v = velocities.empty() ? Eigen::Vector3d::Zero() : velocities[i];
    if (!v.allFinite()) v.setZero();
    prior_moving_ = prior_moving_ || !v.isZero(0.0);
    prior_position_.push_back(p);
    prior_velocity_.push_back(v);
    if (i < bounding) prior_bounding_ = prior_position_.size();
  }
  // Points that only widen do not make a gate.
  prior_points_ = static_cast<int>(prior_bounding_);
}

void CandidateTriangulator::buildGate(double dt) {
  clearGate();
  for (std::size_t i = 0; i < prior_position_.size(); ++i) {
    const Eigen::Vector3d p = prior_moving_ ? Eigen::Vector3d(prior_position_[i] + dt * prior_velocity_[i]) : prior_position_[i];
    if (!(p.z() > 1e-6)) continue;
    int cx = 0, cy = 0;
    if (!gateCell(idealOf(p), &cx, &cy)) continue;  // no frontal blob near it
    const float z = static_cast<float>(p.z());
    const bool bounds = i < prior_bounding_;  // the bounding points come first
    // Written into the 3x3 cells around it, so that a lookup reads one cell.
    for (int y = std::max(0, cy - 1); y <= std::min(gate_rows_ - 1, cy + 1); ++y) {
      for (int x = std::max(0, cx - 1); x <= std::min(gate_cols_ - 1, cx + 1); ++x) {
        const std::int32_t c = y * gate_cols_ + x;
        if (gate_min_[c] > gate_max_[c]) {
          if (!bounds) continue;
          gate_touched_.push_back(c);
        }
        gate_min_[c] = std::min(gate_min_[c], z);
        gate_max_[c] = std::max(gate_max_[c], z);
      }
    }
  }
}

inline bool CandidateTriangulator::gateInterval(const Eigen::Vector2d& u, double* s_min, double* s_max) const {
  int cx = 0, cy = 0;
  if (!gateCell(u, &cx, &cy)) return false;
  const std::size_t c = static_cast<std::size_t>(cy) * gate_cols_ + cx;
  if (!(gate_min_[c] <= gate_max_[c])) return false;
  *s_min = gate_min_[c] - gate_half_width_;
  *s_max = gate_max_[c] + gate_half_width_;
  return true;
}

Eigen::Vector2d CandidateTriangulator::idealOf(const Eigen::Vector3d& p) const {
  return camera_.normalisedToIdealPixel(p.head<2>() / p.z());
}

Eigen::Vector2d CandidateTriangulator::undistort(const Eigen::Vector2d& pixel, Eigen::Matrix2d* jacobian) const {
  const double yd = (pixel.y() - camera_.cy()) / camera_.fy();
  const double xd = (pixel.x() - camera_.cx() - camera_.K()[1] * yd) / camera_.fx();
  if (!grid_.empty() && insideGrid(pixel)) {
    // Bilinear start from the grid: within ~1e-6 of the solution, so that the first Newton step
    // lands within ~1e-12.
    return newtonUndistort({xd, yd}, gridStart(pixel), 1e-5, jacobian);
  }
  // Start from the radial inverse to first order.
  const auto& D = camera_.D();
  const double rd2 = xd * xd + yd * yd;
  const double start = 1.0 / (1.0 + rd2 * (D[0] + rd2 * (D[1] + rd2 * D[4])));
  const double f = std::isfinite(start) && start > 0.0 ? start : 1.0;
  return newtonUndistort({xd, yd}, {xd * f, yd * f}, 1e-12, jacobian);
}

// The per-blob helpers from here on are defined inline (they are used only in this file): in a
// position-independent library an out-of-line function with external linkage may be interposed,
// so the compiler calls it instead of inlining it.
inline bool CandidateTriangulator::insideGrid(const Eigen::Vector2d& pixel) const {
  // Pixel (0,0) is grid node (1,1).
  const double gx = pixel.x() / kGridStep + 1.0, gy = pixel.y() / kGridStep + 1.0;
  return gx >= 0.0 && gy >= 0.0 && gx < grid_x_end_ && gy < grid_y_end_;
}

inline Eigen::Vector2d CandidateTriangulator::gridStart(const Eigen::Vector2d& pixel) const {
  const double gx = pixel.x() / kGridStep + 1.0, gy = pixel.y() / kGridStep + 1.0;
  const int ix = static_cast<int>(gx), iy = static_cast<int>(gy);
  const double fx = gx - ix, fy = gy - iy;
  const Eigen::Vector2f* row0 = &grid_[iy * grid_cols_ + ix];
  const Eigen::Vector2f* row1 = row0 + grid_cols_;
  const double w00 = (1.0 - fy) * (1.0 - fx), w01 = (1.0 - fy) * fx, w10 = fy * (1.0 - fx), w11 = fy * fx;
  const Eigen::Vector2d linear = linearNormalised(pixel);
  return {linear.x() + w00 * row0[0].x() + w01 * row0[1].x() + w10 * row1[0].x() + w11 * row1[1].x(),
          linear.y() + w00 * row0[0].y() + w01 * row0[1].y() + w10 * row1[0].y() + w11 * row1[1].y()};
}

inline Eigen::Vector2d CandidateTriangulator::linearNormalised(const Eigen::Vector2d& pixel) const {
  // K2⁻¹ · (pixel − c): multiplications only (per blob, on its critical path).
  const double dx = pixel.x() - camera_.cx(), dy = pixel.y() - camera_.cy();
  return {k2_inv_(0, 0) * dx + k2_inv_(0, 1) * dy, k2_inv_(1, 1) * dy};
}

inline Eigen::Vector2d CandidateTriangulator::undistortBlob(const Eigen::Vector2d& pixel, Eigen::Matrix2d* jacobian_inv_t) const {
  if (!distorted_) {
    // Distorted and ideal pixels coincide.
    if (jacobian_inv_t) jacobian_inv_t->setIdentity();
    return linearNormalised(pixel);
  }
  if (!grid_only_ || !insideGrid(pixel)) {
    Eigen::Matrix2d J;
    const Eigen::Vector2d n = undistort(pixel, jacobian_inv_t ? &J : nullptr);
    if (jacobian_inv_t) *jacobian_inv_t = J.inverse().transpose();
    return n;
  }
  const Eigen::Vector2d n = gridStart(pixel);
  if (jacobian_inv_t) {
    // (K2 · Jd · K2⁻¹)⁻ᵀ = K2⁻ᵀ · Jd⁻ᵀ · K2ᵀ, Jd the distortion Jacobian at n.
    double j00 = 0.0, j01 = 0.0, j11 = 0.0;
    distortionJacobian(n, &j00, &j01, &j11);
    // Jd is symmetric: Jd⁻¹ = [a b; b c]. M = K2 · Jd⁻¹ · K2⁻¹ written out (K2 = [fx s; 0 fy],
    // K2⁻¹ = [p q; 0 r]) with one division.
    const double inv = 1.0 / (j00 * j11 - j01 * j01);
    const double a = j11 * inv, b = -j01 * inv, c = j00 * inv;
    const double f_x = k2_(0, 0), sk = k2_(0, 1), f_y = k2_(1, 1);
    const double p = k2_inv_(0, 0), q = k2_inv_(0, 1), r = k2_inv_(1, 1);
    const double u0 = f_x * a + sk * b, u1 = f_x * b + sk * c;  // first row of K2 · Jd⁻¹
    const double m00 = u0 * p, m01 = u0 * q + u1 * r;
    const double m10 = f_y * b * p, m11 = f_y * (b * q + c * r);
    *jacobian_inv_t << m00, m10, m01, m11;  // Mᵀ
  }
  return n;
}

inline void CandidateTriangulator::distortionJacobian(const Eigen::Vector2d& n, double* j00, double* j01, double* j11) const {
  const auto& D = camera_.D();
  const double k1 = D[0], k2 = D[1], p1 = D[2], p2 = D[3], k3 = D[4];
  const double x = n.x(), y = n.y();
  const double r2 = x * x + y * y;
  const double radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
  const double dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);  // d radial / d r²
  *j00 = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x;
  *j01 = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y;
  *j11 = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x;
}

// Newton on distort(n) = target (distorted normalised coordinates), stopping after a step shorter
// than `tolerance` (the error left is then about the step squared).
Eigen::Vector2d CandidateTriangulator::newtonUndistort(const Eigen::Vector2d& target, Eigen::Vector2d start, double tolerance,
                                                       Eigen::Matrix2d* jacobian) const {
  const auto& D = camera_.D();
  const double k1 = D[0], k2 = D[1], p1 = D[2], p2 = D[3], k3 = D[4];
  const double xd = target.x(), yd = target.y();
  double x = start.x(), y = start.y();
  double j00 = 1.0, j01 = 0.0, j10 = 0.0, j11 = 1.0;
  const double tol2 = tolerance * tolerance;
  for (int iter = 0; iter < 12; ++iter) {
    const double r2 = x * x + y * y;
    const double radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
    const double fx = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - xd;
    const double fy = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - yd;
    distortionJacobian({x, y}, &j00, &j01, &j11);
    j10 = j01;
    const double det = j00 * j11 - j01 * j10;
    if (!(std::abs(det) > 1e-12)) break;
    const double inv = 1.0 / det;
    const double dx = (j11 * fx - j01 * fy) * inv;
    const double dy = (-j10 * fx + j00 * fy) * inv;
    x -= dx;
    y -= dy;
    if (dx * dx + dy * dy < tol2) break;
  }
  if (jacobian) {
    // d(distorted px)/d(ideal px) = K2 · J · K2⁻¹ with K2 = [fx s; 0 fy].
    Eigen::Matrix2d J;
    J << j00, j01, j10, j11;
    *jacobian = k2_ * J * k2_inv_;
  }
  return {x, y};
}

inline bool CandidateTriangulator::pencilKey(const MirrorGeometry& g, const Eigen::Vector2d& u, double* key) const {
  if (!g.epipole_finite) {
    *key = u.dot(g.axis_perp);
    return true;
  }
  return pencilKeyOfDirection(g, u - g.epipole, key);
}

inline bool CandidateTriangulator::pencilKeyOfDirection(const MirrorGeometry& g, const Eigen::Vector2d& r, double* key) {
  const double along = r.dot(g.axis);
  // Within ±84° of the axis: the tangent is monotone and well conditioned there.
  if (!(along > 0.0) || !(along * along > 0.01 * r.squaredNorm())) return false;
  *key = r.dot(g.axis_perp) / along;
  return true;
}

bool CandidateTriangulator::boxInterval(const Eigen::Vector3d& p, double* s_min, double* s_max) const {
  // Inside the (widened) face box: s·p within [min, max] per axis (p.z = 1).
  double lo = std::max(1e-6, search_box_.min.z()), hi = std::min(1e3, search_box_.max.z());
  for (int i = 0; i < 2; ++i) {
    if (std::abs(p[i]) < 1e-15) {
      if (search_box_.min[i] > 0.0 || search_box_.max[i] < 0.0) return false;
      continue;
    }
    const double inv = 1.0 / p[i];
    double a = search_box_.min[i] * inv, b = search_box_.max[i] * inv;
    if (a > b) std::swap(a, b);
    lo = std::max(lo, a);
    hi = std::min(hi, b);
  }
  *s_min = lo;
  *s_max = hi;
  return lo < hi;
}

bool CandidateTriangulator::clipRay(const MirrorGeometry& g, const Eigen::Vector3d& p, double* s_min, double* s_max) const {
  double lo = *s_min, hi = *s_max;
  if (!(lo < hi)) return false;
  const double np = g.normal.dot(p);
  const double d = g.distance;
  // In front of the mirror: s·np + d > 0.
  clipLinear(-np, -d + 1e-9, &lo, &hi);
  // The virtual point X'(s) = s·R p + o' in front of the camera.
  const Eigen::Vector3d Rp = p - 2.0 * np * g.normal;
  clipLinear(-Rp.z(), -g.virtual_centre.z() + 1e-6, &lo, &hi);
  // The reflection point h(s) (where the camera ray to X'(s) meets the plane) inside the finite
  // mirror: h(s) - c = (α s + β) / (s np + 2d) along each rectangle axis, with s np + 2d > 0.
  const Eigen::Vector3d lin = np * g.virtual_centre + d * p - np * g.centre;
  const Eigen::Vector3d cst = d * (g.virtual_centre - 2.0 * g.centre);
  const Eigen::Vector3d* axes[2] = {&g.axis_u, &g.axis_v};
  const double halves[2] = {g.half_width, g.half_height};
  for (int k = 0; k < 2; ++k) {
    if (!std::isfinite(halves[k])) continue;
    const double alpha = axes[k]->dot(lin), beta = axes[k]->dot(cst);
    clipLinear(alpha - halves[k] * np, beta - 2.0 * d * halves[k], &lo, &hi);
    clipLinear(-alpha - halves[k] * np, -beta - 2.0 * d * halves[k], &lo, &hi);
  }
  if (!(lo < hi)) return false;
  *s_min = lo;
  *s_max = hi;
  return true;
}

bool CandidateTriangulator::bandSegment(int side, const Eigen::Vector2d& n, Eigen::Vector2d* a, Eigen::Vector2d* b) const {
  double s0 = 0.0, s1 = 0.0;
  if (!boxInterval({n.x(), n.y(), 1.0}, &s0, &s1)) return false;
  return bandSegment(side, n, s0, s1, a, b);
}

bool CandidateTriangulator::bandSegment(int side, const Eigen::Vector2d& n, double s0, double s1, Eigen::Vector2d* a,
                                        Eigen::Vector2d* b) const {
  const MirrorGeometry& g = geometry_[side];
  const Eigen::Vector3d p(n.x(), n.y(), 1.0);
  if (!clipRay(g, p, &s0, &s1)) return false;
  const Eigen::Vector3d Rp = p - 2.0 * g.normal.dot(p) * g.normal;
  *a = idealOf(s0 * Rp + g.virtual_centre);
  *b = idealOf(s1 * Rp + g.virtual_centre);
  return true;
}

inline std::size_t CandidateTriangulator::cellOf(int side, std::uint8_t colour, double key) const {
  const double x = (key - key_min_[side]) * bin_scale_[side];
  const int bins = bins_[side];
  const int bin = x > 0.0 ? (x < bins ? static_cast<int>(x) : bins - 1) : 0;  // NaN -> 0
  return static_cast<std::size_t>(colour) * bins + static_cast<std::size_t>(bin);
}

template <typename Visit>
void CandidateTriangulator::forEachInBand(int side, const Eigen::Vector3d& p, double s_ref, std::uint8_t colour, double depth_lo,
                                          double depth_hi, Visit&& visit) {
  const std::vector<std::int32_t>& cells = cell_start_[side];
  const int bins = bins_[side];
  const std::size_t colour_cells = static_cast<std::size_t>(colour) * bins;
  const std::int32_t loose_begin = loose_begin_[side], loose_end = loose_end_[side];
  if (cells[colour_cells] == cells[colour_cells + bins] && loose_begin == loose_end) return;
  const MirrorGeometry& g = geometry_[side];
  // One point of the mirrored epipolar line: the mirror image of the ray's point at depth s_ref.
  // The line runs through it and the epipole. Its ends need not be found: a blob seen in the
  // mirror was reflected inside the mirror's extent, and the pair's point is checked against the
  // face box and the mirror plane after triangulation.
  const Eigen::Vector3d reflected = p - 2.0 * g.normal.dot(p) * g.normal;  // X'(s) = s·reflected + o'
  const Eigen::Vector3d image = s_ref * reflected + g.virtual_centre;
  if (!(image.z() > 1e-9)) return;
  const double k = options_.band_px;
  const double k2 = k * k;
  const double h = k * ideal_per_distorted_max_;  // conservative half-width in ideal pixels
  // With a depth gate, only the part of the line its depths map to, widened by h (a blob within h
  // of the line is within h of it along the axis too).
  double along_lo = -kInf, along_hi = kInf;
  if (std::isfinite(depth_lo)) {
    const Eigen::Vector3d near = depth_lo * reflected + g.virtual_centre, far = depth_hi * reflected + g.virtual_centre;
    if (near.z() > 1e-9 && far.z() > 1e-9) {
      const double a = alongOf(g, idealOf(near)), b = alongOf(g, idealOf(far));
      along_lo = std::min(a, b) - h;
      along_hi = std::max(a, b) + h;
    }
  }
  // The band test below is homogeneous in the line's normal, which therefore needs no length.
  Eigen::Vector2d origin, normal;  // a point of the line (ideal px) and a normal of any length
  double key_q = 0.0, half_window = h;
  bool windowed = false;
  if (g.epipole_finite) {
    // The line runs through the epipole e and the image u of `image`; z·(u − e) needs no division.
    const Eigen::Vector2d direction(k2_(0, 0) * image.x() + k2_(0, 1) * image.y() + (camera_.cx() - g.epipole.x()) * image.z(),
                                    k2_(1, 1) * image.y() + (camera_.cy() - g.epipole.y()) * image.z());
    origin = g.epipole;
    normal = perp(direction);
    // A point at distance δ from the line of pencil coordinate κ, at distance A from the epipole
    // along the axis, has the coordinate κ ± δ·√(1 + κ²) / A (√(1 + κ²) ≤ 1 + κ²/2); A is at
    // least the frame's smallest.
    if (inv_min_along_[side] > 0.0 && pencilKeyOfDirection(g, direction, &key_q)) {
      windowed = true;
      half_window = h * (1.0 + 0.5 * key_q * key_q) * inv_min_along_[side];
    }
  } else {
    origin = idealOf(image);
    normal = g.axis_perp;  // lines along g.axis
    key_q = origin.dot(g.axis_perp);
    windowed = true;
  }

  const MirrorBlob* const blobs = mirror_blobs_[side].data();
  auto test = [&](std::int32_t i) {
    const MirrorBlob& m = blobs[i];
    ++stats_.band_tests;
    const double r = (m.ideal - origin).dot(normal);
    // Distance in the distorted image = |r| / |J⁻ᵀ n̂| (both scale with the normal's length).
    const Eigen::Vector2d gn = m.jacobian_inv_t * normal;
    if (r * r <= k2 * gn.squaredNorm()) visit(i);
  };
  // The cells of [first_cell, last_cell], in each only the blobs with `along` in the window.
  const bool along_window = along_lo > -kInf || along_hi < kInf;
  auto scan = [&](std::size_t first_cell, std::size_t last_cell, auto&& consider) {
    if (!along_window) {
      for (std::int32_t i = cells[first_cell]; i < cells[last_cell + 1]; ++i) consider(i);
      return;
    }
    for (std::size_t c = first_cell; c <= last_cell; ++c) {
      const MirrorBlob* end = blobs + cells[c + 1];
      const MirrorBlob* it =
          std::lower_bound(blobs + cells[c], end, along_lo, [](const MirrorBlob& m, double a) { return m.along < a; });
      for (; it != end && it->along <= along_hi; ++it) consider(static_cast<std::int32_t>(it - blobs));
    }
  };
  if (windowed) {
    const double key_lo = key_q - half_window, key_hi = key_q + half_window;
    scan(cellOf(side, colour, key_lo), cellOf(side, colour, key_hi), [&](std::int32_t i) {
      if (blobs[i].key >= key_lo && blobs[i].key <= key_hi) test(i);
    });
  } else {
    scan(colour_cells, colour_cells + bins - 1, test);
  }
  for (std::int32_t i = loose_begin; i < loose_end; ++i) {
    if (blobs[i].colour == colour) test(i);
  }
}

void CandidateTriangulator::prepareMirrorBlobs(const BlobFrame& frame, int colours, bool sort_along) {
  // Undistort, reflect and key each mirror blob, in frame order; the key range and the smallest
  // distance from the epipole on the way. Blobs without a finite undistorted position are dropped.
  std::array<double, 2> min_along = {kInf, kInf}, key_min = {kInf, kInf}, key_max = {-kInf, -kInf};
  mirror_count_ = {0, 0};
  for (std::vector<MirrorBlob>& blobs : frame_order_) {
    if (blobs.size() < frame.blobs.size()) blobs.resize(frame.blobs.size());
  }
  for (std::size_t i = 0; i < frame.blobs.size(); ++i) {
    const Blob& blob = frame.blobs[i];
    if (blob.view != View::LeftMirror && blob.view != View::RightMirror) continue;
    const int side = blob.view == View::LeftMirror ? 0 : 1;
    ++stats_.mirror_blobs[side];
    MirrorBlob& m = frame_order_[side][mirror_count_[side]];
    const MirrorGeometry& g = geometry_[side];
    const Eigen::Vector2d n = undistortBlob({blob.x, blob.y}, &m.jacobian_inv_t);
    if (!n.allFinite()) continue;
    ++mirror_count_[side];
    m.ideal = camera_.normalisedToIdealPixel(n);
    m.ray_direction = unit(mirror(side).reflectDirection(Eigen::Vector3d(n.x(), n.y(), 1.0)));
    m.direction_dot_centre = m.ray_direction.dot(g.virtual_centre);
    m.index = static_cast<std::int32_t>(i);
    m.colour = blob.colour_class;
    if (!pencilKey(g, m.ideal, &m.key)) {
      m.key = -kInf;
      continue;
    }
    m.along = alongOf(g, m.ideal);
    min_along[side] = std::min(min_along[side], m.along);
    key_min[side] = std::min(key_min[side], m.key);
    key_max[side] = std::max(key_max[side], m.key);
  }
  // Keyed blobs into (colour, pencil-coordinate bin) cells by a counting sort (stable: frame order
  // within a cell), then the blobs without a key, which every band query tests.
  for (int side = 0; side < 2; ++side) {
    const std::vector<MirrorBlob>& blobs = frame_order_[side];
    const std::int32_t count = mirror_count_[side];
    // A few blobs of a colour per bin, so that a band query reads few blobs beyond its own however
    // many markers there are.
    bins_[side] = std::clamp(count / (4 * std::max(1, colours)), kMinBins, kMaxBins);
    const int bins = bins_[side];
    const std::size_t num_cells = static_cast<std::size_t>(colours) * bins;
    inv_min_along_[side] = 1.0 / min_along[side];  // 0 when no blob has a pencil coordinate
    key_min_[side] = key_min[side];
    bin_scale_[side] = key_max[side] > key_min[side] ? (bins - 1e-9) / (key_max[side] - key_min[side]) : 0.0;
    std::vector<std::int32_t>& cells = cell_start_[side];
    if (cells.size() < num_cells + 1) cells.resize(num_cells + 1);
    std::fill(cells.begin(), cells.begin() + num_cells + 1, 0);
    if (blob_cell_.size() < static_cast<std::size_t>(count)) blob_cell_.resize(count);
    for (std::int32_t i = 0; i < count; ++i) {
      blob_cell_[i] = blobs[i].key != -kInf ? static_cast<std::int32_t>(cellOf(side, blobs[i].colour, blobs[i].key)) : -1;
      if (blob_cell_[i] >= 0) ++cells[blob_cell_[i] + 1];
    }
    for (std::size_t c = 0; c < num_cells; ++c) cells[c + 1] += cells[c];
    std::vector<MirrorBlob>& sorted = mirror_blobs_[side];
    if (sorted.size() < static_cast<std::size_t>(count)) sorted.resize(count);
    cell_fill_.assign(cells.begin(), cells.begin() + num_cells);
    std::int32_t loose = cells[num_cells];
    loose_begin_[side] = loose;
    for (std::int32_t i = 0; i < count; ++i) sorted[blob_cell_[i] >= 0 ? cell_fill_[blob_cell_[i]]++ : loose++] = blobs[i];
    loose_end_[side] = loose;
    for (std::size_t c = 0; sort_along && c < num_cells; ++c) {
      if (cells[c + 1] - cells[c] < 2) continue;
      std::sort(sorted.begin() + cells[c], sorted.begin() + cells[c + 1],
                [](const MirrorBlob& a, const MirrorBlob& b) { return a.along < b.along; });
    }
    stats_.unbucketed_blobs += loose - loose_begin_[side];
  }
}

void CandidateTriangulator::triangulate(const BlobFrame& frame, CandidateFrame& out) {
  out.stamp = frame.stamp;
  out.frame = frame.frame;
  out.candidates.clear();
  stats_ = TriangulationStats();
  // Cells only up to the largest colour class present.
  int colours = 0;
  for (const Blob& blob : frame.blobs) colours = std::max(colours, blob.colour_class + 1);
  // The prior gates only the frames that follow it closely; a frame at or before it (time went
  // back) makes it meaningless.
  if (prior_points_ > 0 && !(frame.stamp > prior_stamp_)) clearDepthPrior();
  const bool gate = prior_points_ > 0 && frame.stamp - prior_stamp_ <= options_.depth_gate_max_age;
  stats_.depth_gate = gate;
  if (gate) {
    const double dt = frame.stamp - prior_stamp_;
    gate_half_width_ = options_.depth_gate_margin + options_.depth_gate_face_speed * dt;
    stats_.depth_gate_half_width = gate_half_width_;
    buildGate(dt);
  }
  prepareMirrorBlobs(frame, colours, gate);
  blob_ray_.resize(frame.blobs.size());

  const double consistency_px = options_.three_view_max_px > 0.0 ? options_.three_view_max_px : options_.band_px;
  // (8 ε)², ε the allowed angular residual of a 3-ray candidate.
  const double angle2 = (consistency_px / focal_) * (consistency_px / focal_);
  const double s_ref = 0.5 * (search_box_.min.z() + search_box_.max.z());
  const double prefilter2 = 64.0 * angle2;
  for (std::size_t fi = 0; fi < frame.blobs.size(); ++fi) {
    const Blob& blob = frame.blobs[fi];
    if (blob.view != View::Frontal) continue;
    ++stats_.frontal_blobs;
    const Eigen::Vector2d n = undistortBlob({blob.x, blob.y}, nullptr);
    if (!n.allFinite()) {
      blob_ray_[fi].direction = Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN());
      continue;
    }
    const Ray front = frontalRay(n);
    blob_ray_[fi] = front;
    const Eigen::Vector3d p(n.x(), n.y(), 1.0);
    // Depth interval of the pair points (depth s = z, as p.z = 1); unbounded without a gate.
    double gate_lo = -kInf, gate_hi = kInf;
    if (gate && gateInterval(camera_.normalisedToIdealPixel(n), &gate_lo, &gate_hi)) ++stats_.gated_frontal_blobs;
    const double front_dot_centre[2] = {front.direction.dot(geometry_[0].virtual_centre),
                                        front.direction.dot(geometry_[1].virtual_centre)};
    for (int side = 0; side < 2; ++side) {
      partners_[side].clear();
      // Any depth near the face gives a point of the line; a ray missing the face box yields pairs
      // that the box check drops.
      forEachInBand(side, p, s_ref, blob.colour_class, gate_lo, gate_hi, [&](std::int32_t mi) {
        const MirrorBlob& m = mirror_blobs_[side][mi];
        ++stats_.in_band_pairs;
        Eigen::Vector3d X;
        double rms = 0.0;
        if (!triangulateFrontMirror(front.direction, front_dot_centre[side], m.ray_direction, m.direction_dot_centre,
                                    geometry_[side].virtual_centre, &X, &rms)) {
          return;
        }
        // In front of the mirror (a point behind it is not seen in it).
        if (!(geometry_[side].normal.dot(X) + geometry_[side].distance > 0.0)) return;
        // Outside the gate: neither a candidate nor a partner of a 3-ray one.
        if (!(X.z() >= gate_lo && X.z() <= gate_hi)) {
          ++stats_.outside_depth_gate;
          return;
        }
        partners_[side].push_back({mi, X});
        if (!search_box_.contains(X)) {
          ++stats_.outside_face_box;
          return;
        }
        Candidate& c = out.candidates.emplace_back();
        c.position = X;
        c.colour_class = blob.colour_class;
        c.mirrors = side == 0 ? kMirrorLeftBit : kMirrorRightBit;
        c.frontal_blob = static_cast<std::int32_t>(fi);
        (side == 0 ? c.left_blob : c.right_blob) = m.index;
        c.residual = rms;
        ++stats_.two_view;
      });
    }
    if (!options_.three_view) continue;
    for (const Partner& l : partners_[0]) {
      // Cheap rejection first. When the three rays are consistent (each within ε of the point), the
      // right ray passes the front-left point within (1 + 1/sin(θ/2))·ε, θ the angle between the
      // frontal and left rays: under 8ε for views over 17° apart (measured: at most 3.4ε).
      const Eigen::Vector3d v = l.point - geometry_[1].virtual_centre;
      const double v2 = v.squaredNorm();
      for (const Partner& r : partners_[1]) {
        const Eigen::Vector3d& right_direction = mirror_blobs_[1][r.mirror_blob].ray_direction;
        const double along = v.dot(right_direction);
        const double miss2 = v2 - along * along;
        if (!(along > 0.0) || miss2 > prefilter2 * along * along) continue;
        const Ray rays[3] = {front,
                             {geometry_[0].virtual_centre, mirror_blobs_[0][l.mirror_blob].ray_direction},
                             {geometry_[1].virtual_centre, right_direction}};
        Eigen::Vector3d X;
        if (!solveWeighted3(rays, 0.5 * (l.point + r.point), &X)) continue;
        // Every ray in front and within the angle consistency_px / focal of X (squared, no division).
        double sum = 0.0;
        bool consistent = true;
        for (const Ray& ray : rays) {
          const Eigen::Vector3d w = X - ray.origin;
          const double range = ray.direction.dot(w);
          const double dist2 = w.squaredNorm() - range * range;
          consistent = consistent && range > 0.0 && dist2 <= angle2 * range * range;
          sum += std::max(0.0, dist2);
        }
        if (!consistent) continue;
        const double rms = std::sqrt(sum / 3.0);
        if (!search_box_.contains(X)) continue;
        Candidate& c = out.candidates.emplace_back();
        c.position = X;
        c.colour_class = blob.colour_class;
        c.mirrors = kMirrorLeftBit | kMirrorRightBit;
        c.frontal_blob = static_cast<std::int32_t>(fi);
        c.left_blob = mirror_blobs_[0][l.mirror_blob].index;
        c.right_blob = mirror_blobs_[1][r.mirror_blob].index;
        c.residual = rms;
        ++stats_.three_view;
      }
    }
  }
  collectUnusedRays(frame, out);
}

void CandidateTriangulator::collectUnusedRays(const BlobFrame& frame, CandidateFrame& out) {
  // -1: no ray (not undistorted); 0: a ray (blob_ray_), unused so far; 1: used by a candidate.
  blob_use_.assign(frame.blobs.size(), -1);
  for (std::size_t i = 0; i < frame.blobs.size(); ++i) {
    if (frame.blobs[i].view == View::Frontal && blob_ray_[i].direction.allFinite()) blob_use_[i] = 0;
  }
  // Mirror blobs' reflected rays, by blob index (a blob is in at most one mirror).
  for (int side = 0; side < 2; ++side) {
    for (std::int32_t k = 0; k < mirror_count_[side]; ++k) {
      const MirrorBlob& m = frame_order_[side][k];
      blob_ray_[m.index] = {geometry_[side].virtual_centre, m.ray_direction};
      blob_use_[m.index] = 0;
    }
  }
  for (const Candidate& c : out.candidates) {
    for (const std::int32_t b : {c.frontal_blob, c.left_blob, c.right_blob}) {
      if (b >= 0) blob_use_[b] = 1;
    }
  }
  out.rays.clear();
  for (std::size_t i = 0; i < frame.blobs.size(); ++i) {
    if (blob_use_[i] != 0) continue;
    const Blob& blob = frame.blobs[i];
    BlobRay& r = out.rays.emplace_back();
    r.origin = blob_ray_[i].origin;
    r.direction = blob_ray_[i].direction;
    r.colour_class = blob.colour_class;
    r.view = blob.view;
    r.blob = static_cast<std::int32_t>(i);
  }
  stats_.unused_rays = static_cast<int>(out.rays.size());
}

}  // namespace core
}  // namespace mirror_mocap
