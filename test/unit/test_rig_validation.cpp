// Rig geometry that cannot work is rejected, by loadRig (naming the file and the key) and by
// validateRig on rigs built in code; the package's rigs pass.
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "mirror_mocap/core/rig.h"
#include "../../bench/bench_frames.h"

using namespace mirror_mocap::core;
namespace bench = mirror_mocap::bench;

namespace {

const std::string kSource = MIRROR_MOCAP_SOURCE_DIR;

std::string readFile(const std::string& path) {
  std::ifstream in(path);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string replaced(std::string text, const std::string& from, const std::string& to) {
  const std::size_t at = text.find(from);
  EXPECT_NE(at, std::string::npos) << from;
  if (at != std::string::npos) text.replace(at, from.size(), to);
  return text;
}

// loadRig on the text must throw naming the file and every one of `words`.
void expectRejected(const std::string& text, const std::vector<std::string>& words) {
  const std::string path = ::testing::TempDir() + "/mirror_mocap_bad_geometry_rig.yaml";
  std::ofstream(path) << text;
  try {
    loadRig(path);
    ADD_FAILURE() << "accepted; expected an error naming " << words.front();
  } catch (const std::runtime_error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find(path), std::string::npos) << what;
    for (const std::string& w : words) EXPECT_NE(what.find(w), std::string::npos) << "'" << w << "' not in: " << what;
  }
}

}  // namespace

TEST(RigValidation, PackageRigsPass) {
  for (const std::string& file :
       {kSource + "/config/rig.yaml", kSource + "/config/rig_1280x720.yaml", kSource + "/test/fixtures/blender_jaw/rig.yaml"}) {
    EXPECT_NO_THROW(loadRig(file)) << file;
  }
  // The scaled rigs the benchmarks and tests build in code.
  const RigConfig rig = loadRig(kSource + "/config/rig.yaml");
  EXPECT_NO_THROW(validateRig(rig));
  EXPECT_NO_THROW(validateRig(bench::scaledRig(rig, 1920, 1080)));
  EXPECT_NO_THROW(validateRig(bench::scaledRig(rig, 1280, 720)));
}

TEST(RigValidation, ViewsOutsideTheImageOrOverlappingAreRejected) {
  const std::string good = readFile(kSource + "/config/rig.yaml");
  expectRejected(replaced(good, "right: [510.0, 0.0, 720.0, 480.0]", "right: [510.0, 0.0, 800.0, 480.0]"),
                 {"views.right", "outside"});
  expectRejected(replaced(good, "left: [0.0, 0.0, 210.0, 480.0]", "left: [-5.0, 0.0, 210.0, 480.0]"), {"views.left", "outside"});
  expectRejected(replaced(good, "frontal: [210.0, 0.0, 510.0, 480.0]", "frontal: [210.0, 0.0, 510.0, 481.0]"),
                 {"views.frontal", "outside"});
  expectRejected(replaced(good, "frontal: [210.0, 0.0, 510.0, 480.0]", "frontal: [200.0, 0.0, 510.0, 480.0]"),
                 {"views.frontal", "overlaps views.left"});
  expectRejected(replaced(good, "right: [510.0, 0.0, 720.0, 480.0]", "right: [100.0, 100.0, 150.0, 150.0]"),
                 {"views.left", "overlaps views.right"});
  // Touching edges are not an overlap (regions are half-open).
  RigConfig rig = loadRig(kSource + "/config/rig.yaml");
  rig.view_regions[static_cast<int>(View::LeftMirror)].x_max = 210.0;
  EXPECT_NO_THROW(validateRig(rig));
}

TEST(RigValidation, FaceBoxBehindTheCameraIsRejected) {
  const std::string good = readFile(kSource + "/config/rig.yaml");
  expectRejected(replaced(good, "min: [-0.15, -0.18, 0.38]", "min: [-0.15, -0.18, -0.10]"), {"face_box.min", "in front"});
  expectRejected(replaced(good, "min: [-0.15, -0.18, 0.38]\n  max: [0.15, 0.17, 0.66]",
                          "min: [-0.15, -0.18, -0.66]\n  max: [0.15, 0.17, -0.38]"),
                 {"face_box.min"});
}

TEST(RigValidation, MirrorsBehindTheCameraOrNotShowingTheFaceAreRejected) {
  const std::string good = readFile(kSource + "/config/rig.yaml");
  // The left mirror moved behind the camera (its plane still faces the camera: n.0 + d > 0).
  const std::string behind =
      replaced(good,
               "    normal: [0.994427700126074, 0.0, -0.10542081967983043]\n    distance: 0.19495151071131417\n"
               "    centre: [-0.16, 0.0, 0.34]",
               "    normal: [0.994427700126074, 0.0, 0.10542081967983043]\n    distance: 0.19495151071131417\n"
               "    centre: [-0.16, 0.0, -0.34]");
  expectRejected(behind, {"mirrors.left.centre", "in front"});
  // A mirror facing away from the face: the face box centre is behind its plane.
  RigConfig rig = loadRig(kSource + "/config/rig.yaml");
  {
    const Eigen::Vector3d n(0.994427700126074, 0.0, 0.10542081967983043);  // turned about y, still facing the camera
    const Eigen::Vector3d c(-0.16, 0.0, 0.34);
    const double d = -n.dot(c);
    ASSERT_GT(d, 0.0);
    RigConfig turned = rig;
    turned.left_mirror = MirrorPlane("left", n, d, c, 0.22, 0.30);
    turned.face_box.min = Eigen::Vector3d(-0.40, -0.18, 0.38);  // the face box centre moved left of the mirror's plane
    turned.face_box.max = Eigen::Vector3d(-0.30, 0.17, 0.66);
    try {
      validateRig(turned, "turned");
      ADD_FAILURE() << "accepted a mirror not facing the face";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("mirrors.left.normal"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("turned"), std::string::npos) << e.what();
    }
  }
  // A mirror facing the face but whose image of it falls outside the image: turned far outwards.
  {
    const Eigen::Vector3d n = Eigen::Vector3d(1.0, 0.0, 0.3).normalized();
    const Eigen::Vector3d c(-0.16, 0.0, 0.34);
    RigConfig wide = rig;
    wide.left_mirror = MirrorPlane("left", n, -n.dot(c), c, 0.22, 0.30);
    try {
      validateRig(wide, "wide");
      ADD_FAILURE() << "accepted a mirror that does not show the face in the image";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("mirrors.left"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("outside the 720x480 image"), std::string::npos) << e.what();
    }
  }
}

TEST(RigValidation, ViewsAndMirrorsThatDoNotShowTheFaceAreRejected) {
  const std::string good = readFile(kSource + "/config/rig.yaml");
  // The left view region away from where the left mirror shows the face.
  expectRejected(replaced(good, "left: [0.0, 0.0, 210.0, 480.0]", "left: [0.0, 0.0, 210.0, 100.0]"),
                 {"views.left", "does not hold pixel", "mirrors.left"});
  // The frontal region away from the face.
  expectRejected(replaced(good, "frontal: [210.0, 0.0, 510.0, 480.0]", "frontal: [210.0, 0.0, 510.0, 100.0]"),
                 {"views.frontal", "does not hold pixel", "face box centre"});
  // The left mirror's rectangle moved up its plane: the camera's ray to the face's image misses it.
  expectRejected(replaced(good, "centre: [-0.16, 0.0, 0.34]", "centre: [-0.16, 0.25, 0.34]"),
                 {"mirrors.left", "misses", "does not show the face"});
}
