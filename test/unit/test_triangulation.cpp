// Mirrored epipolar bands and 3D candidates, measured against synthetic ground truth.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <random>
#include <set>
#include <tuple>

#include "mirror_mocap/core/rig.h"
#include "mirror_mocap/core/triangulation.h"
#include "test_triangulation_synthetic.h"

using namespace mirror_mocap::core;
using mirror_mocap::synthetic::SyntheticFace;
using mirror_mocap::synthetic::SyntheticFrame;
using mirror_mocap::synthetic::truePairKeys;

namespace {
const std::string kRig = std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/rig.yaml";
const std::string kRigHd = std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/rig_1280x720.yaml";

double segmentDistance(const Eigen::Vector2d& q, const Eigen::Vector2d& a, const Eigen::Vector2d& b) {
  const Eigen::Vector2d ab = b - a;
  const double t = std::clamp((q - a).dot(ab) / std::max(1e-18, ab.squaredNorm()), 0.0, 1.0);
  return (q - (a + t * ab)).norm();
}

struct Measured {
  int true_pairs = 0, found_pairs = 0;
  int true_triples = 0, found_triples = 0;
  double sq_error_2 = 0.0, sq_error_3 = 0.0;
  int n_error_2 = 0, n_error_3 = 0;
  long two_view = 0, three_view = 0, all_pairs_same_colour = 0;
  double rms2() const { return std::sqrt(sq_error_2 / std::max(1, n_error_2)); }
  double rms3() const { return std::sqrt(sq_error_3 / std::max(1, n_error_3)); }
};

Measured measure(const RigConfig& rig, double band_px, double noise_px, int frames, std::uint32_t seed, int markers = 300) {
  SyntheticFace face(rig, markers, seed);
  TriangulationOptions options;
  options.band_px = band_px;
  CandidateTriangulator triangulator(rig, options);
  Measured m;
  CandidateFrame out;
  for (int f = 0; f < frames; ++f) {
    const SyntheticFrame frame = face.frame(f, noise_px);
    triangulator.triangulate(frame.blobs, out);
    // Index candidates by their blob triple.
    std::map<std::tuple<int, int, int>, const Candidate*> by_blobs;
    for (const Candidate& c : out.candidates) {
      by_blobs[{c.frontal_blob, c.left_blob, c.right_blob}] = &c;
      if (c.mirrors == (kMirrorLeftBit | kMirrorRightBit)) {
        ++m.three_view;
      } else {
        ++m.two_view;
      }
      EXPECT_TRUE(rig.face_box.contains(c.position));
    }
    for (const auto& marker : frame.markers) {
      const int fb = marker.blob[0], lb = marker.blob[1], rb = marker.blob[2];
      if (fb < 0) continue;
      for (int side = 0; side < 2; ++side) {
        const int mb = side == 0 ? lb : rb;
        if (mb < 0) continue;
        ++m.true_pairs;
        auto it = by_blobs.find(side == 0 ? std::make_tuple(fb, mb, -1) : std::make_tuple(fb, -1, mb));
        if (it == by_blobs.end()) continue;
        ++m.found_pairs;
        m.sq_error_2 += (it->second->position - marker.position).squaredNorm();
        ++m.n_error_2;
      }
      if (lb >= 0 && rb >= 0) {
        ++m.true_triples;
        auto it = by_blobs.find({fb, lb, rb});
        if (it != by_blobs.end()) {
          ++m.found_triples;
          m.sq_error_3 += (it->second->position - marker.position).squaredNorm();
          ++m.n_error_3;
        }
      }
    }
    // Guenter et al.'s N_f·N_s: every same-colour frontal/mirror pair.
    std::map<std::pair<int, int>, long> count;  // (view, colour) -> blobs
    for (const Blob& b : frame.blobs.blobs) ++count[{static_cast<int>(b.view), b.colour_class}];
    for (int c = 0; c < 256; ++c) {
      const long nf = count.count({0, c}) ? count[{0, c}] : 0;
      for (int v = 1; v <= 2; ++v) m.all_pairs_same_colour += nf * (count.count({v, c}) ? count[{v, c}] : 0);
    }
  }
  return m;
}
}  // namespace

TEST(Triangulation, UndistortMatchesCameraModelAndJacobian) {
  for (const std::string& path : {kRig, kRigHd}) {
    const RigConfig rig = loadRig(path);
    const CandidateTriangulator t(rig);
    const CameraModel& cam = rig.camera;
    double worst = 0.0, worst_jacobian = 0.0;
    for (int y = 0; y < cam.height(); y += 7) {
      for (int x = 0; x < cam.width(); x += 7) {
        const Eigen::Vector2d px(x + 0.3, y + 0.6);
        Eigen::Matrix2d J;
        const Eigen::Vector2d n = t.undistort(px, &J);
        worst = std::max(worst, (cam.normalisedToPixel(n) - px).norm());
        // Numerical d(distorted px)/d(ideal px).
        const double h = 1e-4;
        const Eigen::Vector2d u = cam.normalisedToIdealPixel(n);
        Eigen::Matrix2d Jn;
        for (int k = 0; k < 2; ++k) {
          Eigen::Vector2d du = Eigen::Vector2d::Zero();
          du[k] = h;
          const auto toPx = [&](const Eigen::Vector2d& ideal) {
            const double ny = (ideal.y() - cam.cy()) / cam.fy();
            const double nx = (ideal.x() - cam.cx() - cam.K()[1] * ny) / cam.fx();
            return cam.normalisedToPixel({nx, ny});
          };
          Jn.col(k) = (toPx(u + du) - toPx(u - du)) / (2 * h);
        }
        worst_jacobian = std::max(worst_jacobian, (Jn - J).cwiseAbs().maxCoeff());
      }
    }
    EXPECT_LT(worst, 1e-8) << path;
    EXPECT_LT(worst_jacobian, 1e-6) << path;
  }
}

TEST(Triangulation, RejectsInvalidOptions) {
  const RigConfig rig = loadRig(kRig);
  for (double bad : {0.0, -1.0, std::nan(""), std::numeric_limits<double>::infinity()}) {
    TriangulationOptions o;
    o.band_px = bad;
    EXPECT_THROW(CandidateTriangulator(rig, o), std::invalid_argument) << bad;
  }
  TriangulationOptions o;
  o.face_box_margin = -0.01;
  EXPECT_THROW(CandidateTriangulator(rig, o), std::invalid_argument);
}

TEST(Triangulation, RaysMeetAtTheMarker) {
  const RigConfig rig = loadRig(kRig);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int tested = 0;
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector3d X =
        rig.face_box.min + (rig.face_box.max - rig.face_box.min).cwiseProduct(Eigen::Vector3d(u(rng), u(rng), u(rng)));
    if (!rig.left_mirror.seesInMirror(X) || !rig.right_mirror.seesInMirror(X)) continue;
    const Eigen::Vector3d XL = rig.left_mirror.reflectPoint(X), XR = rig.right_mirror.reflectPoint(X);
    const Ray rays[3] = {frontalRay(X.head<2>() / X.z()), mirrorRay(rig.left_mirror, XL.head<2>() / XL.z()),
                         mirrorRay(rig.right_mirror, XR.head<2>() / XR.z())};
    Eigen::Vector3d P;
    double rms = 1.0, worst = 1.0;
    ASSERT_TRUE(triangulateRays(rays, 2, &P, &rms, &worst));
    EXPECT_LT((P - X).norm(), 1e-9);
    EXPECT_LT(rms, 1e-9);
    ASSERT_TRUE(triangulateRays(rays, 3, &P, &rms, &worst));
    EXPECT_LT((P - X).norm(), 1e-9);
    EXPECT_LT(worst, 1e-9);
    ++tested;
  }
  EXPECT_GT(tested, 100);
  // Parallel rays have no point.
  const Ray parallel[2] = {frontalRay({0.1, 0.0}), frontalRay({0.1, 0.0})};
  Eigen::Vector3d P;
  double rms = 0.0;
  EXPECT_FALSE(triangulateRays(parallel, 2, &P, &rms));
}

// The band segment is the image of the part of the frontal ray inside the face box whose mirror
// image is seen through the finite mirror, and nothing more.
TEST(Triangulation, BandSegmentIsTheVisiblePartOfTheMirroredRay) {
  const RigConfig rig = loadRig(kRig);
  const CandidateTriangulator t(rig);
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int inside = 0, outside = 0;
  for (int i = 0; i < 3000; ++i) {
    const Eigen::Vector3d X =
        rig.face_box.min + (rig.face_box.max - rig.face_box.min).cwiseProduct(Eigen::Vector3d(u(rng), u(rng), u(rng)));
    const Eigen::Vector2d n = X.head<2>() / X.z();
    for (int side = 0; side < 2; ++side) {
      const MirrorPlane& m = side == 0 ? rig.left_mirror : rig.right_mirror;
      Eigen::Vector2d a, b;
      const bool has = t.bandSegment(side, n, &a, &b);
      const Eigen::Vector3d image = m.reflectPoint(X);
      const Eigen::Vector2d q = rig.camera.normalisedToIdealPixel(image.head<2>() / image.z());
      if (m.seesInMirror(X)) {
        ASSERT_TRUE(has);
        EXPECT_LT(segmentDistance(q, a, b), 1e-6);
        ++inside;
      } else if (has && image.z() > 0.0) {
        // On the mirrored line but beyond the finite mirror's end (or off the mirror's side).
        const Eigen::Vector2d ab = b - a;
        const double t_along = (q - a).dot(ab) / ab.squaredNorm();
        const double perp = std::abs((q - a).x() * ab.y() - (q - a).y() * ab.x()) / ab.norm();
        EXPECT_LT(perp, 1e-6);
        EXPECT_TRUE(t_along < 1e-9 || t_along > 1.0 - 1e-9) << t_along;
        ++outside;
      }
    }
  }
  EXPECT_GT(inside, 300);
  EXPECT_GT(outside, 300);
}

// A blob 0.9 k px from the true mirror image (perpendicular to the distorted epipolar curve) is in
// the band; one 1.1 k px away is not: the band is k pixels wide in the distorted image.
TEST(Triangulation, BandIsKPixelsWideInTheDistortedImage) {
  const RigConfig rig = loadRig(kRig);
  const double k = 1.5;
  TriangulationOptions o;
  o.band_px = k;
  o.three_view = false;
  CandidateTriangulator t(rig, o);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  int tested = 0;
  for (int i = 0; i < 4000 && tested < 400; ++i) {
    const Eigen::Vector3d X =
        rig.face_box.min + (rig.face_box.max - rig.face_box.min).cwiseProduct(Eigen::Vector3d(u(rng), u(rng), u(rng)));
    for (int side = 0; side < 2; ++side) {
      const MirrorPlane& m = side == 0 ? rig.left_mirror : rig.right_mirror;
      const Eigen::Vector3d X2 = X * 1.003;  // a nearby point on the same frontal ray
      if (!m.seesInMirror(X) || !m.seesInMirror(X2) || !m.seesInMirror(X * 0.997)) continue;
      const Eigen::Vector2d px = rig.camera.project(m.reflectPoint(X));
      const Eigen::Vector2d tangent = (rig.camera.project(m.reflectPoint(X2)) - px).normalized();
      const Eigen::Vector2d normal(-tangent.y(), tangent.x());
      for (double factor : {0.9, 1.1}) {
        BlobFrame frame;
        Blob front;
        const Eigen::Vector2d fp = rig.camera.project(X);
        front.x = fp.x();
        front.y = fp.y();
        frame.blobs.push_back(front);
        Blob mirror_blob;
        mirror_blob.view = side == 0 ? View::LeftMirror : View::RightMirror;
        const Eigen::Vector2d q = px + factor * k * normal;
        mirror_blob.x = q.x();
        mirror_blob.y = q.y();
        frame.blobs.push_back(mirror_blob);
        CandidateFrame out;
        t.triangulate(frame, out);
        // A candidate may still fall outside the face box near its faces; skip those.
        if (t.lastStats().in_band_pairs == 1 && out.candidates.empty() && factor < 1.0) continue;
        EXPECT_EQ(t.lastStats().in_band_pairs, factor < 1.0 ? 1 : 0) << "factor " << factor << " at " << px.transpose();
      }
      ++tested;
    }
  }
  EXPECT_GE(tested, 400);
}

// The bucketed search finds exactly what a scan of every same-colour blob with the same band test
// finds.
TEST(Triangulation, BucketedSearchEqualsExhaustiveScan) {
  const RigConfig rig = loadRig(kRig);
  SyntheticFace face(rig, 300, 21);
  TriangulationOptions o;
  o.band_px = 3.0;
  o.three_view = false;
  o.face_box_margin = 0.5;  // keep every in-band pair
  CandidateTriangulator t(rig, o);
  for (int f = 0; f < 5; ++f) {
    const SyntheticFrame frame = face.frame(f, 0.3);
    CandidateFrame out;
    t.triangulate(frame.blobs, out);
    std::set<std::pair<int, int>> bucketed, scanned;
    for (const Candidate& c : out.candidates) bucketed.insert({c.frontal_blob, std::max(c.left_blob, c.right_blob)});
    const auto& blobs = frame.blobs.blobs;
    for (std::size_t i = 0; i < blobs.size(); ++i) {
      if (blobs[i].view != View::Frontal) continue;
      const Eigen::Vector2d n = t.undistort({blobs[i].x, blobs[i].y});
      for (int side = 0; side < 2; ++side) {
        Eigen::Vector2d a, b;
        if (!t.bandSegment(side, n, &a, &b)) continue;
        const Eigen::Vector2d e = (b - a).normalized(), nn(-e.y(), e.x());
        for (std::size_t j = 0; j < blobs.size(); ++j) {
          if (blobs[j].view != (side == 0 ? View::LeftMirror : View::RightMirror)) continue;
          if (blobs[j].colour_class != blobs[i].colour_class) continue;
          Eigen::Matrix2d J;
          const Eigen::Vector2d q = rig.camera.normalisedToIdealPixel(t.undistort({blobs[j].x, blobs[j].y}, &J));
          const double along = (q - a).dot(e);
          const double slack = 1.5 * o.band_px;  // the along tolerance is at most this
          if (along < -slack || along > (b - a).norm() + slack) continue;
          const double dist_px = std::abs((q - a).dot(nn)) / (J.inverse().transpose() * nn).norm();
          if (dist_px <= o.band_px * 0.999) scanned.insert({static_cast<int>(i), static_cast<int>(j)});
        }
      }
    }
    // Every pair the scan finds is found; the bucketed set is not larger than the scan's with a
    // slightly wider band.
    for (const auto& p : scanned) EXPECT_TRUE(bucketed.count(p)) << p.first << "," << p.second;
    EXPECT_GE(bucketed.size(), scanned.size());
    EXPECT_LE(bucketed.size(), scanned.size() + scanned.size() / 50 + 2);
  }
}

// The paper's claims, measured: the true pair is among the candidates, accurately, with few
// false pairs.
TEST(Triangulation, FindsTruePairsAccuratelyWithFewCandidates) {
  const RigConfig rig = loadRig(kRig);
  const Measured m = measure(rig, 1.5, 0.1, 40, 1);
  const double recall = double(m.found_pairs) / m.true_pairs;
  const double recall3 = double(m.found_triples) / m.true_triples;
  std::printf(
      "[triangulation] synthetic 300 markers x 40 frames, noise 0.1 px, k 1.5 px: true pairs %d, found %.4f%%; "
      "3-view %d found %.4f%%\n",
      m.true_pairs, 100.0 * recall, m.true_triples, 100.0 * recall3);
  std::printf("[triangulation] 3D error RMS: 2-view %.4f mm (%d), 3-view %.4f mm (%d)\n", 1e3 * m.rms2(), m.n_error_2,
              1e3 * m.rms3(), m.n_error_3);
  ASSERT_GT(m.true_pairs, 5000);
  ASSERT_GT(m.true_triples, 500);
  EXPECT_GE(recall, 0.999);
  EXPECT_GE(recall3, 0.999);
  EXPECT_LE(m.rms2(), 0.3e-3);
  EXPECT_LE(m.rms3(), 0.3e-3);
  EXPECT_LT(m.rms3(), m.rms2());  // the third ray helps
}

TEST(Triangulation, CandidatesPerTrueMarkerVersusBandWidth) {
  const RigConfig rig = loadRig(kRig);
  double previous = 0.0;
  for (double k : {1.0, 1.5, 3.0}) {
    const Measured m = measure(rig, k, 0.1, 20, 2);
    const double per_marker = double(m.two_view) / m.true_pairs;
    const double unbanded = double(m.all_pairs_same_colour) / m.true_pairs;
    std::printf(
        "[triangulation] k %.1f px: 2-view candidates per true pair %.3f (found %.4f%%), 3-view per true "
        "triple %.3f; all same-colour pairs N_f*N_s per true pair %.1f\n",
        k, per_marker, 100.0 * m.found_pairs / m.true_pairs, double(m.three_view) / m.true_triples, unbanded);
    EXPECT_GE(per_marker, 1.0 * m.found_pairs / m.true_pairs);
    EXPECT_LT(per_marker, 3.0);
    EXPECT_LT(per_marker * 10.0, unbanded);
    EXPECT_GE(per_marker, previous);  // a wider band admits more
    previous = per_marker;
  }
}

// A mirror whose normal has no z component puts the epipole at infinity (parallel epipolar lines).
TEST(Triangulation, ParallelEpipolarLines) {
  RigConfig rig = loadRig(kRig);
  rig.left_mirror = MirrorPlane("left", {1.0, 0.0, 0.0}, 0.17, {-0.17, 0.0, 0.40}, 0.3, 0.3);
  rig.right_mirror = MirrorPlane("right", {-1.0, 0.0, 0.0}, 0.17, {0.17, 0.0, 0.40}, 0.3, 0.3);
  const Measured m = measure(rig, 1.5, 0.1, 10, 3);
  std::printf("[triangulation] parallel epipolar lines: %d true pairs, found %.4f%%, RMS %.4f mm\n", m.true_pairs,
              100.0 * m.found_pairs / std::max(1, m.true_pairs), 1e3 * m.rms2());
  ASSERT_GT(m.true_pairs, 300);
  EXPECT_GE(double(m.found_pairs) / m.true_pairs, 0.999);
}

TEST(Triangulation, EmptyAndOneSidedFrames) {
  const RigConfig rig = loadRig(kRig);
  CandidateTriangulator t(rig);
  BlobFrame frame;
  frame.stamp = 12.5;
  frame.frame = 7;
  CandidateFrame out;
  out.candidates.resize(3);
  t.triangulate(frame, out);
  EXPECT_TRUE(out.candidates.empty());
  EXPECT_EQ(out.stamp, 12.5);
  EXPECT_EQ(out.frame, 7u);
  // Frontal blobs only, and a non-finite centroid: nothing, and no crash.
  Blob b;
  b.x = 360;
  b.y = 240;
  frame.blobs.push_back(b);
  b.x = NAN;
  frame.blobs.push_back(b);
  b.view = View::LeftMirror;
  frame.blobs.push_back(b);
  t.triangulate(frame, out);
  EXPECT_TRUE(out.candidates.empty());
}

// Every blob that no candidate uses comes out as a ray, and only those; a marker whose frontal
// blob is gone (no candidate can hold it) lies on the rays of its mirror blobs, reflected off
// their mirrors, and a marker seen frontally only on its frontal ray.
TEST(Triangulation, UnusedBlobsAreRaysThroughTheirMarkers) {
  const RigConfig rig = loadRig(kRig);
  SyntheticFace face(rig, 300, 11);
  SyntheticFrame frame = face.frame(0, 0.0);
  // A tenth of the markers seen in the mirrors only, another tenth frontally only.
  int mirrors_only = 0, frontal_only = 0;
  for (std::size_t k = 0; k < frame.markers.size(); ++k) {
    const auto& m = frame.markers[k];
    if (k % 10 == 0 && m.blob[0] >= 0 && (m.blob[1] >= 0 || m.blob[2] >= 0)) {
      frame.blobs.blobs[m.blob[0]].x = std::numeric_limits<double>::quiet_NaN();
      ++mirrors_only;
    } else if (k % 10 == 5 && m.blob[0] >= 0) {
      for (int v = 1; v < kNumViews; ++v) {
        if (m.blob[v] >= 0) frame.blobs.blobs[m.blob[v]].x = std::numeric_limits<double>::quiet_NaN();
      }
      ++frontal_only;
    }
  }
  ASSERT_GT(mirrors_only, 10);
  ASSERT_GT(frontal_only, 10);
  CandidateTriangulator t(rig);
  CandidateFrame out;
  t.triangulate(frame.blobs, out);
  std::vector<int> used(frame.blobs.blobs.size(), 0);
  for (const Candidate& c : out.candidates) {
    for (const int b : {c.frontal_blob, c.left_blob, c.right_blob}) {
      if (b >= 0) used[b] = 1;
    }
  }
  std::vector<int> ray_of(frame.blobs.blobs.size(), -1);
  for (std::size_t k = 0; k < out.rays.size(); ++k) {
    const BlobRay& r = out.rays[k];
    ASSERT_GE(r.blob, 0);
    ASSERT_LT(r.blob, static_cast<int>(frame.blobs.blobs.size()));
    EXPECT_EQ(used[r.blob], 0) << r.blob;
    EXPECT_EQ(r.view, frame.blobs.blobs[r.blob].view);
    EXPECT_EQ(r.colour_class, frame.blobs.blobs[r.blob].colour_class);
    EXPECT_NEAR(r.direction.norm(), 1.0, 1e-12);
    if (k > 0) {
      EXPECT_GT(r.blob, out.rays[k - 1].blob);  // in blob order
    }
    ray_of[r.blob] = static_cast<int>(k);
  }
  EXPECT_EQ(t.lastStats().unused_rays, static_cast<int>(out.rays.size()));
  int unused = 0;
  for (std::size_t b = 0; b < frame.blobs.blobs.size(); ++b) {
    if (used[b] || !std::isfinite(frame.blobs.blobs[b].x)) continue;
    ++unused;
    EXPECT_GE(ray_of[b], 0) << b;
  }
  EXPECT_EQ(unused, static_cast<int>(out.rays.size()));
  int on_ray = 0;
  for (const auto& m : frame.markers) {
    for (int v = 0; v < kNumViews; ++v) {
      if (m.blob[v] < 0 || ray_of[m.blob[v]] < 0) continue;
      const BlobRay& r = out.rays[ray_of[m.blob[v]]];
      const Eigen::Vector3d w = m.position - r.origin;
      EXPECT_GT(w.dot(r.direction), 0.0);
      EXPECT_LT((w - w.dot(r.direction) * r.direction).norm(), 1e-6) << viewName(static_cast<View>(v));
      ++on_ray;
    }
  }
  // Some of their blobs are in false pairs with other markers' blobs (no ray then): most are not.
  EXPECT_GT(2 * on_ray, mirrors_only + frontal_only);
}

TEST(TriangulationDepthGate, RejectsInvalidOptions) {
  const RigConfig rig = loadRig(kRig);
  const double nan = std::nan(""), inf = std::numeric_limits<double>::infinity();
  for (double bad : {-0.01, nan, inf}) {
    TriangulationOptions o;
    o.depth_gate_margin = bad;
    EXPECT_THROW(CandidateTriangulator(rig, o), std::invalid_argument) << bad;
  }
  for (double bad : {0.0, 0.5, nan, inf}) {
    TriangulationOptions o;
    o.depth_gate_cell_px = bad;
    EXPECT_THROW(CandidateTriangulator(rig, o), std::invalid_argument) << bad;
  }
  for (double bad : {0.0, -1.0, nan, inf}) {
    TriangulationOptions o;
    o.depth_gate_max_age = bad;
    EXPECT_THROW(CandidateTriangulator(rig, o), std::invalid_argument) << bad;
  }
  for (double bad : {-0.1, nan, inf}) {
    TriangulationOptions o;
    o.depth_gate_face_speed = bad;
    EXPECT_THROW(CandidateTriangulator(rig, o), std::invalid_argument) << bad;
  }
  try {
    TriangulationOptions o;
    o.depth_gate_margin = nan;
    CandidateTriangulator t(rig, o);
    ADD_FAILURE() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("depth_gate_margin"), std::string::npos) << e.what();
  }
  TriangulationOptions off;
  off.depth_gate_margin = 0.0;  // 0: the gate is off, not an error
  EXPECT_NO_THROW(CandidateTriangulator(rig, off));
}

namespace {
using PairKey = std::tuple<int, int, int>;
std::set<PairKey> pairKeys(const CandidateFrame& frame) {
  std::set<PairKey> keys;
  for (const Candidate& c : frame.candidates) keys.insert({c.frontal_blob, c.left_blob, c.right_blob});
  return keys;
}

// The markers' camera-frame positions in `frame`, each moved by `offset` (a prior off in depth or
// from an earlier time).
std::vector<Eigen::Vector3d> markerPositions(const SyntheticFrame& frame,
                                             const Eigen::Vector3d& offset = Eigen::Vector3d::Zero()) {
  std::vector<Eigen::Vector3d> positions;
  for (const auto& m : frame.markers) positions.push_back(m.position + offset);
  return positions;
}

// The first frame of a synthetic face of 300 markers (seed `seed`), its blobs stamped at 10 s.
SyntheticFrame gateTestFrame(const RigConfig& rig, std::uint32_t seed) {
  SyntheticFace face(rig, 300, seed);
  SyntheticFrame frame = face.frame(0, 0.1);
  frame.blobs.stamp = 10.0;
  return frame;
}
}  // namespace

// With the true marker positions as the prior, the gate keeps every pair the ungated search finds
// that is within the margin of the surface (so every true pair) and drops pairs at other depths
// (on this spherical face, whose depth varies more in a gate cell than a face's, a quarter).
TEST(TriangulationDepthGate, KeepsTruePairsAndDropsOthers) {
  const RigConfig rig = loadRig(kRig);
  SyntheticFace face(rig, 1000, 11);
  TriangulationOptions ungated_options;
  ungated_options.depth_gate_margin = 0.0;
  CandidateTriangulator ungated(rig, ungated_options);
  CandidateTriangulator gated(rig);
  const double margin = gated.options().depth_gate_margin;
  long true_pairs = 0, true_kept = 0, all = 0, kept = 0, near_surface = 0, near_kept = 0;
  for (std::uint32_t f = 0; f < 5; ++f) {
    SyntheticFrame frame = face.frame(f, 0.1);
    frame.blobs.stamp = 1.0 + f;
    const std::vector<Eigen::Vector3d> prior = markerPositions(frame);
    gated.setDepthPrior(prior, frame.blobs.stamp - 0.033);
    CandidateFrame a, b;
    ungated.triangulate(frame.blobs, a);
    gated.triangulate(frame.blobs, b);
    ASSERT_TRUE(gated.lastStats().depth_gate);
    EXPECT_FALSE(ungated.lastStats().depth_gate);
    EXPECT_EQ(gated.lastStats().gated_frontal_blobs, gated.lastStats().frontal_blobs);
    const std::set<PairKey> in_a = pairKeys(a), in_b = pairKeys(b);
    // Gated candidates are a subset of the ungated ones.
    for (const PairKey& k : in_b) EXPECT_TRUE(in_a.count(k)) << "a gated candidate the full search lacks";
    for (const PairKey& k : truePairKeys(frame)) {
      if (!in_a.count(k)) continue;
      ++true_pairs;
      true_kept += in_b.count(k);
    }
    // A pair is within the margin of the surface where its depth is within the margin of the prior
    // point nearest to its frontal ray; those are kept, and most of the rest are dropped.
    for (const Candidate& c : a.candidates) {
      ++all;
      const bool in = in_b.count({c.frontal_blob, c.left_blob, c.right_blob}) > 0;
      kept += in;
      double nearest = 1e9, depth = 0.0;
      const Eigen::Vector2d ray = c.position.head<2>() / c.position.z();
      for (const Eigen::Vector3d& p : prior) {
        const double d = (p.head<2>() / p.z() - ray).norm();
        if (d < nearest) {
          nearest = d;
          depth = p.z();
        }
      }
      if (std::abs(c.position.z() - depth) < 0.5 * margin) {
        ++near_surface;
        near_kept += in;
      }
    }
  }
  std::printf("[ gate ] true pairs kept %ld of %ld; candidates kept %ld of %ld; near the surface kept %ld of %ld\n", true_kept,
              true_pairs, kept, all, near_kept, near_surface);
  EXPECT_GT(true_pairs, 5000);
  EXPECT_EQ(true_kept, true_pairs);
  EXPECT_EQ(near_kept, near_surface);
  EXPECT_LT(kept, 0.85 * all);
}

// The prior gates only frames shortly after it; an old prior, one stamped at or after the frame (a
// loop back in time), an empty or all-NaN one, and blobs far from every prior point are not gated.
TEST(TriangulationDepthGate, AppliesOnlyToRecentPriorsAndNearbyBlobs) {
  const RigConfig rig = loadRig(kRig);
  const SyntheticFrame frame = gateTestFrame(rig, 5);
  const std::vector<Eigen::Vector3d> prior = markerPositions(frame);
  CandidateTriangulator t(rig);
  CandidateFrame out;
  const double max_age = t.options().depth_gate_max_age;

  t.setDepthPrior(prior, 10.0 - 0.5 * max_age);
  t.triangulate(frame.blobs, out);
  EXPECT_TRUE(t.lastStats().depth_gate);
  EXPECT_TRUE(t.hasDepthPrior());

  t.setDepthPrior(prior, 10.0 - 2.0 * max_age);  // too old: not used, but kept for nothing newer
  t.triangulate(frame.blobs, out);
  EXPECT_FALSE(t.lastStats().depth_gate);
  EXPECT_EQ(t.lastStats().outside_depth_gate, 0);

  t.setDepthPrior(prior, 10.5);  // from the future: time went back, the prior is dropped
  t.triangulate(frame.blobs, out);
  EXPECT_FALSE(t.lastStats().depth_gate);
  EXPECT_FALSE(t.hasDepthPrior());

  t.setDepthPrior({}, 9.99);
  t.triangulate(frame.blobs, out);
  EXPECT_FALSE(t.lastStats().depth_gate);
  const double nan = std::nan("");
  t.setDepthPrior({Eigen::Vector3d(nan, 0.0, 0.5), Eigen::Vector3d(0.0, 0.0, -0.5)}, 9.99);
  EXPECT_FALSE(t.hasDepthPrior());
  t.triangulate(frame.blobs, out);
  EXPECT_FALSE(t.lastStats().depth_gate);

  // One prior point: only the frontal blobs near its image are bounded, and the rest keep every pair.
  CandidateFrame full;
  t.clearDepthPrior();
  t.triangulate(frame.blobs, full);
  t.setDepthPrior({prior.front()}, 9.99);
  t.triangulate(frame.blobs, out);
  EXPECT_TRUE(t.lastStats().depth_gate);
  EXPECT_GE(t.lastStats().gated_frontal_blobs, 1);
  EXPECT_LE(t.lastStats().gated_frontal_blobs, 5);
  const std::set<PairKey> kept = pairKeys(out);
  int dropped = 0;
  for (const Candidate& c : full.candidates) dropped += kept.count({c.frontal_blob, c.left_blob, c.right_blob}) ? 0 : 1;
  EXPECT_EQ(static_cast<int>(full.candidates.size()) - dropped, static_cast<int>(out.candidates.size()));
  EXPECT_LE(dropped, 12);
}

namespace {
// Triangulates `frame` gated by a prior and counts the true pairs the ungated search finds that
// the gated one keeps.
struct KeptPairs {
  long true_pairs = 0, kept = 0;
};
KeptPairs keptTruePairs(CandidateTriangulator& gated, const SyntheticFrame& frame) {
  TriangulationOptions off = gated.options();
  off.depth_gate_margin = 0.0;
  CandidateTriangulator ungated(gated.camera(), gated.mirror(0), gated.mirror(1), gated.faceBox(), off);
  CandidateFrame a, b;
  ungated.triangulate(frame.blobs, a);
  gated.triangulate(frame.blobs, b);
  const std::set<PairKey> in_a = pairKeys(a), in_b = pairKeys(b);
  KeptPairs k;
  for (const PairKey& key : truePairKeys(frame)) {
    if (!in_a.count(key)) continue;
    ++k.true_pairs;
    k.kept += in_b.count(key);
  }
  return k;
}
}  // namespace

// A prior with velocities is moved to the frame's stamp: markers of 0.1 s before, 50 mm nearer and
// moving away at 0.5 m/s (a fast head), gate every true pair; the same points without their
// velocities, 50 mm off with a 20 mm allowance, lose most of them (on this spherical face the
// depths in a gate cell span more than on a face).
TEST(TriangulationDepthGate, MovingPriorIsMovedToTheFrame) {
  const RigConfig rig = loadRig(kRig);
  const SyntheticFrame frame = gateTestFrame(rig, 17);
  const double dt = 0.1;
  const Eigen::Vector3d velocity(0.0, 0.0, 0.5);
  const std::vector<Eigen::Vector3d> before = markerPositions(frame, -dt * velocity);
  const std::vector<Eigen::Vector3d> velocities(before.size(), velocity);
  CandidateTriangulator t(rig);
  const TriangulationOptions& o = t.options();
  const double allowance = o.depth_gate_margin + o.depth_gate_face_speed * dt;
  ASSERT_LT(allowance, (dt * velocity).norm());

  t.setDepthPrior(before, velocities, frame.blobs.stamp - dt);
  const KeptPairs moving = keptTruePairs(t, frame);
  ASSERT_TRUE(t.lastStats().depth_gate);
  EXPECT_NEAR(t.lastStats().depth_gate_half_width, allowance, 1e-12);
  EXPECT_GT(moving.true_pairs, 300);
  EXPECT_EQ(moving.kept, moving.true_pairs);

  t.setDepthPrior(before, frame.blobs.stamp - dt);
  const KeptPairs still = keptTruePairs(t, frame);
  ASSERT_TRUE(t.lastStats().depth_gate);
  std::printf("[ gate ] prior 50 mm behind: with its velocity %ld of %ld true pairs kept, without %ld\n", moving.kept,
              moving.true_pairs, still.kept);
  EXPECT_LT(still.kept, still.true_pairs / 2);

  // Non-finite velocities count as zero; a velocity list of another length is refused.
  std::vector<Eigen::Vector3d> nan_velocities(before.size(), Eigen::Vector3d::Constant(std::nan("")));
  t.setDepthPrior(before, nan_velocities, frame.blobs.stamp - dt);
  EXPECT_EQ(keptTruePairs(t, frame).kept, still.kept);
  EXPECT_THROW(t.setDepthPrior(before, {velocity}, frame.blobs.stamp - dt), std::invalid_argument);
}

// The allowance grows with the time since the prior (the face moves on): a prior 30 mm off in
// depth loses most true pairs one frame later, and keeps them all after a gap of 0.19 s.
TEST(TriangulationDepthGate, AllowanceGrowsWithTheTimeSinceThePrior) {
  const RigConfig rig = loadRig(kRig);
  const SyntheticFrame frame = gateTestFrame(rig, 19);
  const std::vector<Eigen::Vector3d> off = markerPositions(frame, Eigen::Vector3d(0.0, 0.0, 0.03));
  CandidateTriangulator t(rig);
  const TriangulationOptions& o = t.options();
  const double gap = 0.19;
  ASSERT_LT(o.depth_gate_margin + o.depth_gate_face_speed / 30.0, 0.03);
  ASSERT_GT(o.depth_gate_margin + o.depth_gate_face_speed * gap, 0.03);
  ASSERT_LE(gap, o.depth_gate_max_age);

  t.setDepthPrior(off, frame.blobs.stamp - 1.0 / 30.0);
  const KeptPairs next = keptTruePairs(t, frame);
  t.setDepthPrior(off, frame.blobs.stamp - gap);
  const KeptPairs after_gap = keptTruePairs(t, frame);
  ASSERT_TRUE(t.lastStats().depth_gate);
  EXPECT_NEAR(t.lastStats().depth_gate_half_width, o.depth_gate_margin + o.depth_gate_face_speed * gap, 1e-12);
  std::printf("[ gate ] prior 30 mm off: %ld of %ld true pairs kept 1/30 s later, %ld of %ld after %.2f s\n", next.kept,
              next.true_pairs, after_gap.kept, after_gap.true_pairs, gap);
  EXPECT_LT(next.kept, next.true_pairs / 2);
  EXPECT_EQ(after_gap.kept, after_gap.true_pairs);
}

// Points past `bounding` (head markers) widen the depths the others bound, and alone bound
// nothing: a prior of the true positions as widening points only is no gate; behind a bounding
// prior 30 mm off, they bring every true pair back.
TEST(TriangulationDepthGate, WideningPointsOnlyWidenBoundedDepths) {
  const RigConfig rig = loadRig(kRig);
  const SyntheticFrame frame = gateTestFrame(rig, 23);
  const std::vector<Eigen::Vector3d> truth = markerPositions(frame);
  const std::vector<Eigen::Vector3d> off = markerPositions(frame, Eigen::Vector3d(0.0, 0.0, 0.03));
  CandidateTriangulator t(rig);
  t.setDepthPrior(truth, {}, 9.97, 0);
  EXPECT_FALSE(t.hasDepthPrior());
  const KeptPairs alone = keptTruePairs(t, frame);
  EXPECT_FALSE(t.lastStats().depth_gate);
  EXPECT_EQ(alone.kept, alone.true_pairs);

  t.setDepthPrior(off, 9.97);
  const KeptPairs bounded = keptTruePairs(t, frame);
  EXPECT_LT(bounded.kept, bounded.true_pairs / 2);
  std::vector<Eigen::Vector3d> both = off;
  both.insert(both.end(), truth.begin(), truth.end());
  t.setDepthPrior(both, {}, 9.97, off.size());
  EXPECT_TRUE(t.hasDepthPrior());
  const KeptPairs widened = keptTruePairs(t, frame);
  EXPECT_TRUE(t.lastStats().depth_gate);
  EXPECT_EQ(widened.kept, widened.true_pairs);
}

// The prior from a frame of markers: tracked and estimated ones, facial first, head markers after
// them; velocities are the head's rigid motion between the two poses at each marker.
TEST(DepthPriorPoints, FacialFirstWithTheHeadsRigidVelocities) {
  MarkerFrame markers;
  auto add = [&](bool head, MarkerStatus status, const Eigen::Vector3d& p) {
    MarkerState m;
    m.id = static_cast<std::uint32_t>(markers.markers.size());
    m.head_marker = head;
    m.status = status;
    m.position = p;
    markers.markers.push_back(m);
  };
  add(true, MarkerStatus::Tracked, Eigen::Vector3d(0.0, -0.08, 0.02));
  add(false, MarkerStatus::Tracked, Eigen::Vector3d(0.03, 0.01, 0.05));
  add(false, MarkerStatus::Lost, Eigen::Vector3d(0.0, 0.0, 0.0));
  add(false, MarkerStatus::Estimated, Eigen::Vector3d(-0.02, 0.04, 0.06));
  add(false, MarkerStatus::Tracked, Eigen::Vector3d::Constant(std::nan("")));
  const Eigen::Isometry3d before = Eigen::Translation3d(0.01, 0.0, 0.5) * Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitY());
  const Eigen::Isometry3d now =
      Eigen::Translation3d(0.012, -0.001, 0.49) * Eigen::AngleAxisd(0.21, Eigen::Vector3d(0.1, 1.0, 0.0).normalized());
  const double dt = 0.025;
  std::vector<Eigen::Vector3d> points, velocities;
  ASSERT_EQ(depthPriorPoints(markers, now, before, dt, &points, &velocities), 2u);
  ASSERT_EQ(points.size(), 3u);
  ASSERT_EQ(velocities.size(), 3u);
  const int order[3] = {1, 3, 0};
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector3d& m = markers.markers[order[k]].position;
    EXPECT_LT((points[k] - now * m).norm(), 1e-12) << k;
    EXPECT_LT((velocities[k] - (now * m - before * m) / dt).norm(), 1e-9) << k;
  }
  // No time between the poses: no velocity.
  ASSERT_EQ(depthPriorPoints(markers, now, before, 0.0, &points, &velocities), 2u);
  for (const Eigen::Vector3d& v : velocities) EXPECT_EQ(v, Eigen::Vector3d::Zero());
  std::vector<Eigen::Vector3d> still;
  EXPECT_EQ(depthPriorPoints(markers, now, &still), 2u);
  EXPECT_EQ(still, points);
}
