// Constant-velocity Kalman filter: a hand-computed step, Joseph form, rejection of bad
// measurements, angle wrapping, adaptive noise and the paper's Table 2 unit conversion.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <stdexcept>

#include <Eigen/LU>

#include "mirror_mocap/core/kalman.h"

using namespace mirror_mocap::core;

namespace {
ConstantVelocityKalmanParams handParams() {
  ConstantVelocityKalmanParams p;
  p.measurement_variance = 0.5;       // R
  p.process_noise_density = 0.6;      // q
  p.initial_velocity_variance = 2.0;  // P_vv at reset, P_pp = R
  return p;
}
}  // namespace

// Worked by hand: x0 = [1, 0.5], P0 = diag(0.5, 2), dt = 0.5, z = 2.
//   x^- = [1.25, 0.5]
//   F P0 F^T = [1 1; 1 2],  Q = 0.6 [0.125/3 0.125; 0.125 0.5] = [0.025 0.075; 0.075 0.3]
//   P^- = [1.025 1.075; 1.075 2.3]
//   nu = 0.75, S = 1.525, K = [1.025, 1.075] / 1.525 = [0.6721311, 0.7049180]
//   x^+ = [1.7540984, 1.0286885]
//   P^+ = P^- - K S K^T = [0.3360656 0.3524590; 0.3524590 1.5422131]
TEST(Kalman, MatchesHandComputedStep) {
  ConstantVelocityKalman kf(handParams());
  EXPECT_FALSE(kf.initialised());
  kf.reset(1.0, 0.5);
  ASSERT_TRUE(kf.initialised());
  kf.predict(0.5);
  EXPECT_NEAR(kf.position(), 1.25, 1e-12);
  EXPECT_NEAR(kf.velocity(), 0.5, 1e-12);
  EXPECT_NEAR(kf.covariance()(0, 0), 1.025, 1e-12);
  EXPECT_NEAR(kf.covariance()(0, 1), 1.075, 1e-12);
  EXPECT_NEAR(kf.covariance()(1, 0), 1.075, 1e-12);
  EXPECT_NEAR(kf.covariance()(1, 1), 2.3, 1e-12);
  EXPECT_NEAR(kf.predictedPosition(0.5), 1.5, 1e-12);

  ASSERT_EQ(kf.update(2.0), KalmanUpdateResult::Accepted);
  EXPECT_NEAR(kf.lastInnovation(), 0.75, 1e-12);
  EXPECT_NEAR(kf.lastInnovationVariance(), 1.525, 1e-12);
  EXPECT_NEAR(kf.position(), 1.7540983606557377, 1e-12);
  EXPECT_NEAR(kf.velocity(), 1.028688524590164, 1e-12);
  EXPECT_NEAR(kf.covariance()(0, 0), 0.3360655737704918, 1e-12);
  EXPECT_NEAR(kf.covariance()(0, 1), 0.3524590163934426, 1e-12);
  EXPECT_NEAR(kf.covariance()(1, 0), 0.3524590163934426, 1e-12);
  EXPECT_NEAR(kf.covariance()(1, 1), 1.5422131147540983, 1e-12);
  // Fixed noise: nothing adapts.
  EXPECT_EQ(kf.measurementVariance(), 0.5);
  EXPECT_EQ(kf.processNoiseDensity(), 0.6);
}

TEST(Kalman, TransitionAndProcessNoiseMatrices) {
  const Eigen::Matrix2d F = ConstantVelocityKalman::transition(0.1);
  EXPECT_DOUBLE_EQ(F(0, 1), 0.1);
  EXPECT_DOUBLE_EQ(F(1, 0), 0.0);
  const Eigen::Matrix2d Q = ConstantVelocityKalman::processNoise(3.0, 0.1);
  EXPECT_NEAR(Q(0, 0), 3.0 * 0.001 / 3.0, 1e-15);
  EXPECT_NEAR(Q(0, 1), 3.0 * 0.01 / 2.0, 1e-15);
  EXPECT_NEAR(Q(1, 1), 3.0 * 0.1, 1e-15);
  // A zero time step changes nothing.
  ConstantVelocityKalman kf(handParams());
  kf.reset(1.0, 0.5);
  const auto P = kf.covariance();
  kf.predict(0.0);
  EXPECT_EQ(kf.covariance(), P);
  EXPECT_EQ(kf.position(), 1.0);
  EXPECT_THROW(kf.predict(-0.01), std::invalid_argument);
  EXPECT_THROW(kf.predict(std::nan("")), std::invalid_argument);
}

TEST(Kalman, JosephFormStaysSymmetricPositiveOverManySteps) {
  ConstantVelocityKalmanParams p;
  p.measurement_variance = 1e-12;  // nearly noise-free measurements stress the covariance update
  p.process_noise_density = 1e-9;
  p.initial_velocity_variance = 1e3;
  ConstantVelocityKalman kf(p);
  kf.reset(0.0);
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 1e-6);
  for (int k = 0; k < 5000; ++k) {
    kf.predict(1.0 / 30.0);
    ASSERT_EQ(kf.update(0.01 * k / 30.0 + noise(rng)), KalmanUpdateResult::Accepted);
    const auto& P = kf.covariance();
    ASSERT_EQ(P(0, 1), P(1, 0));
    ASSERT_GT(P(0, 0), 0.0);
    ASSERT_GT(P.determinant(), 0.0) << "step " << k;
  }
  EXPECT_NEAR(kf.velocity(), 0.01, 1e-4);
}

TEST(Kalman, RejectsNonFiniteAndGatedMeasurements) {
  ConstantVelocityKalmanParams p = handParams();
  p.gate_sigma = 3.0;
  ConstantVelocityKalman kf(p);
  EXPECT_EQ(kf.update(1.0), KalmanUpdateResult::NotInitialised);
  kf.reset(1.0, 0.0);
  kf.predict(0.5);
  const auto x = kf.state();
  const auto P = kf.covariance();
  EXPECT_EQ(kf.update(std::nan("")), KalmanUpdateResult::RejectedNonFinite);
  EXPECT_EQ(kf.update(INFINITY), KalmanUpdateResult::RejectedNonFinite);
  // S = P^-_pp + R; a 10-sigma jump is gated and leaves the state alone.
  const double S = P(0, 0) + p.measurement_variance;
  EXPECT_EQ(kf.update(1.0 + 10.0 * std::sqrt(S)), KalmanUpdateResult::RejectedGate);
  EXPECT_EQ(kf.state(), x);
  EXPECT_EQ(kf.covariance(), P);
  EXPECT_EQ(kf.update(1.0 + 2.9 * std::sqrt(S)), KalmanUpdateResult::Accepted);
  EXPECT_GT(kf.position(), 1.0);
  kf.clear();
  EXPECT_EQ(kf.update(1.0), KalmanUpdateResult::NotInitialised);
}

TEST(Kalman, AngularAxisWrapsInnovation) {
  ConstantVelocityKalmanParams p = handParams();
  p.angular = true;
  ConstantVelocityKalman kf(p);
  kf.reset(M_PI - 0.01, 0.0);
  kf.predict(0.1);
  // -pi + 0.01 is 0.02 rad away, not 2 pi - 0.02.
  ASSERT_EQ(kf.update(-M_PI + 0.01), KalmanUpdateResult::Accepted);
  EXPECT_NEAR(kf.lastInnovation(), 0.02, 1e-12);
  EXPECT_GT(std::abs(kf.position()), M_PI - 0.02);
  EXPECT_NEAR(wrapAngle(3.0 * M_PI), M_PI, 1e-12);
  EXPECT_NEAR(wrapAngle(-M_PI), M_PI, 1e-12);
  EXPECT_NEAR(wrapAngle(-0.5), -0.5, 1e-15);
}

TEST(Kalman, AdaptiveNoiseConvergesToTheTrueMeasurementNoise) {
  // A still target measured with sigma = 0.2 mm while the filter starts at R0 = 1 mm^2.
  ConstantVelocityKalmanParams p;
  p.measurement_variance = 1e-6;
  p.process_noise_density = 0.7;
  p.initial_velocity_variance = 1e-2;
  p.adaptive.enabled = true;
  p.adaptive.forgetting = 0.02;
  p.adaptive.min_scale = 1e-5;
  ConstantVelocityKalman kf(p);
  ConstantVelocityKalman fixed([&] {
    auto f = p;
    f.adaptive.enabled = false;
    return f;
  }());
  const double sigma = 0.2e-3;
  std::mt19937 rng(11);
  std::normal_distribution<double> noise(0.0, sigma);
  kf.reset(0.0);
  fixed.reset(0.0);
  double err2_adaptive = 0.0, err2_fixed = 0.0;
  int n = 0;
  for (int k = 0; k < 1500; ++k) {
    const double z = 0.05 + noise(rng);
    kf.predict(kPaperFramePeriod);
    fixed.predict(kPaperFramePeriod);
    kf.update(z);
    fixed.update(z);
    if (k >= 500) {
      err2_adaptive += std::pow(kf.position() - 0.05, 2);
      err2_fixed += std::pow(fixed.position() - 0.05, 2);
      ++n;
    }
  }
  // R within a factor 2 of sigma^2, q well below its initial value (the target does not move).
  EXPECT_GT(kf.measurementVariance(), 0.5 * sigma * sigma);
  EXPECT_LT(kf.measurementVariance(), 2.0 * sigma * sigma);
  EXPECT_LT(kf.processNoiseDensity(), 0.1 * p.process_noise_density);
  EXPECT_GE(kf.processNoiseDensity(), p.process_noise_density * p.adaptive.min_scale);
  // ...and therefore smooths better than the fixed filter, which just follows the measurements.
  const double rms_adaptive = std::sqrt(err2_adaptive / n), rms_fixed = std::sqrt(err2_fixed / n);
  EXPECT_LT(rms_adaptive, 0.8 * rms_fixed) << rms_adaptive << " vs " << rms_fixed;
  EXPECT_GT(rms_fixed, 0.9 * sigma);
}

TEST(Kalman, AdaptiveProcessNoiseGrowsWhenTheModelIsTooStiff) {
  // Starts with a tiny q; the target then oscillates fast, so innovations exceed S and q grows.
  ConstantVelocityKalmanParams p;
  p.measurement_variance = 1e-8;
  p.process_noise_density = 1e-4;
  p.initial_velocity_variance = 1e-4;
  p.adaptive.enabled = true;
  p.adaptive.max_scale = 1e4;
  ConstantVelocityKalman kf(p);
  kf.reset(0.0);
  for (int k = 0; k < 300; ++k) {
    const double t = k * kPaperFramePeriod;
    kf.predict(kPaperFramePeriod);
    kf.update(0.03 * std::sin(2.0 * M_PI * 1.5 * t));
  }
  EXPECT_GT(kf.processNoiseDensity(), 30.0 * p.process_noise_density);
  EXPECT_LE(kf.processNoiseDensity(), p.process_noise_density * p.adaptive.max_scale);
}

TEST(Kalman, AdaptiveNoiseStaysWithinBounds) {
  ConstantVelocityKalmanParams p;
  p.measurement_variance = 1.0;
  p.process_noise_density = 1.0;
  p.adaptive.enabled = true;
  p.adaptive.min_scale = 0.5;
  p.adaptive.max_scale = 2.0;
  ConstantVelocityKalman kf(p);
  kf.reset(0.0);
  std::mt19937 rng(5);
  std::normal_distribution<double> wild(0.0, 100.0);
  for (int k = 0; k < 200; ++k) {
    kf.predict(0.1);
    kf.update(wild(rng));
    ASSERT_LE(kf.measurementVariance(), 2.0);
    ASSERT_GE(kf.measurementVariance(), 0.5);
    ASSERT_LE(kf.processNoiseDensity(), 2.0);
    ASSERT_GE(kf.processNoiseDensity(), 0.5);
  }
  kf.reset(0.0);
  EXPECT_EQ(kf.measurementVariance(), 1.0);
  EXPECT_EQ(kf.processNoiseDensity(), 1.0);
}

TEST(Kalman, InvalidParametersThrowNamingTheField) {
  ConstantVelocityKalmanParams p;
  p.measurement_variance = -1.0;
  try {
    ConstantVelocityKalman kf(p);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("measurement_variance"), std::string::npos);
  }
  p = {};
  p.adaptive.enabled = true;
  p.adaptive.forgetting = 0.0;
  EXPECT_THROW(ConstantVelocityKalman{p}, std::invalid_argument);
}

TEST(Kalman, PaperTable2ConversionToSi) {
  // Table 2, head translation: 27.00 (mm/frame)^2 of velocity change per frame at 29.97 fps.
  const double q = processNoiseDensityFromVelocityChange(27.0e-6, kPaperFramePeriod);
  EXPECT_NEAR(q, 0.72681518627, 1e-9);  // m^2/s^3
  // One nominal frame of prediction adds exactly the table's velocity variance, in (m/s)^2.
  const Eigen::Matrix2d Q = ConstantVelocityKalman::processNoise(q, kPaperFramePeriod);
  EXPECT_NEAR(Q(1, 1), 27.0e-6 / (kPaperFramePeriod * kPaperFramePeriod), 1e-12);
}

TEST(Kalman3, JointGateAndPerAxisUpdate) {
  ConstantVelocityKalmanParams p = handParams();
  ConstantVelocityKalman3 kf(p);
  EXPECT_EQ(kf.update(Eigen::Vector3d::Zero()), KalmanUpdateResult::NotInitialised);
  kf.reset(Eigen::Vector3d(1.0, 1.0, 1.0), Eigen::Vector3d(0.5, 0.5, 0.5));
  kf.predict(0.5);
  EXPECT_TRUE(kf.predictedPosition(0.0).isApprox(Eigen::Vector3d::Constant(1.25)));
  // Each axis follows the hand-computed step (see MatchesHandComputedStep).
  ASSERT_EQ(kf.update(Eigen::Vector3d(2.0, 2.0, 2.0), 3.0), KalmanUpdateResult::Accepted);
  EXPECT_NEAR(kf.position()(2), 1.7540983606557377, 1e-12);
  EXPECT_NEAR(kf.velocity()(0), 1.028688524590164, 1e-12);
  kf.predict(0.5);
  const Eigen::Vector3d before = kf.position();
  // Each axis 2 sigma off: individually fine, jointly d = 2 sqrt(3) = 3.46 > 3.
  const Eigen::Vector3d sd = (kf.positionVariance().array() + p.measurement_variance).sqrt();
  EXPECT_EQ(kf.update(before + 2.0 * sd, 3.0), KalmanUpdateResult::RejectedGate);
  EXPECT_EQ(kf.position(), before);
  EXPECT_NEAR(kf.mahalanobisSquared(before + 2.0 * sd), 12.0, 1e-9);
  EXPECT_EQ(kf.update(Eigen::Vector3d(NAN, 0, 0)), KalmanUpdateResult::RejectedNonFinite);
  EXPECT_EQ(kf.update(before + 1.5 * sd, 3.0), KalmanUpdateResult::Accepted);
}

TEST(Kalman3, IsotropicFilterEqualsThePerAxisOneExactly) {
  // The tracker's shared-covariance filter must give the per-axis filter's numbers, not close ones.
  ConstantVelocityKalmanParams p;
  p.measurement_variance = 0.0003 * 0.0003;
  p.process_noise_density = 2.0;
  p.initial_velocity_variance = 0.05 * 0.05;
  ConstantVelocityKalman3 per_axis(p);
  IsotropicConstantVelocityKalman3 shared(p);
  EXPECT_EQ(shared.update(Eigen::Vector3d::Zero()), KalmanUpdateResult::NotInitialised);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-0.01, 0.01), step(0.0, 0.1);
  const Eigen::Vector3d start(0.01, -0.02, 0.5);
  per_axis.reset(start);
  shared.reset(start);
  for (int k = 0; k < 500; ++k) {
    const double dt = k % 50 == 7 ? 0.0 : step(rng);
    per_axis.predict(dt);
    shared.predict(dt);
    const Eigen::Vector3d z = shared.position() + Eigen::Vector3d(u(rng), u(rng), u(rng));
    if (k % 40 == 39) {
      per_axis.reset(z, 0.5 * per_axis.velocity());
      shared.reset(z, 0.5 * shared.velocity());
    } else if (k % 9 != 4) {
      ASSERT_EQ(per_axis.update(z), KalmanUpdateResult::Accepted);
      ASSERT_EQ(shared.update(z), KalmanUpdateResult::Accepted);
    }
    ASSERT_EQ(per_axis.position(), shared.position()) << "step " << k;
    ASSERT_EQ(per_axis.velocity(), shared.velocity()) << "step " << k;
    for (int a = 0; a < 3; ++a) ASSERT_EQ(per_axis.axis(a).covariance(), shared.axisCovariance()) << "step " << k;
  }
  EXPECT_EQ(shared.update(Eigen::Vector3d(NAN, 0.0, 0.0)), KalmanUpdateResult::RejectedNonFinite);
  EXPECT_THROW(shared.predict(-1.0), std::invalid_argument);
  ConstantVelocityKalmanParams gated = p;
  gated.gate_sigma = 3.0;
  EXPECT_THROW(IsotropicConstantVelocityKalman3{gated}, std::invalid_argument);
}
