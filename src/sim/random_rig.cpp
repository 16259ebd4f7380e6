#include "mirror_mocap/sim/random_rig.h"

#include <Eigen/Geometry>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <stdexcept>
#include <vector>

#include "mirror_mocap/sim/face_model.h"

namespace mirror_mocap {
namespace sim {

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr int kMaxAttempts = 200;
// A marker counts towards a view when its surface faces that view's (virtual) camera by more than
// this cosine, as the simulator's visibility test has it.
constexpr double kFacingCos = 0.1;
// Least horizontal gap (pixels) between a mirror's outline and the frontal face.
constexpr double kMinBorderGapPx = 6.0;
constexpr double kFaceBoxMargin = 0.03;  // m, as config/rig.yaml's face box
constexpr double kMirrorHeight = 0.30;   // m

struct Extent {
  double lo = std::numeric_limits<double>::infinity();
  double hi = -std::numeric_limits<double>::infinity();
  void add(double v) {
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
};

// The mirror at `centre` turned so that the camera's ray to its centre is reflected towards `aim`:
// the normal halves the angle between the directions to the camera and to the aim, kept in the
// camera's x-z plane so that the mirror's height edges stay vertical.
core::MirrorPlane aimedMirror(const std::string& name, const Eigen::Vector3d& centre, const Eigen::Vector3d& aim, double width) {
  Eigen::Vector3d n = (-centre).normalized() + (aim - centre).normalized();
  n.y() = 0.0;
  n.normalize();
  return core::MirrorPlane(name, n, -n.dot(centre), centre, width, kMirrorHeight);
}

// The x extent of a mirror rectangle's outline in the (distorted) image.
Extent outlineExtent(const core::MirrorPlane& mirror, const core::CameraModel& camera) {
  Extent x;
  const double hw = 0.5 * mirror.width(), hh = 0.5 * mirror.height();
  constexpr int kSteps = 40;
  for (int k = 0; k <= kSteps; ++k) {
    const double a = -1.0 + 2.0 * k / kSteps;
    for (const Eigen::Vector2d& uv :
         {Eigen::Vector2d(a * hw, -hh), Eigen::Vector2d(a * hw, hh), Eigen::Vector2d(-hw, a * hh), Eigen::Vector2d(hw, a * hh)}) {
      const Eigen::Vector3d p = mirror.centre() + uv.x() * mirror.axisU() + uv.y() * mirror.axisV();
      x.add(camera.project(p).x());
    }
  }
  return x;
}

// Head motions at the corners and centres of the simulated motion's range (head frame).
std::vector<Eigen::Isometry3d> motionRange(double rotation_deg, double translation_m) {
  std::vector<Eigen::Isometry3d> out;
  const double a = rotation_deg * kPi / 180.0;
  for (int rx = -1; rx <= 1; ++rx)
    for (int ry = -1; ry <= 1; ++ry)
      for (int rz = -1; rz <= 1; ++rz)
        for (int tx = -1; tx <= 1; ++tx)
          for (int ty = -1; ty <= 1; ++ty)
            for (int tz = -1; tz <= 1; ++tz) {
              Eigen::Isometry3d m = Eigen::Isometry3d::Identity();
              m.linear() =
                  (Eigen::AngleAxisd(a * rz, Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(a * ry, Eigen::Vector3d::UnitY()) *
                   Eigen::AngleAxisd(a * rx, Eigen::Vector3d::UnitX()))
                      .toRotationMatrix();
              m.translation() = translation_m * Eigen::Vector3d(tx, ty, tz);
              out.push_back(m);
            }
  return out;
}

// The face's markers in the head frame with their outward surface normals.
struct FacePoints {
  std::vector<Eigen::Vector3d> points, normals;
  std::vector<bool> facial;
};

FacePoints facePoints(const Simulator& face) {
  std::vector<Eigen::Vector3d> vertex_normals;
  computeVertexNormals(face.neutralMeshVertices(), face.meshTriangles(), &vertex_normals);
  const auto& V = face.neutralMeshVertices();
  FacePoints out;
  for (const core::MarkerSpec& m : face.layout().markers) {
    size_t nearest = 0;
    double best = std::numeric_limits<double>::infinity();
    for (size_t v = 0; v < V.size(); ++v) {
      const double d = (V[v] - m.neutral_position).squaredNorm();
      if (d < best) {
        best = d;
        nearest = v;
      }
    }
    out.points.push_back(m.neutral_position);
    out.normals.push_back(vertex_normals[nearest]);
    out.facial.push_back(!m.head_marker);
  }
  return out;
}

bool facesCamera(const Eigen::Vector3d& p, const Eigen::Vector3d& normal) { return normal.dot(-p) > kFacingCos * p.norm(); }

bool inImage(const Eigen::Vector2d& px, const core::CameraModel& camera) {
  return px.x() >= 0.0 && px.y() >= 0.0 && px.x() <= camera.width() - 1.0 && px.y() <= camera.height() - 1.0;
}

// The geometry of one draw; false when it does not hold.
bool completeRig(const FacePoints& face, const std::vector<Eigen::Isometry3d>& motions, RandomRig* out) {
  core::RigConfig& rig = out->rig;
  const core::CameraModel& camera = rig.camera;
  Eigen::Isometry3d neutral = Eigen::Isometry3d::Identity();
  neutral.translation() = Eigen::Vector3d(0.0, -0.01, out->head_distance_m);
  Extent frontal_x;
  std::array<Extent, 3> box;
  std::array<int, 2> seen{{0, 0}};
  int facial = 0;
  for (size_t pose = 0; pose < motions.size(); ++pose) {
    const Eigen::Isometry3d T = neutral * motions[pose];
    const bool is_neutral = motions[pose].isApprox(Eigen::Isometry3d::Identity());
    for (size_t i = 0; i < face.points.size(); ++i) {
      const Eigen::Vector3d p = T * face.points[i];
      const Eigen::Vector3d n = T.linear() * face.normals[i];
      for (int k = 0; k < 3; ++k) box[k].add(p[k]);
      if (p.z() < 0.05) return false;
      if (facesCamera(p, n)) {
        const Eigen::Vector2d px = camera.project(p);
        if (!inImage(px, camera)) return false;  // the frontal face must stay in the picture
        frontal_x.add(px.x());
      }
      if (!is_neutral || !face.facial[i]) continue;
      ++facial;
      for (int m = 0; m < 2; ++m) {
        const core::MirrorPlane& mirror = m == 0 ? rig.left_mirror : rig.right_mirror;
        if (!mirror.seesInMirror(p)) continue;
        const Eigen::Vector3d q = mirror.reflectPoint(p);
        if (!facesCamera(q, mirror.reflectDirection(n)) || !inImage(camera.project(q), camera)) continue;
        ++seen[m];
      }
    }
  }
  if (facial == 0 || !std::isfinite(frontal_x.lo)) return false;
  const Extent left = outlineExtent(rig.left_mirror, camera), right = outlineExtent(rig.right_mirror, camera);
  out->border_gap_px = {{frontal_x.lo - left.hi, right.lo - frontal_x.hi}};
  out->mirror_coverage = {{static_cast<double>(seen[0]) / facial, static_cast<double>(seen[1]) / facial}};
  if (out->border_gap_px[0] < kMinBorderGapPx || out->border_gap_px[1] < kMinBorderGapPx) return false;
  if (out->mirror_coverage[0] < kMinMirrorCoverage || out->mirror_coverage[1] < kMinMirrorCoverage) return false;
  const double W = camera.width(), H = camera.height();
  const double border_left = std::max(1.0, 0.5 * (left.hi + frontal_x.lo));
  const double border_right = std::min(W - 1.0, 0.5 * (right.lo + frontal_x.hi));
  rig.view_regions[static_cast<int>(core::View::LeftMirror)] = {0.0, 0.0, border_left, H};
  rig.view_regions[static_cast<int>(core::View::Frontal)] = {border_left, 0.0, border_right, H};
  rig.view_regions[static_cast<int>(core::View::RightMirror)] = {border_right, 0.0, W, H};
  for (int k = 0; k < 3; ++k) {
    rig.face_box.min[k] = box[k].lo - kFaceBoxMargin;
    rig.face_box.max[k] = box[k].hi + kFaceBoxMargin;
  }
  try {
    core::validateRig(rig, "random rig");
  } catch (const std::runtime_error&) {
    return false;
  }
  return true;
}

// The drawn parameters of one attempt (everything but the derived borders and face box).
RandomRig drawParameters(std::uint32_t seed, int attempt) {
  std::seed_seq seq{seed, static_cast<std::uint32_t>(attempt), 0x7269u};
  std::mt19937 rng(seq);
  auto uniform = [&](double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(rng); };
  RandomRig out;
  out.seed = seed;
  const bool hd = uniform(0.0, 1.0) < 0.5;
  const int W = hd ? 1280 : 720, H = hd ? 720 : 480;
  const double f = uniform(500.0, 800.0);
  // Mild distortion: barrel k1 as a camcorder's, a smaller k2, decentring of a tenth of a percent.
  const std::array<double, 5> D = {
      {uniform(-0.10, -0.02), uniform(0.0, 0.04), uniform(-0.001, 0.001), uniform(-0.001, 0.001), 0.0}};
  out.rig.camera = core::CameraModel(W, H, {{f, 0.0, 0.5 * (W - 1), 0.0, f, 0.5 * (H - 1), 0.0, 0.0, 1.0}}, D);
  out.head_distance_m = uniform(0.50, 0.65);
  const Eigen::Vector3d head(0.0, -0.01, out.head_distance_m);
  for (int side = 0; side < 2; ++side) {
    const double sign = side == 0 ? -1.0 : 1.0;
    const Eigen::Vector3d centre(sign * uniform(0.14, 0.20), 0.0, uniform(0.30, 0.40));
    // Aimed near the head centre, a little towards the mirror's side of the face and forwards or back.
    const Eigen::Vector3d aim = head + Eigen::Vector3d(sign * uniform(0.0, 0.03), 0.0, uniform(-0.03, 0.03));
    const double width = uniform(0.18, 0.26);
    (side == 0 ? out.rig.left_mirror : out.rig.right_mirror) = aimedMirror(side == 0 ? "left" : "right", centre, aim, width);
  }
  return out;
}

}  // namespace

RandomRig drawRandomRig(std::uint32_t seed, const SimOptions& options) {
  const std::vector<Eigen::Isometry3d> motions = motionRange(options.head_rotation_deg, options.head_translation_m);
  RandomRig first = drawParameters(seed, 0);
  SimOptions face_options = options;
  face_options.head_distance_m = first.head_distance_m;
  // The layout depends on the face and the seed, not on the rig or the motion: one face serves
  // every attempt, built without what only the motion and the images need.
  face_options.motion_file.clear();
  face_options.blendshape_curves = "random";
  face_options.noise_sigma = 0.0;
  const FacePoints face = facePoints(Simulator(first.rig, face_options));
  for (int attempt = 0; attempt < kMaxAttempts; ++attempt) {
    RandomRig draw = attempt == 0 ? first : drawParameters(seed, attempt);
    draw.attempts = attempt + 1;
    if (completeRig(face, motions, &draw)) return draw;
  }
  throw std::runtime_error("random rig " + std::to_string(seed) + ": no draw of " + std::to_string(kMaxAttempts) +
                           " keeps the face in view and apart from the mirrors with this head motion");
}

std::string describeRandomRig(const RandomRig& r) {
  const core::CameraModel& c = r.rig.camera;
  char text[512];
  std::snprintf(text, sizeof(text),
                "%dx%d, f %.1f px, k1 %.3f k2 %.3f p1 %.4f p2 %.4f; head at %.3f m; left mirror at (%.3f, %.3f) m, "
                "%.3f m wide, normal (%.3f, %.3f); right mirror at (%.3f, %.3f) m, %.3f m wide, normal (%.3f, %.3f); "
                "mirrors show %.0f / %.0f %% of the markers; borders at x %.1f / %.1f px",
                c.width(), c.height(), c.fx(), c.D()[0], c.D()[1], c.D()[2], c.D()[3], r.head_distance_m,
                r.rig.left_mirror.centre().x(), r.rig.left_mirror.centre().z(), r.rig.left_mirror.width(),
                r.rig.left_mirror.normal().x(), r.rig.left_mirror.normal().z(), r.rig.right_mirror.centre().x(),
                r.rig.right_mirror.centre().z(), r.rig.right_mirror.width(), r.rig.right_mirror.normal().x(),
                r.rig.right_mirror.normal().z(), 100.0 * r.mirror_coverage[0], 100.0 * r.mirror_coverage[1],
                r.rig.view_regions[static_cast<int>(core::View::Frontal)].x_min,
                r.rig.view_regions[static_cast<int>(core::View::Frontal)].x_max);
  return text;
}

}  // namespace sim
}  // namespace mirror_mocap
