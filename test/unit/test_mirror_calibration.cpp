// Mirror plane calibration: simulated chessboard images through the rig's camera and mirror,
// point pairs, and the real images of Takahashi et al. (a board seen only through a mirror).
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <random>

#include "mirror_mocap/core/mirror_calibration.h"
#include "mirror_mocap/core/rig.h"

using namespace mirror_mocap::core;

namespace {
const std::string kRig = std::string(MIRROR_MOCAP_SOURCE_DIR) + "/config/rig.yaml";
const std::string kTakahashi = std::string(MIRROR_MOCAP_TEST_DATA_DIR) + "/mirror_calib_takahashi2012";
constexpr double kDeg = M_PI / 180.0;

// A board pose facing halfway between the camera and the mirror's virtual camera.
Eigen::Isometry3d boardPose(double yaw_deg, double pitch_deg, const Eigen::Vector3d& centre, int cols, int rows, double square) {
  Eigen::Isometry3d pose = Eigen::Isometry3d::Identity();
  pose.linear() = (Eigen::AngleAxisd(yaw_deg * kDeg, Eigen::Vector3d::UnitY()) *
                   Eigen::AngleAxisd(pitch_deg * kDeg, Eigen::Vector3d::UnitX()))
                      .toRotationMatrix();
  // The board's centre at `centre`.
  pose.translation() = centre - pose.linear() * Eigen::Vector3d(0.5 * (cols - 1) * square, 0.5 * (rows - 1) * square, 0);
  return pose;
}

// Renders the board (with a white quiet zone) directly and through the mirror, 4x supersampled
// with sub-pixel polygon vertices, then area-averaged down, plus grey-level noise.
cv::Mat renderBoard(const RigConfig& rig, const MirrorPlane& mirror, const Eigen::Isometry3d& pose, int cols, int rows,
                    double square, std::mt19937& rng) {
  const int ss = 4, shift = 4;
  cv::Mat big(rig.camera.height() * ss, rig.camera.width() * ss, CV_8UC1, cv::Scalar(90));
  auto draw = [&](const std::vector<Eigen::Vector3d>& board_points, bool through_mirror, int value) {
    std::vector<cv::Point> poly;
    for (const Eigen::Vector3d& b : board_points) {
      Eigen::Vector3d X = pose * b;
      if (through_mirror) X = mirror.reflectPoint(X);
      const Eigen::Vector2d px = rig.camera.project(X);
      // Pixel centres are integers: the supersampled pixel grid is offset by (ss - 1) / 2.
      const double u = (px.x() + 0.5) * ss - 0.5, v = (px.y() + 0.5) * ss - 0.5;
      poly.emplace_back(static_cast<int>(std::lround(u * (1 << shift))), static_cast<int>(std::lround(v * (1 << shift))));
    }
    cv::fillConvexPoly(big, poly, cv::Scalar(value), cv::LINE_8, shift);
  };
  for (bool through_mirror : {false, true}) {
    const double m = 1.5 * square;
    draw({{-m, -m, 0},
          {(cols - 1) * square + m, -m, 0},
          {(cols - 1) * square + m, (rows - 1) * square + m, 0},
          {-m, (rows - 1) * square + m, 0}},
         through_mirror, 235);
    for (int b = -1; b < rows; ++b) {
      for (int a = -1; a < cols; ++a) {
        if (((a + b) & 1) != 0) continue;
        const double x0 = a * square, y0 = b * square, x1 = x0 + square, y1 = y0 + square;
        draw({{x0, y0, 0}, {x1, y0, 0}, {x1, y1, 0}, {x0, y1, 0}}, through_mirror, 20);
      }
    }
  }
  cv::Mat image;
  cv::resize(big, image, cv::Size(rig.camera.width(), rig.camera.height()), 0, 0, cv::INTER_AREA);
  cv::Mat noise(image.size(), CV_16SC1);
  cv::randn(noise, 0, 2.0);
  cv::Mat out;
  image.convertTo(out, CV_16SC1);
  out += noise;
  out.convertTo(image, CV_8UC1);
  (void)rng;
  return image;
}
}  // namespace

TEST(MirrorCalibration, BisectorPlaneOfExactPairs) {
  const RigConfig rig = loadRig(kRig);
  std::vector<Eigen::Vector3d> real, virt;
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> u(-0.05, 0.05);
  for (int i = 0; i < 20; ++i) {
    const Eigen::Vector3d X(u(rng), u(rng), 0.55 + u(rng));
    real.push_back(X);
    virt.push_back(rig.left_mirror.reflectPoint(X));
  }
  const PlaneFit fit = bisectorPlane(real, virt);
  EXPECT_LT(normalAngle(fit.normal, rig.left_mirror.normal()), 1e-9);
  EXPECT_NEAR(fit.distance, rig.left_mirror.distance(), 1e-9);
  EXPECT_LT(fit.rms_m, 1e-12);
}

// The virtual board is a left-handed copy: with the mirrored model the pose is exact; its corners
// are the reflections of the real ones.
TEST(MirrorCalibration, MirroredBoardPoseFromSyntheticCorners) {
  const RigConfig rig = loadRig(kRig);
  const int cols = 8, rows = 6;
  const double square = 0.012;
  const auto model = chessboardModel(cols, rows, square);
  const Eigen::Isometry3d pose = boardPose(20, 5, {-0.02, 0.0, 0.52}, cols, rows, square);
  std::vector<Eigen::Vector2d> mirrored;
  std::vector<Eigen::Vector3d> truth;
  for (const auto& m : model) {
    const Eigen::Vector3d X = rig.left_mirror.reflectPoint(pose * m);
    truth.push_back(X);
    mirrored.push_back(rig.camera.project(X));
  }
  const BoardPose virt = solveBoardPose(model, mirrored, rig.camera, true);
  EXPECT_LT(virt.rms_px, 1e-6);
  EXPECT_NEAR(virt.rotation.determinant(), 1.0, 1e-9);
  const auto corners = virt.corners(model);
  for (std::size_t i = 0; i < corners.size(); ++i) EXPECT_LT((corners[i] - truth[i]).norm(), 1e-7);
}

TEST(MirrorCalibration, PlaneFromSyntheticCornersWithNoise) {
  const RigConfig rig = loadRig(kRig);
  const int cols = 7, rows = 5;
  const double square = 0.014;
  const auto model = chessboardModel(cols, rows, square);
  std::mt19937 rng(4);
  std::normal_distribution<double> noise(0.0, 0.1);
  for (int side = 0; side < 2; ++side) {
    const MirrorPlane& mirror = side == 0 ? rig.left_mirror : rig.right_mirror;
    const double s = side == 0 ? 1.0 : -1.0;
    std::vector<MirrorBoardView> views;
    for (int k = 0; k < 4; ++k) {
      const Eigen::Isometry3d pose = boardPose(s * (22 + 4 * k), -8 + 5 * k,
                                               {s * (-0.03 + 0.01 * k), -0.04 + 0.025 * k, 0.5 + 0.02 * k}, cols, rows, square);
      MirrorBoardView v;
      for (const auto& m : model) {
        const Eigen::Vector3d X = pose * m;
        ASSERT_TRUE(mirror.seesInMirror(X)) << mirror.name() << " view " << k << " corner " << X.transpose();
        v.direct.push_back(rig.camera.project(X) + Eigen::Vector2d(noise(rng), noise(rng)));
        v.mirrored.push_back(rig.camera.project(mirror.reflectPoint(X)) + Eigen::Vector2d(noise(rng), noise(rng)));
      }
      views.push_back(v);
    }
    const MirrorCalibration cal = calibrateMirrorFromBoard(model, views, rig.camera);
    const double angle = normalAngle(cal.normal, mirror.normal()) / kDeg;
    const double dd = std::abs(cal.distance - mirror.distance());
    std::printf(
        "[mirror calibration] synthetic corners (0.1 px), %s mirror, 4 views: normal off by %.4f deg, d off by "
        "%.4f mm; reprojection RMS %.3f px (bisector only %.3f px)\n",
        mirror.name().c_str(), angle, 1e3 * dd, cal.rms_px, cal.initial_rms_px);
    EXPECT_LT(angle, 0.1);
    EXPECT_LT(dd, 0.5e-3);
    EXPECT_LT(cal.rms_px, 0.2);
    EXPECT_LE(cal.rms_px, cal.initial_rms_px + 1e-9);
  }
}

// Rendered images of a chessboard seen directly and in the left mirror, detected with OpenCV.
TEST(MirrorCalibration, PlaneFromRenderedChessboardImages) {
  const RigConfig rig = loadRig(kRig);
  const int cols = 7, rows = 5;
  const double square = 0.014;
  const auto model = chessboardModel(cols, rows, square);
  std::mt19937 rng(8);
  for (int side = 0; side < 2; ++side) {
    const MirrorPlane& mirror = side == 0 ? rig.left_mirror : rig.right_mirror;
    const View mirror_view = side == 0 ? View::LeftMirror : View::RightMirror;
    const double s = side == 0 ? 1.0 : -1.0;
    std::vector<MirrorBoardView> views;
    for (int k = 0; k < 4; ++k) {
      const Eigen::Isometry3d pose = boardPose(s * (22 + 4 * k), -8 + 5 * k,
                                               {s * (-0.03 + 0.01 * k), -0.04 + 0.025 * k, 0.5 + 0.02 * k}, cols, rows, square);
      for (const auto& m : model) ASSERT_TRUE(mirror.seesInMirror(pose * m)) << mirror.name() << " view " << k;
      const cv::Mat image = renderBoard(rig, mirror, pose, cols, rows, square, rng);
      if (side == 0 && k == 0) cv::imwrite(::testing::TempDir() + "mirror_calibration_rendered.png", image);
      MirrorBoardView view;
      ASSERT_TRUE(detectMirrorBoardView(image, cols, rows, rig.view_regions[static_cast<int>(View::Frontal)],
                                        rig.view_regions[static_cast<int>(mirror_view)], &view))
          << mirror.name() << " view " << k;
      views.push_back(view);
    }
    const MirrorCalibration cal = calibrateMirrorFromBoard(model, views, rig.camera);
    const double angle = normalAngle(cal.normal, mirror.normal()) / kDeg;
    const double dd = std::abs(cal.distance - mirror.distance());
    std::printf(
        "[mirror calibration] rendered images, %s mirror, 4 views: normal off by %.4f deg, d off by %.4f mm; "
        "reprojection RMS direct %.3f px, mirrored %.3f px\n",
        mirror.name().c_str(), angle, 1e3 * dd, cal.direct_rms_px, cal.mirrored_rms_px);
    EXPECT_LT(angle, 0.1);
    EXPECT_LT(dd, 0.5e-3);
    EXPECT_LT(cal.rms_px, 0.3);
  }
}

TEST(MirrorCalibration, PlaneFromPointPairsAndOneLength) {
  const RigConfig rig = loadRig(kRig);
  std::mt19937 rng(6);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::normal_distribution<double> noise(0.0, 0.1 / rig.camera.fx());  // 0.1 px in normalised units
  for (int side = 0; side < 2; ++side) {
    const MirrorPlane& mirror = side == 0 ? rig.left_mirror : rig.right_mirror;
    std::vector<Eigen::Vector2d> p, q;
    std::vector<Eigen::Vector3d> truth;
    while (p.size() < 60) {
      const Eigen::Vector3d X(0.07 * u(rng), 0.09 * u(rng), 0.56 + 0.06 * u(rng));
      if (!mirror.seesInMirror(X)) continue;
      const Eigen::Vector3d Y = mirror.reflectPoint(X);
      truth.push_back(X);
      p.push_back(X.head<2>() / X.z() + Eigen::Vector2d(noise(rng), noise(rng)));
      q.push_back(Y.head<2>() / Y.z() + Eigen::Vector2d(noise(rng), noise(rng)));
    }
    // The known length: the two points farthest apart.
    int bi = 0, bj = 1;
    for (int i = 0; i < 60; ++i) {
      for (int j = i + 1; j < 60; ++j) {
        if ((truth[i] - truth[j]).norm() > (truth[bi] - truth[bj]).norm()) bi = i, bj = j;
      }
    }
    const PointPairCalibration cal = calibrateMirrorFromPointPairs(p, q, bi, bj, (truth[bi] - truth[bj]).norm());
    const double angle = normalAngle(cal.normal, mirror.normal()) / kDeg;
    const double dd = std::abs(cal.distance - mirror.distance());
    std::printf(
        "[mirror calibration] 60 point pairs (0.1 px), %s mirror: normal off by %.4f deg, d off by %.3f mm, "
        "epipolar RMS %.3f px\n",
        mirror.name().c_str(), angle, 1e3 * dd, cal.epipolar_rms * rig.camera.fx());
    EXPECT_LT(angle, 0.1);
    EXPECT_LT(dd, 1e-3);
    EXPECT_GT(cal.distance, 0.0);
  }
  EXPECT_THROW(calibrateMirrorFromPointPairs({{0, 0}}, {{0.1, 0}}, 0, 0, 0.1), std::invalid_argument);
}

// Real photographs: a chessboard seen only through a mirror (Takahashi, Nobuhara, Matsuyama 2012).
// The pose of the virtual (left-handed) board with the mirrored model fits each image.
// calibrate_mirrors' reader of its text files: white space or commas between numbers, '#'
// comments, blank lines skipped; a missing file is an error, not an empty table.
TEST(MirrorCalibration, NumberRowsOfCalibrationFiles) {
  const std::string path = ::testing::TempDir() + "/mirror_mocap_number_rows.txt";
  std::ofstream(path) << "# x y x' y'\n1 2.5 -3 4e-3\n\n5,6, 7 ,8  # pixels\n   \n9\n";
  const std::vector<std::vector<double>> rows = readNumberRows(path);
  ASSERT_EQ(rows.size(), 3u);
  EXPECT_EQ(rows[0], (std::vector<double>{1.0, 2.5, -3.0, 4e-3}));
  EXPECT_EQ(rows[1], (std::vector<double>{5.0, 6.0, 7.0, 8.0}));
  EXPECT_EQ(rows[2], (std::vector<double>{9.0}));
  EXPECT_THROW(readNumberRows(path + ".missing"), std::runtime_error);
  // A typo is an error naming the line, never a shorter row.
  for (const std::string bad : {"1 0.0.27", "1 fast", "1 1e999", "1 nan"}) {
    std::ofstream(path) << "# x y\n" << bad << "\n";
    try {
      readNumberRows(path);
      ADD_FAILURE() << "'" << bad << "' was read";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(":2: "), std::string::npos) << e.what();
    }
  }
}

TEST(MirrorCalibration, RealMirroredBoardPosesTakahashi2012) {
  const auto K_rows = readNumberRows(kTakahashi + "/camera.txt");
  ASSERT_EQ(K_rows.size(), 3u) << kTakahashi;
  std::array<double, 9> K{};
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) K[3 * r + c] = K_rows[r][c];
  }
  const CameraModel camera(1600, 1200, K, {0, 0, 0, 0, 0});
  std::vector<Eigen::Vector3d> model;
  for (const auto& row : readNumberRows(kTakahashi + "/model.txt")) model.emplace_back(row[0] / 1e3, row[1] / 1e3, row[2] / 1e3);
  ASSERT_EQ(model.size(), 70u);
  std::vector<BoardPose> poses;
  std::vector<std::vector<Eigen::Vector2d>> all_pixels;
  for (int n = 1; n <= 5; ++n) {
    std::vector<Eigen::Vector2d> pixels;
    for (const auto& row : readNumberRows(kTakahashi + "/input" + std::to_string(n) + ".txt"))
      pixels.emplace_back(row[0], row[1]);
    ASSERT_EQ(pixels.size(), 70u);
    const BoardPose pose = solveBoardPose(model, pixels, camera, true);
    std::printf(
        "[mirror calibration] Takahashi 2012 input%d: virtual board (mirrored model) reprojection RMS %.3f px, "
        "max %.3f px, distance %.3f m\n",
        n, pose.rms_px, pose.max_px, pose.translation.norm());
    EXPECT_LT(pose.rms_px, 1.0) << "input" << n;
    EXPECT_GT(pose.translation.z(), 0.1);
    EXPECT_NEAR(pose.rotation.determinant(), 1.0, 1e-9);
    poses.push_back(pose);
    all_pixels.push_back(pixels);
  }
  // The five virtual boards are images of one real board in five mirror poses: the board's
  // size is preserved (corner spacing equals the model's).
  for (const BoardPose& pose : poses) {
    const auto corners = pose.corners(model);
    EXPECT_NEAR((corners[1] - corners[0]).norm(), 0.0275, 1e-9);
  }
  // One real board and five mirrors explain all five images (orthogonality constraint).
  const MirrorsFromVirtualBoards rec = recoverMirrorsFromVirtualBoards(model, poses, all_pixels, camera);
  std::printf("[mirror calibration] Takahashi 2012: real board at %.3f m; mirrors re-predict the corners with RMS",
              rec.real.translation.norm());
  for (double r : rec.reprojection_rms_px) std::printf(" %.2f", r);
  std::printf(" px\n");
  for (std::size_t i = 0; i < rec.normals.size(); ++i) {
    EXPECT_GT(rec.distances[i], 0.0) << "mirror " << i;
    EXPECT_LT(rec.reprojection_rms_px[i], 1.5) << "mirror " << i;
  }
}

// The recovery from virtual boards alone is exact on exact data.
TEST(MirrorCalibration, MirrorsFromVirtualBoardsSynthetic) {
  const CameraModel camera(1600, 1200, {2400, 0, 800, 0, 2400, 600, 0, 0, 1}, {0, 0, 0, 0, 0});
  const auto model = chessboardModel(10, 7, 0.0275);
  BoardPose real;
  real.rotation = Eigen::AngleAxisd(2.6, Eigen::Vector3d(0.1, 1.0, 0.2).normalized()).toRotationMatrix();
  real.translation = Eigen::Vector3d(-0.1, 0.05, -0.3);  // behind the camera: seen only in mirrors
  const std::vector<Eigen::Vector3d> normals = {
      Eigen::Vector3d(0.1, 0.05, -1.0).normalized(), Eigen::Vector3d(-0.2, 0.1, -1.0).normalized(),
      Eigen::Vector3d(0.05, -0.25, -1.0).normalized(), Eigen::Vector3d(0.25, 0.2, -1.0).normalized()};
  const std::vector<double> distances = {0.6, 0.7, 0.65, 0.55};
  std::vector<BoardPose> virt;
  std::vector<std::vector<Eigen::Vector2d>> pixels;
  for (std::size_t i = 0; i < normals.size(); ++i) {
    std::vector<Eigen::Vector2d> px;
    for (const Eigen::Vector3d& c : real.corners(model)) {
      px.push_back(camera.project(c - 2.0 * (normals[i].dot(c) + distances[i]) * normals[i]));
    }
    virt.push_back(solveBoardPose(model, px, camera, true));
    pixels.push_back(px);
  }
  const MirrorsFromVirtualBoards rec = recoverMirrorsFromVirtualBoards(model, virt, pixels, camera);
  EXPECT_LT((rec.real.translation - real.translation).norm(), 1e-6);
  EXPECT_LT(Eigen::AngleAxisd(rec.real.rotation * real.rotation.transpose()).angle(), 1e-6);
  for (std::size_t i = 0; i < normals.size(); ++i) {
    EXPECT_LT(normalAngle(rec.normals[i], normals[i]), 1e-6);
    EXPECT_NEAR(rec.distances[i], distances[i], 1e-6);
    EXPECT_LT(rec.reprojection_rms_px[i], 1e-3);
  }
}
