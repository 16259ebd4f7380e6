#include "mirror_mocap/core/scan_registration.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "mirror_mocap/core/layout_init.h"
#include "mirror_mocap/core/rigid_transform.h"
#include "mirror_mocap/core/yaml_io.h"

namespace mirror_mocap {
namespace core {

namespace {

std::string mm(double metres) {
  char text[32];
  std::snprintf(text, sizeof(text), "%.2f mm", 1e3 * metres);
  return text;
}

std::string pixelText(const Eigen::Vector2d& p) {
  char text[48];
  std::snprintf(text, sizeof(text), "(%.1f, %.1f)", p.x(), p.y());
  return text;
}

}  // namespace

std::vector<ScanPair> loadScanPairs(const std::string& path) {
  const YamlFileReader r("scan pairs file", path);
  r.onlyKeys(r.root(), "", {"pairs"});
  const YAML::Node list = r.root()["pairs"];
  r.sequence(list, "pairs");
  std::vector<ScanPair> pairs;
  for (std::size_t i = 0; i < list.size(); ++i) {
    const std::string where = "pairs[" + std::to_string(i) + "]";
    const YAML::Node node = list[i];
    r.onlyKeys(node, where, {"pixel", "vertex", "point"});
    ScanPair p;
    const std::vector<double> px = r.numbers(node["pixel"], where + ".pixel", 2);
    p.pixel = Eigen::Vector2d(px[0], px[1]);
    const bool has_vertex = YamlFileReader::has(node, "vertex"), has_point = YamlFileReader::has(node, "point");
    if (has_vertex == has_point) r.fail(node, where, "needs one of 'vertex' (a scan vertex) and 'point' (scan frame)");
    if (has_vertex) {
      p.vertex = static_cast<int>(r.integer(node["vertex"], where + ".vertex", 0, std::numeric_limits<int>::max()));
    } else {
      p.point = r.vec3(node["point"], where + ".point");
    }
    pairs.push_back(p);
  }
  return pairs;
}

void saveScanPairs(const std::vector<ScanPair>& pairs, const std::string& path, const std::string& comment) {
  YAML::Emitter out;
  out.SetIndent(2);
  if (!comment.empty()) out << YAML::Comment(comment) << YAML::Newline;
  out << YAML::BeginMap << YAML::Key << "pairs" << YAML::Value << YAML::BeginSeq;
  for (const ScanPair& p : pairs) {
    out << YAML::Flow << YAML::BeginMap << YAML::Key << "pixel" << YAML::Value;
    emitDoubles(out, {p.pixel.x(), p.pixel.y()});
    if (p.vertex >= 0) {
      out << YAML::Key << "vertex" << YAML::Value << p.vertex;
    } else {
      out << YAML::Key << "point" << YAML::Value;
      emitDoubles(out, {p.point.x(), p.point.y(), p.point.z()});
    }
    out << YAML::EndMap;
  }
  out << YAML::EndSeq << YAML::EndMap;
  writeYamlFile(out, path, "scan pairs");
}

void checkScanUnits(const ScanMesh& scan, const std::string& source) {
  if (scan.vertices.empty()) throw InitialisationError("scan '" + source + "' has no vertices");
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()), hi = -lo;
  for (const auto& v : scan.vertices) {
    if (!v.allFinite()) throw InitialisationError("scan '" + source + "' has a vertex that is not finite");
    lo = lo.cwiseMin(v);
    hi = hi.cwiseMax(v);
  }
  const double extent = (hi - lo).norm();  // a face or head: about 0.15..0.4 m across
  char text[64];
  std::snprintf(text, sizeof(text), "%.4g", extent);
  const std::string says = "scan '" + source + "' is " + text + " units across, and a face is 0.05..0.6 m";
  if (extent >= 5.0 && extent <= 60.0) {
    throw InitialisationError(says + ": it looks like centimetres; scale it by 0.01 to metres (the pairs' points too)");
  }
  if (extent > 60.0 && extent <= 600.0) {
    throw InitialisationError(says + ": it looks like millimetres; scale it by 0.001 to metres (the pairs' points too)");
  }
  if (!(extent >= 0.05 && extent <= 0.6)) throw InitialisationError(says + ": give the scan in metres");
}

bool castRay(const std::vector<Eigen::Vector3d>& vertices, const std::vector<std::array<int, 3>>& triangles,
             const Eigen::Vector3d& origin, const Eigen::Vector3d& direction, Eigen::Vector3d* hit) {
  // Möller-Trumbore, nearest hit in front of the origin.
  double best = std::numeric_limits<double>::infinity();
  for (const auto& t : triangles) {
    const Eigen::Vector3d& a = vertices[t[0]];
    const Eigen::Vector3d e1 = vertices[t[1]] - a, e2 = vertices[t[2]] - a;
    const Eigen::Vector3d p = direction.cross(e2);
    const double det = e1.dot(p);
    if (std::abs(det) < 1e-15) continue;
    const double inv = 1.0 / det;
    const Eigen::Vector3d s = origin - a;
    const double u = s.dot(p) * inv;
    if (u < 0.0 || u > 1.0) continue;
    const Eigen::Vector3d q = s.cross(e1);
    const double v = direction.dot(q) * inv;
    if (v < 0.0 || u + v > 1.0) continue;
    const double d = e2.dot(q) * inv;
    if (d > 0.0 && d < best) best = d;
  }
  if (!std::isfinite(best)) return false;
  *hit = origin + best * direction;
  return true;
}

bool nearestOnRay(const std::vector<Eigen::Vector3d>& vertices, const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
                  double gap, Eigen::Vector3d* point) {
  const Eigen::Vector3d d = direction.normalized();
  double best = gap;
  bool found = false;
  for (const Eigen::Vector3d& v : vertices) {
    const double along = (v - origin).dot(d);
    if (along <= 0.0) continue;
    const double off = (v - origin - along * d).norm();
    if (off <= best) best = off, *point = origin + along * d, found = true;
  }
  return found;
}

ScanResult markersFromScan(const ScanMesh& scan, const std::vector<ScanPair>& pairs, const RigConfig& rig, const BlobFrame& blobs,
                           const CandidateFrame& candidates, const ScanOptions& options) {
  if (pairs.size() < 4) {
    throw InitialisationError("registering the scan needs at least 4 pairs (frontal pixel and scan point), got " +
                              std::to_string(pairs.size()));
  }
  for (const auto& t : scan.triangles) {
    for (const int v : t) {
      if (v < 0 || v >= static_cast<int>(scan.vertices.size()))
        throw InitialisationError("the scan has a triangle with a vertex index out of range");
    }
  }
  // 1. Each pair's marker: the frontal blob at its pixel and that blob's candidates.
  std::vector<Eigen::Vector3d> scan_points;
  std::vector<std::vector<int>> choices;
  for (std::size_t k = 0; k < pairs.size(); ++k) {
    const ScanPair& p = pairs[k];
    if (p.vertex >= static_cast<int>(scan.vertices.size())) {
      throw InitialisationError("pair " + std::to_string(k) + " names vertex " + std::to_string(p.vertex) + " but the scan has " +
                                std::to_string(scan.vertices.size()));
    }
    scan_points.push_back(p.vertex >= 0 ? scan.vertices[p.vertex] : p.point);
    int blob = -1;
    double best = options.pair_pixel_tolerance;
    for (std::size_t b = 0; b < blobs.blobs.size(); ++b) {
      const Blob& bl = blobs.blobs[b];
      const double d = (Eigen::Vector2d(bl.x, bl.y) - p.pixel).norm();
      if (bl.view == View::Frontal && d <= best) best = d, blob = static_cast<int>(b);
    }
    if (blob < 0) {
      throw InitialisationError("pair " + std::to_string(k) + ": no frontal marker within " +
                                std::to_string(options.pair_pixel_tolerance) + " px of " + pixelText(p.pixel) +
                                " in the first frame: give the pixel of a marker");
    }
    std::vector<int> of_blob;
    for (std::size_t c = 0; c < candidates.candidates.size(); ++c) {
      if (candidates.candidates[c].frontal_blob == blob) of_blob.push_back(static_cast<int>(c));
    }
    if (of_blob.empty()) {
      throw InitialisationError("pair " + std::to_string(k) + ": the marker at " + pixelText(p.pixel) +
                                " is not seen in a mirror in the first frame: pick markers seen directly and in a mirror");
    }
    choices.push_back(of_blob);
  }
  // The combination of candidates that registers best (each pair's marker has few candidates).
  ScanResult result;
  double best_rms = std::numeric_limits<double>::infinity();
  std::vector<std::size_t> pick(pairs.size(), 0);
  long combinations = 0;
  for (;;) {
    std::vector<Eigen::Vector3d> to;
    for (std::size_t k = 0; k < pairs.size(); ++k) to.push_back(candidates.candidates[choices[k][pick[k]]].position);
    const RigidFit fit = fitRigidTransform(scan_points, to);
    if (fit.ok && fit.rms < best_rms) {
      best_rms = fit.rms;
      result.camera_from_scan = fit.isometry();
      result.pair_residuals.clear();
      for (std::size_t k = 0; k < pairs.size(); ++k) {
        result.pair_residuals.push_back((result.camera_from_scan * scan_points[k] - to[k]).norm());
      }
    }
    std::size_t k = 0;
    while (k < pick.size() && ++pick[k] == choices[k].size()) pick[k++] = 0;
    if (k == pick.size() || ++combinations > 100000) break;
  }
  if (!std::isfinite(best_rms)) {
    throw InitialisationError("the pairs do not register: their points are (nearly) collinear; pick points spread over the face");
  }
  result.registration_rms = best_rms;
  if (best_rms > options.max_registration_rms) {
    const std::size_t worst = static_cast<std::size_t>(
        std::max_element(result.pair_residuals.begin(), result.pair_residuals.end()) - result.pair_residuals.begin());
    throw InitialisationError("the pairs do not register: RMS residual " + mm(best_rms) + " (at most " +
                              mm(options.max_registration_rms) + "), pair " + std::to_string(worst) + " off by " +
                              mm(result.pair_residuals[worst]) +
                              ": check that each pixel and scan point name the same marker, in the same order, and "
                              "that the scan is in metres");
  }

  // 2. Cast every frontal blob onto the registered scan and match its mirror images.
  std::vector<Eigen::Vector3d> vertices;
  for (const auto& v : scan.vertices) vertices.push_back(result.camera_from_scan * v);
  if (scan.triangles.empty()) throw InitialisationError("the scan has no triangles: give a mesh (OBJ or PLY with faces)");
  for (std::size_t b = 0; b < blobs.blobs.size(); ++b) {
    const Blob& frontal = blobs.blobs[b];
    if (frontal.view != View::Frontal) continue;
    ++result.frontal_blobs;
    Eigen::Vector3d m;
    const Eigen::Vector3d ray = rig.camera.pixelToRay({frontal.x, frontal.y});
    if (!castRay(vertices, scan.triangles, Eigen::Vector3d::Zero(), ray, &m) &&
        !nearestOnRay(vertices, Eigen::Vector3d::Zero(), ray, options.edge_gap, &m)) {
      continue;
    }
    ++result.cast;
    // Per mirror: the mirrored hit's image, and of the mirror blobs that pair with this frontal
    // blob (its candidates: same colour, inside the mirrored epipolar band) the nearest to it
    // within the tolerance.
    std::array<int, 3> found = {static_cast<int>(b), -1, -1};
    std::array<double, 3> found_distance = {0.0, options.match_tolerance, options.match_tolerance};
    for (const View side : {View::LeftMirror, View::RightMirror}) {
      const MirrorPlane& mirror = rig.mirror(side);
      const Eigen::Vector3d mirrored = mirror.reflectPoint(m);
      if (mirrored.z() <= 0.0 || !mirror.seesInMirror(m)) continue;
      // Hidden from the mirror's virtual camera by the face itself (the nose, a cheek): its image
      // there belongs to another marker, if any.
      const Eigen::Vector3d virtual_camera = mirror.reflectPoint(Eigen::Vector3d::Zero());
      Eigen::Vector3d first;
      if (castRay(vertices, scan.triangles, virtual_camera, (m - virtual_camera).normalized(), &first) &&
          (first - m).norm() > options.occlusion_tolerance) {
        continue;
      }
      const Eigen::Vector2d px = rig.camera.project(mirrored);
      const int v = side == View::LeftMirror ? 1 : 2;
      for (const Candidate& cand : candidates.candidates) {
        const int mirror_blob = v == 1 ? cand.left_blob : cand.right_blob;
        if (cand.frontal_blob != static_cast<int>(b) || mirror_blob < 0) continue;
        const Blob& bl = blobs.blobs[mirror_blob];
        const double d = (Eigen::Vector2d(bl.x, bl.y) - px).norm();
        if (d <= found_distance[v]) found_distance[v] = d, found[v] = mirror_blob;
      }
    }
    // The candidate of those blobs: both mirrors' if there is one, else either mirror's.
    int chosen = -1, chosen_views = 0;
    for (std::size_t c = 0; c < candidates.candidates.size(); ++c) {
      const Candidate& cand = candidates.candidates[c];
      if (cand.frontal_blob != static_cast<int>(b)) continue;
      const bool left = found[1] >= 0 && cand.left_blob == found[1], right = found[2] >= 0 && cand.right_blob == found[2];
      const bool wrong =
          (cand.left_blob >= 0 && cand.left_blob != found[1]) || (cand.right_blob >= 0 && cand.right_blob != found[2]);
      const int views = left + right;
      if (!wrong && views > chosen_views) chosen = static_cast<int>(c), chosen_views = views;
    }
    if (chosen < 0) continue;
    const Candidate& cand = candidates.candidates[chosen];
    ++result.matched;
    MarkerSpec s;
    s.id = static_cast<std::uint32_t>(result.markers.markers.size());
    char name[16];
    std::snprintf(name, sizeof(name), "m%03u", static_cast<unsigned>(s.id));
    s.name = name;
    s.colour_class = cand.colour_class;
    s.neutral_position = cand.position;
    result.markers.markers.push_back(s);
    result.blobs.push_back({static_cast<int>(b), cand.left_blob, cand.right_blob});
  }
  return result;
}

}  // namespace core
}  // namespace mirror_mocap
