#include "mirror_mocap/core/face_retarget.h"

#include <Eigen/LU>
#include <Eigen/SVD>

#include <cmath>
#include <sstream>
#include <stdexcept>

#include "mirror_mocap/core/mesh_registration.h"
#include "mirror_mocap/core/rbf.h"
#include "mirror_mocap/core/yaml_io.h"

namespace mirror_mocap {
namespace core {

PointPairs loadPointPairs(const std::string& path, const std::vector<Eigen::Vector3d>& source_vertices,
                          const std::vector<Eigen::Vector3d>& target_vertices) {
  const YamlFileReader file("correspondence file", path);
  file.onlyKeys(file.root(), "", {"pairs"});
  if (!YamlFileReader::has(file.root(), "pairs")) file.fail("pairs", "missing");
  const YAML::Node& list = file.root()["pairs"];
  file.sequence(list, "pairs");
  PointPairs out;
  for (std::size_t i = 0; i < list.size(); ++i) {
    const YAML::Node& entry = list[i];
    const std::string where = "pairs[" + std::to_string(i) + "]";
    file.onlyKeys(entry, where, {"source", "target", "source_vertex", "target_vertex"});
    auto side = [&](const std::string& name, const std::vector<Eigen::Vector3d>& mesh) {
      const bool has_point = YamlFileReader::has(entry, name), has_vertex = YamlFileReader::has(entry, name + "_vertex");
      if (has_point == has_vertex) file.fail(entry, where, "needs one of '" + name + "' and '" + name + "_vertex'");
      if (has_point) return file.vec3(entry[name], where + "." + name);
      if (mesh.empty()) file.fail(entry, where + "." + name + "_vertex", "vertex entries need the " + name + " mesh");
      const auto v =
          file.integer(entry[name + "_vertex"], where + "." + name + "_vertex", 0, static_cast<std::int64_t>(mesh.size()) - 1);
      return mesh[static_cast<std::size_t>(v)];
    };
    out.source.push_back(side("source", source_vertices));
    out.target.push_back(side("target", target_vertices));
  }
  return out;
}

PointPairs vertexPairs(const std::vector<int>& vertices, const std::vector<Eigen::Vector3d>& source_vertices,
                       const std::vector<Eigen::Vector3d>& target_vertices) {
  PointPairs out;
  for (int v : vertices) {
    if (v < 0 || v >= static_cast<int>(source_vertices.size()) || v >= static_cast<int>(target_vertices.size())) {
      throw std::invalid_argument("vertexPairs: vertex " + std::to_string(v) + " is not on both meshes (" +
                                  std::to_string(source_vertices.size()) + " and " + std::to_string(target_vertices.size()) +
                                  " vertices)");
    }
    out.source.push_back(source_vertices[v]);
    out.target.push_back(target_vertices[v]);
  }
  return out;
}

FaceRetargeter::FaceRetargeter(const MarkerLayout& source_layout, const std::vector<Eigen::Vector3d>& target_vertices,
                               const std::vector<std::array<int, 3>>& target_triangles, const PointPairs& pairs,
                               const FaceRetargetOptions& options)
    : source_layout_(source_layout) {
  validateFaceMesh(target_vertices, target_triangles, "target mesh");
  const int n = static_cast<int>(pairs.source.size());
  if (static_cast<int>(pairs.target.size()) != n) throw std::invalid_argument("FaceRetargeter: unpaired points");
  if (n < options.min_correspondences) {
    throw std::invalid_argument("FaceRetargeter: " + std::to_string(n) + " correspondences between source and target, " +
                                std::to_string(options.min_correspondences) + " needed");
  }
  // How far the pairs are from one similarity: the warp must bend that much.
  const SimilarityFit sim = fitUmeyama(pairs.source, pairs.target);
  if (!sim.ok) throw std::invalid_argument("FaceRetargeter: the correspondences are degenerate (collinear or coincident)");
  similarity_scale_ = sim.scale;
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  for (const auto& p : pairs.target) centroid += p;
  centroid /= n;
  double sum2 = 0.0, spread2 = 0.0;
  for (int i = 0; i < n; ++i) {
    sum2 += (sim.scale * (sim.R * pairs.source[i]) + sim.t - pairs.target[i]).squaredNorm();
    spread2 += (pairs.target[i] - centroid).squaredNorm();
  }
  residual_rms_ = std::sqrt(sum2 / n);
  const double spread = std::sqrt(spread2 / n);
  if (!(residual_rms_ <= options.max_relative_residual * spread)) {
    std::ostringstream msg;
    msg << "FaceRetargeter: the correspondences do not register: residual RMS " << 1e3 * residual_rms_
        << " mm after the best similarity, " << residual_rms_ / spread << " of their spread (at most "
        << options.max_relative_residual << ")";
    throw std::invalid_argument(msg.str());
  }

  // The warp x -> x + g(x) through the pairs.
  std::vector<Eigen::Vector3d> offsets(n);
  for (int i = 0; i < n; ++i) offsets[i] = pairs.target[i] - pairs.source[i];
  const RbfInterpolator warp(pairs.source, options.regularisation);
  const Eigen::MatrixXd coef = warp.fit(offsets);
  MarkerLayout target_layout = source_layout;
  const int nm = static_cast<int>(source_layout.markers.size());
  scale_.resize(nm);
  rotation_.resize(nm);
  for (int i = 0; i < nm; ++i) {
    const Eigen::Vector3d& x = source_layout.markers[i].neutral_position;
    target_layout.markers[i].neutral_position = x + warp.evaluate(coef, x);
    const Eigen::Matrix3d J = Eigen::Matrix3d::Identity() + warp.jacobian(coef, x);
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(J, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d R = svd.matrixU() * svd.matrixV().transpose();
    if (R.determinant() < 0.0) {
      Eigen::Matrix3d U = svd.matrixU();
      U.col(2) = -U.col(2);
      R = U * svd.matrixV().transpose();
    }
    rotation_[i] = R;
    scale_[i] = std::cbrt(std::abs(J.determinant()));
  }
  FaceDeformerOptions target_options = options.target;
  target_options.register_mesh = false;
  target_ = std::make_unique<FaceDeformer>(target_vertices, target_triangles, target_layout, target_options);
}

MarkerFrame FaceRetargeter::carry(const MarkerFrame& source) const {
  MarkerFrame out = source;
  const MarkerLayout& target_layout = target_->layout();
  for (MarkerState& m : out.markers) {
    const int i = source_layout_.indexOf(m.id);
    if (i < 0 || !m.position.allFinite()) continue;
    const Eigen::Vector3d d = m.position - source_layout_.markers[i].neutral_position;
    m.position = target_layout.markers[i].neutral_position + scale_[i] * (rotation_[i] * d);
  }
  return out;
}

void FaceRetargeter::deform(const MarkerFrame& source_markers, MeshVertices* target_vertices) {
  target_->deform(carry(source_markers), target_vertices);
}

}  // namespace core
}  // namespace mirror_mocap
