// Blendshape solver on the ICT face (data/ict_face): weights recovered from synthetic marker
// displacements, bounds, missing and NaN markers, left/right, unobservable shapes, units, and a
// layout from another face (the MediaPipe face of data/face).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>
#include <vector>

#include "mirror_mocap/core/blendshape_solver.h"
#include "blendshape_test_options.h"
#include "mirror_mocap/core/pipeline.h"
#include "mirror_mocap/sim/face_model.h"
#include "mirror_mocap/sim/ict_face.h"
#include "mirror_mocap/sim/ict_markers.h"
#include "mirror_mocap/sim/marker_placement.h"

using namespace mirror_mocap;

namespace {

const sim::IctFace& ictFace() {
  static const sim::IctFace face = sim::loadIctFace(MIRROR_MOCAP_SOURCE_DIR "/data");
  return face;
}

// A layout on the ICT face: its head markers and `count` facial markers spread over the skin,
// with each marker's surface point (to synthesise displacements).
struct IctLayout {
  core::MarkerLayout layout;
  std::vector<sim::SurfacePoint> points;  // per facial marker
};

IctLayout ictLayout(int count, std::uint32_t seed) {
  const sim::IctMarkers markers = sim::placeIctMarkers(ictFace(), count, seed);
  IctLayout out;
  out.layout = markers.layout;
  // The facial markers' points (the head markers' follow).
  out.points.assign(markers.points.begin(), markers.points.end() - static_cast<long>(ictFace().face.head_marker_vertices.size()));
  return out;
}

// Head-frame displacement of every layout marker under the given weights (head markers: none).
std::vector<Eigen::Vector3d> displacements(const IctLayout& l, const std::vector<double>& w) {
  const sim::IctFace& ict = ictFace();
  std::vector<Eigen::Vector3d> d(l.layout.markers.size(), Eigen::Vector3d::Zero());
  for (size_t i = 0; i < l.points.size(); ++i) {
    const auto& tri = ict.face.mesh.triangles[l.points[i].triangle];
    const Eigen::Vector3d& b = l.points[i].barycentric;
    for (size_t k = 0; k < w.size(); ++k) {
      const auto& o = ict.expressions[k];
      d[i] += w[k] * (b[0] * o[tri[0]] + b[1] * o[tri[1]] + b[2] * o[tri[2]]);
    }
  }
  return d;
}

// Sparse random weights: `active` observable shapes at 0.1..1, the rest 0.
std::vector<double> randomWeights(const core::BlendshapeSolver& solver, int active, std::mt19937& rng) {
  const int K = static_cast<int>(solver.names().size());
  std::vector<double> w(K, 0.0);
  std::uniform_int_distribution<int> pick(0, K - 1);
  std::uniform_real_distribution<double> value(0.1, 1.0);
  for (int n = 0; n < active;) {
    const int k = pick(rng);
    if (!solver.observable(k) || w[k] != 0.0) continue;
    w[k] = value(rng);
    ++n;
  }
  return w;
}

double maxError(const std::vector<double>& a, const std::vector<double>& b, const core::BlendshapeSolver& s) {
  double e = 0.0;
  for (size_t k = 0; k < a.size(); ++k) {
    if (s.observable(static_cast<int>(k))) e = std::max(e, std::abs(a[k] - b[k]));
  }
  return e;
}

}  // namespace

TEST(BlendshapeSolver, IctFaceLoadsInHeadFrameMetres) {
  const sim::IctFace& ict = ictFace();
  EXPECT_EQ(ict.face.mesh.vertices.size(), 9409u);
  EXPECT_EQ(ict.expression_names.size(), 53u);
  EXPECT_EQ(ict.identity_modes.size(), 12u);
  EXPECT_EQ(ict.landmarks_68.size(), 68u);
  // Face about 15 cm wide; nose tip in front of (-z) and below (+y) the nasion.
  double x_lo = 1e9, x_hi = -1e9;
  for (const auto& v : ict.face.mesh.vertices) {
    x_lo = std::min(x_lo, v.x());
    x_hi = std::max(x_hi, v.x());
  }
  EXPECT_GT(x_hi - x_lo, 0.12);
  EXPECT_LT(x_hi - x_lo, 0.25);
  const Eigen::Vector3d& tip = ict.face.anatomyPoint("nose_tip");
  const Eigen::Vector3d& nasion = ict.face.anatomyPoint("nasion");
  EXPECT_LT(tip.z(), nasion.z());
  EXPECT_GT(tip.y(), nasion.y());
  // jawOpen moves the chin down (+y in the head frame) by centimetres.
  const int jaw = ict.expressionIndex("jawOpen");
  ASSERT_GE(jaw, 0);
  const Eigen::Vector3d chin = ict.expressions[jaw][ict.face.anatomyVertex("chin")];
  EXPECT_GT(chin.y(), 0.01);
}

TEST(BlendshapeSolver, LeftShapesActOnTheSubjectsLeftWhichIsPlusX) {
  const sim::IctFace& ict = ictFace();
  // ARKit "Left" = the subject's left; in the head frame the subject's left is +x.
  for (const char* base : {"mouthSmile", "eyeBlink", "browOuterUp", "cheekPuff"}) {
    for (const char* side : {"_L", "_R"}) {
      const int k = ict.expressionIndex(std::string(base) + side);
      ASSERT_GE(k, 0) << base << side;
      double sum_x = 0.0, sum_w = 0.0;
      for (size_t v = 0; v < ict.face.mesh.vertices.size(); ++v) {
        const double m = ict.expressions[k][v].norm();
        sum_x += m * ict.face.mesh.vertices[v].x();
        sum_w += m;
      }
      const double centroid_x = sum_x / sum_w;
      if (std::string(side) == "_L") {
        EXPECT_GT(centroid_x, 0.01) << base << side;
      } else {
        EXPECT_LT(centroid_x, -0.01) << base << side;
      }
    }
  }
  // And the solver keeps them apart: a left smile is found as mouthSmile_L.
  const IctLayout l = ictLayout(300, 3);
  core::BlendshapeSolver solver(ict.basis(), l.layout, test::unregularisedSolverOptions());
  std::vector<double> w(53, 0.0);
  const int left = ict.expressionIndex("mouthSmile_L"), right = ict.expressionIndex("mouthSmile_R");
  w[left] = 0.8;
  const core::BlendshapeFit& fit = solver.solveDisplacements(displacements(l, w));
  EXPECT_NEAR(fit.weights[left], 0.8, 1e-3);
  EXPECT_NEAR(fit.weights[right], 0.0, 1e-3);
}

TEST(BlendshapeSolver, RegistersItsOwnFaceExactly) {
  const IctLayout l = ictLayout(300, 1);
  core::BlendshapeSolver solver(ictFace().basis(), l.layout);
  EXPECT_NEAR(solver.registrationScale(), 1.0, 1e-6);
  EXPECT_LT(solver.registrationRms(), 1e-6);
  EXPECT_EQ(solver.numAttached(), static_cast<int>(l.layout.markers.size()));
  EXPECT_TRUE(solver.unitsNote().empty()) << solver.unitsNote();
}

TEST(BlendshapeSolver, RecoversKnownWeightsNoiseFree) {
  const IctLayout l = ictLayout(300, 1);
  core::BlendshapeSolver solver(ictFace().basis(), l.layout, test::unregularisedSolverOptions());
  std::printf("[ figures  ] 300 markers on the ICT face: %zu shapes unobservable:", solver.unobservable().size());
  for (const auto& n : solver.unobservable()) std::printf(" %s", n.c_str());
  std::printf("\n[ figures  ] distinct offsets (mm):");
  for (size_t k = 0; k < solver.names().size(); ++k)
    std::printf(" %s %.2f", solver.names()[k].c_str(), 1e3 * solver.distinctOffsets()[k]);
  std::printf("\n");
  std::mt19937 rng(7);
  for (int trial = 0; trial < 10; ++trial) {
    solver.reset();
    const std::vector<double> truth = randomWeights(solver, 6, rng);
    const core::BlendshapeFit& fit = solver.solveDisplacements(displacements(l, truth));
    ASSERT_TRUE(fit.ok);
    EXPECT_LT(maxError(fit.weights, truth, solver), 1e-3) << "trial " << trial;
    EXPECT_LT(fit.residual_rms, 1e-5);
  }
}

TEST(BlendshapeSolver, RecoversKnownWeightsWithNoise) {
  const IctLayout l = ictLayout(300, 2);
  core::BlendshapeSolver solver(ictFace().basis(), l.layout);  // default regularisation
  std::mt19937 rng(11);
  std::normal_distribution<double> noise(0.0, 0.0001);  // 0.1 mm
  double sum2 = 0.0;
  int n = 0;
  for (int trial = 0; trial < 10; ++trial) {
    solver.reset();
    const std::vector<double> truth = randomWeights(solver, 6, rng);
    std::vector<Eigen::Vector3d> d = displacements(l, truth);
    for (auto& v : d) v += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    const core::BlendshapeFit& fit = solver.solveDisplacements(d);
    for (size_t k = 0; k < truth.size(); ++k) {
      if (!solver.observable(static_cast<int>(k))) continue;
      // Noise of sigma moves a weight by sigma / (its distinct offset) (one standard deviation).
      EXPECT_LT(std::abs(fit.weights[k] - truth[k]), 5.0 * 0.0001 / solver.distinctOffsets()[k] + 0.01)
          << solver.names()[k] << " trial " << trial;
      sum2 += (fit.weights[k] - truth[k]) * (fit.weights[k] - truth[k]);
      ++n;
    }
  }
  const double rms = std::sqrt(sum2 / n);
  std::printf("[ figures  ] 0.1 mm noise, 6 active shapes: weight RMS %.4f\n", rms);
  EXPECT_LT(rms, 0.02);
}

TEST(BlendshapeSolver, WeightsStayInTheBox) {
  const IctLayout l = ictLayout(200, 4);
  const sim::IctFace& ict = ictFace();
  core::BlendshapeSolver solver(ict.basis(), l.layout);
  std::vector<double> w(53, 0.0);
  w[ict.expressionIndex("jawOpen")] = 1.6;        // beyond the model's range
  w[ict.expressionIndex("mouthSmile_R")] = -0.7;  // against the shape
  const core::BlendshapeFit& fit = solver.solveDisplacements(displacements(l, w));
  for (double x : fit.weights) {
    EXPECT_GE(x, 0.0);
    EXPECT_LE(x, 1.0);
  }
  EXPECT_NEAR(fit.weights[ict.expressionIndex("jawOpen")], 1.0, 1e-9);
  EXPECT_NEAR(fit.weights[ict.expressionIndex("mouthSmile_R")], 0.0, 1e-9);
}

TEST(BlendshapeSolver, LostEstimatedAndNaNMarkers) {
  const IctLayout l = ictLayout(300, 5);
  core::BlendshapeSolver solver(ictFace().basis(), l.layout, test::unregularisedSolverOptions());
  std::mt19937 rng(13);
  const std::vector<double> truth = randomWeights(solver, 5, rng);
  const std::vector<Eigen::Vector3d> d = displacements(l, truth);
  core::MarkerFrame frame;
  frame.stamp = 2.5;
  frame.frame = 9;
  for (size_t i = 0; i < l.layout.markers.size(); ++i) {
    core::MarkerState m;
    m.id = l.layout.markers[i].id;
    m.position = l.layout.markers[i].neutral_position + d[i];
    m.status = core::MarkerStatus::Tracked;
    if (i % 7 == 0) {
      m.status = core::MarkerStatus::Lost;
      m.position += Eigen::Vector3d(0.05, -0.03, 0.02);  // a stale position must not count
    } else if (i % 11 == 0) {
      m.position.x() = std::numeric_limits<double>::quiet_NaN();
    } else if (i % 13 == 0) {
      m.status = core::MarkerStatus::Estimated;  // exact here: down-weighting changes nothing
    }
    frame.markers.push_back(m);
  }
  std::reverse(frame.markers.begin(), frame.markers.end());  // matched by id, not by order
  const core::BlendshapeFit& fit = solver.solve(frame);
  ASSERT_TRUE(fit.ok);
  EXPECT_EQ(fit.frame, 9u);
  EXPECT_DOUBLE_EQ(fit.stamp, 2.5);
  EXPECT_LT(fit.num_markers, 300 - 300 / 7 - 300 / 11 + 4);
  EXPECT_LT(maxError(fit.weights, truth, solver), 1e-3);
  for (double x : fit.weights) EXPECT_TRUE(std::isfinite(x));

  // Every marker lost: no fit, nothing turned into weights.
  for (auto& m : frame.markers) m.status = core::MarkerStatus::Lost;
  solver.reset();
  const core::BlendshapeFit& none = solver.solve(frame);
  EXPECT_FALSE(none.ok);
  EXPECT_EQ(none.num_markers, 0);
  for (double x : none.weights) EXPECT_EQ(x, 0.0);
}

TEST(BlendshapeSolver, ASparseLayoutNamesTheShapesItCannotSee) {
  // Markers only above the eyes (head frame: y down, so y < the eyes' y): the jaw and mouth are
  // out of sight and fixed at 0.
  const IctLayout full = ictLayout(300, 6);
  const double brow_y = ictFace().face.anatomyPoint("brow_left").y();
  IctLayout upper;
  for (size_t i = 0; i < full.points.size(); ++i) {
    if (full.points[i].position.y() < brow_y + 0.005) {
      upper.points.push_back(full.points[i]);
      upper.layout.markers.push_back(full.layout.markers[i]);
    }
  }
  for (const auto& m : full.layout.markers) {
    if (m.head_marker) upper.layout.markers.push_back(m);
  }
  ASSERT_GT(upper.points.size(), 20u);
  core::BlendshapeSolver solver(ictFace().basis(), upper.layout);
  const auto& blind = solver.unobservable();
  std::printf("[ figures  ] %zu markers above the brows: %zu shapes unobservable:", upper.points.size(), blind.size());
  for (const auto& n : blind) std::printf(" %s", n.c_str());
  std::printf("\n");
  // (jawOpen stretches the forehead skin a little in the ICT model: it stays in sight.)
  for (const char* name : {"mouthSmile_L", "mouthPucker", "mouthFunnel", "jawLeft", "cheekPuff_R"}) {
    EXPECT_NE(std::find(blind.begin(), blind.end(), name), blind.end()) << name;
  }
  for (const char* name : {"browInnerUp_L", "browOuterUp_R"}) {
    EXPECT_EQ(std::find(blind.begin(), blind.end(), name), blind.end()) << name;
  }
  std::vector<double> w(53, 0.0);
  w[ictFace().expressionIndex("mouthSmile_L")] = 0.7;
  w[ictFace().expressionIndex("browOuterUp_L")] = 0.5;
  const core::BlendshapeFit& fit = solver.solveDisplacements(displacements(upper, w));
  EXPECT_EQ(fit.weights[ictFace().expressionIndex("mouthSmile_L")], 0.0);
  EXPECT_NEAR(fit.weights[ictFace().expressionIndex("browOuterUp_L")], 0.5, 0.05);
}

TEST(BlendshapeSolver, SaysWhenTheUnitsOfModelAndLayoutDiffer) {
  const IctLayout l = ictLayout(200, 8);
  std::vector<double> w(53, 0.0);
  w[ictFace().expressionIndex("jawOpen")] = 0.4;
  // The model in cm or mm, the layout in m.
  for (const double model_units_per_m : {100.0, 1000.0}) {
    core::BlendshapeBasis scaled = ictFace().basis();
    for (auto& v : scaled.neutral) v *= model_units_per_m;
    for (auto& shape : scaled.offsets) {
      for (auto& d : shape) d *= model_units_per_m;
    }
    core::BlendshapeSolver solver(scaled, l.layout, test::unregularisedSolverOptions());
    EXPECT_NEAR(solver.registrationScale(), 1.0 / model_units_per_m, 1e-6);
    const char* unit = model_units_per_m == 100.0 ? "model in cm" : "model in mm";
    EXPECT_NE(solver.unitsNote().find(unit), std::string::npos) << solver.unitsNote();
    const core::BlendshapeFit& fit = solver.solveDisplacements(displacements(l, w));
    EXPECT_NEAR(fit.weights[ictFace().expressionIndex("jawOpen")], 0.4, 1e-3) << unit;
  }
  // The model in m, the layout in cm (displacements in cm too).
  core::MarkerLayout cm = l.layout;
  for (auto& m : cm.markers) m.neutral_position *= 100.0;
  core::BlendshapeSolverOptions options = test::unregularisedSolverOptions();
  options.max_attach_distance *= 100.0;  // layout units
  core::BlendshapeSolver layout_cm(ictFace().basis(), cm, options);
  EXPECT_NEAR(layout_cm.registrationScale(), 100.0, 1e-3);
  EXPECT_NE(layout_cm.unitsNote().find("layout in cm"), std::string::npos) << layout_cm.unitsNote();
  std::vector<Eigen::Vector3d> d = displacements(l, w);
  for (auto& x : d) x *= 100.0;
  EXPECT_NEAR(layout_cm.solveDisplacements(d).weights[ictFace().expressionIndex("jawOpen")], 0.4, 1e-3);
  // The same units: no note.
  EXPECT_TRUE(core::BlendshapeSolver(ictFace().basis(), l.layout).unitsNote().empty());
}

TEST(BlendshapeSolver, NaNMarkersAreNeverTurnedIntoWeights) {
  const IctLayout l = ictLayout(300, 5);
  core::BlendshapeSolver solver(ictFace().basis(), l.layout, test::unregularisedSolverOptions());
  std::vector<double> truth(53, 0.0);
  truth[ictFace().expressionIndex("jawOpen")] = 0.6;
  const std::vector<double> before = solver.solveDisplacements(displacements(l, truth)).weights;
  // Every marker NaN or infinite (TRACKED, as a broken upstream stage might send them): no fit,
  // the last weights held, nothing NaN.
  const double nan = std::numeric_limits<double>::quiet_NaN(), inf = std::numeric_limits<double>::infinity();
  core::MarkerFrame frame;
  for (size_t i = 0; i < l.layout.markers.size(); ++i) {
    core::MarkerState m;
    m.id = l.layout.markers[i].id;
    m.status = core::MarkerStatus::Tracked;
    m.position = i % 2 ? Eigen::Vector3d(nan, 0.0, 0.0) : Eigen::Vector3d(0.0, inf, 0.0);
    frame.markers.push_back(m);
  }
  const core::BlendshapeFit& none = solver.solve(frame);
  EXPECT_FALSE(none.ok);
  EXPECT_EQ(none.num_markers, 0);
  EXPECT_TRUE(std::isnan(none.residual_rms));
  ASSERT_EQ(none.weights.size(), before.size());
  for (size_t k = 0; k < before.size(); ++k) EXPECT_EQ(none.weights[k], before[k]) << k;
  // NaN displacements alike.
  const core::BlendshapeFit& also_none =
      solver.solveDisplacements(std::vector<Eigen::Vector3d>(l.layout.markers.size(), Eigen::Vector3d(nan, nan, nan)));
  EXPECT_FALSE(also_none.ok);
  for (double x : also_none.weights) EXPECT_TRUE(std::isfinite(x));
}

TEST(BlendshapeSolver, RegistersALayoutFromAnotherFace) {
  // The MediaPipe face of the default simulator: another shape and size, its own head markers.
  const sim::FaceModel mp = sim::loadFaceModel(MIRROR_MOCAP_SOURCE_DIR "/data");
  std::mt19937 rng(1);
  std::vector<Eigen::Vector3d> heads;
  for (const auto& h : mp.head_marker_vertices) heads.push_back(mp.mesh.vertices[h.second]);
  const auto points = sim::placeFacialMarkers(mp, 300, heads, sim::PlacementOptions(), rng);
  core::MarkerLayout layout;
  for (size_t i = 0; i < points.size(); ++i) {
    core::MarkerSpec m;
    m.id = static_cast<std::uint32_t>(i);
    m.neutral_position = points[i].position;
    layout.markers.push_back(m);
  }
  core::BlendshapeSolver solver(ictFace().basis(), layout);
  std::printf("[ figures  ] MediaPipe layout on the ICT face: scale %.3f, %d of 300 attached, rms %.2f mm, %zu unobservable\n",
              solver.registrationScale(), solver.numAttached(), 1e3 * solver.registrationRms(), solver.unobservable().size());
  EXPECT_GT(solver.numAttached(), 270);
  EXPECT_LT(solver.registrationRms(), 0.005);
  EXPECT_GT(solver.registrationScale(), 0.8);
  EXPECT_LT(solver.registrationScale(), 1.25);
  // The warped neutral passes through the markers: each lies on it to within a fraction of a mm.
  const auto& warped = solver.warpedNeutral();
  const auto& tris = ictFace().face.mesh.triangles;
  double worst = 0.0;
  for (int i = 0; i < 300; i += 10) {
    double best = 1e9;
    for (const auto& t : tris) {
      Eigen::Vector3d b;
      const Eigen::Vector3d p =
          core::closestPointOnTriangle(layout.markers[i].neutral_position, warped[t[0]], warped[t[1]], warped[t[2]], &b);
      best = std::min(best, (p - layout.markers[i].neutral_position).norm());
    }
    worst = std::max(worst, best);
  }
  EXPECT_LT(worst, 0.0005);
  // The mouth corner of the MediaPipe face moves the ICT smile of the same side.
  const int corner_left = mp.anatomyVertex("mouth_corner_left");
  int nearest = 0;
  for (size_t i = 0; i < points.size(); ++i) {
    if ((points[i].position - mp.mesh.vertices[corner_left]).norm() <
        (points[nearest].position - mp.mesh.vertices[corner_left]).norm()) {
      nearest = static_cast<int>(i);
    }
  }
  const int left = ictFace().expressionIndex("mouthSmile_L"), right = ictFace().expressionIndex("mouthSmile_R");
  EXPECT_GT(solver.markerOffset(nearest, left).norm(), 3.0 * solver.markerOffset(nearest, right).norm());
}

TEST(BlendshapeSolver, AFrameCostsWellUnderHalfAMillisecond) {
  const IctLayout l = ictLayout(300, 9);
  core::BlendshapeSolver solver(ictFace().basis(), l.layout);
  std::mt19937 rng(17);
  std::normal_distribution<double> noise(0.0, 0.0001);
  std::vector<core::MarkerFrame> frames;
  for (int f = 0; f < 50; ++f) {
    const std::vector<Eigen::Vector3d> d = displacements(l, randomWeights(solver, 6, rng));
    core::MarkerFrame frame;
    for (size_t i = 0; i < l.layout.markers.size(); ++i) {
      core::MarkerState m;
      m.id = l.layout.markers[i].id;
      m.position = l.layout.markers[i].neutral_position + d[i] + Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
      m.status =
          (i % 17 == 0) ? core::MarkerStatus::Lost : (i % 5 == 0 ? core::MarkerStatus::Estimated : core::MarkerStatus::Tracked);
      frame.markers.push_back(m);
    }
    frames.push_back(frame);
  }
  const double t0 = core::threadCpuSeconds();
  int n = 0;
  for (int rep = 0; rep < 4; ++rep) {
    for (const auto& f : frames) {
      solver.solve(f);
      ++n;
    }
  }
  const double per_frame = (core::threadCpuSeconds() - t0) / n;
  std::printf("[ figures  ] 300 markers: %.3f ms CPU a frame\n", 1e3 * per_frame);
  EXPECT_LT(per_frame, 0.0005);
}

TEST(BlendshapeSolver, FitsTheIdentityOfAnotherIctPerson) {
  // A layout on another person's face (identity modes applied); the solver's basis is the generic
  // face and fits the identity while registering.
  const sim::IctFace person = sim::loadIctFace(MIRROR_MOCAP_SOURCE_DIR "/data", 1.0, sim::randomIdentityWeights(3));
  std::mt19937 rng(21);
  std::vector<Eigen::Vector3d> heads;
  for (const auto& h : person.face.head_marker_vertices) heads.push_back(person.face.mesh.vertices[h.second]);
  IctLayout l;
  l.points = sim::placeFacialMarkers(person.face, 300, heads, sim::PlacementOptions(), rng);
  for (size_t i = 0; i < l.points.size(); ++i) {
    core::MarkerSpec m;
    m.id = static_cast<std::uint32_t>(i);
    m.neutral_position = l.points[i].position;
    l.layout.markers.push_back(m);
  }
  core::BlendshapeBasis without_modes = ictFace().basis();
  without_modes.identity_modes.clear();
  const core::BlendshapeSolver rigid_only(without_modes, l.layout, test::unregularisedSolverOptions());
  core::BlendshapeSolver solver(ictFace().basis(), l.layout, test::unregularisedSolverOptions());
  std::printf("[ figures  ] another ICT identity: registration rms %.3f mm with identity modes, %.3f mm without\n",
              1e3 * solver.registrationRms(), 1e3 * rigid_only.registrationRms());
  EXPECT_LT(solver.registrationRms(), 0.5 * rigid_only.registrationRms());
  std::vector<double> truth(53, 0.0);
  truth[ictFace().expressionIndex("jawOpen")] = 0.5;
  truth[ictFace().expressionIndex("mouthSmile_R")] = 0.6;
  truth[ictFace().expressionIndex("browInnerUp_L")] = 0.4;
  // The person's expression offsets are the generic ones (the model is linear).
  const core::BlendshapeFit& fit = solver.solveDisplacements(displacements(l, truth));
  for (const char* name : {"jawOpen", "mouthSmile_R", "browInnerUp_L"}) {
    const int k = ictFace().expressionIndex(name);
    EXPECT_NEAR(fit.weights[k], truth[k], 0.05) << name;
  }
}
