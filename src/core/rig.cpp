#include "mirror_mocap/core/rig.h"

#include "mirror_mocap/core/yaml_io.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace mirror_mocap {
namespace core {

namespace {

// 1 when the region holds the pixel, else 0, without branches (the four comparisons counted).
inline int holds(const ImageRegion& g, double x, double y) {
  return (static_cast<int>(x >= g.x_min) + static_cast<int>(x < g.x_max) + static_cast<int>(y >= g.y_min) +
          static_cast<int>(y < g.y_max)) >>
         2;
}

}  // namespace

// Without branches: extraction asks for every blob, and which view the next blob lies in (left
// mirror, face, right mirror along a row) is not predictable. No pixel lies in two regions
// (validateRig), so the view is the sum of each region's test times its number.
bool RigConfig::viewOf(double x, double y, View* view) const {
  const int left = holds(view_regions[static_cast<int>(View::LeftMirror)], x, y);
  const int right = holds(view_regions[static_cast<int>(View::RightMirror)], x, y);
  const int frontal = holds(view_regions[static_cast<int>(View::Frontal)], x, y);
  *view = static_cast<View>(left * static_cast<int>(View::LeftMirror) + right * static_cast<int>(View::RightMirror) +
                            frontal * static_cast<int>(View::Frontal));
  return (left | right | frontal) != 0;
}

void validateRig(const RigConfig& rig, const std::string& source) {
  auto fail = [&](const std::string& key, const std::string& why) {
    throw std::runtime_error("rig file '" + source + "': " + key + ": " + why);
  };
  auto num = [](double v) {
    std::ostringstream os;
    os << v;
    return os.str();
  };
  auto vec = [&](const Eigen::Vector3d& v) { return "[" + num(v.x()) + ", " + num(v.y()) + ", " + num(v.z()) + "]"; };
  const double width = rig.camera.width(), height = rig.camera.height();
  const std::string image = num(width) + "x" + num(height);

  // Views: inside the image, and no pixel in two of them (a blob is one view's).
  const View views[] = {View::Frontal, View::LeftMirror, View::RightMirror};
  auto regionText = [&](const ImageRegion& g) {
    return "[" + num(g.x_min) + ", " + num(g.y_min) + ", " + num(g.x_max) + ", " + num(g.y_max) + "]";
  };
  for (View v : views) {
    const ImageRegion& g = rig.view_regions[static_cast<int>(v)];
    const std::string key = std::string("views.") + viewName(v);
    if (!(std::isfinite(g.x_min) && std::isfinite(g.y_min) && std::isfinite(g.x_max) && std::isfinite(g.y_max)))
      fail(key, "not finite");
    if (!(g.x_max > g.x_min && g.y_max > g.y_min)) fail(key, regionText(g) + " is empty (needs [x_min, y_min, x_max, y_max])");
    if (g.x_min < 0.0 || g.y_min < 0.0 || g.x_max > width || g.y_max > height)
      fail(key, regionText(g) + " reaches outside the " + image + " image (camera.width, camera.height)");
  }
  for (int a = 0; a < kNumViews; ++a) {
    for (int b = a + 1; b < kNumViews; ++b) {
      const ImageRegion& p = rig.view_regions[static_cast<int>(views[a])];
      const ImageRegion& q = rig.view_regions[static_cast<int>(views[b])];
      const double overlap_x = std::min(p.x_max, q.x_max) - std::max(p.x_min, q.x_min);
      const double overlap_y = std::min(p.y_max, q.y_max) - std::max(p.y_min, q.y_min);
      if (overlap_x > 0.0 && overlap_y > 0.0) {
        fail(std::string("views.") + viewName(views[a]),
             regionText(p) + " overlaps views." + viewName(views[b]) + " " + regionText(q) + " (each pixel belongs to one view)");
      }
    }
  }

  // Face box: in front of the camera.
  const Box3& box = rig.face_box;
  if (!box.min.allFinite() || !box.max.allFinite()) fail("face_box", "not finite");
  if (!(box.max.array() > box.min.array()).all()) fail("face_box", "max " + vec(box.max) + " must exceed min " + vec(box.min));
  if (!(box.min.z() > 0.0))
    fail("face_box.min", "z = " + num(box.min.z()) + " m: the face box must lie in front of the camera (z > 0)");

  // Mirrors: in front of the camera, facing it and the face, and showing the face in the image.
  const Eigen::Vector3d face = 0.5 * (box.min + box.max);
  for (const MirrorPlane* m : {&rig.left_mirror, &rig.right_mirror}) {
    const std::string key = std::string("mirrors.") + (m == &rig.left_mirror ? "left" : "right");
    const Eigen::Vector3d& c = m->centre();
    const Eigen::Vector3d& n = m->normal();
    if (!(c.z() > 0.0)) fail(key + ".centre", vec(c) + " is not in front of the camera (z > 0)");
    if (!(n.dot(-c) > 0.0)) fail(key + ".normal", vec(n) + " does not face the camera (normal . (camera - centre) <= 0)");
    if (!(n.dot(face - c) > 0.0))
      fail(key + ".normal", vec(n) + " does not face the face box centre " + vec(face) + " (normal . (face - centre) <= 0)");
    const Eigen::Vector3d mirrored = m->reflectPoint(face);
    if (!(mirrored.z() > 0.0))
      fail(key, "the mirrored face box centre " + vec(mirrored) + " is behind the camera: the mirror cannot show the face");
    const Eigen::Vector2d px = rig.camera.project(mirrored);
    if (!(px.allFinite() && px.x() >= 0.0 && px.x() < width && px.y() >= 0.0 && px.y() < height)) {
      fail(key, "the mirrored face box centre projects to pixel (" + num(px.x()) + ", " + num(px.y()) + "), outside the " +
                    image + " image: the mirror does not show the face");
    }
    if (!m->seesInMirror(face)) {
      fail(key, "the camera's ray to the mirrored face box centre " + vec(mirrored) + " misses the " + num(m->width()) + " x " +
                    num(m->height()) + " m mirror about " + vec(c) + ": the mirror does not show the face");
    }
    const View v = m == &rig.left_mirror ? View::LeftMirror : View::RightMirror;
    const ImageRegion& region = rig.view_regions[static_cast<int>(v)];
    if (!region.contains(px.x(), px.y())) {
      fail(std::string("views.") + viewName(v), regionText(region) + " does not hold pixel (" + num(px.x()) + ", " + num(px.y()) +
                                                    "), where " + key + " shows the face box centre");
    }
  }
  // The face seen directly: the face box centre inside the frontal view.
  const Eigen::Vector2d px = rig.camera.project(face);
  const ImageRegion& frontal = rig.view_regions[static_cast<int>(View::Frontal)];
  if (!(px.allFinite() && frontal.contains(px.x(), px.y()))) {
    fail("views.frontal", regionText(frontal) + " does not hold pixel (" + num(px.x()) + ", " + num(px.y()) +
                              "), where the camera sees the face box centre " + vec(face));
  }
}

std::string radialDistortionFold(const CameraModel& camera) {
  const auto& D = camera.D();
  const double k1 = D[0], k2 = D[1], k3 = D[4];
  // The distorted radius of the image's farthest corner, in normalised coordinates.
  double corner = 0.0;
  for (const double x : {0.0, static_cast<double>(camera.width())}) {
    for (const double y : {0.0, static_cast<double>(camera.height())}) {
      corner = std::max(corner, std::hypot((x - camera.cx()) / camera.fx(), (y - camera.cy()) / camera.fy()));
    }
  }
  if (!(corner > 0.0)) return {};
  // r_d(r) = r (1 + k1 r^2 + k2 r^4 + k3 r^6) must rise until it reaches the corner.
  constexpr int kSteps = 4000;
  const double step = 4.0 * corner / kSteps;
  for (int i = 0; i <= kSteps; ++i) {
    const double r = i * step, r2 = r * r;
    const double slope = 1.0 + 3.0 * k1 * r2 + 5.0 * k2 * r2 * r2 + 7.0 * k3 * r2 * r2 * r2;
    const double rd = r * (1.0 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2);
    if (rd >= corner) return {};
    if (!(slope > 0.0)) {
      std::ostringstream os;
      os << "the radial distortion (k1 " << k1 << ", k2 " << k2 << ", k3 " << k3 << ") folds back at " << rd / corner * 100.0
         << " % of the way to the image corners (normalised radius " << rd << "): not a calibration of this " << camera.width()
         << "x" << camera.height() << " camera";
      return os.str();
    }
  }
  std::ostringstream os;
  os << "the radial distortion (k1 " << k1 << ", k2 " << k2 << ", k3 " << k3
     << ") never reaches the image corners: not a calibration of this " << camera.width() << "x" << camera.height() << " camera";
  return os.str();
}

RigConfig loadRig(const std::string& path) {
  const YamlFileReader r("rig file", path);
  const YAML::Node& root = r.root();
  r.onlyKeys(root, "", {"camera", "mirrors", "views", "face_box"});

  RigConfig rig;
  if (!r.has(root, "camera")) r.fail("camera", "missing");
  const YAML::Node cam = root["camera"];
  r.onlyKeys(cam, "camera", {"frame_id", "width", "height", "fps", "K", "D", "distortion_model"});
  if (r.has(cam, "frame_id")) rig.camera_frame = r.string(cam["frame_id"], "camera.frame_id");
  rig.fps = r.number(cam["fps"], "camera.fps", kMinRigFps, kMaxRigFps);
  const auto width = static_cast<int>(r.integer(cam["width"], "camera.width", 1, kMaxImageSide));
  const auto height = static_cast<int>(r.integer(cam["height"], "camera.height", 1, kMaxImageSide));
  // K = [fx s cx; 0 fy cy; 0 0 1]: focal lengths in pixels, the principal point inside the image.
  r.sequence(cam["K"], "camera.K", 9);
  const YAML::Node kn = cam["K"];
  const auto kKey = [](int i) { return "camera.K[" + std::to_string(i) + "]"; };
  std::vector<double> k(9);
  k[0] = r.number(kn[0], kKey(0) + " (fx)", kMinFocalLength, kMaxFocalLength);
  k[1] = r.number(kn[1], kKey(1) + " (skew)", -kMaxFocalLength, kMaxFocalLength);
  k[2] = r.number(kn[2], kKey(2) + " (cx)", 0.0, width);
  k[3] = r.number(kn[3], kKey(3), 0.0, 0.0);
  k[4] = r.number(kn[4], kKey(4) + " (fy)", kMinFocalLength, kMaxFocalLength);
  k[5] = r.number(kn[5], kKey(5) + " (cy)", 0.0, height);
  k[6] = r.number(kn[6], kKey(6), 0.0, 0.0);
  k[7] = r.number(kn[7], kKey(7), 0.0, 0.0);
  k[8] = r.number(kn[8], kKey(8), 1.0, 1.0);
  // D = [k1 k2 p1 p2 k3]
  r.sequence(cam["D"], "camera.D", 5);
  const YAML::Node dn = cam["D"];
  const char* const kD[5] = {" (k1)", " (k2)", " (p1)", " (p2)", " (k3)"};
  std::vector<double> d(5);
  for (int i = 0; i < 5; ++i) {
    const double limit = i == 2 || i == 3 ? kMaxTangentialDistortion : kMaxRadialDistortion;
    d[i] = r.number(dn[i], "camera.D[" + std::to_string(i) + "]" + kD[i], -limit, limit);
  }
  if (r.has(cam, "distortion_model") && r.string(cam["distortion_model"], "camera.distortion_model") != "plumb_bob") {
    r.fail(cam["distortion_model"], "camera.distortion_model", "only plumb_bob is supported");
  }
  try {
    rig.camera =
        CameraModel(width, height, {k[0], k[1], k[2], k[3], k[4], k[5], k[6], k[7], k[8]}, {d[0], d[1], d[2], d[3], d[4]});
  } catch (const std::invalid_argument& e) {
    r.fail(cam, "camera", e.what());
  }
  const std::string folds = radialDistortionFold(rig.camera);
  if (!folds.empty()) r.fail(cam["D"], "camera.D", folds);

  if (!r.has(root, "mirrors") || !root["mirrors"].IsMap()) r.fail("mirrors", "missing (a map with 'left' and 'right')");
  const YAML::Node mirrors = root["mirrors"];
  r.onlyKeys(mirrors, "mirrors", {"left", "right"});
  for (const std::string side : {"left", "right"}) {
    const std::string key = "mirrors." + side;
    if (!r.has(mirrors, side)) r.fail(key, "missing");
    const YAML::Node m = mirrors[side];
    r.onlyKeys(m, key, {"normal", "distance", "centre", "width", "height"});
    try {
      MirrorPlane plane(side, r.vec3(m["normal"], key + ".normal", -1e6, 1e6),
                        r.number(m["distance"], key + ".distance", -kMaxRigDistance, kMaxRigDistance),
                        r.vec3(m["centre"], key + ".centre", -kMaxRigDistance, kMaxRigDistance),
                        r.number(m["width"], key + ".width", 1e-3, kMaxRigDistance),
                        r.number(m["height"], key + ".height", 1e-3, kMaxRigDistance));
      (side == "left" ? rig.left_mirror : rig.right_mirror) = plane;
    } catch (const std::invalid_argument& e) {
      r.fail(m, key, e.what());
    }
  }

  if (!r.has(root, "views")) r.fail("views", "missing");
  const YAML::Node views = root["views"];
  r.onlyKeys(views, "views", {"frontal", "left", "right"});
  for (View v : {View::Frontal, View::LeftMirror, View::RightMirror}) {
    const std::string key = std::string("views.") + viewName(v);
    const auto b = r.numbers(views[viewName(v)], key, 4, -kMaxImageSide, 2.0 * kMaxImageSide);
    ImageRegion reg{b[0], b[1], b[2], b[3]};
    if (!(reg.x_max > reg.x_min) || !(reg.y_max > reg.y_min))
      r.fail(views[viewName(v)], key, "needs [x_min, y_min, x_max, y_max]");
    rig.view_regions[static_cast<int>(v)] = reg;
  }

  if (!r.has(root, "face_box")) r.fail("face_box", "missing");
  const YAML::Node box = root["face_box"];
  r.onlyKeys(box, "face_box", {"min", "max"});
  rig.face_box.min = r.vec3(box["min"], "face_box.min", -kMaxRigDistance, kMaxRigDistance);
  rig.face_box.max = r.vec3(box["max"], "face_box.max", -kMaxRigDistance, kMaxRigDistance);
  if (!(rig.face_box.max.array() > rig.face_box.min.array()).all()) r.fail(box, "face_box", "max must exceed min");
  validateRig(rig, path);
  return rig;
}

namespace {
void keyDoubles(YAML::Emitter& out, const std::string& key, const std::vector<double>& v) {
  out << YAML::Key << key << YAML::Value;
  emitDoubles(out, v);
}
}  // namespace

void saveRig(const RigConfig& rig, const std::string& path) {
  const CameraModel& c = rig.camera;
  YAML::Emitter out;
  out.SetIndent(2);
  out << YAML::BeginMap;
  out << YAML::Key << "camera" << YAML::Value << YAML::BeginMap;
  out << YAML::Key << "frame_id" << YAML::Value;
  emitString(out, rig.camera_frame);
  out << YAML::Key << "width" << YAML::Value << c.width() << YAML::Key << "height" << YAML::Value << c.height();
  out << YAML::Key << "fps" << YAML::Value << yamlDouble(rig.fps);
  keyDoubles(out, "K", {c.K().begin(), c.K().end()});
  out << YAML::Key << "distortion_model" << YAML::Value << "plumb_bob";
  keyDoubles(out, "D", {c.D().begin(), c.D().end()});
  out << YAML::EndMap;
  out << YAML::Key << "mirrors" << YAML::Value << YAML::BeginMap;
  for (const MirrorPlane* m : {&rig.left_mirror, &rig.right_mirror}) {
    out << YAML::Key << (m == &rig.left_mirror ? "left" : "right") << YAML::Value << YAML::BeginMap;
    keyDoubles(out, "normal", {m->normal().x(), m->normal().y(), m->normal().z()});
    out << YAML::Key << "distance" << YAML::Value << yamlDouble(m->distance());
    keyDoubles(out, "centre", {m->centre().x(), m->centre().y(), m->centre().z()});
    out << YAML::Key << "width" << YAML::Value << yamlDouble(m->width());
    out << YAML::Key << "height" << YAML::Value << yamlDouble(m->height());
    out << YAML::EndMap;
  }
  out << YAML::EndMap;
  out << YAML::Key << "views" << YAML::Value << YAML::BeginMap;
  for (View v : {View::Frontal, View::LeftMirror, View::RightMirror}) {
    const ImageRegion& g = rig.view_regions[static_cast<int>(v)];
    keyDoubles(out, viewName(v), {g.x_min, g.y_min, g.x_max, g.y_max});
  }
  out << YAML::EndMap;
  out << YAML::Key << "face_box" << YAML::Value << YAML::BeginMap;
  keyDoubles(out, "min", {rig.face_box.min.x(), rig.face_box.min.y(), rig.face_box.min.z()});
  keyDoubles(out, "max", {rig.face_box.max.x(), rig.face_box.max.y(), rig.face_box.max.z()});
  out << YAML::EndMap;
  out << YAML::EndMap;
  writeYamlFile(out, path, "rig file");
}

}  // namespace core
}  // namespace mirror_mocap
