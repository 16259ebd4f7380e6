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

// The two closest points of two rays (unit directions) and their ranges along the rays; false when
// nearly parallel.
inline bool closestPoints(const Ray& r1, const Ray& r2, Eigen::Vector3d* p1, Eigen::Vector3d* p2, double* t1,
                          double* t2) {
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
  for (int i = 0; i < 3; ++i) {
    const Eigen::Vector3d& d = rays[i].direction;
    const Eigen::Vector3d& o = rays[i].origin;
    const double range = d.dot(guess - o);
    const double w = range > 1e-9 ? 1.0 / (range * range) : 1.0;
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

inline void residuals(const Ray* rays, int n, const Eigen::Vector3d& point, double* rms, double* max_angle,
                      bool* in_front) {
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
    throw std::invalid_argument("face_box_margin must be non-negative and finite, got " +
                                std::to_string(o.face_box_margin));
  }
}

Ray frontalRay(const Eigen::Vector2d& n) {
  Ray r;
  r.direction = Eigen::Vector3d(n.x(), n.y(), 1.0).normalized();
  return r;
}

Ray mirrorRay(const MirrorPlane& mirror, const Eigen::Vector2d& n) {
  // The camera ray towards the virtual image, reflected: it passes through the reflection of the
  // camera centre with the reflected direction.
  Ray r;
  r.origin = -2.0 * mirror.distance() * mirror.normal();
  r.direction = mirror.reflectDirection(Eigen::Vector3d(n.x(), n.y(), 1.0)).normalized();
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

CandidateTriangulator::CandidateTriangulator(const CameraModel& camera, const MirrorPlane& left,
                                             const MirrorPlane& right, const Box3& face_box,
                                             const TriangulationOptions& options)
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

  if (camera_.hasDistortion()) {
    // Grid nodes from one step outside the image to one beyond: exact (full Newton) values.
    grid_cols_ = camera_.width() / kGridStep + 3;
    grid_rows_ = camera_.height() / kGridStep + 3;
    std::vector<Eigen::Vector2d> grid(static_cast<std::size_t>(grid_cols_) * grid_rows_);
    for (int r = 0; r < grid_rows_; ++r) {
      for (int c = 0; c < grid_cols_; ++c) {
        grid[r * grid_cols_ + c] = undistort({(c - 1.0) * kGridStep, (r - 1.0) * kGridStep});
      }
    }
    grid_.swap(grid);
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
}

Eigen::Vector2d CandidateTriangulator::idealOf(const Eigen::Vector3d& p) const {
  return camera_.normalisedToIdealPixel(p.head<2>() / p.z());
}

Eigen::Vector2d CandidateTriangulator::undistort(const Eigen::Vector2d& pixel, Eigen::Matrix2d* jacobian) const {
  const double yd = (pixel.y() - camera_.cy()) / camera_.fy();
  const double xd = (pixel.x() - camera_.cx() - camera_.K()[1] * yd) / camera_.fx();
  if (!grid_.empty()) {
    // Bilinear start from the grid (pixel (0,0) is grid node (1,1)): within ~1e-6 of the solution,
    // so that the first Newton step lands within ~1e-12.
    const double gx = pixel.x() / kGridStep + 1.0, gy = pixel.y() / kGridStep + 1.0;
    if (gx >= 0.0 && gy >= 0.0 && gx < grid_cols_ - 1 && gy < grid_rows_ - 1) {
      const int ix = static_cast<int>(gx), iy = static_cast<int>(gy);
      const double fx = gx - ix, fy = gy - iy;
      const Eigen::Vector2d* row0 = &grid_[iy * grid_cols_ + ix];
      const Eigen::Vector2d* row1 = row0 + grid_cols_;
      const Eigen::Vector2d start =
          (1.0 - fy) * ((1.0 - fx) * row0[0] + fx * row0[1]) + fy * ((1.0 - fx) * row1[0] + fx * row1[1]);
      return newtonUndistort({xd, yd}, start, 1e-5, jacobian);
    }
  }
  // Start from the radial inverse to first order.
  const auto& D = camera_.D();
  const double rd2 = xd * xd + yd * yd;
  const double start = 1.0 / (1.0 + rd2 * (D[0] + rd2 * (D[1] + rd2 * D[4])));
  const double f = std::isfinite(start) && start > 0.0 ? start : 1.0;
  return newtonUndistort({xd, yd}, {xd * f, yd * f}, 1e-12, jacobian);
}

// Newton on distort(n) = target (distorted normalised coordinates), stopping after a step shorter
// than `tolerance` (the error left is then about the step squared).
Eigen::Vector2d CandidateTriangulator::newtonUndistort(const Eigen::Vector2d& target, Eigen::Vector2d start,
                                                       double tolerance, Eigen::Matrix2d* jacobian) const {
  const auto& D = camera_.D();
  const double k1 = D[0], k2 = D[1], p1 = D[2], p2 = D[3], k3 = D[4];
  const double xd = target.x(), yd = target.y();
  double x = start.x(), y = start.y();
  double j00 = 1.0, j01 = 0.0, j10 = 0.0, j11 = 1.0;
  const double tol2 = tolerance * tolerance;
  for (int iter = 0; iter < 12; ++iter) {
    const double r2 = x * x + y * y;
    const double radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
    const double dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2);  // d radial / d r²
    const double fx = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - xd;
    const double fy = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - yd;
    j00 = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x;
    j01 = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y;
    j10 = j01;
    j11 = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x;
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

bool CandidateTriangulator::pencilKey(const MirrorGeometry& g, const Eigen::Vector2d& u, double* key) const {
  if (!g.epipole_finite) {
    *key = u.dot(g.axis_perp);
    return true;
  }
  const Eigen::Vector2d r = u - g.epipole;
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

bool CandidateTriangulator::clipRay(const MirrorGeometry& g, const Eigen::Vector3d& p, double* s_min,
                                    double* s_max) const {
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

bool CandidateTriangulator::bandSegment(int side, const Eigen::Vector2d& n, Eigen::Vector2d* a,
                                        Eigen::Vector2d* b) const {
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

void CandidateTriangulator::findPartners(int side, const Eigen::Vector2d& n, double s0, double s1,
                                         std::uint8_t colour, std::vector<std::int32_t>* hits) {
  hits->clear();
  const std::vector<MirrorBlob>& blobs = mirror_blobs_[side];
  const std::int32_t begin = colour_start_[side][colour], end = colour_start_[side][colour + 1];
  const std::vector<std::int32_t>& loose = unbucketed_[side];
  if (begin == end && loose.empty()) return;
  Eigen::Vector2d a, b;
  if (!bandSegment(side, n, s0, s1, &a, &b)) return;
  const double k = options_.band_px;
  const double k2 = k * k;
  const double h = k * ideal_per_distorted_max_;  // conservative half-width in ideal pixels
  Eigen::Vector2d along = b - a;
  const double length = along.norm();
  along = length > 1e-9 ? Eigen::Vector2d(along / length) : Eigen::Vector2d(geometry_[side].axis);
  const Eigen::Vector2d normal = perp(along);

  auto test = [&](std::int32_t i) {
    const MirrorBlob& m = blobs[i];
    ++stats_.band_tests;
    const Eigen::Vector2d w = m.ideal - a;
    const double t = w.dot(along);
    if (t < -h || t > length + h) return;
    const double r = w.dot(normal);
    // Distance in the distorted image = |r| / |J⁻ᵀ n̂|.
    const Eigen::Vector2d gn = m.jacobian_inv_t * normal;
    if (r * r <= k2 * gn.squaredNorm()) hits->push_back(i);
  };

  // The window of pencil coordinates covered by the band's bounding rectangle. Its sides run along
  // a line through the epipole, so its widest angles there are at the two corners nearest the
  // epipole; for an epipole at infinity (parallel lines) all four corners are looked at.
  const MirrorGeometry& g = geometry_[side];
  Eigen::Vector2d corners[4];
  int num_corners = 4;
  if (g.epipole_finite) {
    const bool a_near = (a - g.epipole).dot(g.axis) <= (b - g.epipole).dot(g.axis);
    const Eigen::Vector2d near = a_near ? Eigen::Vector2d(a - h * along) : Eigen::Vector2d(b + h * along);
    corners[0] = near + h * normal;
    corners[1] = near - h * normal;
    num_corners = 2;
  } else {
    corners[0] = a - h * along + h * normal;
    corners[1] = a - h * along - h * normal;
    corners[2] = b + h * along + h * normal;
    corners[3] = b + h * along - h * normal;
  }
  double key_lo = kInf, key_hi = -kInf;
  bool windowed = true;
  for (int k = 0; k < num_corners; ++k) {
    double key = 0.0;
    if (!pencilKey(g, corners[k], &key)) {
      windowed = false;
      break;
    }
    key_lo = std::min(key_lo, key);
    key_hi = std::max(key_hi, key);
  }
  if (windowed) {
    // Branch-free lower bound (the comparisons are unpredictable).
    const SortKey* first = sorted_[side].data() + begin;
    const SortKey* const last = sorted_[side].data() + end;
    for (std::int32_t n = end - begin; n > 1;) {
      const std::int32_t half = n / 2;
      first = first[half - 1].key < key_lo ? first + half : first;
      n -= half;
    }
    if (first != last && first->key < key_lo) ++first;
    for (; first != last && first->key <= key_hi; ++first) test(first->blob);
  } else {
    for (std::int32_t i = begin; i < end; ++i) {
      if (blobs[i].key != -kInf) test(i);
    }
  }
  for (std::int32_t i : loose) {
    if (blobs[i].colour == colour) test(i);
  }
}

void CandidateTriangulator::triangulate(const BlobFrame& frame, CandidateFrame& out) {
  out.stamp = frame.stamp;
  out.frame = frame.frame;
  out.candidates.clear();
  stats_ = TriangulationStats();

  // Mirror blobs: undistort, key, bucket by colour (counting sort), then sort each bucket by key.
  // Colour buckets only up to the largest class present; the blob arrays only grow (their
  // elements are all overwritten), so that a frame allocates and clears nothing.
  int colours = 0;
  for (const Blob& blob : frame.blobs) colours = std::max(colours, blob.colour_class + 1);
  std::array<std::array<std::int32_t, 257>, 2>& start = colour_start_;
  for (int side = 0; side < 2; ++side) {
    unbucketed_[side].clear();
    std::fill(start[side].begin(), start[side].begin() + colours + 1, 0);
  }
  for (const Blob& blob : frame.blobs) {
    if (blob.view == View::LeftMirror) ++start[0][blob.colour_class + 1];
    if (blob.view == View::RightMirror) ++start[1][blob.colour_class + 1];
  }
  std::array<std::array<std::int32_t, 256>, 2> fill;
  for (int side = 0; side < 2; ++side) {
    for (int c = 0; c < colours; ++c) start[side][c + 1] += start[side][c];
    for (int c = 0; c < colours; ++c) fill[side][c] = start[side][c];
    mirror_count_[side] = start[side][colours];
    if (mirror_blobs_[side].size() < static_cast<std::size_t>(mirror_count_[side])) mirror_blobs_[side].resize(mirror_count_[side]);
    stats_.mirror_blobs[side] = mirror_count_[side];
  }
  for (std::size_t i = 0; i < frame.blobs.size(); ++i) {
    const Blob& blob = frame.blobs[i];
    if (blob.view == View::Frontal) {
      ++stats_.frontal_blobs;
      continue;
    }
    const int side = blob.view == View::LeftMirror ? 0 : 1;
    if (blob.view != View::LeftMirror && blob.view != View::RightMirror) continue;
    MirrorBlob& m = mirror_blobs_[side][fill[side][blob.colour_class]++];
    Eigen::Matrix2d J;
    m.normalised = undistort({blob.x, blob.y}, &J);
    m.ideal = camera_.normalisedToIdealPixel(m.normalised);
    m.jacobian_inv_t = J.inverse().transpose();
    m.ray_direction = mirror(side).reflectDirection(Eigen::Vector3d(m.normalised.x(), m.normalised.y(), 1.0)).normalized();
    m.index = static_cast<std::int32_t>(i);
    m.colour = blob.colour_class;
    if (!m.normalised.allFinite() || !pencilKey(geometry_[side], m.ideal, &m.key)) m.key = -kInf;
  }
  for (int side = 0; side < 2; ++side) {
    const std::vector<MirrorBlob>& blobs = mirror_blobs_[side];
    const std::int32_t count = mirror_count_[side];
    std::vector<SortKey>& keys = sorted_[side];
    keys.resize(count);
    for (std::int32_t i = 0; i < count; ++i) keys[i] = {blobs[i].key, i};
    for (int c = 0; c < colours; ++c) {
      const std::int32_t b = start[side][c], e = start[side][c + 1];
      if (e - b > 1) {
        std::sort(keys.begin() + b, keys.begin() + e, [](const SortKey& x, const SortKey& y) { return x.key < y.key; });
      }
    }
    // Blobs without a pencil coordinate (key -inf, sorted first) are tested against every band.
    for (std::int32_t i = 0; i < count; ++i) {
      if (blobs[i].key == -kInf && blobs[i].normalised.allFinite()) unbucketed_[side].push_back(i);
    }
    stats_.unbucketed_blobs += static_cast<int>(unbucketed_[side].size());
  }

  const double consistency_px = options_.three_view_max_px > 0.0 ? options_.three_view_max_px : options_.band_px;
  for (std::size_t fi = 0; fi < frame.blobs.size(); ++fi) {
    const Blob& blob = frame.blobs[fi];
    if (blob.view != View::Frontal) continue;
    const Eigen::Vector2d n = undistort({blob.x, blob.y});
    if (!n.allFinite()) continue;
    const Ray front = frontalRay(n);
    double s0 = 0.0, s1 = 0.0;
    if (!boxInterval({n.x(), n.y(), 1.0}, &s0, &s1)) continue;
    for (int side = 0; side < 2; ++side) {
      partners_[side].clear();
      findPartners(side, n, s0, s1, blob.colour_class, &hits_[side]);
      for (std::int32_t mi : hits_[side]) {
        const MirrorBlob& m = mirror_blobs_[side][mi];
        ++stats_.in_band_pairs;
        Ray reflected;
        reflected.origin = geometry_[side].virtual_centre;
        reflected.direction = m.ray_direction;
        Eigen::Vector3d X;
        double rms = 0.0;
        if (!triangulateTwo(front, reflected, &X, &rms, nullptr)) continue;
        partners_[side].push_back({mi, X});
        if (!search_box_.contains(X)) {
          ++stats_.outside_face_box;
          continue;
        }
        Candidate c;
        c.position = X;
        c.colour_class = blob.colour_class;
        c.mirrors = side == 0 ? kMirrorLeftBit : kMirrorRightBit;
        c.frontal_blob = static_cast<std::int32_t>(fi);
        (side == 0 ? c.left_blob : c.right_blob) = m.index;
        c.residual = rms;
        out.candidates.push_back(c);
        ++stats_.two_view;
      }
    }
    if (!options_.three_view) continue;
    for (const Partner& l : partners_[0]) {
      for (const Partner& r : partners_[1]) {
        const Ray rays[3] = {front, {geometry_[0].virtual_centre, mirror_blobs_[0][l.mirror_blob].ray_direction},
                             {geometry_[1].virtual_centre, mirror_blobs_[1][r.mirror_blob].ray_direction}};
        Eigen::Vector3d X;
        if (!solveWeighted3(rays, 0.5 * (l.point + r.point), &X)) continue;
        double rms = 0.0, worst = 0.0;
        bool in_front = true;
        residuals(rays, 3, X, &rms, &worst, &in_front);
        if (!in_front || worst * focal_ > consistency_px) continue;
        if (!search_box_.contains(X)) continue;
        Candidate c;
        c.position = X;
        c.colour_class = blob.colour_class;
        c.mirrors = kMirrorLeftBit | kMirrorRightBit;
        c.frontal_blob = static_cast<std::int32_t>(fi);
        c.left_blob = mirror_blobs_[0][l.mirror_blob].index;
        c.right_blob = mirror_blobs_[1][r.mirror_blob].index;
        c.residual = rms;
        out.candidates.push_back(c);
        ++stats_.three_view;
      }
    }
  }
}

}  // namespace core
}  // namespace mirror_mocap
