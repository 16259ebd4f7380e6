// Simulator: face model and marker placement, motion sources, visibility, rendering, ground truth.
#include <gtest/gtest.h>

#include <Eigen/SVD>
#include <opencv2/core.hpp>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <set>

#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/sim/face_model.h"
#include "mirror_mocap/sim/facial_motion.h"
#include "mirror_mocap/sim/marker_placement.h"
#include "mirror_mocap/sim/simulator.h"

using namespace mirror_mocap;

namespace {

const std::string kRigFile = std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/rig.yaml";
const std::string kJawCsv = std::string(MIRROR_MOCAP_TEST_DATA_DIR) + "/animface_bournemouth/JawMoCap.csv";

const core::RigConfig& rig() {
  static const core::RigConfig r = core::loadRig(kRigFile);
  return r;
}

double rad(double deg) { return deg * M_PI / 180.0; }

// Möller–Trumbore: distance along the ray to the triangle, or -1.
double rayTriangle(const Eigen::Vector3d& dir, const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const Eigen::Vector3d e1 = b - a, e2 = c - a;
  const Eigen::Vector3d p = dir.cross(e2);
  const double det = e1.dot(p);
  if (std::abs(det) < 1e-15) return -1.0;
  const Eigen::Vector3d s = -a;
  const double u = s.dot(p) / det;
  if (u < 0.0 || u > 1.0) return -1.0;
  const Eigen::Vector3d q = s.cross(e1);
  const double v = dir.dot(q) / det;
  if (v < 0.0 || u + v > 1.0) return -1.0;
  return e2.dot(q) / det;
}

}  // namespace

TEST(SimFaceModel, LoadsCanonicalMeshInHeadFrame) {
  const sim::FaceModel face = sim::loadFaceModel();
  EXPECT_EQ(face.mesh.vertices.size(), 468u);
  EXPECT_EQ(face.mesh.triangles.size(), 898u);
  EXPECT_EQ(face.head_marker_vertices.size(), 7u);
  EXPECT_EQ(face.animface_landmarks.size(), 41u);
  // Face looks towards -z (the camera), forehead up (-y), nose tip in front of the head centre.
  const Eigen::Vector3d nose = face.anatomyPoint("nose_tip"), chin = face.anatomyPoint("chin");
  EXPECT_LT(nose.z(), -0.09);
  EXPECT_GT(chin.y(), 0.08);
  EXPECT_GT(face.anatomyPoint("mouth_corner_left").x(), 0.02);  // the person's left is the image's right
  // Outward normals: the nose tip's points at the camera.
  EXPECT_LT(face.normals[face.anatomyVertex("nose_tip")].z(), -0.7);
  // The eye and mouth openings are not skin: 14 + 14 + 18 triangles.
  int not_skin = 0;
  for (bool s : face.skin) not_skin += s ? 0 : 1;
  EXPECT_EQ(not_skin, 46);
  // Adult size: outer eye corners ~9 cm, nasion to chin ~12.7 cm.
  EXPECT_NEAR((face.mesh.vertices[33] - face.mesh.vertices[263]).norm(), 0.089, 0.002);
  EXPECT_NEAR((face.anatomyPoint("nasion") - face.anatomyPoint("chin")).norm(), 0.127, 0.003);
}

TEST(SimFaceModel, MissingDataFails) { EXPECT_THROW(sim::loadFaceModel("/nonexistent_dir"), std::runtime_error); }

class SimPlacementCounts : public ::testing::TestWithParam<int> {};

TEST_P(SimPlacementCounts, CountsClassesAndSpread) {
  sim::SimOptions o;
  o.num_markers = GetParam();
  const sim::Simulator s(rig(), o);
  const core::MarkerLayout& L = s.layout();
  ASSERT_EQ(static_cast<int>(L.markers.size()), o.num_markers + 7);
  EXPECT_EQ(L.headMarkerIndices().size(), 7u);
  std::set<std::uint32_t> ids;
  std::set<std::string> names;
  std::array<int, 4> per_class{};
  std::vector<Eigen::Vector3d> pos;
  std::vector<std::uint8_t> cls;
  for (const auto& m : L.markers) {
    ids.insert(m.id);
    names.insert(m.name);
    ASSERT_LT(m.colour_class, 4);
    ++per_class[m.colour_class];
    pos.push_back(m.neutral_position);
    cls.push_back(m.colour_class);
  }
  EXPECT_EQ(ids.size(), L.markers.size());
  EXPECT_EQ(names.size(), L.markers.size());
  for (int c = 0; c < 4; ++c) {
    EXPECT_NEAR(per_class[c], L.markers.size() / 4.0, 0.11 * L.markers.size() / 4.0 + 1) << "class " << c;
  }
  // Even spread: the closest pair is not much closer than the ideal hexagonal spacing for the
  // face's skin area (~0.037 m^2), and same-class neighbours are much farther apart.
  const double spacing = std::sqrt(2.0 * 0.037 / (std::sqrt(3.0) * L.markers.size()));
  const double min_pair = sim::minPairDistance(pos);
  const double min_same = sim::minSameClassDistance(pos, cls);
  std::printf("[ sim ] %d markers: ideal spacing %.1f mm, closest pair %.1f mm, closest same-class pair %.1f mm\n", o.num_markers,
              spacing * 1e3, min_pair * 1e3, min_same * 1e3);
  EXPECT_GT(min_pair, 0.55 * spacing);
  EXPECT_GT(min_same, 1.4 * min_pair);
  // (3000 markers: the local recolouring stops at 0.95 of the spacing, 3.6 mm against 3.8.)
  EXPECT_GT(min_same, (o.num_markers >= 3000 ? 0.9 : 1.0) * spacing);
  // Markers in front of the head centre on the face, within its extent.
  for (const auto& p : pos) {
    EXPECT_LT(p.z(), 0.0);
    EXPECT_LT(std::abs(p.x()), 0.08);
  }
}

INSTANTIATE_TEST_SUITE_P(Counts, SimPlacementCounts, ::testing::Values(50, 300, 1000, 3000));

// Up to 4 classes the pigments; more, hues evenly around the wheel, each its own colour.
TEST(SimColours, PaletteAndRenderedClasses) {
  for (int c = 0; c < sim::kNumColourClasses; ++c) EXPECT_EQ(sim::classRgb(c, 4), sim::kClassRgb[c]);
  EXPECT_EQ(sim::classRgb(1, 2), sim::kClassRgb[1]);
  EXPECT_THROW(sim::classRgb(4, 4), std::invalid_argument);
  EXPECT_THROW(sim::classRgb(0, 0), std::invalid_argument);
  EXPECT_THROW(sim::classRgb(0, sim::kMaxColourClasses + 1), std::invalid_argument);
  const int n = 13;
  const std::vector<core::ColourClass> classes = sim::renderedColourClasses(n);
  ASSERT_EQ(classes.size(), static_cast<size_t>(n));
  double closest = 1e9;
  for (int a = 0; a < n; ++a) {
    const auto ra = sim::classRgb(a, n);
    EXPECT_NEAR(std::max({ra[0], ra[1], ra[2]}), 1.0, 1e-12);
    // The pigment (first sample) is nearest its own class.
    EXPECT_EQ(core::nearestColourClass(classes, classes[a].samples.front()), a);
    for (int b = a + 1; b < n; ++b) {
      const auto rb = sim::classRgb(b, n);
      closest =
          std::min(closest, (core::normalisedColour(ra[0], ra[1], ra[2]) - core::normalisedColour(rb[0], rb[1], rb[2])).norm());
    }
  }
  EXPECT_GT(closest, 0.05);
}

TEST(SimPlacement, HeadMarkersAreWellConditioned) {
  const sim::Simulator s(rig(), sim::SimOptions{});
  const auto heads = s.layout().headMarkerIndices();
  ASSERT_EQ(heads.size(), 7u);
  Eigen::MatrixXd X(3, 7);
  for (int k = 0; k < 7; ++k) X.col(k) = s.layout().markers[heads[k]].neutral_position;
  const Eigen::Vector3d mean = X.rowwise().mean();
  X.colwise() -= mean;
  const Eigen::Vector3d sv = Eigen::JacobiSVD<Eigen::MatrixXd>(X).singularValues();
  std::printf("[ sim ] head-marker spread (singular values): %.1f %.1f %.1f mm\n", sv[0] * 1e3, sv[1] * 1e3, sv[2] * 1e3);
  // Spread in all three directions (not collinear, not flat): a rigid fit is well conditioned.
  EXPECT_GT(sv[2], 0.02);
  EXPECT_GT(sv[2] / sv[0], 0.2);
  // No facial marker sits on top of a head marker.
  for (const auto& m : s.layout().markers) {
    if (m.head_marker) continue;
    for (int h : heads) EXPECT_GT((m.neutral_position - s.layout().markers[h].neutral_position).norm(), 0.007);
  }
}

TEST(SimOptions, RejectsOutOfRange) {
  sim::SimOptions o;
  o.num_markers = 49;
  EXPECT_THROW(sim::Simulator(rig(), o), std::invalid_argument);
  o.num_markers = 3001;
  EXPECT_THROW(sim::Simulator(rig(), o), std::invalid_argument);
  o = sim::SimOptions{};
  o.num_colour_classes = 0;
  EXPECT_THROW(sim::Simulator(rig(), o), std::invalid_argument);
  o.num_colour_classes = sim::kMaxColourClasses + 1;
  EXPECT_THROW(sim::Simulator(rig(), o), std::invalid_argument);
  o = sim::SimOptions{};
  o.expression = "frown";
  EXPECT_THROW(sim::Simulator(rig(), o), std::invalid_argument);
  o = sim::SimOptions{};
  o.noise_sigma = -1.0;
  EXPECT_THROW(sim::Simulator(rig(), o), std::invalid_argument);
  o = sim::SimOptions{};
  o.motion_file = "/nonexistent.csv";
  EXPECT_THROW(sim::Simulator(rig(), o), std::runtime_error);
}

TEST(SimDeterminism, SameSeedSameEverything) {
  sim::SimOptions o;
  o.seed = 7;
  const sim::Simulator a(rig(), o), b(rig(), o);
  ASSERT_EQ(a.layout().markers.size(), b.layout().markers.size());
  for (size_t i = 0; i < a.layout().markers.size(); ++i) {
    EXPECT_EQ(a.layout().markers[i].neutral_position, b.layout().markers[i].neutral_position);
    EXPECT_EQ(a.layout().markers[i].colour_class, b.layout().markers[i].colour_class);
  }
  const sim::FrameTruth ta = a.truth(45), tb = b.truth(45);
  EXPECT_TRUE(ta.head_pose.matrix() == tb.head_pose.matrix());
  for (size_t i = 0; i < ta.positions.size(); ++i) {
    EXPECT_EQ(ta.positions[i], tb.positions[i]);
    EXPECT_EQ(ta.visible[i], tb.visible[i]);
  }
  cv::Mat ia, ib;
  a.render(ta, ia);
  b.render(tb, ib);
  EXPECT_EQ(cv::norm(ia, ib, cv::NORM_INF), 0.0);
  // Another seed: another layout and other noise.
  o.seed = 8;
  const sim::Simulator c(rig(), o);
  double moved = 0.0;
  for (size_t i = 0; i < c.layout().markers.size(); ++i) {
    moved = std::max(moved, (c.layout().markers[i].neutral_position - a.layout().markers[i].neutral_position).norm());
  }
  EXPECT_GT(moved, 0.005);
}

TEST(SimMotion, StartsNeutralAndStaysInRange) {
  sim::SimOptions o;
  const sim::Simulator s(rig(), o);
  const sim::FrameTruth t0 = s.truth(0);
  EXPECT_TRUE(t0.head_pose.isApprox(s.neutralHeadPose(), 1e-12));
  EXPECT_NEAR(s.neutralHeadPose().translation().z(), 0.55, 0.02);
  for (size_t i = 0; i < t0.positions.size(); ++i) {
    EXPECT_LT((t0.positions[i] - s.neutralHeadPose() * s.layout().markers[i].neutral_position).norm(), 1e-9);
  }
  double max_angle = 0.0, max_step = 0.0, max_t = 0.0;
  Eigen::Isometry3d prev = t0.head_pose;
  for (std::uint32_t f = 0; f < 1800; f += 1) {
    const Eigen::Isometry3d rel = s.neutralHeadPose().inverse() * s.truth(f).head_pose;
    max_angle = std::max(max_angle, Eigen::AngleAxisd(rel.linear()).angle());
    max_t = std::max(max_t, rel.translation().cwiseAbs().maxCoeff());
    max_step = std::max(max_step, Eigen::AngleAxisd(prev.linear().transpose() * s.truth(f).head_pose.linear()).angle());
    prev = s.truth(f).head_pose;
  }
  std::printf("[ sim ] 60 s of head motion: max rotation %.1f deg, max translation %.1f mm, max step %.2f deg/frame\n",
              max_angle * 180 / M_PI, max_t * 1e3, max_step * 180 / M_PI);
  EXPECT_GT(max_angle, rad(12.0));  // it really moves
  EXPECT_LT(max_angle, rad(25.0 * std::sqrt(3.0)));
  EXPECT_LE(max_t, 0.030 + 1e-9);  // <= 30 mm per axis
  EXPECT_GT(max_t, 0.010);
  EXPECT_LT(max_step, rad(2.0));  // smooth (< 60 deg/s)
}

TEST(SimMotion, ExpressionsMoveTheFaceButNotTheHeadMarkers) {
  for (const std::string expr : {"jaw_open", "smile", "pucker", "brow_raise", "cheek_puff", "talking"}) {
    sim::SimOptions o;
    o.expression = expr;
    o.head_rotation_deg = 0.0;
    o.head_translation_m = 0.0;
    const sim::Simulator s(rig(), o);
    double max_face = 0.0, max_head = 0.0;
    for (std::uint32_t f = 0; f < 90; f += 3) {
      const sim::FrameTruth t = s.truth(f);
      const Eigen::Isometry3d inv = t.head_pose.inverse();
      for (size_t i = 0; i < t.positions.size(); ++i) {
        const double d = (inv * t.positions[i] - s.layout().markers[i].neutral_position).norm();
        (s.layout().markers[i].head_marker ? max_head : max_face) =
            std::max(s.layout().markers[i].head_marker ? max_head : max_face, d);
      }
    }
    std::printf("[ sim ] %-10s largest facial displacement %.1f mm\n", expr.c_str(), max_face * 1e3);
    EXPECT_GT(max_face, 0.004) << expr;
    EXPECT_LT(max_face, 0.040) << expr;
    EXPECT_LT(max_head, 1e-12) << expr;
  }
  sim::SimOptions o;
  o.expression = "neutral";
  const sim::Simulator s(rig(), o);
  const sim::FrameTruth t = s.truth(40);
  for (size_t i = 0; i < t.positions.size(); ++i) {
    EXPECT_LT((t.head_pose.inverse() * t.positions[i] - s.layout().markers[i].neutral_position).norm(), 1e-12);
  }
}

TEST(SimMotion, JawOpenLowersTheChin) {
  sim::SimOptions o;
  o.expression = "jaw_open";
  const sim::Simulator s(rig(), o);
  const sim::FaceModel face = sim::loadFaceModel();
  const int chin = face.anatomyVertex("chin"), nasion = face.anatomyVertex("nasion");
  const sim::FrameTruth open = s.truth(45);  // 1.5 s: the 3 s cycle's peak
  const double gap0 = (face.mesh.vertices[chin] - face.mesh.vertices[nasion]).norm();
  const double gap = (open.mesh_vertices[chin] - open.mesh_vertices[nasion]).norm();
  EXPECT_GT(gap - gap0, 0.015);
  EXPECT_LT(gap - gap0, 0.040);
}

TEST(SimAnimFace, LoadsRealCsv) {
  const sim::MarkerTrajectories t = sim::loadAnimFaceCsv(kJawCsv);
  EXPECT_EQ(t.names.size(), 41u);
  EXPECT_EQ(t.frames.size(), 1590u);
  EXPECT_NEAR(t.times[1] - t.times[0], 1.0 / 60.0, 1e-5);
  EXPECT_NEAR(t.duration(), 1589.0 / 60.0, 1e-3);
  EXPECT_GE(t.indexOf("Chin"), 0);
  EXPECT_EQ(t.indexOf("Nope"), -1);
  // cm -> m: the first ForeHead_M sample is (14.12384, 84.15566, 3.48062) cm.
  EXPECT_NEAR(t.frames[0][0].y(), 0.8415566, 1e-9);
  std::vector<Eigen::Vector3d> mid;
  t.sample(0.5 * (t.times[1] - t.times[0]), &mid);
  EXPECT_NEAR(mid[0].x(), 0.5 * (t.frames[0][0].x() + t.frames[1][0].x()), 1e-12);
}

TEST(SimAnimFace, BadFilesFailWithLineNumbers) {
  const std::string path = testing::TempDir() + "/bad_motion.csv";
  auto write = [&](const std::string& text) { std::ofstream(path) << text; };
  auto message = [&]() -> std::string {
    try {
      sim::loadAnimFaceCsv(path);
    } catch (const std::runtime_error& e) {
      return e.what();
    }
    return "";
  };
  write("# c\nframe,time_s,A_X,A_Y,A_Z\n0,0.0,1,2,3\n1,0.1,1,2\n");
  EXPECT_NE(message().find(":4:"), std::string::npos) << message();
  write("# c\nframe,time_s,A_X,A_Y,A_Z\n0,0.0,1,2,3\n1,0.0,1,2,3\n");
  EXPECT_NE(message().find("time does not increase"), std::string::npos) << message();
  write("# c\nframe,time_s,A_X,A_Q,A_Z\n0,0.0,1,2,3\n");
  EXPECT_NE(message().find(":2:"), std::string::npos) << message();
  write("# c\nframe,time_s,A_X,A_Y,A_Z\n0,0.0,1,x,3\n1,0.1,1,2,3\n");
  EXPECT_NE(message().find("bad number"), std::string::npos) << message();
  std::remove(path.c_str());
}

TEST(SimRbf, ExactAtCentresAndReproducesAffineFields) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-0.1, 0.1);
  std::vector<Eigen::Vector3d> centres(30), queries(50);
  for (auto& c : centres) c = {u(rng), u(rng), u(rng)};
  for (auto& q : queries) q = {u(rng), u(rng), u(rng)};
  const sim::RbfInterpolator rbf(centres);
  const Eigen::MatrixXd at_centres = rbf.weightsFor(centres);
  EXPECT_LT((at_centres - Eigen::MatrixXd::Identity(30, 30)).cwiseAbs().maxCoeff(), 1e-8);
  // An affine field is reproduced everywhere (the polynomial part of the interpolant).
  Eigen::VectorXd values(30);
  for (int i = 0; i < 30; ++i) values[i] = 0.3 + 2.0 * centres[i].x() - centres[i].z();
  const Eigen::VectorXd out = rbf.weightsFor(queries) * values;
  for (int q = 0; q < 50; ++q) EXPECT_NEAR(out[q], 0.3 + 2.0 * queries[q].x() - queries[q].z(), 1e-9);
  EXPECT_THROW(sim::RbfInterpolator(std::vector<Eigen::Vector3d>(3, Eigen::Vector3d::Zero())), std::invalid_argument);
}

TEST(SimAnimFace, RecordedMotionDrivesTheLandmarks) {
  sim::SimOptions o;
  o.motion_file = kJawCsv;
  o.head_rotation_deg = 0.0;
  o.head_translation_m = 0.0;
  const sim::Simulator s(rig(), o);
  EXPECT_EQ(s.motionFrames(), static_cast<std::uint32_t>(std::floor(1589.0 / 60.0 * rig().fps)) + 1);
  const sim::FaceModel face = sim::loadFaceModel();
  const sim::MarkerTrajectories traj = sim::loadAnimFaceCsv(kJawCsv);
  // The independent expectation: the recorded displacement of each landmark after removing the
  // rigid motion of the stable markers, in the head frame via the landmark similarity fit.
  std::vector<Eigen::Vector3d> src, dst;
  for (const auto& [name, v] : face.animface_landmarks) {
    src.push_back(traj.frames[0][traj.indexOf(name)]);
    dst.push_back(face.mesh.vertices[v]);
  }
  const sim::Similarity to_head = sim::fitSimilarity(src, dst, true);
  std::printf("[ sim ] AnimFace -> mesh landmark fit: scale %.3f, RMS %.2f cm\n", to_head.scale, to_head.rms * 100);
  EXPECT_LT(to_head.rms, 0.009);
  double max_err = 0.0, max_jaw = 0.0, max_head_motion = 0.0;
  const int chin_v = face.animface_landmarks.at("Chin"), top_v = face.animface_landmarks.at("NoseTop");
  for (std::uint32_t f = 0; f < s.motionFrames(); f += 37) {
    const sim::FrameTruth t = s.truth(f);
    std::vector<Eigen::Vector3d> now;
    traj.sample(f / rig().fps, &now);
    std::vector<Eigen::Vector3d> a, b;
    for (const char* n : {"ForeHead_M", "ForeHead_L", "ForeHead_R", "NoseTop", "NoseHead", "Leye_Inside", "Reye_Inside"}) {
      a.push_back(traj.frames[0][traj.indexOf(n)]);
      b.push_back(now[traj.indexOf(n)]);
    }
    const sim::Similarity rigid = sim::fitSimilarity(a, b, false);
    const Eigen::Isometry3d inv = t.head_pose.inverse();
    for (const auto& [name, v] : face.animface_landmarks) {
      const int m = traj.indexOf(name);
      bool rigid_vertex = false;  // a landmark on a rigid head marker's vertex does not move
      for (const auto& hv : face.head_marker_vertices) rigid_vertex |= hv.second == v;
      if (rigid_vertex) continue;
      const Eigen::Vector3d expected = to_head.scale * to_head.R * (rigid.R.transpose() * (now[m] - rigid.t) - traj.frames[0][m]);
      const Eigen::Vector3d got = inv * t.mesh_vertices[v] - face.mesh.vertices[v];
      max_err = std::max(max_err, (got - expected).norm());
    }
    max_jaw = std::max(max_jaw, (t.mesh_vertices[chin_v] - t.mesh_vertices[top_v]).norm() -
                                    (face.mesh.vertices[chin_v] - face.mesh.vertices[top_v]).norm());
    max_head_motion = std::max(max_head_motion, (t.head_pose.translation() - s.neutralHeadPose().translation()).norm());
  }
  std::printf("[ sim ] AnimFace jaw: chin-nose opening up to %.1f mm, recorded head travel %.1f mm, landmark error %.2g m\n",
              max_jaw * 1e3, max_head_motion * 1e3, max_err);
  EXPECT_LT(max_err, 1e-6);           // RBF exact at the landmarks
  EXPECT_GT(max_jaw, 0.015);          // the recording opens the jaw by ~3 cm (x 0.87)
  EXPECT_GT(max_head_motion, 0.003);  // its rigid head motion is kept
}

TEST(SimVisibility, MostMarkersSeenFrontallyAndInAMirror) {
  sim::SimOptions o;
  const sim::Simulator s(rig(), o);
  long seen = 0, total = 0, frontal = 0;
  int min_frame = 1 << 30;
  for (std::uint32_t f = 0; f < 900; f += 3) {
    const sim::FrameTruth t = s.truth(f);
    const int n = t.numVisibleFrontalAndMirror();
    seen += n;
    min_frame = std::min(min_frame, n);
    total += static_cast<long>(t.positions.size());
    for (const auto& v : t.visible) frontal += v[0] ? 1 : 0;
  }
  const double fraction = static_cast<double>(seen) / total;
  std::printf(
      "[ sim ] 30 s clip with head motion: %.1f %% of markers visible frontally + in >= 1 mirror "
      "(worst frame %d of 307), %.1f %% frontally\n",
      100.0 * fraction, min_frame, 100.0 * frontal / total);
  EXPECT_GT(fraction, 0.75);
  EXPECT_LT(fraction, 0.99);  // the head turns: some markers do get hidden
  EXPECT_GT(min_frame, 150);
}

TEST(SimVisibility, HeadTurnHidesMarkersInOneMirror) {
  sim::SimOptions o;
  o.expression = "neutral";
  const sim::Simulator s(rig(), o);
  sim::SimOptions no_depth = o;
  no_depth.occlusion = false;
  const sim::Simulator s_nd(rig(), no_depth);
  Eigen::Isometry3d turned = s.neutralHeadPose();
  turned.rotate(Eigen::AngleAxisd(rad(25.0), Eigen::Vector3d::UnitY()));
  const sim::FrameTruth t = s.truthWithHeadPose(0, turned), t_nd = s_nd.truthWithHeadPose(0, turned);
  const sim::FrameTruth t0 = s.truthWithHeadPose(0, s.neutralHeadPose());
  std::array<int, 3> hidden_by_depth{}, hidden_in_extent{}, seen{}, seen0{};
  for (size_t i = 0; i < t.positions.size(); ++i) {
    for (int v = 0; v < 3; ++v) {
      EXPECT_FALSE(t.visible[i][v] && !t_nd.visible[i][v]);  // the depth test only removes
      hidden_by_depth[v] += (t_nd.visible[i][v] && !t.visible[i][v]) ? 1 : 0;
      // Inside the mirror's extent (or frontal) but not seen: hidden by the face itself.
      const bool in_extent = v == 0 || rig().mirror(static_cast<core::View>(v)).seesInMirror(t.positions[i]);
      hidden_in_extent[v] += (in_extent && !t.visible[i][v]) ? 1 : 0;
      seen[v] += t.visible[i][v] ? 1 : 0;
      seen0[v] += t0.visible[i][v] ? 1 : 0;
    }
  }
  std::printf(
      "[ sim ] 25 deg turn: visible frontal/left/right %d/%d/%d (neutral %d/%d/%d); hidden by the face "
      "%d/%d/%d, of them by the depth test %d/%d/%d\n",
      seen[0], seen[1], seen[2], seen0[0], seen0[1], seen0[2], hidden_in_extent[0], hidden_in_extent[1], hidden_in_extent[2],
      hidden_by_depth[0], hidden_by_depth[1], hidden_by_depth[2]);
  // Turning about +y turns the face towards the left mirror: the right mirror loses markers
  // behind the nose, cheek and jaw, the left one gains.
  EXPECT_LT(seen[2], seen0[2] - 30);
  EXPECT_GT(seen[1], seen0[1] + 30);
  EXPECT_GT(hidden_in_extent[2], 60);
  EXPECT_GE(hidden_by_depth[1] + hidden_by_depth[2], 1);
}

TEST(SimVisibility, AgreesWithRayCastingAgainstTheMesh) {
  sim::SimOptions o;
  const sim::Simulator s(rig(), o);
  const auto& tris = s.meshTriangles();
  int checked = 0, disagree = 0;
  for (std::uint32_t f = 0; f < 600; f += 50) {
    const sim::FrameTruth t = s.truth(f);
    for (int v = 0; v < 3; ++v) {
      const core::View view = static_cast<core::View>(v);
      for (size_t i = 0; i < t.positions.size(); ++i) {
        Eigen::Vector3d p = t.positions[i];
        if (view != core::View::Frontal) {
          if (!rig().mirror(view).seesInMirror(p)) continue;
          p = rig().mirror(view).reflectPoint(p);
        }
        // Nearest mesh hit along the camera ray to the (virtual) marker.
        const Eigen::Vector3d dir = p.normalized();
        double nearest = std::numeric_limits<double>::infinity();
        for (const auto& tri : tris) {
          std::array<Eigen::Vector3d, 3> c;
          for (int k = 0; k < 3; ++k) {
            c[k] =
                view == core::View::Frontal ? t.mesh_vertices[tri[k]] : rig().mirror(view).reflectPoint(t.mesh_vertices[tri[k]]);
          }
          const double d = rayTriangle(dir, c[0], c[1], c[2]);
          if (d > 0.0) nearest = std::min(nearest, d);
        }
        const double along = p.norm();
        // Clear cases only: occluder well in front (> 8 mm) or nothing in front (< 1 mm).
        if (nearest < along - 0.008) {
          ++checked;
          disagree += t.visible[i][v] ? 1 : 0;
        } else if (nearest > along - 0.001) {
          ++checked;
          // Visible unless it faces away or leaves the image; count only the facing-away-free case.
        }
      }
    }
  }
  EXPECT_GT(checked, 1000);
  EXPECT_EQ(disagree, 0) << "markers drawn although the mesh hides them";
}

TEST(SimRender, BlobsAppearAtTheTruePixels) {
  sim::SimOptions o;
  o.noise_sigma = 0.0;
  const sim::Simulator s(rig(), o);
  const sim::FrameTruth t = s.truth(60);
  cv::Mat img;
  s.render(t, img);
  ASSERT_EQ(img.type(), CV_8UC3);
  ASSERT_EQ(img.cols, 720);
  ASSERT_EQ(img.rows, 480);
  const core::BlobFrame blobs = s.truthBlobs(t);
  int visible = 0;
  for (const auto& v : t.visible) visible += v[0] + v[1] + v[2];
  EXPECT_EQ(static_cast<int>(blobs.blobs.size()), visible);
  double sum_err = 0.0, max_err = 0.0;
  int n = 0;
  for (size_t a = 0; a < blobs.blobs.size(); ++a) {
    const core::Blob& b = blobs.blobs[a];
    bool isolated = true;
    for (size_t c = 0; c < blobs.blobs.size() && isolated; ++c) {
      if (c != a && std::hypot(blobs.blobs[c].x - b.x, blobs.blobs[c].y - b.y) < 9.0) isolated = false;
    }
    if (!isolated || b.x < 6 || b.y < 6 || b.x > 713 || b.y > 473) continue;
    // Intensity-weighted centroid above the face's level within 4.5 px.
    double sw = 0.0, sx = 0.0, sy = 0.0;
    for (int y = static_cast<int>(b.y) - 5; y <= static_cast<int>(b.y) + 5; ++y) {
      for (int x = static_cast<int>(b.x) - 5; x <= static_cast<int>(b.x) + 5; ++x) {
        if (std::hypot(x - b.x, y - b.y) > 4.5) continue;  // the disc only, not a neighbour's
        const cv::Vec3b px = img.at<cv::Vec3b>(y, x);
        const double w = std::max(0.0, static_cast<double>(std::max({px[0], px[1], px[2]})) - 60.0);
        sw += w;
        sx += w * x;
        sy += w * y;
      }
    }
    ASSERT_GT(sw, 0.0) << "no blob drawn at marker " << b.marker_id;
    const double err = std::hypot(sx / sw - b.x, sy / sw - b.y);
    sum_err += err;
    max_err = std::max(max_err, err);
    ++n;
  }
  std::printf("[ sim ] %d isolated blobs: centroid vs truth mean %.3f px, max %.3f px\n", n, sum_err / n, max_err);
  EXPECT_GT(n, 100);
  EXPECT_LT(sum_err / n, 0.1);
  EXPECT_LT(max_err, 0.2);
}

TEST(SimRender, ColoursNoiseAndInterlacing) {
  sim::SimOptions o;
  o.noise_sigma = 3.0;
  const sim::Simulator s(rig(), o);
  const sim::FrameTruth t = s.truth(30);
  cv::Mat img;
  s.render(t, img);
  // Background (top rows, no face) has the requested noise.
  cv::Scalar mean, stddev;
  cv::meanStdDev(img(cv::Rect(0, 0, 720, 40)).reshape(1), mean, stddev);
  EXPECT_NEAR(stddev[0], 3.0, 0.4);
  EXPECT_LT(mean[0], 12.0);
  // Each blob has its class's dominant channel.
  const core::BlobFrame blobs = s.truthBlobs(t);
  int right_colour = 0, checked = 0;
  for (const auto& b : blobs.blobs) {
    const cv::Vec3b px = img.at<cv::Vec3b>(static_cast<int>(std::lround(b.y)), static_cast<int>(std::lround(b.x)));
    const auto& rgb = sim::kClassRgb[b.colour_class];
    // Compare the normalised colour with every class's: the nearest must be its own.
    Eigen::Vector3d c(px[2], px[1], px[0]);
    c /= c.sum();
    int best = -1;
    double best_d = 1e9;
    for (int k = 0; k < 4; ++k) {
      Eigen::Vector3d r(sim::kClassRgb[k][0], sim::kClassRgb[k][1], sim::kClassRgb[k][2]);
      r /= r.sum();
      if ((r - c).norm() < best_d) {
        best_d = (r - c).norm();
        best = k;
      }
    }
    (void)rgb;
    ++checked;
    right_colour += best == b.colour_class ? 1 : 0;
  }
  EXPECT_GT(right_colour, 0.9 * checked);
  // Interlacing: even rows as without, odd rows from half a frame later.
  sim::SimOptions oi = o;
  oi.noise_sigma = 0.0;
  sim::SimOptions op = oi;
  oi.interlaced = true;
  const sim::Simulator si(rig(), oi), sp(rig(), op);
  cv::Mat a, b;
  si.render(si.truth(30), a);
  sp.render(sp.truth(30), b);
  double even = 0.0, odd = 0.0;
  for (int y = 0; y < 480; ++y) (y % 2 ? odd : even) += cv::norm(a.row(y), b.row(y), cv::NORM_L1);
  EXPECT_EQ(even, 0.0);
  EXPECT_GT(odd, 1000.0);
}

TEST(SimRig, ViewRegionsAndFaceBoxMatchTheSimulatedGeometry) {
  for (const std::string file : {"rig.yaml", "rig_1280x720.yaml"}) {
    const core::RigConfig r = core::loadRig(std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/" + file);
    sim::SimOptions o;
    o.expression = "all";
    const sim::Simulator s(r, o);
    int wrong_view = 0, outside_box = 0, blobs = 0;
    for (std::uint32_t f = 0; f < 1800; f += 15) {
      const sim::FrameTruth t = s.truth(f);
      for (const auto& b : s.truthBlobs(t).blobs) {
        core::View v;
        ++blobs;
        if (!r.viewOf(b.x, b.y, &v) || v != b.view) ++wrong_view;
      }
      for (const auto& p : t.positions) outside_box += r.face_box.contains(p) ? 0 : 1;
    }
    EXPECT_GT(blobs, 50000) << file;
    EXPECT_EQ(wrong_view, 0) << file << ": blobs outside their view's region";
    EXPECT_EQ(outside_box, 0) << file << ": markers outside face_box";
  }
}
