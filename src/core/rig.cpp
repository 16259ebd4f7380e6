#include "mirror_mocap/core/rig.h"

#include <opencv2/core.hpp>

#include "mirror_mocap/core/yaml_check.h"

#include <cmath>
#include <set>
#include <sstream>
#include <stdexcept>

namespace mirror_mocap {
namespace core {

bool RigConfig::viewOf(double x, double y, View* view) const {
  for (View v : {View::LeftMirror, View::RightMirror, View::Frontal}) {
    if (view_regions[static_cast<int>(v)].contains(x, y)) {
      *view = v;
      return true;
    }
  }
  return false;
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
        fail(std::string("views.") + viewName(views[a]), regionText(p) + " overlaps views." + viewName(views[b]) + " " +
                                                            regionText(q) + " (each pixel belongs to one view)");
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
  }
}

namespace {

struct Reader {
  std::string path;

  [[noreturn]] void fail(const std::string& key, const std::string& why) const {
    throw std::runtime_error("rig file '" + path + "': " + key + ": " + why);
  }

  double number(const cv::FileNode& node, const std::string& key) const {
    if (node.empty() || node.isNone()) fail(key, "missing");
    if (!node.isReal() && !node.isInt()) fail(key, "not a number");
    const double v = static_cast<double>(node);
    if (!std::isfinite(v)) fail(key, "not finite");
    return v;
  }

  std::vector<double> numbers(const cv::FileNode& node, const std::string& key, size_t n) const {
    if (node.empty() || node.isNone()) fail(key, "missing");
    if (!node.isSeq()) fail(key, "not a list");
    if (node.size() != n) fail(key, "expected " + std::to_string(n) + " numbers, got " + std::to_string(node.size()));
    std::vector<double> out;
    for (size_t i = 0; i < n; ++i) out.push_back(number(node[static_cast<int>(i)], key + "[" + std::to_string(i) + "]"));
    return out;
  }

  Eigen::Vector3d vec3(const cv::FileNode& node, const std::string& key) const {
    const auto v = numbers(node, key, 3);
    return {v[0], v[1], v[2]};
  }

  void onlyKeys(const cv::FileNode& node, const std::string& where, const std::set<std::string>& allowed) const {
    // FileNode::keys() throws cv::Exception on anything but a map.
    if (!node.isMap()) fail(where.empty() ? "top level" : where, "not a map of keys");
    for (const auto& key : node.keys()) {
      if (!allowed.count(key)) fail(where.empty() ? key : where + "." + key, "unknown key");
    }
  }
};

}  // namespace

RigConfig loadRig(const std::string& path) {
  Reader r{path};
  cv::FileStorage fs;
  // Text OpenCV's parser would hang on is rejected before it is parsed.
  if (const std::string problem = yamlFileIndentationProblem(path); !problem.empty())
    r.fail("file", "is not valid YAML: " + problem);
  bool opened = false;
  try {
    opened = fs.open(path, cv::FileStorage::READ);
  } catch (const cv::Exception& e) {
    r.fail("file", std::string("is not valid YAML (it must start with '%YAML 1.0'): ") + e.what());
  } catch (const std::exception& e) {
    // OpenCV's parser rethrows what it hits on some malformed text (std::length_error).
    r.fail("file", std::string("is not valid YAML: ") + e.what());
  }
  if (!opened) r.fail("file", "cannot be opened");
  const cv::FileNode root = fs.root();
  r.onlyKeys(root, "", {"camera", "mirrors", "views", "face_box"});

  RigConfig rig;
  const cv::FileNode cam = root["camera"];
  if (cam.empty()) r.fail("camera", "missing");
  r.onlyKeys(cam, "camera", {"frame_id", "width", "height", "fps", "K", "D", "distortion_model"});
  if (!cam["frame_id"].empty()) rig.camera_frame = static_cast<std::string>(cam["frame_id"]);
  rig.fps = r.number(cam["fps"], "camera.fps");
  if (!(rig.fps > 0.0)) r.fail("camera.fps", "must be positive");
  const double width = r.number(cam["width"], "camera.width");
  const double height = r.number(cam["height"], "camera.height");
  const auto k = r.numbers(cam["K"], "camera.K", 9);
  const auto d = r.numbers(cam["D"], "camera.D", 5);
  if (!cam["distortion_model"].empty() && static_cast<std::string>(cam["distortion_model"]) != "plumb_bob") {
    r.fail("camera.distortion_model", "only plumb_bob is supported");
  }
  try {
    rig.camera = CameraModel(static_cast<int>(width), static_cast<int>(height),
                             {k[0], k[1], k[2], k[3], k[4], k[5], k[6], k[7], k[8]}, {d[0], d[1], d[2], d[3], d[4]});
  } catch (const std::invalid_argument& e) {
    r.fail("camera", e.what());
  }

  const cv::FileNode mirrors = root["mirrors"];
  if (mirrors.empty() || !mirrors.isMap()) r.fail("mirrors", "missing (a map with 'left' and 'right')");
  r.onlyKeys(mirrors, "mirrors", {"left", "right"});
  for (const std::string side : {"left", "right"}) {
    const cv::FileNode m = mirrors[side];
    const std::string key = "mirrors." + side;
    if (m.empty()) r.fail(key, "missing");
    r.onlyKeys(m, key, {"normal", "distance", "centre", "width", "height"});
    try {
      MirrorPlane plane(side, r.vec3(m["normal"], key + ".normal"), r.number(m["distance"], key + ".distance"),
                        r.vec3(m["centre"], key + ".centre"), r.number(m["width"], key + ".width"),
                        r.number(m["height"], key + ".height"));
      (side == "left" ? rig.left_mirror : rig.right_mirror) = plane;
    } catch (const std::invalid_argument& e) {
      r.fail(key, e.what());
    }
  }

  const cv::FileNode views = root["views"];
  if (views.empty()) r.fail("views", "missing");
  r.onlyKeys(views, "views", {"frontal", "left", "right"});
  for (View v : {View::Frontal, View::LeftMirror, View::RightMirror}) {
    const std::string key = std::string("views.") + viewName(v);
    const auto b = r.numbers(views[viewName(v)], key, 4);
    ImageRegion reg{b[0], b[1], b[2], b[3]};
    if (!(reg.x_max > reg.x_min) || !(reg.y_max > reg.y_min)) r.fail(key, "needs [x_min, y_min, x_max, y_max]");
    rig.view_regions[static_cast<int>(v)] = reg;
  }

  const cv::FileNode box = root["face_box"];
  if (box.empty()) r.fail("face_box", "missing");
  r.onlyKeys(box, "face_box", {"min", "max"});
  rig.face_box.min = r.vec3(box["min"], "face_box.min");
  rig.face_box.max = r.vec3(box["max"], "face_box.max");
  if (!(rig.face_box.max.array() > rig.face_box.min.array()).all()) r.fail("face_box", "max must exceed min");
  validateRig(rig, path);
  return rig;
}

namespace {
void writeVec(cv::FileStorage& fs, const std::string& key, const std::vector<double>& v) {
  fs << key << "[:";
  for (double x : v) fs << x;
  fs << "]";
}
}  // namespace

void saveRig(const RigConfig& rig, const std::string& path) {
  cv::FileStorage fs(path, cv::FileStorage::WRITE | cv::FileStorage::FORMAT_YAML);
  if (!fs.isOpened()) throw std::runtime_error("cannot write rig file '" + path + "'");
  const CameraModel& c = rig.camera;
  fs << "camera" << "{";
  fs << "frame_id" << rig.camera_frame << "width" << c.width() << "height" << c.height() << "fps" << rig.fps;
  writeVec(fs, "K", {c.K().begin(), c.K().end()});
  fs << "distortion_model" << "plumb_bob";
  writeVec(fs, "D", {c.D().begin(), c.D().end()});
  fs << "}";
  fs << "mirrors" << "{";
  for (const MirrorPlane* m : {&rig.left_mirror, &rig.right_mirror}) {
    fs << (m == &rig.left_mirror ? "left" : "right") << "{";
    writeVec(fs, "normal", {m->normal().x(), m->normal().y(), m->normal().z()});
    fs << "distance" << m->distance();
    writeVec(fs, "centre", {m->centre().x(), m->centre().y(), m->centre().z()});
    fs << "width" << m->width() << "height" << m->height();
    fs << "}";
  }
  fs << "}";
  fs << "views" << "{";
  for (View v : {View::Frontal, View::LeftMirror, View::RightMirror}) {
    const ImageRegion& g = rig.view_regions[static_cast<int>(v)];
    writeVec(fs, viewName(v), {g.x_min, g.y_min, g.x_max, g.y_max});
  }
  fs << "}";
  fs << "face_box" << "{";
  writeVec(fs, "min", {rig.face_box.min.x(), rig.face_box.min.y(), rig.face_box.min.z()});
  writeVec(fs, "max", {rig.face_box.max.x(), rig.face_box.max.y(), rig.face_box.max.z()});
  fs << "}";
}

}  // namespace core
}  // namespace mirror_mocap
