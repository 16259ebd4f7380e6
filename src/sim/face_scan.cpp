#include "mirror_mocap/sim/face_scan.h"

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <limits>
#include <random>
#include <stdexcept>

namespace mirror_mocap {
namespace sim {

FaceScan makeFaceScan(const Simulator& simulator, const FaceScanOptions& options) {
  if (!(options.noise_sigma >= 0.0 && options.noise_sigma <= 0.01)) {
    throw std::invalid_argument("scan noise must be in 0..0.01 m");
  }
  if (options.num_pairs < 4) throw std::invalid_argument("a scan needs at least 4 pairs");
  std::mt19937 rng(options.seed);
  FaceScan scan;
  // The scanner's own frame: turned up to about 35 degrees about a random axis, 0.1..0.3 m away.
  std::normal_distribution<double> unit(0.0, 1.0);
  std::uniform_real_distribution<double> angle(-0.6, 0.6), distance(0.1, 0.3);
  const Eigen::Vector3d axis = Eigen::Vector3d(unit(rng), unit(rng), unit(rng)).normalized();
  scan.scan_from_head = Eigen::Isometry3d::Identity();
  scan.scan_from_head.linear() = Eigen::AngleAxisd(angle(rng), axis).toRotationMatrix();
  scan.scan_from_head.translation() = distance(rng) * Eigen::Vector3d(unit(rng), unit(rng), unit(rng)).normalized();
  std::normal_distribution<double> noise(0.0, options.noise_sigma);
  for (const Eigen::Vector3d& v : simulator.neutralMeshVertices()) {
    scan.mesh.vertices.push_back(scan.scan_from_head * v + (options.noise_sigma > 0.0
                                                                ? Eigen::Vector3d(noise(rng), noise(rng), noise(rng))
                                                                : Eigen::Vector3d::Zero()));
  }
  scan.mesh.triangles = simulator.meshTriangles();

  // Pairs: markers seen directly and in a mirror in the first frame, spread by farthest points
  // from the one nearest the face's centre.
  const FrameTruth first = simulator.truth(0);
  const core::MarkerLayout& layout = simulator.layout();
  std::vector<int> seen;
  for (std::size_t i = 0; i < layout.markers.size(); ++i) {
    const auto& v = first.visible[i];
    if (v[0] && (v[1] || v[2])) seen.push_back(static_cast<int>(i));
  }
  if (static_cast<int>(seen.size()) < options.num_pairs) throw std::invalid_argument("too few markers in view for the pairs");
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (const int i : seen) centre += layout.markers[i].neutral_position;
  centre /= static_cast<double>(seen.size());
  std::vector<int> chosen;
  int start = seen.front();
  for (const int i : seen) {
    if ((layout.markers[i].neutral_position - centre).norm() < (layout.markers[start].neutral_position - centre).norm())
      start = i;
  }
  chosen.push_back(start);
  while (static_cast<int>(chosen.size()) < options.num_pairs) {
    int best = -1;
    double best_d = -1.0;
    for (const int i : seen) {
      double d = std::numeric_limits<double>::infinity();
      for (const int c : chosen)
        d = std::min(d, (layout.markers[i].neutral_position - layout.markers[c].neutral_position).norm());
      if (d > best_d) best_d = d, best = i;
    }
    chosen.push_back(best);
  }
  for (const int i : chosen) {
    core::ScanPair p;
    p.pixel = first.pixels[i][0];
    p.point = scan.scan_from_head * layout.markers[i].neutral_position;
    scan.pairs.push_back(p);
    scan.pair_marker_ids.push_back(layout.markers[i].id);
  }
  return scan;
}

void writeObj(const core::ScanMesh& mesh, const std::string& path) {
  std::ofstream out(path);
  if (!out) throw std::runtime_error("cannot write scan '" + path + "'");
  out << "# face scan (metres)\n";
  char line[128];
  for (const auto& v : mesh.vertices) {
    std::snprintf(line, sizeof(line), "v %.9g %.9g %.9g\n", v.x(), v.y(), v.z());
    out << line;
  }
  for (const auto& t : mesh.triangles) out << "f " << t[0] + 1 << ' ' << t[1] + 1 << ' ' << t[2] + 1 << '\n';
  if (!out) throw std::runtime_error("cannot write scan '" + path + "'");
}

}  // namespace sim
}  // namespace mirror_mocap
