#include "mirror_mocap/sim/simulator.h"

#include <opencv2/imgcodecs.hpp>  // the codec flags only: the codecs are core::encodeImage's
#include <opencv2/imgproc.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <stdexcept>

#include "mirror_mocap/core/blendshape_export.h"
#include "mirror_mocap/core/image_codecs.h"
#include "mirror_mocap/sim/face_model.h"
#include "mirror_mocap/sim/facial_motion.h"
#include "mirror_mocap/sim/ict_face.h"
#include "mirror_mocap/sim/marker_placement.h"

namespace mirror_mocap {
namespace sim {

// Fluorescent marker colours under UV light (linear RGB): pink, cyan-green, dark blue, purple.
const std::array<std::array<double, 3>, kNumColourClasses> kClassRgb = {{
    {{1.00, 0.38, 0.80}},
    {{0.30, 1.00, 0.75}},
    {{0.25, 0.35, 1.00}},
    {{0.72, 0.36, 1.00}},
}};

int FrameTruth::numVisibleFrontalAndMirror() const {
  int n = 0;
  for (const auto& v : visible) n += (v[0] && (v[1] || v[2])) ? 1 : 0;
  return n;
}

namespace {

constexpr double kPi = 3.14159265358979323846;
// A marker counts as seen when its surface faces the (virtual) camera by more than this cosine
// (about 84 deg off the normal): the half-sunk sphere then still shows a blob.
constexpr double kFacingCos = 0.1;
// Depth test slack: the marker centre lies on the skin, the z-buffer interpolates the same skin.
constexpr double kDepthTolerance = 0.004;
// Per-pixel test of partial occlusion: the deformed markers sit on the deformed skin to within a
// fraction of a millimetre.
constexpr double kPartialOcclusionTolerance = 0.0003;
constexpr double kMirrorReflectance = 0.92;
// A marker's emitted colour at a gain (8-bit full scale times brightness and reflectance):
// bright fluorescence nearly saturates the sensor, so a little white mixes into the colour.
double markerChannel(double gain, double rgb_channel) { return gain * (0.85 * rgb_channel + 0.15); }
// Full-brightness gain of a marker seen directly (its brightness and the mirror scale it).
constexpr double kMarkerFullScale = 1.15 * 255.0;
// Markers are given brightness 0.7..1.
constexpr double kMinMarkerBrightness = 0.7;
// UV-lit skin near a marker (linear 8-bit RGB): the rim pixels blend the marker over it.
constexpr double kSkinRgb[3] = {30.0, 27.6, 25.5};

double smoothstep(double x) {
  x = std::clamp(x, 0.0, 1.0);
  return x * x * (3.0 - 2.0 * x);
}
double gaussian(const Eigen::Vector3d& p, const Eigen::Vector3d& c, double sigma) {
  return std::exp(-(p - c).squaredNorm() / (2.0 * sigma * sigma));
}
// 0 .. 1 raised cosine with the given period, 0 at t = 0.
double cycle(double t, double period) { return 0.5 - 0.5 * std::cos(2.0 * kPi * t / period); }

enum class Expression { Neutral, Talking, JawOpen, Smile, Pucker, BrowRaise, CheekPuff, All };

Expression parseExpression(const std::string& name) {
  if (name == "neutral") return Expression::Neutral;
  if (name == "talking") return Expression::Talking;
  if (name == "jaw_open") return Expression::JawOpen;
  if (name == "smile") return Expression::Smile;
  if (name == "pucker") return Expression::Pucker;
  if (name == "brow_raise") return Expression::BrowRaise;
  if (name == "cheek_puff") return Expression::CheekPuff;
  if (name == "all") return Expression::All;
  throw std::invalid_argument("unknown expression '" + name +
                              "' (use talking, jaw_open, smile, pucker, brow_raise, cheek_puff, all or neutral)");
}

// Rasterises triangles given in pixel coordinates; calls fn(x, y, tri, b0, b1, b2) for every
// pixel centre inside a triangle (barycentric weights b of its corners).
template <typename Fn>
void rasterize(const std::vector<Eigen::Vector2d>& px, const std::vector<std::array<int, 3>>& tris, int x_min, int y_min,
               int x_end, int y_end, Fn&& fn) {
  for (size_t t = 0; t < tris.size(); ++t) {
    const Eigen::Vector2d& a = px[tris[t][0]];
    const Eigen::Vector2d& b = px[tris[t][1]];
    const Eigen::Vector2d& c = px[tris[t][2]];
    const double area = (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());
    if (std::abs(area) < 1e-9 || !std::isfinite(area)) continue;
    const int x0 = std::max(x_min, static_cast<int>(std::ceil(std::min({a.x(), b.x(), c.x()}))));
    const int x1 = std::min(x_end - 1, static_cast<int>(std::floor(std::max({a.x(), b.x(), c.x()}))));
    const int y0 = std::max(y_min, static_cast<int>(std::ceil(std::min({a.y(), b.y(), c.y()}))));
    const int y1 = std::min(y_end - 1, static_cast<int>(std::floor(std::max({a.y(), b.y(), c.y()}))));
    if (x0 > x1 || y0 > y1) continue;
    const double inv_area = 1.0 / area;
    // Edge functions are affine in (x, y): step them instead of recomputing.
    const double w0_dx = (b.y() - c.y()) * inv_area, w0_dy = (c.x() - b.x()) * inv_area;
    const double w1_dx = (c.y() - a.y()) * inv_area, w1_dy = (a.x() - c.x()) * inv_area;
    const double w0_00 = ((b.x() - x0) * (c.y() - y0) - (b.y() - y0) * (c.x() - x0)) * inv_area;
    const double w1_00 = ((c.x() - x0) * (a.y() - y0) - (c.y() - y0) * (a.x() - x0)) * inv_area;
    for (int y = y0; y <= y1; ++y) {
      double w0 = w0_00 + (y - y0) * w0_dy;
      double w1 = w1_00 + (y - y0) * w1_dy;
      for (int x = x0; x <= x1; ++x, w0 += w0_dx, w1 += w1_dx) {
        const double w2 = 1.0 - w0 - w1;
        if (w0 >= -1e-9 && w1 >= -1e-9 && w2 >= -1e-9) fn(x, y, static_cast<int>(t), w0, w1, w2);
      }
    }
  }
}

// Inverse depth of the nearest surface per pixel over a bounding box of the image.
struct DepthBuffer {
  int x0 = 0, y0 = 0, w = 0, h = 0;
  std::vector<float> inv_depth;
  void reset(int bx0, int by0, int bx1, int by1) {
    x0 = bx0;
    y0 = by0;
    w = std::max(0, bx1 - bx0);
    h = std::max(0, by1 - by0);
    inv_depth.assign(static_cast<size_t>(w) * h, 0.0f);
  }
  float* at(int x, int y) {
    const int u = x - x0, v = y - y0;
    return (u >= 0 && v >= 0 && u < w && v < h) ? &inv_depth[static_cast<size_t>(v) * w + u] : nullptr;
  }
  float sample(int x, int y) const {
    const int u = x - x0, v = y - y0;
    return (u >= 0 && v >= 0 && u < w && v < h) ? inv_depth[static_cast<size_t>(v) * w + u] : 0.0f;
  }
};

// The mesh seen in one view: projected vertices, inverse depths, normals in the view.
struct ViewGeometry {
  std::vector<Eigen::Vector3d> points;  // mesh vertices in the view (reflected for mirrors)
  std::vector<Eigen::Vector2d> pixels;
  std::vector<double> inv_z;
  int bx0 = 0, by0 = 0, bx1 = 0, by1 = 0;  // pixel bounding box, clipped to the image
};

// Screen-space bins of the projected mesh triangles, for exact per-marker depth tests.
struct TriangleGrid {
  static constexpr double kCell = 8.0;  // pixels
  double ox = 0.0, oy = 0.0;
  int cols = 0, rows = 0;
  std::vector<int> start;  // per cell: first index into items (size cells + 1)
  std::vector<int> items;  // triangle indices
  std::vector<std::array<int, 4>> ranges;
  // Per triangle: barycentric weights w0, w1 and inverse depth as affine functions of (x, y).
  struct Plane {
    double w0[3], w1[3], iz[3];
  };
  std::vector<Plane> planes;

  void build(const ViewGeometry& g, const std::vector<std::array<int, 3>>& tris) {
    ox = g.bx0 - 1.0;
    oy = g.by0 - 1.0;
    cols = std::max(1, static_cast<int>(std::ceil((g.bx1 - g.bx0 + 2) / kCell)));
    rows = std::max(1, static_cast<int>(std::ceil((g.by1 - g.by0 + 2) / kCell)));
    start.assign(static_cast<size_t>(cols) * rows + 1, 0);
    ranges.resize(tris.size());
    planes.resize(tris.size());
    for (size_t t = 0; t < tris.size(); ++t) {
      const Eigen::Vector2d& a = g.pixels[tris[t][0]];
      const Eigen::Vector2d& b = g.pixels[tris[t][1]];
      const Eigen::Vector2d& c = g.pixels[tris[t][2]];
      auto& r = ranges[t];
      const double area = (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());
      if (!(a.allFinite() && b.allFinite() && c.allFinite()) || std::abs(area) < 1e-12) {
        r = {{0, -1, 0, -1}};
        continue;
      }
      Plane& pl = planes[t];
      // w0(p) = cross(b - p, c - p) / area, w1(p) = cross(c - p, a - p) / area: affine in p.
      pl.w0[0] = (b.y() - c.y()) / area;
      pl.w0[1] = (c.x() - b.x()) / area;
      pl.w0[2] = (b.x() * c.y() - b.y() * c.x()) / area;
      pl.w1[0] = (c.y() - a.y()) / area;
      pl.w1[1] = (a.x() - c.x()) / area;
      pl.w1[2] = (c.x() * a.y() - c.y() * a.x()) / area;
      const double z0 = g.inv_z[tris[t][0]], z1 = g.inv_z[tris[t][1]], z2 = g.inv_z[tris[t][2]];
      for (int k = 0; k < 3; ++k) pl.iz[k] = pl.w0[k] * (z0 - z2) + pl.w1[k] * (z1 - z2) + (k == 2 ? z2 : 0.0);
      r[0] = std::max(0, static_cast<int>((std::min({a.x(), b.x(), c.x()}) - ox) / kCell));
      r[1] = std::min(cols - 1, static_cast<int>((std::max({a.x(), b.x(), c.x()}) - ox) / kCell));
      r[2] = std::max(0, static_cast<int>((std::min({a.y(), b.y(), c.y()}) - oy) / kCell));
      r[3] = std::min(rows - 1, static_cast<int>((std::max({a.y(), b.y(), c.y()}) - oy) / kCell));
      for (int y = r[2]; y <= r[3]; ++y) {
        for (int x = r[0]; x <= r[1]; ++x) ++start[static_cast<size_t>(y) * cols + x + 1];
      }
    }
    for (size_t k = 1; k < start.size(); ++k) start[k] += start[k - 1];
    items.resize(start.back());
    std::vector<int> fill(start.begin(), start.end() - 1);
    for (size_t t = 0; t < tris.size(); ++t) {
      const auto& r = ranges[t];
      for (int y = r[2]; y <= r[3]; ++y) {
        for (int x = r[0]; x <= r[1]; ++x) items[fill[static_cast<size_t>(y) * cols + x]++] = static_cast<int>(t);
      }
    }
  }

  // Whether a triangle covers pixel px at a depth smaller than max_z.
  bool occluded(const Eigen::Vector2d& px, double max_z) const {
    const int cx = static_cast<int>((px.x() - ox) / kCell), cy = static_cast<int>((px.y() - oy) / kCell);
    if (cx < 0 || cy < 0 || cx >= cols || cy >= rows) return false;
    const size_t cell = static_cast<size_t>(cy) * cols + cx;
    const double min_iz = 1.0 / max_z;
    for (int k = start[cell]; k < start[cell + 1]; ++k) {
      const Plane& pl = planes[items[k]];
      const double w0 = pl.w0[0] * px.x() + pl.w0[1] * px.y() + pl.w0[2];
      if (w0 < 0.0) continue;
      const double w1 = pl.w1[0] * px.x() + pl.w1[1] * px.y() + pl.w1[2];
      if (w1 < 0.0 || w0 + w1 > 1.0) continue;
      if (pl.iz[0] * px.x() + pl.iz[1] * px.y() + pl.iz[2] > min_iz) return true;
    }
    return false;
  }
};

}  // namespace

std::array<double, 3> classRgb(int colour_class, int num_colour_classes) {
  if (num_colour_classes < 1 || num_colour_classes > kMaxColourClasses) {
    throw std::invalid_argument("number of colour classes must be in 1.." + std::to_string(kMaxColourClasses));
  }
  if (colour_class < 0 || colour_class >= num_colour_classes) {
    throw std::invalid_argument("colour class " + std::to_string(colour_class) + " of " + std::to_string(num_colour_classes));
  }
  if (num_colour_classes <= kNumColourClasses) return kClassRgb[colour_class];
  // Hue wheel (HSV, value and saturation 1): neighbours differ by 360/n degrees of hue. In each
  // sixth of the wheel one channel is 1, one 0, and one ramps by the fraction f of the sixth.
  const double h = 6.0 * colour_class / num_colour_classes;
  const int sector = static_cast<int>(std::floor(h)) % 6;
  const double f = h - std::floor(h);
  switch (sector) {
    case 0: return {{1.0, f, 0.0}};
    case 1: return {{1.0 - f, 1.0, 0.0}};
    case 2: return {{0.0, 1.0, f}};
    case 3: return {{0.0, 1.0 - f, 1.0}};
    case 4: return {{f, 0.0, 1.0}};
    default: return {{1.0, 0.0, 1.0 - f}};
  }
}

std::vector<core::ColourClass> renderedColourClasses(int num_colour_classes, double marker_gain) {
  std::vector<core::ColourClass> classes;
  for (int k = 0; k < num_colour_classes; ++k) {
    const std::array<double, 3> rgb = classRgb(k, num_colour_classes);
    core::ColourClass c;
    c.name = "c" + std::to_string(k);
    auto add = [&](double gain, double coverage) {
      double v[3];
      for (int ch = 0; ch < 3; ++ch) {
        const double marker = std::clamp(std::round(markerChannel(gain, rgb[ch])), 0.0, 255.0);
        v[ch] = coverage * marker + (1.0 - coverage) * kSkinRgb[ch];
      }
      c.samples.push_back(core::normalisedColour(v[0], v[1], v[2]));
    };
    for (double brightness : {kMinMarkerBrightness, 1.0}) {
      for (double reflectance : {1.0, kMirrorReflectance}) add(marker_gain * kMarkerFullScale * brightness * reflectance, 1.0);
    }
    for (double coverage : {0.6, 0.35, 0.2}) add(marker_gain * kMarkerFullScale * 0.85, coverage);
    classes.push_back(std::move(c));
  }
  return classes;
}

struct Simulator::Impl {
  core::RigConfig rig;
  SimOptions opt;
  Expression expression = Expression::Talking;
  FaceModel face;
  core::MarkerLayout layout;
  int num_facial = 0;
  std::vector<SurfacePoint> attach;                               // facial markers on the mesh
  std::vector<int> head_vertex;                                   // rigid head markers: their mesh vertex
  std::vector<float> brightness;                                  // per marker, 0..1
  std::vector<std::pair<std::size_t, std::size_t>> hidden_index;  // per hidden head marker: its index, its decoy's
  std::vector<std::array<double, 3>> class_rgb;                   // rendered colour per colour class
  Eigen::Isometry3d neutral = Eigen::Isometry3d::Identity();

  // Head motion: 6 dofs (rx, ry, rz, tx, ty, tz), each a sum of 3 sinusoids.
  struct Term {
    double weight, freq, phase;
  };
  std::array<std::array<Term, 3>, 6> head_terms{};

  // Built-in expression fields (displacement per vertex at full strength, head frame).
  std::vector<Eigen::Vector3d> smile_field, pucker_field, brow_field, puff_field;
  std::vector<double> jaw_weight;
  Eigen::Vector3d jaw_hinge = Eigen::Vector3d::Zero();
  double jaw_max_rad = 0.26;
  std::array<double, 6> talk_phase{};

  // Real motion.
  bool has_motion = false;
  MarkerTrajectories traj;
  std::vector<int> centre_traj_marker;          // per RBF centre: trajectory marker, or -1 (fixed anchor)
  std::vector<int> stable_markers;              // trajectory markers for the rigid fit
  std::vector<Eigen::Vector3d> traj_reference;  // first sample of the clip (file axes)
  Similarity file_to_head;                      // trajectory (file axes) -> head frame
  Eigen::MatrixXd vertex_rbf;                   // vertices x centres

  // The ICT blendshape face (SimOptions::face "ict") and its weight curves: random bumps from
  // curve_seed, or keyframes (visemes, a file) interpolated between key_times.
  bool is_ict = false;
  IctFace ict;
  enum class Curves { Random, Keyframes } curves = Curves::Random;
  std::uint32_t curve_seed = 0;
  std::vector<double> key_times;
  std::vector<std::vector<double>> key_weights;
  bool keys_smooth = false;  // smoothstep between keys (visemes) instead of linear (recorded rows)
  double keys_period = 0.0;  // > 0: the keys repeat with this period

  // Rendering.
  std::array<cv::Mat1b, 2> mirror_mask;  // pixels showing each mirror
  std::vector<std::int16_t> noise_table;

  void setup();
  void setupHeadMotion(std::mt19937& rng);
  void setupExpressions(std::mt19937& rng);
  void setupMotionFile();
  void setupBlendshapeCurves();
  std::vector<double> blendshapeWeights(double tt) const;
  void setupMirrorMasks();
  void setupHiddenHeadMarkers();
  Eigen::Isometry3d headMotion(double t) const;
  // A motion file's rigid motion at tt (seconds after the neutral start): its sample `now` and the
  // fit of its stable markers, and that motion in the head frame.
  Similarity recordedMotion(double tt, std::vector<Eigen::Vector3d>* now, Eigen::Isometry3d* recorded_rigid) const;
  // The head pose the simulated motion gives at t (camera <- head).
  Eigen::Isometry3d simulatedHeadPose(double t) const;
  // The head pose (about the head centre) of the initialisation sequence at t < neutral_start_s.
  Eigen::Isometry3d initialisationHeadMove(double t) const;
  void deform(double t, std::vector<Eigen::Vector3d>* vertices, Eigen::Isometry3d* recorded_rigid,
              std::vector<double>* blendshape_weights) const;
  FrameTruth evaluate(std::uint32_t frame, double t, const Eigen::Isometry3d* head_pose_override) const;
  void computeVisibility(FrameTruth* truth, const std::vector<Eigen::Vector3d>& marker_normals,
                         const std::vector<Eigen::Vector3d>& vertex_normals) const;
  void viewGeometry(core::View view, const std::vector<Eigen::Vector3d>& cam_vertices, ViewGeometry* g) const;
  void renderInto(const FrameTruth& truth, cv::Mat& bgr) const;
  void renderExposure(const FrameTruth& truth, cv::Mat& bgr) const;
  double markerRadiusPx(const Eigen::Vector3d& view_point) const {
    return rig.camera.fx() * 0.5 * opt.marker_diameter_m / view_point.z();
  }
  Eigen::Vector3d inView(core::View v, const Eigen::Vector3d& p) const {
    return v == core::View::Frontal ? p : rig.mirror(v).reflectPoint(p);
  }
};

void Simulator::Impl::setup() {
  if (opt.num_markers < 50 || opt.num_markers > 3000) {
    throw std::invalid_argument("num_markers must be in 50..3000 (got " + std::to_string(opt.num_markers) + ")");
  }
  if (opt.num_colour_classes < 1 || opt.num_colour_classes > kMaxColourClasses) {
    throw std::invalid_argument("num_colour_classes must be in 1.." + std::to_string(kMaxColourClasses) + " (got " +
                                std::to_string(opt.num_colour_classes) + ")");
  }
  if (!(opt.noise_sigma >= 0.0) || !std::isfinite(opt.noise_sigma) || opt.noise_sigma > 64.0) {
    throw std::invalid_argument("noise_sigma must be in 0..64 grey levels");
  }
  if (!(opt.head_rotation_deg >= 0.0 && opt.head_rotation_deg <= 60.0)) {
    throw std::invalid_argument("head_rotation_deg must be in 0..60");
  }
  if (!(opt.head_translation_m >= 0.0 && opt.head_translation_m <= 0.1)) {
    throw std::invalid_argument("head_translation_m must be in 0..0.1 m");
  }
  if (!(opt.marker_diameter_m >= 0.001 && opt.marker_diameter_m <= 0.02)) {
    throw std::invalid_argument("marker_diameter_m must be in 0.001..0.02 m");
  }
  if (!(opt.neutral_start_s >= 0.0) || !std::isfinite(opt.neutral_start_s)) {
    throw std::invalid_argument("neutral_start_s must be >= 0");
  }
  if (opt.head_colour >= 0 && (opt.head_colour >= opt.num_colour_classes || opt.num_colour_classes < 2)) {
    throw std::invalid_argument("head_colour must be a class below num_colour_classes (" +
                                std::to_string(opt.num_colour_classes) + "), with another class left for the face");
  }
  if (!(opt.neutral_seconds >= 0.0) || !std::isfinite(opt.neutral_seconds)) {
    throw std::invalid_argument("neutral_seconds must be >= 0");
  }
  if (!(opt.motion_start_s >= 0.0) || !std::isfinite(opt.motion_start_s)) {
    throw std::invalid_argument("motion_start_s must be >= 0");
  }
  if (!(opt.face_scale >= 0.5 && opt.face_scale <= 2.0)) throw std::invalid_argument("face_scale must be in 0.5..2");
  if (!(opt.skin_noise >= 0.0 && opt.skin_noise <= 1.0)) throw std::invalid_argument("skin_noise must be in 0..1");
  if (!(opt.marker_edge_px >= 0.5 && opt.marker_edge_px <= 6.0)) throw std::invalid_argument("marker_edge_px must be in 0.5..6");
  if (!(opt.marker_gain > 0.0 && opt.marker_gain <= 4.0)) throw std::invalid_argument("marker_gain must be in (0, 4]");
  if (opt.chroma_subsampling != "none" && opt.chroma_subsampling != "4:2:0" && opt.chroma_subsampling != "4:1:1") {
    throw std::invalid_argument("chroma_subsampling must be none, 4:2:0 or 4:1:1 (got '" + opt.chroma_subsampling + "')");
  }
  if (opt.jpeg_quality < 0 || opt.jpeg_quality > 100) throw std::invalid_argument("jpeg_quality must be in 0..100");
  if (!(opt.head_distance_m >= 0.2 && opt.head_distance_m <= 2.0))
    throw std::invalid_argument("head_distance_m must be in 0.2..2 m");
  if (!(opt.head_speed >= 0.0 && opt.head_speed <= 20.0)) throw std::invalid_argument("head_speed must be in 0..20");
  if (!(opt.shutter >= 0.0 && opt.shutter <= 1.0))
    throw std::invalid_argument("shutter must be in 0..1 (a fraction of the frame period)");
  if (!(opt.expression_scale >= 0.0 && opt.expression_scale <= 4.0))
    throw std::invalid_argument("expression_scale must be in 0..4");
  if (!(rig.fps > 0.0) || rig.camera.width() <= 0) throw std::invalid_argument("rig has no valid camera or frame rate");
  expression = parseExpression(opt.expression);
  if (opt.face != "mediapipe" && opt.face != "ict") {
    throw std::invalid_argument("face must be mediapipe or ict (got '" + opt.face + "')");
  }
  is_ict = opt.face == "ict";
  if (is_ict) {
    if (!opt.motion_file.empty()) throw std::invalid_argument("a motion file moves the mediapipe face only, not the ict face");
    const std::vector<double> identity =
        opt.identity_seed >= 0 ? randomIdentityWeights(static_cast<std::uint32_t>(opt.identity_seed)) : std::vector<double>();
    ict = loadIctFace("", opt.face_scale, identity);
    face = ict.face;
  } else {
    face = loadFaceModel("", opt.face_scale);
    if (opt.identity_seed >= 0) {
      applyIctIdentity(loadIctFace("", opt.face_scale), randomIdentityWeights(static_cast<std::uint32_t>(opt.identity_seed)),
                       &face);
    }
  }
  if (opt.num_head_markers < 0 || opt.num_head_markers > static_cast<int>(face.head_marker_vertices.size())) {
    throw std::invalid_argument("num_head_markers must be in 0.." + std::to_string(face.head_marker_vertices.size()));
  }
  std::mt19937 rng(opt.seed);

  // Markers: head markers first (they seed the even spread), then facial markers.
  std::vector<Eigen::Vector3d> head_points;
  for (int h = 0; h < opt.num_head_markers; ++h) {
    head_vertex.push_back(face.head_marker_vertices[h].second);
    head_points.push_back(face.mesh.vertices[head_vertex.back()]);
  }
  num_facial = opt.num_markers;
  PlacementOptions placement;
  // Enough surface samples that the farthest-point spread stays even for dense layouts.
  placement.candidates = std::max(placement.candidates, 8 * num_facial);
  attach = placeFacialMarkers(face, num_facial, head_points, placement, rng);
  std::vector<Eigen::Vector3d> all_points = head_points;
  for (const auto& a : attach) all_points.push_back(a.position);
  std::vector<std::uint8_t> classes = assignColourClasses(all_points, opt.num_colour_classes);
  if (opt.head_colour >= 0) {
    // Head markers in their own class; the facial markers spread over the other classes.
    std::vector<Eigen::Vector3d> facial_points(all_points.begin() + opt.num_head_markers, all_points.end());
    const std::vector<std::uint8_t> facial = assignColourClasses(facial_points, opt.num_colour_classes - 1);
    for (int h = 0; h < opt.num_head_markers; ++h) classes[h] = static_cast<std::uint8_t>(opt.head_colour);
    for (std::size_t i = 0; i < facial.size(); ++i) {
      classes[opt.num_head_markers + i] = static_cast<std::uint8_t>(facial[i] + (facial[i] >= opt.head_colour ? 1 : 0));
    }
  }
  for (int k = 0; k < opt.num_colour_classes; ++k) class_rgb.push_back(classRgb(k, opt.num_colour_classes));

  layout = core::MarkerLayout{};
  layout.frame_id = "head";
  const int total = num_facial + opt.num_head_markers;
  layout.markers.resize(total);
  for (int i = 0; i < num_facial; ++i) {
    core::MarkerSpec& m = layout.markers[i];
    m.id = static_cast<std::uint32_t>(i);
    char name[16];
    std::snprintf(name, sizeof(name), "m%03d", i);
    m.name = name;
    m.colour_class = classes[opt.num_head_markers + i];
    m.head_marker = false;
    m.neutral_position = attach[i].position;
  }
  for (int h = 0; h < opt.num_head_markers; ++h) {
    core::MarkerSpec& m = layout.markers[num_facial + h];
    m.id = static_cast<std::uint32_t>(num_facial + h);
    m.name = face.head_marker_vertices[h].first;
    m.colour_class = classes[h];
    m.head_marker = true;
    m.neutral_position = head_points[h];
  }
  std::uniform_real_distribution<float> bright(static_cast<float>(kMinMarkerBrightness), 1.0f);
  brightness.resize(total);
  for (auto& b : brightness) b = bright(rng);

  // The head centre head_distance_m in front of the camera, face centred in the image.
  neutral = Eigen::Isometry3d::Identity();
  neutral.translation() = Eigen::Vector3d(0.0, -0.01, opt.head_distance_m);
  setupHiddenHeadMarkers();

  setupHeadMotion(rng);
  if (is_ict) {
    setupBlendshapeCurves();
  } else {
    setupExpressions(rng);
  }
  if (!opt.motion_file.empty()) setupMotionFile();
  setupMirrorMasks();

  // Pixel noise: a seeded table of Gaussian values read at per-row random offsets.
  if (opt.noise_sigma > 0.0) {
    std::normal_distribution<double> gauss(0.0, opt.noise_sigma);
    noise_table.resize((1u << 18) + 3 * static_cast<size_t>(rig.camera.width()));
    for (auto& v : noise_table) v = static_cast<std::int16_t>(std::lround(std::clamp(gauss(rng), -255.0, 255.0)));
  }
}

// Decoys come after every other marker and draw nothing from the random generator: the rest of
// the clip is the one without hidden head markers.
void Simulator::Impl::setupHiddenHeadMarkers() {
  for (const HiddenHeadMarker& hidden : opt.hidden_head_markers) {
    std::size_t head = layout.markers.size();
    for (std::size_t i = 0; i < layout.markers.size(); ++i)
      if (layout.markers[i].head_marker && layout.markers[i].id == hidden.id) head = i;
    if (head == layout.markers.size()) {
      throw std::invalid_argument("hidden head marker " + std::to_string(hidden.id) + " is not a head marker id (ids " +
                                  std::to_string(num_facial) + ".." + std::to_string(num_facial + opt.num_head_markers - 1) +
                                  ")");
    }
    core::MarkerSpec decoy = layout.markers[head];
    decoy.id = static_cast<std::uint32_t>(layout.markers.size());
    decoy.name = "decoy_" + decoy.name;
    decoy.head_marker = false;
    decoy.neutral_position = neutral.inverse() * decoyPosition(rig, hidden, neutral * decoy.neutral_position);
    hidden_index.emplace_back(head, layout.markers.size());
    layout.markers.push_back(decoy);
    brightness.push_back(brightness[head]);
  }
}

void Simulator::Impl::setupHeadMotion(std::mt19937& rng) {
  // Slow incommensurate sinusoids (0.04..0.3 Hz); weights sum to 1 so |dof| <= amplitude.
  std::uniform_real_distribution<double> freq(0.04, 0.3), weight(0.3, 1.0), sign(-1.0, 1.0);
  for (auto& dof : head_terms) {
    double sum = 0.0;
    for (auto& term : dof) {
      term.weight = weight(rng) * (sign(rng) < 0.0 ? -1.0 : 1.0);
      term.freq = freq(rng);
      term.phase = 0.0;  // every term starts at 0: the clip starts at the neutral pose
      sum += std::abs(term.weight);
    }
    for (auto& term : dof) term.weight /= sum;
  }
}

Eigen::Isometry3d Simulator::Impl::headMotion(double t) const {
  if (t < opt.neutral_start_s) return initialisationHeadMove(t);
  const double tt = opt.head_speed * std::max(0.0, t - opt.neutral_start_s - opt.neutral_seconds);
  std::array<double, 6> q{};
  for (int d = 0; d < 6; ++d) {
    for (const auto& term : head_terms[d]) q[d] += term.weight * std::sin(2.0 * kPi * term.freq * tt + term.phase);
  }
  const double rot = opt.head_rotation_deg * kPi / 180.0;
  const double tr = opt.head_translation_m;
  // R = Rz * Ry * Rx about the head centre.
  const Eigen::Matrix3d R =
      (Eigen::AngleAxisd(rot * q[2], Eigen::Vector3d::UnitZ()) * Eigen::AngleAxisd(rot * q[1], Eigen::Vector3d::UnitY()) *
       Eigen::AngleAxisd(rot * q[0], Eigen::Vector3d::UnitX()))
          .toRotationMatrix();
  Eigen::Isometry3d m = Eigen::Isometry3d::Identity();
  m.linear() = R;
  m.translation() = Eigen::Vector3d(tr * q[3], tr * q[4], tr * q[5]);
  return m;
}

Eigen::Isometry3d Simulator::Impl::initialisationHeadMove(double t) const {
  // Four slow moves about the head centre, each out to its corner and back with a sin^2 profile:
  // right-up, right-down, left-up, left-down (the subject's right is the image's left, -x).
  constexpr double kYaw = 12.0 * kPi / 180.0, kPitch = 8.0 * kPi / 180.0;
  const double quarter = opt.neutral_start_s / 4.0;
  const int move = std::min(3, static_cast<int>(t / quarter));
  const double u = (t - move * quarter) / quarter;
  const double s = std::sin(kPi * u) * std::sin(kPi * u);
  const double yaw = (move < 2 ? 1.0 : -1.0) * kYaw * s;           // about the camera's y axis
  const double pitch = (move % 2 == 0 ? 1.0 : -1.0) * kPitch * s;  // about x: +: chin down, face up
  Eigen::Isometry3d m = Eigen::Isometry3d::Identity();
  m.linear() =
      (Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitY()) * Eigen::AngleAxisd(pitch, Eigen::Vector3d::UnitX())).toRotationMatrix();
  return m;
}

void Simulator::Impl::setupExpressions(std::mt19937& rng) {
  const auto& V = face.mesh.vertices;
  const size_t n = V.size();
  smile_field.assign(n, Eigen::Vector3d::Zero());
  pucker_field.assign(n, Eigen::Vector3d::Zero());
  brow_field.assign(n, Eigen::Vector3d::Zero());
  puff_field.assign(n, Eigen::Vector3d::Zero());
  jaw_weight.assign(n, 0.0);
  const double s = opt.face_scale;
  const Eigen::Vector3d mc_l = face.anatomyPoint("mouth_corner_left"), mc_r = face.anatomyPoint("mouth_corner_right");
  const Eigen::Vector3d lips = 0.5 * (face.anatomyPoint("upper_lip") + face.anatomyPoint("lower_lip"));
  const Eigen::Vector3d brow_l = face.anatomyPoint("brow_left"), brow_r = face.anatomyPoint("brow_right");
  const Eigen::Vector3d cb_l = face.anatomyPoint("cheekbone_left"), cb_r = face.anatomyPoint("cheekbone_right");
  const Eigen::Vector3d ch_l = face.anatomyPoint("cheek_left"), ch_r = face.anatomyPoint("cheek_right");
  const double lid_y = 0.5 * (face.anatomyPoint("upper_eyelid_left").y() + face.anatomyPoint("upper_eyelid_right").y());
  const double slit_y = 0.5 * (face.anatomyPoint("lip_inner_upper").y() + face.anatomyPoint("lip_inner_lower").y());
  // The jaw hinges just in front of the ears.
  jaw_hinge = 0.5 * (face.anatomyPoint("ear_left") + face.anatomyPoint("ear_right")) + Eigen::Vector3d(0.0, 0.0, -0.01 * s);
  std::vector<Eigen::Vector3d> heads;
  for (int v : head_vertex) heads.push_back(V[v]);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d& p = V[i];
    // Fields fade to zero at the rigid head markers (they sit on bone / a headband).
    double mask = 1.0;
    for (const auto& h : heads) mask *= smoothstep((p - h).norm() / (0.025 * s));
    smile_field[i] = mask *
                     (gaussian(p, mc_l, 0.016 * s) * Eigen::Vector3d(0.006, -0.004, 0.003) +
                      gaussian(p, mc_r, 0.016 * s) * Eigen::Vector3d(-0.006, -0.004, 0.003) +
                      (gaussian(p, cb_l, 0.018 * s) + gaussian(p, cb_r, 0.018 * s)) * Eigen::Vector3d(0.0, -0.003, -0.0015)) *
                     s;
    pucker_field[i] = mask * gaussian(p, lips, 0.016 * s) * Eigen::Vector3d(-(p.x() - lips.x()) * 0.6, 0.0, -0.007 * s);
    const double above = smoothstep((lid_y - p.y()) / (0.012 * s));
    brow_field[i] =
        mask * above * (gaussian(p, brow_l, 0.02 * s) + gaussian(p, brow_r, 0.02 * s)) * Eigen::Vector3d(0.0, -0.008 * s, 0.0);
    puff_field[i] = mask * 0.008 * s * (gaussian(p, ch_l, 0.018 * s) + gaussian(p, ch_r, 0.018 * s)) * face.normals[i];
    // Jaw: everything below the lip slit turns about the hinge; the band widens beside the mouth.
    const double band = 0.004 * s + std::max(0.0, std::abs(p.x()) - 0.02 * s);
    jaw_weight[i] = mask * smoothstep((p.y() - slit_y) / band + 0.5);
  }
  std::uniform_real_distribution<double> phase(0.0, 2.0 * kPi);
  for (auto& ph : talk_phase) ph = phase(rng);
}

void Simulator::Impl::setupMotionFile() {
  traj = loadAnimFaceCsv(opt.motion_file);
  if (opt.motion_start_s >= traj.duration()) {
    throw std::invalid_argument("motion_start_s (" + std::to_string(opt.motion_start_s) + " s) is beyond the end of '" +
                                opt.motion_file + "' (" + std::to_string(traj.duration()) + " s)");
  }
  traj.sample(opt.motion_start_s, &traj_reference);
  // Map the named markers onto mesh landmarks.
  std::vector<Eigen::Vector3d> src, dst;
  std::vector<int> centre_vertices;
  for (size_t m = 0; m < traj.names.size(); ++m) {
    const auto it = face.animface_landmarks.find(traj.names[m]);
    if (it == face.animface_landmarks.end()) continue;
    if (std::find(centre_vertices.begin(), centre_vertices.end(), it->second) != centre_vertices.end()) continue;
    centre_vertices.push_back(it->second);
    centre_traj_marker.push_back(static_cast<int>(m));
    src.push_back(traj_reference[m]);
    dst.push_back(face.mesh.vertices[it->second]);
  }
  if (src.size() < 6) {
    throw std::runtime_error("motion file '" + opt.motion_file + "': only " + std::to_string(src.size()) +
                             " of its markers are in the landmark table (need >= 6)");
  }
  file_to_head = fitSimilarity(src, dst, true);
  // Stable markers carry the recorded rigid head motion.
  for (const char* name : {"ForeHead_M", "ForeHead_L", "ForeHead_R", "NoseTop", "NoseHead", "Leye_Inside", "Reye_Inside"}) {
    const int m = traj.indexOf(name);
    if (m >= 0) stable_markers.push_back(m);
  }
  if (stable_markers.size() < 3) {
    throw std::runtime_error(
        "motion file '" + opt.motion_file +
        "': needs at least 3 of the stable markers ForeHead_M/L/R, NoseTop, NoseHead, Leye_Inside, Reye_Inside");
  }
  // Fixed anchors (zero facial displacement) at the head markers and ears keep the far head still.
  std::vector<int> anchors = head_vertex;
  for (const char* a : {"ear_left", "ear_right"}) anchors.push_back(face.anatomyVertex(a));
  for (int v : anchors) {
    if (std::find(centre_vertices.begin(), centre_vertices.end(), v) != centre_vertices.end()) continue;
    centre_vertices.push_back(v);
    centre_traj_marker.push_back(-1);
  }
  std::vector<Eigen::Vector3d> centres;
  for (int v : centre_vertices) centres.push_back(face.mesh.vertices[v]);
  const RbfInterpolator rbf(centres);
  vertex_rbf = rbf.weightsFor(face.mesh.vertices);
  // Rigid markers do not move with the face.
  for (int v : head_vertex) vertex_rbf.row(v).setZero();
  has_motion = true;
}

Similarity Simulator::Impl::recordedMotion(double tt, std::vector<Eigen::Vector3d>* now,
                                           Eigen::Isometry3d* recorded_rigid) const {
  traj.sample(opt.motion_start_s + tt, now);
  std::vector<Eigen::Vector3d> a, b;
  for (int m : stable_markers) {
    a.push_back(traj_reference[m]);
    b.push_back((*now)[m]);
  }
  const Similarity rigid = fitSimilarity(a, b, false);  // now ≈ R ref + c
  // The recorded head motion, expressed in the head frame: T_h = S T S^-1.
  const Eigen::Matrix3d R = file_to_head.R;
  recorded_rigid->linear() = R * rigid.R * R.transpose();
  recorded_rigid->translation() = file_to_head.scale * (R * rigid.t) + file_to_head.t - recorded_rigid->linear() * file_to_head.t;
  return rigid;
}

Eigen::Isometry3d Simulator::Impl::simulatedHeadPose(double t) const {
  Eigen::Isometry3d recorded = Eigen::Isometry3d::Identity();
  if (has_motion) {
    std::vector<Eigen::Vector3d> now;
    recordedMotion(std::max(0.0, t - opt.neutral_seconds), &now, &recorded);
  }
  return neutral * headMotion(t) * recorded;
}

void Simulator::Impl::deform(double t, std::vector<Eigen::Vector3d>* vertices, Eigen::Isometry3d* recorded_rigid,
                             std::vector<double>* blendshape_weights) const {
  const auto& V0 = face.mesh.vertices;
  *vertices = V0;
  recorded_rigid->setIdentity();
  const double tt = std::max(0.0, t - opt.neutral_start_s - opt.neutral_seconds);
  if (is_ict) {
    std::vector<double> w = blendshapeWeights(tt);
    if (opt.expression_scale != 1.0) {
      for (auto& x : w) x = std::clamp(opt.expression_scale * x, 0.0, 1.0);
    }
    ict.deform(w, vertices);
    if (blendshape_weights) *blendshape_weights = std::move(w);
    return;
  }
  if (has_motion) {
    std::vector<Eigen::Vector3d> now;
    const Similarity rigid = recordedMotion(tt, &now, recorded_rigid);
    const int c = static_cast<int>(centre_traj_marker.size());
    Eigen::MatrixXd D = Eigen::MatrixXd::Zero(c, 3);
    const Eigen::Matrix3d to_head = file_to_head.scale * file_to_head.R;
    for (int j = 0; j < c; ++j) {
      const int m = centre_traj_marker[j];
      if (m < 0) continue;
      const Eigen::Vector3d local = rigid.R.transpose() * (now[m] - rigid.t) - traj_reference[m];
      D.row(j) = (opt.expression_scale * (to_head * local)).transpose();
    }
    const Eigen::MatrixXd disp = vertex_rbf * D;
    for (size_t v = 0; v < V0.size(); ++v) (*vertices)[v] += disp.row(static_cast<int>(v)).transpose();
    return;
  }
  double w_smile = 0.0, w_pucker = 0.0, w_brow = 0.0, w_puff = 0.0, w_jaw = 0.0;
  const double ramp = smoothstep(tt / 0.5);
  switch (expression) {
    case Expression::Neutral: break;
    case Expression::JawOpen: w_jaw = cycle(tt, 3.0); break;
    case Expression::Smile: w_smile = cycle(tt, 3.0); break;
    case Expression::Pucker: w_pucker = cycle(tt, 3.0); break;
    case Expression::BrowRaise: w_brow = cycle(tt, 3.0); break;
    case Expression::CheekPuff: w_puff = cycle(tt, 3.0); break;
    case Expression::Talking: {
      // Syllables (~2.7 Hz jaw), with slower lip rounding, smiles and brow accents.
      const auto& ph = talk_phase;
      w_jaw = ramp * 0.45 * (0.5 - 0.5 * std::cos(2.0 * kPi * 2.7 * tt + ph[0])) *
              (0.6 + 0.4 * std::sin(2.0 * kPi * 0.31 * tt + ph[1]));
      w_pucker = ramp * 0.5 * std::pow(std::max(0.0, std::sin(2.0 * kPi * 0.9 * tt + ph[2])), 2);
      w_smile = 0.35 * cycle(tt, 1.0 / 0.23);
      w_brow = ramp * 0.4 * std::pow(std::max(0.0, std::sin(2.0 * kPi * 0.37 * tt + ph[3])), 2);
      break;
    }
    case Expression::All: {
      const double seg = 3.0;
      const int k = static_cast<int>(std::floor(tt / seg)) % 6;
      const double w = cycle(std::fmod(tt, seg), seg);
      if (k == 0) w_jaw = w;
      if (k == 1) w_smile = w;
      if (k == 2) w_pucker = w;
      if (k == 3) w_brow = w;
      if (k == 4) w_puff = w;
      if (k == 5) {
        w_jaw = w * 0.45 * (0.5 - 0.5 * std::cos(2.0 * kPi * 2.7 * tt));
        w_pucker = 0.3 * w;
      }
      break;
    }
  }
  const double scale = opt.expression_scale;
  w_smile *= scale;
  w_pucker *= scale;
  w_brow *= scale;
  w_puff *= scale;
  w_jaw *= scale;
  for (size_t v = 0; v < V0.size(); ++v) {
    Eigen::Vector3d p =
        V0[v] + w_smile * smile_field[v] + w_pucker * pucker_field[v] + w_brow * brow_field[v] + w_puff * puff_field[v];
    const double angle = w_jaw * jaw_max_rad * jaw_weight[v];
    if (angle != 0.0) {
      const double c = std::cos(angle), s = std::sin(angle);
      const Eigen::Vector3d r = p - jaw_hinge;
      p = jaw_hinge + Eigen::Vector3d(r.x(), c * r.y() - s * r.z(), s * r.y() + c * r.z());
    }
    (*vertices)[v] = p;
  }
}

void Simulator::Impl::setupBlendshapeCurves() {
  const int K = static_cast<int>(ict.expression_names.size());
  const std::string& c = opt.blendshape_curves;
  if (c == "random") {
    curves = Curves::Random;
    curve_seed = opt.seed;
    return;
  }
  curves = Curves::Keyframes;
  if (c == "visemes") {
    // The vowels a-i-u-e-o as jaw and lip poses, each reached from the one before in 0.5 s,
    // the cycle starting and ending at the neutral face.
    const std::vector<std::vector<std::pair<const char*, double>>> vowels = {
        {},
        {{"jawOpen", 0.55},
         {"mouthLowerDown_L", 0.3},
         {"mouthLowerDown_R", 0.3},
         {"mouthStretch_L", 0.15},
         {"mouthStretch_R", 0.15}},
        {{"jawOpen", 0.12}, {"mouthSmile_L", 0.45}, {"mouthSmile_R", 0.45}, {"mouthStretch_L", 0.4}, {"mouthStretch_R", 0.4}},
        {{"jawOpen", 0.1}, {"mouthPucker", 0.75}, {"mouthFunnel", 0.35}},
        {{"jawOpen", 0.3},
         {"mouthSmile_L", 0.25},
         {"mouthSmile_R", 0.25},
         {"mouthStretch_L", 0.3},
         {"mouthStretch_R", 0.3},
         {"mouthUpperUp_L", 0.2},
         {"mouthUpperUp_R", 0.2}},
        {{"jawOpen", 0.4}, {"mouthFunnel", 0.65}, {"mouthPucker", 0.3}},
    };
    for (size_t v = 0; v < vowels.size(); ++v) {
      std::vector<double> w(K, 0.0);
      for (const auto& [name, value] : vowels[v]) {
        const int k = ict.expressionIndex(name);
        if (k < 0) throw std::runtime_error(std::string("the ICT face has no shape '") + name + "'");
        w[k] = value;
      }
      key_times.push_back(0.5 * static_cast<double>(v));
      key_weights.push_back(std::move(w));
    }
    keys_smooth = true;
    keys_period = 0.5 * static_cast<double>(vowels.size());
    return;
  }
  // A Live Link Face CSV: its ARKit weights on the ICT shapes.
  const std::vector<core::LiveLinkFrame> rows = core::readLiveLinkFaceCsv(c, rig.fps);
  const core::ArkitMapping mapping(ict.expression_names);
  for (const auto& row : rows) {
    key_times.push_back(row.time);
    std::vector<double> w = mapping.fromArkit(row.weights);
    for (auto& x : w) x = std::clamp(x, 0.0, 1.0);
    key_weights.push_back(std::move(w));
  }
}

std::vector<double> Simulator::Impl::blendshapeWeights(double tt) const {
  const int K = static_cast<int>(ict.expression_names.size());
  std::vector<double> w(K, 0.0);
  if (curves == Curves::Random) {
    // Bumps w = peak sin^2(pi (t - start) / duration): one starts every kSpacing seconds on a shape
    // drawn at random, so that about duration / kSpacing (3 to 4) are active at once.
    constexpr double kSpacing = 0.35, kMaxDuration = 1.6;
    const long last = static_cast<long>(std::floor(tt / kSpacing));
    const long first = std::max(0L, static_cast<long>(std::floor((tt - kMaxDuration) / kSpacing)));
    for (long j = first; j <= last; ++j) {
      std::mt19937 rng(curve_seed * 2654435761u ^ static_cast<std::uint32_t>(j * 40503 + 1));
      const int k = std::uniform_int_distribution<int>(0, K - 1)(rng);
      const double duration = std::uniform_real_distribution<double>(0.7, kMaxDuration)(rng);
      const double peak = std::uniform_real_distribution<double>(0.3, 1.0)(rng);
      const double u = (tt - j * kSpacing) / duration;
      if (u <= 0.0 || u >= 1.0) continue;
      const double s = std::sin(kPi * u);
      w[k] += peak * s * s;
    }
    for (auto& x : w) x = std::min(x, 1.0);
    return w;
  }
  double t = tt;
  if (keys_period > 0.0) t = std::fmod(tt, keys_period);
  if (t <= key_times.front()) return key_weights.front();
  if (keys_period > 0.0 && t >= key_times.back()) {
    // Back to the first key over the last stretch of the period.
    const double a = smoothstep((t - key_times.back()) / (keys_period - key_times.back()));
    for (int k = 0; k < K; ++k) w[k] = (1.0 - a) * key_weights.back()[k] + a * key_weights.front()[k];
    return w;
  }
  if (t >= key_times.back()) return key_weights.back();
  const size_t i = static_cast<size_t>(std::upper_bound(key_times.begin(), key_times.end(), t) - key_times.begin()) - 1;
  double a = (t - key_times[i]) / (key_times[i + 1] - key_times[i]);
  if (keys_smooth) a = smoothstep(a);
  for (int k = 0; k < K; ++k) w[k] = (1.0 - a) * key_weights[i][k] + a * key_weights[i + 1][k];
  return w;
}

void Simulator::Impl::setupMirrorMasks() {
  const int W = rig.camera.width(), H = rig.camera.height();
  for (int m = 0; m < 2; ++m) {
    const core::MirrorPlane& mirror = m == 0 ? rig.left_mirror : rig.right_mirror;
    mirror_mask[m] = cv::Mat1b::zeros(H, W);
    // The rectangle's outline, densely sampled so that lens distortion bends its edges.
    std::vector<cv::Point> outline;
    const int steps = 40;
    const double hw = 0.5 * mirror.width(), hh = 0.5 * mirror.height();
    const std::array<Eigen::Vector2d, 5> corners = {{{-hw, -hh}, {hw, -hh}, {hw, hh}, {-hw, hh}, {-hw, -hh}}};
    for (int e = 0; e < 4; ++e) {
      for (int k = 0; k < steps; ++k) {
        const Eigen::Vector2d uv = corners[e] + (corners[e + 1] - corners[e]) * (static_cast<double>(k) / steps);
        Eigen::Vector3d p = mirror.centre() + uv.x() * mirror.axisU() + uv.y() * mirror.axisV();
        if (p.z() < 0.01) p.z() = 0.01;
        const Eigen::Vector2d px = rig.camera.project(p);
        outline.emplace_back(static_cast<int>(std::lround(std::clamp(px.x(), -1e4, 1e4))),
                             static_cast<int>(std::lround(std::clamp(px.y(), -1e4, 1e4))));
      }
    }
    cv::fillPoly(mirror_mask[m], std::vector<std::vector<cv::Point>>{outline}, cv::Scalar(255));
  }
}

void Simulator::Impl::viewGeometry(core::View view, const std::vector<Eigen::Vector3d>& cam_vertices, ViewGeometry* g) const {
  const size_t n = cam_vertices.size();
  g->points.resize(n);
  g->pixels.resize(n);
  g->inv_z.resize(n);
  double x_lo = 1e9, y_lo = 1e9, x_hi = -1e9, y_hi = -1e9;
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d p = inView(view, cam_vertices[i]);
    g->points[i] = p;
    if (p.z() < 0.02) {
      g->pixels[i] = Eigen::Vector2d::Constant(std::numeric_limits<double>::quiet_NaN());
      g->inv_z[i] = 0.0;
      continue;
    }
    g->pixels[i] = rig.camera.project(p);
    g->inv_z[i] = 1.0 / p.z();
    x_lo = std::min(x_lo, g->pixels[i].x());
    x_hi = std::max(x_hi, g->pixels[i].x());
    y_lo = std::min(y_lo, g->pixels[i].y());
    y_hi = std::max(y_hi, g->pixels[i].y());
  }
  const int W = rig.camera.width(), H = rig.camera.height();
  g->bx0 = std::clamp(static_cast<int>(std::floor(x_lo)), 0, W);
  g->bx1 = std::clamp(static_cast<int>(std::ceil(x_hi)) + 1, 0, W);
  g->by0 = std::clamp(static_cast<int>(std::floor(y_lo)), 0, H);
  g->by1 = std::clamp(static_cast<int>(std::ceil(y_hi)) + 1, 0, H);
}

void Simulator::Impl::computeVisibility(FrameTruth* truth, const std::vector<Eigen::Vector3d>& marker_normals,
                                        const std::vector<Eigen::Vector3d>& /*vertex_normals*/) const {
  const size_t n = truth->positions.size();
  truth->visible.assign(n, {{false, false, false}});
  truth->pixels.assign(n, {{Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero(), Eigen::Vector2d::Zero()}});
  const int W = rig.camera.width(), H = rig.camera.height();
  ViewGeometry g;
  TriangleGrid grid;
  const auto& tris = face.mesh.triangles;
  for (int vi = 0; vi < core::kNumViews; ++vi) {
    const core::View view = static_cast<core::View>(vi);
    viewGeometry(view, truth->mesh_vertices, &g);
    grid.build(g, tris);
    for (size_t i = 0; i < n; ++i) {
      const Eigen::Vector3d& P = truth->positions[i];
      Eigen::Vector3d p = P, normal = marker_normals[i];
      if (view != core::View::Frontal) {
        const core::MirrorPlane& mirror = rig.mirror(view);
        if (!mirror.seesInMirror(P)) continue;
        p = mirror.reflectPoint(P);
        normal = mirror.reflectDirection(normal);
      } else {
        // A mirror between camera and marker hides it.
        bool blocked = false;
        for (const core::MirrorPlane* m : {&rig.left_mirror, &rig.right_mirror}) {
          double s = 0.0;
          Eigen::Vector3d hit;
          if (m->intersect(Eigen::Vector3d::Zero(), P, &hit, &s) && s > 0.0 && s < 1.0 && m->contains(hit)) blocked = true;
        }
        if (blocked) continue;
      }
      if (p.z() < 0.02) continue;
      if (normal.dot(-p) < kFacingCos * p.norm()) continue;  // faces away from the (virtual) camera
      const Eigen::Vector2d px = rig.camera.project(p);
      truth->pixels[i][vi] = px;
      if (!(px.x() >= 0.0 && px.y() >= 0.0 && px.x() <= W - 1.0 && px.y() <= H - 1.0)) continue;
      // Exact depth test: is any mesh triangle crossed by the marker's pixel ray nearer than it?
      truth->visible[i][vi] = !opt.occlusion || !grid.occluded(px, p.z() - kDepthTolerance);
    }
  }
}

FrameTruth Simulator::Impl::evaluate(std::uint32_t frame, double t, const Eigen::Isometry3d* head_pose_override) const {
  FrameTruth truth;
  truth.frame = frame;
  truth.stamp = t;
  std::vector<Eigen::Vector3d> head_vertices;
  Eigen::Isometry3d recorded = Eigen::Isometry3d::Identity();
  deform(t, &head_vertices, &recorded, &truth.blendshape_weights);
  truth.head_pose = head_pose_override ? *head_pose_override : Eigen::Isometry3d(neutral * headMotion(t) * recorded);
  const Eigen::Isometry3d& T = truth.head_pose;
  truth.mesh_vertices.resize(head_vertices.size());
  for (size_t v = 0; v < head_vertices.size(); ++v) truth.mesh_vertices[v] = T * head_vertices[v];
  std::vector<Eigen::Vector3d> vertex_normals;
  computeVertexNormals(truth.mesh_vertices, face.mesh.triangles, &vertex_normals);

  const size_t n = layout.markers.size();
  truth.positions.resize(n);
  std::vector<Eigen::Vector3d> marker_normals(n);
  for (int i = 0; i < num_facial; ++i) {
    const auto& tri = face.mesh.triangles[attach[i].triangle];
    const Eigen::Vector3d& b = attach[i].barycentric;
    truth.positions[i] =
        b[0] * truth.mesh_vertices[tri[0]] + b[1] * truth.mesh_vertices[tri[1]] + b[2] * truth.mesh_vertices[tri[2]];
    marker_normals[i] =
        (b[0] * vertex_normals[tri[0]] + b[1] * vertex_normals[tri[1]] + b[2] * vertex_normals[tri[2]]).normalized();
  }
  for (size_t h = 0; h < head_vertex.size(); ++h) {
    truth.positions[num_facial + h] = T * layout.markers[num_facial + h].neutral_position;
    marker_normals[num_facial + h] = vertex_normals[head_vertex[h]];
  }
  for (std::size_t k = 0; k < hidden_index.size(); ++k) {
    const auto [head, decoy] = hidden_index[k];
    truth.positions[decoy] = decoyPosition(rig, opt.hidden_head_markers[k], truth.positions[head]);
    marker_normals[decoy] = marker_normals[head];
  }
  computeVisibility(&truth, marker_normals, vertex_normals);
  for (std::size_t k = 0; k < hidden_index.size(); ++k)
    applyHiddenHeadMarker(opt.hidden_head_markers[k], frame, hidden_index[k].first, hidden_index[k].second, &truth.visible);
  return truth;
}

namespace {

// Per-pixel noise that depends only on (x, y, frame, seed): the rasteriser visits pixels in no
// fixed order across views, so a hash keeps renders reproducible.
std::uint32_t hashPixel(int x, int y, std::uint32_t frame, std::uint32_t seed) {
  std::uint32_t h = static_cast<std::uint32_t>(x) * 0x8da6b343u ^ static_cast<std::uint32_t>(y) * 0xd8163841u ^
                    frame * 0xcb1ab31fu ^ seed * 0x165667b1u;
  h ^= h >> 15;
  h *= 0x2c1b3c6du;
  h ^= h >> 12;
  return h;
}
// Approximately standard normal: the sum of four uniform bytes of successive hashes, centred and
// scaled (variance of a uniform 0..255 byte: 5461.25).
float gaussianFromHash(std::uint32_t* h) {
  *h ^= *h << 13;
  *h ^= *h >> 17;
  *h ^= *h << 5;
  const std::uint32_t v = *h;
  const int sum = int(v & 255u) + int((v >> 8) & 255u) + int((v >> 16) & 255u) + int(v >> 24);
  return static_cast<float>((sum - 510.0) / std::sqrt(4.0 * 5461.25));
}

}  // namespace

void Simulator::Impl::renderInto(const FrameTruth& truth, cv::Mat& bgr) const {
  const int W = rig.camera.width(), H = rig.camera.height();
  bgr.create(H, W, CV_8UC3);
  constexpr int kBackground = 5;
  bgr.setTo(cv::Scalar(kBackground, kBackground, kBackground));
  if (truth.mesh_vertices.size() != face.mesh.vertices.size()) {
    throw std::invalid_argument("render: the truth has no face mesh (was it made by this simulator?)");
  }
  std::vector<Eigen::Vector3d> normals;
  computeVertexNormals(truth.mesh_vertices, face.mesh.triangles, &normals);
  // Dim Lambertian skin lit by a lamp just above the camera; the same radiance reaches the mirrors.
  const Eigen::Vector3d lamp(0.0, -0.08, 0.0);
  std::vector<float> shade(truth.mesh_vertices.size());
  for (size_t v = 0; v < shade.size(); ++v) {
    const Eigen::Vector3d l = (lamp - truth.mesh_vertices[v]).normalized();
    shade[v] = static_cast<float>(5.0 + 27.0 * std::max(0.0, normals[v].dot(l)));
  }
  ViewGeometry g;
  std::array<DepthBuffer, core::kNumViews> depths;  // kept for the markers' per-pixel depth test
  const auto& tris = face.mesh.triangles;
  const float skin_noise = static_cast<float>(opt.skin_noise);
  for (int vi = 0; vi < core::kNumViews; ++vi) {
    const core::View view = static_cast<core::View>(vi);
    const cv::Mat1b* mask = view == core::View::Frontal ? nullptr : &mirror_mask[vi - 1];
    const float gain = view == core::View::Frontal ? 1.0f : static_cast<float>(kMirrorReflectance);
    viewGeometry(view, truth.mesh_vertices, &g);
    DepthBuffer& depth = depths[vi];
    depth.reset(g.bx0, g.by0, g.bx1, g.by1);
    rasterize(g.pixels, tris, g.bx0, g.by0, g.bx1, g.by1, [&](int x, int y, int t, double b0, double b1, double b2) {
      const auto& tri = tris[t];
      const float iz = static_cast<float>(b0 * g.inv_z[tri[0]] + b1 * g.inv_z[tri[1]] + b2 * g.inv_z[tri[2]]);
      float* d = depth.at(x, y);
      if (!d || iz <= *d) return;
      if (mask) {
        if (!(*mask)(y, x)) return;
      } else if (mirror_mask[0](y, x) || mirror_mask[1](y, x)) {
        return;  // the mirrors stand in front of everything behind them
      }
      *d = iz;
      float level = static_cast<float>(b0 * shade[tri[0]] + b1 * shade[tri[1]] + b2 * shade[tri[2]]);
      if (!face.skin[t]) level *= 0.35f;  // eyes and mouth opening are darker
      const float v = gain * level;
      cv::Vec3b& px = bgr.at<cv::Vec3b>(y, x);
      // Dark skin tone (BGR), with the sampling noise of a lit surface when asked for.
      if (skin_noise > 0.0f) {
        std::uint32_t h = hashPixel(x, y, truth.frame, opt.seed);
        const float tone[3] = {0.85f, 0.92f, 1.0f};
        for (int ch = 0; ch < 3; ++ch) {
          px[ch] = cv::saturate_cast<std::uint8_t>(v * tone[ch] * (1.0f + skin_noise * gaussianFromHash(&h)));
        }
      } else {
        const std::uint8_t v8 = cv::saturate_cast<std::uint8_t>(v);
        px = cv::Vec3b(cv::saturate_cast<std::uint8_t>(v8 * 0.85f), cv::saturate_cast<std::uint8_t>(v8 * 0.92f), v8);
      }
    });
  }
  // Markers: anti-aliased emissive discs in their class colour.
  const double edge = opt.marker_edge_px;  // pixels over which a disc's edge fades (optics + sensor blur)
  for (size_t i = 0; i < truth.positions.size(); ++i) {
    const auto& rgb = class_rgb[layout.markers[i].colour_class];
    for (int vi = 0; vi < core::kNumViews; ++vi) {
      if (!truth.visible[i][vi]) continue;
      const core::View view = static_cast<core::View>(vi);
      const Eigen::Vector3d p = inView(view, truth.positions[i]);
      const double r = markerRadiusPx(p);
      const Eigen::Vector2d c = truth.pixels[i][vi];
      const double gain =
          opt.marker_gain * kMarkerFullScale * brightness[i] * (view == core::View::Frontal ? 1.0 : kMirrorReflectance);
      const double reach = r + edge;
      const double sphere_radius_m = 0.5 * opt.marker_diameter_m;
      const int x0 = std::max(0, static_cast<int>(std::floor(c.x() - reach)));
      const int x1 = std::min(W - 1, static_cast<int>(std::ceil(c.x() + reach)));
      const int y0 = std::max(0, static_cast<int>(std::floor(c.y() - reach)));
      const int y1 = std::min(H - 1, static_cast<int>(std::ceil(c.y() + reach)));
      for (int y = y0; y <= y1; ++y) {
        cv::Vec3b* row = bgr.ptr<cv::Vec3b>(y);
        for (int x = x0; x <= x1; ++x) {
          const double d = std::hypot(x - c.x(), y - c.y());
          const double a = std::clamp((r + 0.5 * edge - d) / edge, 0.0, 1.0);
          if (a <= 0.0) continue;
          if (opt.partial_occlusion) {
            // The sphere's near surface on this pixel's ray against the face's nearest surface.
            const double u = std::min(1.0, d / r);
            const double sphere_z = p.z() - sphere_radius_m * std::sqrt(1.0 - u * u);
            const float face_inv_z = depths[vi].sample(x, y);
            if (face_inv_z > 0.0f && 1.0 / face_inv_z < sphere_z - kPartialOcclusionTolerance) continue;
          }
          cv::Vec3b& px = row[x];
          for (int ch = 0; ch < 3; ++ch) {
            const double src = markerChannel(gain, rgb[2 - ch]);  // BGR
            px[ch] = cv::saturate_cast<std::uint8_t>(px[ch] * (1.0 - a) + src * a);
          }
        }
      }
    }
  }
}

Simulator::Simulator(const core::RigConfig& rig, const SimOptions& options) : impl_(std::make_unique<Impl>()) {
  impl_->rig = rig;
  impl_->opt = options;
  impl_->setup();
}
Simulator::~Simulator() = default;
Simulator::Simulator(Simulator&&) noexcept = default;
Simulator& Simulator::operator=(Simulator&&) noexcept = default;

const core::RigConfig& Simulator::rig() const { return impl_->rig; }
const SimOptions& Simulator::options() const { return impl_->opt; }
const core::MarkerLayout& Simulator::layout() const { return impl_->layout; }
Eigen::Isometry3d Simulator::neutralHeadPose() const { return impl_->neutral; }
const std::vector<Eigen::Vector3d>& Simulator::neutralMeshVertices() const { return impl_->face.mesh.vertices; }
const std::vector<std::array<int, 3>>& Simulator::meshTriangles() const { return impl_->face.mesh.triangles; }
const std::vector<std::string>& Simulator::blendshapeNames() const { return impl_->ict.expression_names; }

std::uint32_t Simulator::motionFrames() const {
  if (impl_->is_ict && impl_->curves == Impl::Curves::Keyframes && impl_->keys_period == 0.0) {
    return static_cast<std::uint32_t>(std::floor(
               (impl_->key_times.back() + impl_->opt.neutral_seconds + impl_->opt.neutral_start_s) * impl_->rig.fps + 1e-9)) +
           1;
  }
  if (!impl_->has_motion) return 0;
  const double usable = impl_->traj.duration() - impl_->opt.motion_start_s;
  return static_cast<std::uint32_t>(
             std::floor((usable + impl_->opt.neutral_seconds + impl_->opt.neutral_start_s) * impl_->rig.fps + 1e-9)) +
         1;
}

FrameTruth Simulator::truth(std::uint32_t frame) const { return impl_->evaluate(frame, frame / impl_->rig.fps, nullptr); }

FrameTruth Simulator::truthWithHeadPose(std::uint32_t frame, const Eigen::Isometry3d& head_pose) const {
  return impl_->evaluate(frame, frame / impl_->rig.fps, &head_pose);
}

namespace {

// Chroma subsampling and compression (SimOptions) of a rendered BGR frame.
void applyRecordingEffects(const SimOptions& opt, cv::Mat& bgr) {
  if (opt.chroma_subsampling != "none") {
    // Full-resolution luma, chroma averaged over 2x2 (4:2:0) or 4x1 (4:1:1) blocks and replicated
    // back, as a camcorder records and a decoder without chroma interpolation shows it.
    const int bx = opt.chroma_subsampling == "4:2:0" ? 2 : 4, by = opt.chroma_subsampling == "4:2:0" ? 2 : 1;
    cv::Mat ycc;
    cv::cvtColor(bgr, ycc, cv::COLOR_BGR2YCrCb);
    for (int y0 = 0; y0 < ycc.rows; y0 += by)
      for (int x0 = 0; x0 < ycc.cols; x0 += bx) {
        const int y1 = std::min(ycc.rows, y0 + by), x1 = std::min(ycc.cols, x0 + bx);
        int sum_cr = 0, sum_cb = 0;
        for (int y = y0; y < y1; ++y)
          for (int x = x0; x < x1; ++x) {
            const cv::Vec3b& p = ycc.at<cv::Vec3b>(y, x);
            sum_cr += p[1];
            sum_cb += p[2];
          }
        const int n = (y1 - y0) * (x1 - x0);
        const auto cr = static_cast<std::uint8_t>((sum_cr + n / 2) / n), cb = static_cast<std::uint8_t>((sum_cb + n / 2) / n);
        for (int y = y0; y < y1; ++y)
          for (int x = x0; x < x1; ++x) {
            cv::Vec3b& p = ycc.at<cv::Vec3b>(y, x);
            p[1] = cr;
            p[2] = cb;
          }
      }
    cv::cvtColor(ycc, bgr, cv::COLOR_YCrCb2BGR);
  }
  if (opt.jpeg_quality > 0) {
    std::vector<std::uint8_t> encoded;
    core::encodeImage(".jpg", bgr, encoded, {cv::IMWRITE_JPEG_QUALITY, opt.jpeg_quality});
    bgr = core::decodeImage(encoded, cv::IMREAD_COLOR);
  }
}

}  // namespace

int shutterSamples(double shutter) {
  // About 16 renders per frame period keep a marker's blur smooth up to fast heads (a few pixels
  // of travel per frame); at least 2 once the exposure is not instantaneous.
  if (!(shutter > 0.0)) return 1;
  return std::max(2, static_cast<int>(std::ceil(16.0 * std::min(shutter, 1.0))));
}

void Simulator::Impl::renderExposure(const FrameTruth& truth, cv::Mat& bgr) const {
  const int samples = shutterSamples(opt.shutter);
  if (samples == 1) {
    renderInto(truth, bgr);
    return;
  }
  // The mean of renders at evenly spaced instants across the exposure, centred on the frame's stamp.
  // The head moves over the exposure as the simulated motion does around the truth's own pose
  // (the same pose for a frame of the simulated motion; a given pose moves by the same amount).
  const double exposure = opt.shutter / rig.fps;
  const Eigen::Isometry3d from_stamp = truth.head_pose * simulatedHeadPose(truth.stamp).inverse();
  cv::Mat sum, sub;
  for (int k = 0; k < samples; ++k) {
    const double t = truth.stamp + exposure * ((k + 0.5) / samples - 0.5);
    const Eigen::Isometry3d pose = from_stamp * simulatedHeadPose(t);
    renderInto(evaluate(truth.frame, t, &pose), sub);
    if (k == 0) {
      sub.convertTo(sum, CV_32FC3);
    } else {
      cv::accumulate(sub, sum);
    }
  }
  sum.convertTo(bgr, CV_8UC3, 1.0 / samples);
}

void Simulator::render(const FrameTruth& truth, cv::Mat& bgr) const {
  const Impl& im = *impl_;
  im.renderExposure(truth, bgr);
  if (im.opt.interlaced) {
    // The odd field is exposed half a frame later.
    const FrameTruth later = im.evaluate(truth.frame, truth.stamp + 0.5 / im.rig.fps, nullptr);
    cv::Mat second;
    im.renderExposure(later, second);
    for (int y = 1; y < bgr.rows; y += 2) second.row(y).copyTo(bgr.row(y));
  }
  if (!im.noise_table.empty()) {
    std::mt19937 rng(im.opt.seed * 2654435761u ^ (truth.frame + 0x9e3779b9u));
    const size_t span = im.noise_table.size() - 3 * static_cast<size_t>(bgr.cols);
    std::uniform_int_distribution<size_t> offset(0, span - 1);
    for (int y = 0; y < bgr.rows; ++y) {
      std::uint8_t* row = bgr.ptr<std::uint8_t>(y);
      const std::int16_t* n = &im.noise_table[offset(rng)];
      for (int k = 0; k < 3 * bgr.cols; ++k) row[k] = cv::saturate_cast<std::uint8_t>(row[k] + n[k]);
    }
  }
  applyRecordingEffects(im.opt, bgr);
}

core::BlobFrame Simulator::truthBlobs(const FrameTruth& truth) const {
  const Impl& im = *impl_;
  core::BlobFrame out;
  out.stamp = truth.stamp;
  out.frame = truth.frame;
  out.image_width = im.rig.camera.width();
  out.image_height = im.rig.camera.height();
  for (size_t i = 0; i < truth.positions.size(); ++i) {
    for (int vi = 0; vi < core::kNumViews; ++vi) {
      if (!truth.visible[i][vi]) continue;
      const core::View view = static_cast<core::View>(vi);
      const double r = im.markerRadiusPx(im.inView(view, truth.positions[i]));
      core::Blob b;
      b.x = truth.pixels[i][vi].x();
      b.y = truth.pixels[i][vi].y();
      b.area = static_cast<float>(kPi * r * r);
      b.intensity = im.brightness[i] * static_cast<float>(view == core::View::Frontal ? 1.0 : kMirrorReflectance);
      b.colour_class = im.layout.markers[i].colour_class;
      b.view = view;
      b.marker_id = static_cast<std::int32_t>(im.layout.markers[i].id);
      out.blobs.push_back(b);
    }
  }
  return out;
}

core::MarkerFrame Simulator::truthMarkers(const FrameTruth& truth) const {
  const Impl& im = *impl_;
  core::MarkerFrame out;
  out.stamp = truth.stamp;
  out.frame = truth.frame;
  out.markers.resize(truth.positions.size());
  for (size_t i = 0; i < truth.positions.size(); ++i) {
    const core::MarkerSpec& spec = im.layout.markers[i];
    core::MarkerState& m = out.markers[i];
    m.id = spec.id;
    m.name = spec.name;
    m.colour_class = spec.colour_class;
    m.head_marker = spec.head_marker;
    m.position = truth.positions[i];
    m.status = core::MarkerStatus::Tracked;
    m.quality = 1.0f;
    m.views = 0;
    for (int v = 0; v < core::kNumViews; ++v) {
      if (truth.visible[i][v]) m.views |= core::viewBit(static_cast<core::View>(v));
    }
  }
  out.num_tracked = static_cast<std::uint32_t>(out.markers.size());
  return out;
}

}  // namespace sim
}  // namespace mirror_mocap
