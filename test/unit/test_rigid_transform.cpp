// Kabsch/Arun rigid fits and ZYX Euler angles.
#include <gtest/gtest.h>

#include <Eigen/LU>

#include <cmath>
#include <random>

#include "mirror_mocap/core/rigid_transform.h"

using namespace mirror_mocap::core;

namespace {
constexpr double kDeg = M_PI / 180.0;

Eigen::Matrix3d randomRotation(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Eigen::Quaterniond q(n(rng), n(rng), n(rng), n(rng));
  return q.normalized().toRotationMatrix();
}

Eigen::Matrix3Xd randomCloud(std::mt19937& rng, int n, double extent) {
  std::uniform_real_distribution<double> u(-extent, extent);
  Eigen::Matrix3Xd P(3, n);
  for (int i = 0; i < n; ++i) P.col(i) = Eigen::Vector3d(u(rng), u(rng), u(rng));
  return P;
}
}  // namespace

TEST(RigidFit, RecoversRandomRigidMotionsExactly) {
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> t(-0.5, 0.5);
  for (int trial = 0; trial < 200; ++trial) {
    const int n = 3 + trial % 10;
    const Eigen::Matrix3Xd from = randomCloud(rng, n, 0.1);
    const Eigen::Matrix3d R = randomRotation(rng);
    const Eigen::Vector3d tr(t(rng), t(rng), t(rng));
    const Eigen::Matrix3Xd to = (R * from).colwise() + tr;
    const RigidFit fit = fitRigidTransform(from, to);
    ASSERT_TRUE(fit.ok) << trial;
    EXPECT_LT((fit.rotation - R).norm(), 1e-9) << trial;
    EXPECT_LT((fit.translation - tr).norm(), 1e-9) << trial;
    EXPECT_LT(fit.rms, 1e-10);
    EXPECT_NEAR(fit.rotation.determinant(), 1.0, 1e-12);
    EXPECT_EQ(fit.num_points, n);
  }
}

TEST(RigidFit, NoiseGivesExpectedResidualAndSmallError) {
  // 7 head-like markers spread ~8 cm, 0.2 mm noise per coordinate.
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, 0.2e-3);
  double rot_err2 = 0.0, rms_sum = 0.0;
  const int trials = 300;
  for (int trial = 0; trial < trials; ++trial) {
    const Eigen::Matrix3Xd from = randomCloud(rng, 7, 0.08);
    const Eigen::Matrix3d R = randomRotation(rng);
    const Eigen::Vector3d tr(0.01, -0.02, 0.6);
    Eigen::Matrix3Xd to = (R * from).colwise() + tr;
    for (int i = 0; i < to.cols(); ++i) to.col(i) += Eigen::Vector3d(noise(rng), noise(rng), noise(rng));
    const RigidFit fit = fitRigidTransform(from, to);
    ASSERT_TRUE(fit.ok);
    rot_err2 += std::pow(rotationAngleBetween(fit.rotation, R), 2);
    rms_sum += fit.rms;
  }
  const double rot_rms_deg = std::sqrt(rot_err2 / trials) / kDeg;
  // E[rms^2] = sigma^2 * 3 (n - 2) / n for n points and 6 fitted dof: ~0.29 mm for n = 7.
  const double mean_rms = rms_sum / trials;
  EXPECT_GT(mean_rms, 0.22e-3);
  EXPECT_LT(mean_rms, 0.32e-3);
  EXPECT_LT(rot_rms_deg, 0.3);
  EXPECT_GT(rot_rms_deg, 0.02);  // noise does reach the estimate
}

TEST(RigidFit, ReflectionCaseStillGivesARotation) {
  // A mirrored point set: the best orthogonal map is a reflection; the fit must stay a rotation.
  std::mt19937 rng(3);
  const Eigen::Matrix3Xd from = randomCloud(rng, 8, 0.1);
  Eigen::Matrix3Xd to = from;
  to.row(0) *= -1.0;  // x -> -x
  const RigidFit fit = fitRigidTransform(from, to);
  ASSERT_TRUE(fit.ok);
  EXPECT_NEAR(fit.rotation.determinant(), 1.0, 1e-12);
  EXPECT_LT((fit.rotation * fit.rotation.transpose() - Eigen::Matrix3d::Identity()).norm(), 1e-12);
  EXPECT_GT(fit.rms, 1e-3);  // a reflection cannot be fitted exactly by a rotation

  // Planar points (the classic reflection trap of Arun's method): exact recovery anyway.
  Eigen::Matrix3Xd planar = randomCloud(rng, 6, 0.1);
  planar.row(2).setZero();
  const Eigen::Matrix3d R = randomRotation(rng);
  const Eigen::Matrix3Xd moved = (R * planar).colwise() + Eigen::Vector3d(0.1, 0.2, 0.3);
  const RigidFit pf = fitRigidTransform(planar, moved);
  ASSERT_TRUE(pf.ok);
  EXPECT_LT((pf.rotation - R).norm(), 1e-9);
}

TEST(RigidFit, WeightsDownWeightAnOutlier) {
  std::mt19937 rng(9);
  const Eigen::Matrix3Xd from = randomCloud(rng, 6, 0.08);
  const Eigen::Matrix3d R = rotationFromEulerZYX(Eigen::Vector3d(0.1, -0.2, 0.3));
  Eigen::Matrix3Xd to = (R * from).colwise() + Eigen::Vector3d(0.0, 0.0, 0.5);
  to.col(5) += Eigen::Vector3d(0.02, 0.0, 0.0);  // a 2 cm outlier
  Eigen::VectorXd w = Eigen::VectorXd::Ones(6);
  const RigidFit plain = fitRigidTransform(from, to, w);
  w(5) = 0.0;
  const RigidFit weighted = fitRigidTransform(from, to, w);
  ASSERT_TRUE(plain.ok && weighted.ok);
  EXPECT_GT(rotationAngleBetween(plain.rotation, R), 1e-3);
  EXPECT_LT(rotationAngleBetween(weighted.rotation, R), 1e-9);
  EXPECT_LT(weighted.rms, 1e-10);
  // Equal weights of 2 change nothing.
  const RigidFit twice = fitRigidTransform(from, to, Eigen::VectorXd::Constant(6, 2.0));
  EXPECT_LT((twice.rotation - plain.rotation).norm(), 1e-12);
}

TEST(RigidFit, DegenerateInputIsRejected) {
  Eigen::Matrix3Xd two(3, 2);
  two << 0, 1, 0, 0, 0, 0;
  EXPECT_FALSE(fitRigidTransform(two, two).ok);
  Eigen::Matrix3Xd line(3, 4);
  line << 0, 1, 2, 3, 0, 0, 0, 0, 0, 0, 0, 0;
  EXPECT_FALSE(fitRigidTransform(line, line).ok);
  Eigen::Matrix3Xd tri(3, 3);
  tri << 0, 1, 0, 0, 0, 1, 0, 0, 0;
  Eigen::Matrix3Xd bad = tri;
  bad(0, 1) = NAN;
  EXPECT_TRUE(fitRigidTransform(tri, tri).ok);
  EXPECT_FALSE(fitRigidTransform(tri, bad).ok);
  EXPECT_FALSE(fitRigidTransform(tri, tri, Eigen::Vector3d::Zero()).ok);
  EXPECT_THROW(fitRigidTransform(tri, two), std::invalid_argument);
  // The std::vector overload agrees.
  const std::vector<Eigen::Vector3d> a{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 1}};
  std::vector<Eigen::Vector3d> b;
  const Eigen::Matrix3d R = rotationFromEulerZYX(Eigen::Vector3d(0.3, 0.2, 0.1));
  for (const auto& p : a) b.push_back(R * p + Eigen::Vector3d(1, 2, 3));
  const RigidFit v = fitRigidTransform(a, b);
  ASSERT_TRUE(v.ok);
  EXPECT_LT((v.rotation - R).norm(), 1e-12);
}

TEST(EulerZYX, MatchesTheExplicitMatrixOfThePaper) {
  const double rx = 0.3, ry = -0.4, rz = 1.1;
  const double cx = std::cos(rx), sx = std::sin(rx), cy = std::cos(ry), sy = std::sin(ry), cz = std::cos(rz), sz = std::sin(rz);
  Eigen::Matrix3d expected;
  expected << cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx,  //
      sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx,          //
      -sy, cy * sx, cy * cx;
  EXPECT_LT((rotationFromEulerZYX(Eigen::Vector3d(rx, ry, rz)) - expected).norm(), 1e-15);
}

TEST(EulerZYX, RoundTripsOverTheWholeRange) {
  std::mt19937 rng(1);
  std::uniform_real_distribution<double> a(-M_PI + 1e-6, M_PI);
  std::uniform_real_distribution<double> b(-M_PI / 2 + 1e-4, M_PI / 2 - 1e-4);
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector3d e(a(rng), b(rng), a(rng));
    const Eigen::Vector3d back = eulerZYXFromRotation(rotationFromEulerZYX(e));
    ASSERT_LT((back - e).norm(), 1e-9) << e.transpose();
  }
}

TEST(EulerZYX, NearAndAtNinetyDegreesPitch) {
  for (const double sign : {1.0, -1.0}) {
    // Close to gimbal lock the angles are still recovered.
    for (const double off : {1e-2, 1e-4, 1e-6}) {
      const Eigen::Vector3d e(0.4, sign * (M_PI / 2 - off), -0.7);
      const Eigen::Vector3d back = eulerZYXFromRotation(rotationFromEulerZYX(e));
      EXPECT_LT((back - e).norm(), 1e-12 / off + 1e-9) << "off " << off;
    }
    // Exactly at +-90 deg: any (rx, rz) with the same sum/difference; the matrix round-trips and
    // rz follows the hint.
    const Eigen::Vector3d e(0.4, sign * M_PI / 2, -0.7);
    const Eigen::Matrix3d R = rotationFromEulerZYX(e);
    const Eigen::Vector3d back = eulerZYXFromRotation(R);
    EXPECT_LT((rotationFromEulerZYX(back) - R).norm(), 1e-12);
    EXPECT_NEAR(back(1), sign * M_PI / 2, 1e-12);
    const Eigen::Vector3d hinted = eulerZYXFromRotation(R, Eigen::Vector3d(0.3, sign * 1.5, -0.65));
    EXPECT_LT((rotationFromEulerZYX(hinted) - R).norm(), 1e-12);
    EXPECT_NEAR(hinted(2), -0.65, 1e-12);
    EXPECT_LT((hinted - e).norm(), 0.1);  // the same sum/difference as e, next to the hint
  }
}

TEST(EulerZYX, HintKeepsSequencesContinuous) {
  // Yaw passing through +-180 deg unwraps next to the hint instead of jumping by 2 pi.
  const Eigen::Vector3d e(0.1, 0.2, M_PI - 0.01);
  const Eigen::Matrix3d R = rotationFromEulerZYX(Eigen::Vector3d(0.1, 0.2, -M_PI + 0.01));
  const Eigen::Vector3d u = eulerZYXFromRotation(R, e);
  EXPECT_NEAR(u(2), M_PI + 0.01, 1e-12);
  EXPECT_LT((rotationFromEulerZYX(u) - R).norm(), 1e-12);
  // Pitch passing 90 deg: the twin solution continues the sequence.
  const Eigen::Vector3d over(0.2, M_PI / 2 + 0.05, 0.3);
  const Eigen::Matrix3d Ro = rotationFromEulerZYX(over);
  const Eigen::Vector3d principal = eulerZYXFromRotation(Ro);
  EXPECT_LE(principal(1), M_PI / 2);
  const Eigen::Vector3d cont = eulerZYXFromRotation(Ro, Eigen::Vector3d(0.2, M_PI / 2 + 0.04, 0.3));
  EXPECT_LT((cont - over).norm(), 1e-9);
  // Poses compose as p_cam = R p_head + t.
  const Eigen::Isometry3d T = poseFromEulerZYX(e, Eigen::Vector3d(1, 2, 3));
  EXPECT_LT((T * Eigen::Vector3d::Zero() - Eigen::Vector3d(1, 2, 3)).norm(), 1e-15);
  EXPECT_NEAR(rotationAngleBetween(T.linear(), rotationFromEulerZYX(e)), 0.0, 1e-12);
  EXPECT_NEAR(rotationAngleBetween(Eigen::Matrix3d::Identity(), rotationFromEulerZYX(Eigen::Vector3d(0, 0, 0.25))), 0.25, 1e-12);
}
