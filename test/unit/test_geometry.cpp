// Camera model, mirror planes and the rig file: the geometry everything else stands on.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <random>
#include <utility>

#include "mirror_mocap/core/camera_model.h"
#include "mirror_mocap/core/marker_layout.h"
#include "mirror_mocap/core/mirror.h"
#include "mirror_mocap/core/rig.h"

using namespace mirror_mocap::core;

namespace {
const std::string kRig = std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/rig.yaml";
const std::string kRigHd = std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/rig_1280x720.yaml";

std::string writeTemp(const std::string& name, const std::string& text) {
  const std::string path = ::testing::TempDir() + name;
  std::ofstream(path) << text;
  return path;
}

std::string rigText() {
  std::ifstream in(kRig);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

std::string replaced(std::string text, const std::string& from, const std::string& to) {
  const auto pos = text.find(from);
  EXPECT_NE(pos, std::string::npos) << from;
  if (pos != std::string::npos) text.replace(pos, from.size(), to);
  return text;
}
}  // namespace

TEST(CameraModel, PixelRayRoundTripOverWholeImage) {
  for (const std::string& path : {kRig, kRigHd}) {
    const RigConfig rig = loadRig(path);
    const CameraModel& cam = rig.camera;
    ASSERT_TRUE(cam.hasDistortion());
    double worst = 0.0;
    for (int y = 0; y < cam.height(); y += 4) {
      for (int x = 0; x < cam.width(); x += 4) {
        const Eigen::Vector2d px(x + 0.25, y + 0.75);
        const Eigen::Vector3d ray = cam.pixelToRay(px);
        EXPECT_NEAR(ray.norm(), 1.0, 1e-12);
        ASSERT_GT(ray.z(), 0.0);
        const Eigen::Vector2d back = cam.project(0.6 * ray);
        worst = std::max(worst, (back - px).norm());
      }
    }
    EXPECT_LT(worst, 1e-6) << path;
  }
}

TEST(CameraModel, NoDistortionMatchesPinhole) {
  CameraModel cam(640, 480, {500, 0, 320, 0, 510, 240, 0, 0, 1}, {0, 0, 0, 0, 0});
  const Eigen::Vector2d px = cam.project({0.1, -0.05, 0.5});
  EXPECT_NEAR(px.x(), 500 * 0.2 + 320, 1e-12);
  EXPECT_NEAR(px.y(), 510 * -0.1 + 240, 1e-12);
}

TEST(CameraModel, RejectsBadIntrinsics) {
  EXPECT_THROW(CameraModel(640, 480, {0, 0, 320, 0, 500, 240, 0, 0, 1}, {0, 0, 0, 0, 0}), std::invalid_argument);
  EXPECT_THROW(CameraModel(640, 480, {NAN, 0, 320, 0, 500, 240, 0, 0, 1}, {0, 0, 0, 0, 0}), std::invalid_argument);
  EXPECT_THROW(CameraModel(640, 480, {500, 0, 320, 0, 500, 240, 0, 0, 1}, {0, NAN, 0, 0, 0}), std::invalid_argument);
  EXPECT_THROW(CameraModel(0, 480, {500, 0, 320, 0, 500, 240, 0, 0, 1}, {0, 0, 0, 0, 0}), std::invalid_argument);
}

TEST(Mirror, ReflectionIsInvolutionAndPreservesDistances) {
  const RigConfig rig = loadRig(kRig);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-0.2, 0.2);
  for (const MirrorPlane* m : {&rig.left_mirror, &rig.right_mirror}) {
    EXPECT_NEAR(m->normal().norm(), 1.0, 1e-12);
    EXPECT_NEAR(m->signedDistance(m->centre()), 0.0, 1e-12);
    EXPECT_NEAR(m->reflectionMatrix().determinant(), -1.0, 1e-12);
    for (int i = 0; i < 100; ++i) {
      const Eigen::Vector3d a(u(rng), u(rng), 0.5 + u(rng)), b(u(rng), u(rng), 0.5 + u(rng));
      const Eigen::Vector3d ra = m->reflectPoint(a), rb = m->reflectPoint(b);
      EXPECT_LT((m->reflectPoint(ra) - a).norm(), 1e-12);
      EXPECT_NEAR((ra - rb).norm(), (a - b).norm(), 1e-12);
      EXPECT_NEAR(m->signedDistance(ra), -m->signedDistance(a), 1e-12);
      // The midpoint of a point and its image lies on the mirror.
      EXPECT_NEAR(m->signedDistance(0.5 * (a + ra)), 0.0, 1e-12);
      const Eigen::Vector4d h = m->reflectionMatrix() * a.homogeneous();
      EXPECT_LT((h.head<3>() - ra).norm(), 1e-12);
    }
  }
}

TEST(Mirror, TruePointAndMirrorImageSatisfyMirroredEpipolarConstraint) {
  const RigConfig rig = loadRig(kRig);
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-0.1, 0.1);
  int seen = 0;
  for (const MirrorPlane* m : {&rig.left_mirror, &rig.right_mirror}) {
    for (int i = 0; i < 500; ++i) {
      const Eigen::Vector3d X(u(rng), 1.5 * u(rng), 0.55 + u(rng));
      const Eigen::Vector3d Xm = m->reflectPoint(X);
      const Eigen::Vector3d p(X.x() / X.z(), X.y() / X.z(), 1.0);
      const Eigen::Vector3d pm(Xm.x() / Xm.z(), Xm.y() / Xm.z(), 1.0);
      EXPECT_NEAR(pm.dot(m->epipolarMatrix() * p), 0.0, 1e-12);
      const Eigen::Vector3d line = m->mirroredEpipolarLine(p.head<2>());
      EXPECT_NEAR(line.dot(pm), 0.0, 1e-12);
      // Through the distorted image too: undistort both projections first.
      const Eigen::Vector2d n = rig.camera.pixelToNormalised(rig.camera.project(X));
      const Eigen::Vector2d nm = rig.camera.pixelToNormalised(rig.camera.project(Xm));
      EXPECT_NEAR(m->mirroredEpipolarLine(n).dot(nm.homogeneous()), 0.0, 1e-9);
      if (m->seesInMirror(X)) ++seen;
    }
  }
  EXPECT_GT(seen, 100);  // the default mirrors do show the face region
}

TEST(Mirror, FiniteExtentAndSidedness) {
  const RigConfig rig = loadRig(kRig);
  const MirrorPlane& right = rig.right_mirror;
  // A face point in front of both mirrors is seen in each; its reflection point is on the mirror.
  const Eigen::Vector3d nose(0.0, 0.0, 0.5);
  ASSERT_TRUE(right.seesInMirror(nose));
  const Eigen::Vector3d hit = right.reflectionPoint(nose);
  EXPECT_NEAR(right.signedDistance(hit), 0.0, 1e-12);
  EXPECT_TRUE(right.contains(hit));
  // Far above the mirror's top edge: not seen.
  EXPECT_FALSE(right.seesInMirror({0.0, -0.5, 0.5}));
  // Behind the mirror: not seen.
  EXPECT_FALSE(right.seesInMirror({0.4, 0.0, 0.34}));
}

TEST(Mirror, RejectsBadPlanes) {
  const Eigen::Vector3d c(0.16, 0, 0.34);
  EXPECT_THROW(MirrorPlane("m", Eigen::Vector3d::Zero(), 0.2, c, 0.2, 0.3), std::invalid_argument);
  EXPECT_THROW(MirrorPlane("m", Eigen::Vector3d(NAN, 0, 0), 0.2, c, 0.2, 0.3), std::invalid_argument);
  // Camera behind the mirror (normal facing away from the camera).
  EXPECT_THROW(MirrorPlane("m", Eigen::Vector3d(1, 0, 0), -0.16, c, 0.2, 0.3), std::invalid_argument);
  EXPECT_THROW(MirrorPlane("m", Eigen::Vector3d(-1, 0, 0), 0.16, c, 0.0, 0.3), std::invalid_argument);
}

TEST(Rig, ViewOfHoldsEachRegionsMinimaAndNotItsMaxima) {
  const RigConfig rig = loadRig(kRig);
  for (const View v : {View::Frontal, View::LeftMirror, View::RightMirror}) {
    const ImageRegion& g = rig.view_regions[static_cast<int>(v)];
    View seen;
    ASSERT_TRUE(rig.viewOf(g.x_min, g.y_min, &seen)) << viewName(v);
    EXPECT_EQ(seen, v);
    const double below_x = std::nextafter(g.x_max, g.x_min), below_y = std::nextafter(g.y_max, g.y_min);
    ASSERT_TRUE(rig.viewOf(below_x, below_y, &seen)) << viewName(v);
    EXPECT_EQ(seen, v);
    ASSERT_TRUE(rig.viewOf(0.5 * (g.x_min + g.x_max), 0.5 * (g.y_min + g.y_max), &seen)) << viewName(v);
    EXPECT_EQ(seen, v);
    // Past the region's maxima (half-open) or just before its minima: another view or none.
    for (const auto& [x, y] : {std::pair<double, double>{g.x_max, g.y_min},
                               {g.x_min, g.y_max},
                               {std::nextafter(g.x_min, -1e9), g.y_min},
                               {g.x_min, std::nextafter(g.y_min, -1e9)}}) {
      EXPECT_FALSE(rig.viewOf(x, y, &seen) && seen == v) << viewName(v) << " at " << x << ", " << y;
    }
  }
  View seen;
  EXPECT_FALSE(rig.viewOf(-1.0, -1.0, &seen));
  EXPECT_FALSE(rig.viewOf(1e9, 240.0, &seen));
  EXPECT_FALSE(rig.viewOf(std::nan(""), 240.0, &seen));
}

TEST(Rig, LoadsDefaultAndRoundTrips) {
  const RigConfig rig = loadRig(kRig);
  EXPECT_EQ(rig.camera.width(), 720);
  EXPECT_EQ(rig.camera.height(), 480);
  EXPECT_NEAR(rig.fps, 29.97, 1e-12);
  View v;
  ASSERT_TRUE(rig.viewOf(360, 240, &v));
  EXPECT_EQ(v, View::Frontal);
  ASSERT_TRUE(rig.viewOf(20, 240, &v));
  EXPECT_EQ(v, View::LeftMirror);
  EXPECT_TRUE(rig.face_box.contains({0.0, 0.0, 0.55}));
  const std::string out = ::testing::TempDir() + "rig_roundtrip.yaml";
  saveRig(rig, out);
  const RigConfig back = loadRig(out);
  EXPECT_LT((back.right_mirror.normal() - rig.right_mirror.normal()).norm(), 1e-12);
  EXPECT_NEAR(back.left_mirror.distance(), rig.left_mirror.distance(), 1e-12);
  EXPECT_EQ(back.camera.K(), rig.camera.K());
  EXPECT_EQ(back.camera.D(), rig.camera.D());
}

TEST(Rig, BadFilesNameTheKey) {
  auto expectError = [](const std::string& text, const std::string& key) {
    const std::string path = writeTemp("bad_rig.yaml", text);
    try {
      loadRig(path);
      ADD_FAILURE() << "no error for " << key;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(key), std::string::npos) << e.what();
    }
  };
  const std::string good = rigText();
  expectError(replaced(good, "fps: 29.97", "fps: .nan"), "camera.fps");
  expectError(replaced(good, "normal: [0.994427700126074, 0.0, -0.10542081967983043]", "normal: [0, 0, 0]"), "mirrors.left");
  expectError(replaced(good, "face_box:", "face_bx:"), "face_bx");
  expectError(replaced(good, "K: [560.0, 0.0, 359.5", "K: [0.0, 0.0, 359.5"), "camera");
  expectError(replaced(good, "D: [-0.06, 0.02, 0.0005, -0.0003, 0.0]", "D: [-0.06, 0.02]"), "camera.D");
  expectError("not yaml at all", "bad_rig.yaml");
  expectError(good + "\nextra_key: 1\n", "extra_key");
  EXPECT_THROW(loadRig("/nonexistent/rig.yaml"), std::runtime_error);
}

TEST(Layout, RoundTripAndValidation) {
  MarkerLayout layout;
  for (int i = 0; i < 5; ++i) {
    MarkerSpec m;
    m.id = static_cast<std::uint32_t>(10 + i);
    m.name = "m" + std::to_string(i);
    m.colour_class = static_cast<std::uint8_t>(i % 4);
    m.head_marker = i < 3;
    m.neutral_position = Eigen::Vector3d(0.01 * i, -0.02 * i, 0.003 * i);
    layout.markers.push_back(m);
  }
  const std::string path = ::testing::TempDir() + "layout.yaml";
  saveLayout(layout, path);
  const MarkerLayout back = loadLayout(path, 4, true);
  ASSERT_EQ(back.markers.size(), 5u);
  EXPECT_EQ(back.headMarkerIndices().size(), 3u);
  EXPECT_EQ(back.indexOf(12), 2);
  EXPECT_LT((back.markers[4].neutral_position - layout.markers[4].neutral_position).norm(), 1e-12);
  EXPECT_EQ(back.markers[3].name, "m3");

  MarkerLayout dup = layout;
  dup.markers[1].id = dup.markers[0].id;
  EXPECT_THROW(validateLayout(dup, 4, false, "dup"), std::runtime_error);
  MarkerLayout nohead = layout;
  for (auto& m : nohead.markers) m.head_marker = false;
  EXPECT_THROW(validateLayout(nohead, 4, true, "nohead"), std::runtime_error);
  EXPECT_NO_THROW(validateLayout(nohead, 4, false, "nohead"));
  MarkerLayout nan = layout;
  nan.markers[2].neutral_position.x() = NAN;
  EXPECT_THROW(validateLayout(nan, 4, false, "nan"), std::runtime_error);
  EXPECT_THROW(validateLayout(layout, 3, false, "colour"), std::runtime_error);
}
