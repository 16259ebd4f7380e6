// Small fixed-size constant-velocity (position-velocity) Kalman filters with adaptive noise, used
// for the head pose parameters (rx, ry, rz, tx, ty, tz) and for per-marker tracking.
//
// Model (one axis, textbook notation, state x = [p, v]^T):
//   x_k = F x_{k-1} + w,     F = [1 dt; 0 1],
//   w ~ N(0, Q),             Q = q [dt^3/3  dt^2/2; dt^2/2  dt]   (continuous white acceleration,
//                                                                  spectral density q, unit^2/s^3)
//   z_k = H x_k + e,         H = [1 0],  e ~ N(0, R)              (R: measurement variance, unit^2)
//
// predict(dt):  x^- = F x,  P^- = F P F^T + Q(dt)
// update(z):    innovation  nu = z - H x^-  (wrapped to (-pi, pi] for angular axes)
//               S = H P^- H^T + R,  Mahalanobis d^2 = nu^2 / S
//               z not finite -> rejected (state untouched); d > gate_sigma -> rejected
//               K = P^- H^T / S,  x^+ = x^- + K nu
//               Joseph form  P^+ = (I - K H) P^- (I - K H)^T + K R K^T   (stays symmetric PSD)
//
// Adaptive noise (optional): R and q are re-estimated from the prediction errors of the simplest
// constant-velocity predictor on the accepted measurements,
//   d_k = z_k - (2 z_{k-1} - z_{k-2})   (a second difference)   and   e_k = d_k - d_{k-1},
// assuming uniform steps (the history restarts when a step differs by more than 50 % from the
// previous one). For white acceleration (density q) plus white measurement noise (variance R)
//   E[d^2] = 2/3 q dt^3 + 6 R,    E[e^2] = q dt^3 + 20 R,
// so, with exponentially forgotten means (weight alpha of the newest sample):
//   R <- clamp((2 E[e^2] - 3 E[d^2]) / 22,  R0 min_scale, R0 max_scale)
//   q <- clamp(3/2 (E[d^2] - 6 R) / dt^3,   q0 min_scale, q0 max_scale)
// A smooth but real acceleration shows in d and hardly in e, so it counts as motion, not noise.
// The estimates do not depend on the filter's own gain, so they cannot run away with it. They
// take effect after `warmup` samples; gated or non-finite measurements never feed them.
//
// The paper (Lin & Ouhyoung 2005, Table 2) gives initial noise per frame at 29.97 fps;
// processNoiseDensityFromVelocityChange() converts its "variance of velocity change per frame" to
// the spectral density q used here, so that any dt (taken from the stamps) can be used.
#pragma once

#include <Eigen/Core>

#include <array>
#include <cstdint>

namespace mirror_mocap {
namespace core {

constexpr double kPaperFramePeriod = 1.0 / 29.97;  // seconds, Table 2's "1 frame"

// q [unit^2/s^3] from a variance of velocity change per frame given in (unit/frame)^2 and the frame
// period [s]: velocity in unit/s is v_frame / T, and a white acceleration of density q adds q*T
// of velocity variance per frame, so q = var / T^2 / T.
inline double processNoiseDensityFromVelocityChange(double variance_per_frame_sq, double frame_period) {
  return variance_per_frame_sq / (frame_period * frame_period * frame_period);
}

struct AdaptiveNoiseParams {
  bool enabled = false;
  double forgetting = 0.05;  // alpha: weight of the newest sample (~1/alpha frames of memory)
  int warmup = 10;           // prediction-error samples before the noise starts to adapt
  double min_scale = 1e-3;   // R and q stay within [min_scale, max_scale] x their initial values
  double max_scale = 1e2;
};

struct ConstantVelocityKalmanParams {
  double measurement_variance = 1e-6;      // R0, unit^2 (default: 1 mm^2 for metres)
  double process_noise_density = 1.0;      // q0, unit^2/s^3
  double initial_velocity_variance = 1.0;  // P_vv after reset(), unit^2/s^2
  double gate_sigma = 0.0;                 // reject |nu| > gate_sigma * sqrt(S); <= 0: no gate
  bool angular = false;                    // angles in radians: innovations wrapped to (-pi, pi]
  AdaptiveNoiseParams adaptive;
};

enum class KalmanUpdateResult : std::uint8_t {
  Accepted = 0,
  RejectedNonFinite = 1,  // z was NaN or infinite
  RejectedGate = 2,       // Mahalanobis distance above gate_sigma
  NotInitialised = 3,     // reset() has not been called (or clear() was)
};
const char* kalmanUpdateResultName(KalmanUpdateResult r);

// Wraps an angle to (-pi, pi].
double wrapAngle(double a);

// One axis. Cheap to copy (a few dozen doubles), no allocation.
class ConstantVelocityKalman {
 public:
  using State = Eigen::Vector2d;  // [position, velocity]
  using Covariance = Eigen::Matrix2d;

  // Throws std::invalid_argument naming the field when a parameter is not positive/finite.
  explicit ConstantVelocityKalman(const ConstantVelocityKalmanParams& params = {});

  // Starts the filter at a position (and velocity): P = diag(R0, initial_velocity_variance).
  // Adapted noise is reset to the initial values.
  void reset(double position, double velocity = 0.0);
  void reset(const State& state, const Covariance& covariance);
  // Like reset(position, velocity) but keeps the adapted noise (re-locking after a gap).
  void restart(double position, double velocity = 0.0);
  // Back to "not initialised" (update() then returns NotInitialised).
  void clear();
  bool initialised() const { return initialised_; }

  // Time update by dt seconds (dt >= 0; throws std::invalid_argument otherwise). No-op when not
  // initialised.
  void predict(double dt);
  // Measurement update with a measured position.
  KalmanUpdateResult update(double z);

  // Position predicted dt ahead without changing the filter.
  double predictedPosition(double dt) const { return x_(0) + dt * x_(1); }
  // Mahalanobis distance squared of z against the current state (call after predict()).
  double mahalanobisSquared(double z) const;

  const State& state() const { return x_; }
  const Covariance& covariance() const { return P_; }
  double position() const { return x_(0); }
  double velocity() const { return x_(1); }
  double positionVariance() const { return P_(0, 0); }

  // Current (possibly adapted) noise.
  double measurementVariance() const { return R_; }
  double processNoiseDensity() const { return q_; }
  // Last update's innovation nu, its variance S and nu^2/S (NaN before any update).
  double lastInnovation() const { return last_nu_; }
  double lastInnovationVariance() const { return last_S_; }
  double lastNormalisedInnovationSquared() const { return last_nu_ * last_nu_ / last_S_; }
  int acceptedUpdates() const { return accepted_; }
  const ConstantVelocityKalmanParams& params() const { return params_; }

  static Eigen::Matrix2d transition(double dt);
  static Eigen::Matrix2d processNoise(double q, double dt);
  // P^- = F P F^T + Q(q, dt).
  static void predictCovariance(Covariance* P, double q, double dt);
  // Joseph-form update of P for a position measurement of variance R; returns the gain K.
  static Eigen::Vector2d updateCovariance(Covariance* P, double R);

 private:
  friend class ConstantVelocityKalman3;
  KalmanUpdateResult updateImpl(double z, bool apply_gate);
  double innovation(double z) const;

  ConstantVelocityKalmanParams params_;
  bool initialised_ = false;
  State x_ = State::Zero();
  Covariance P_ = Covariance::Identity();
  double R_ = 0.0;
  double q_ = 0.0;
  int accepted_ = 0;
  // Adaptive noise statistics (see the header comment).
  double since_update_ = 0.0;   // time since the last accepted measurement
  double z1_ = 0.0, z2_ = 0.0;  // last two accepted measurements
  double dt1_ = 0.0;            // step between them
  double d1_ = 0.0;             // last prediction-error sample
  int history_ = 0;             // consecutive uniform measurements in z1_, z2_
  int samples_ = 0;             // prediction-error samples in the statistics
  int d_run_ = 0;               // consecutive samples ending in d1_
  int e_samples_ = 0;
  double mean_d2_ = 0.0, mean_e2_ = 0.0, mean_dt_ = 0.0;
  void adapt(double z);
  double last_nu_;
  double last_S_;
};

// A 3D point as three independent axes (same parameters per axis, or one set per axis), gated
// jointly: the update is accepted or rejected as a whole on d^2 = sum_i nu_i^2 / S_i.
class ConstantVelocityKalman3 {
 public:
  explicit ConstantVelocityKalman3(const ConstantVelocityKalmanParams& params = {});
  explicit ConstantVelocityKalman3(const std::array<ConstantVelocityKalmanParams, 3>& params);

  void reset(const Eigen::Vector3d& position, const Eigen::Vector3d& velocity = Eigen::Vector3d::Zero());
  void clear();
  bool initialised() const { return axes_[0].initialised(); }
  void predict(double dt);
  // gate_sigma here is on the joint 3-dof distance: rejected when sqrt(d^2) > gate_sigma (<= 0: none).
  KalmanUpdateResult update(const Eigen::Vector3d& z, double gate_sigma = 0.0);
  double mahalanobisSquared(const Eigen::Vector3d& z) const;

  Eigen::Vector3d position() const;
  Eigen::Vector3d velocity() const;
  Eigen::Vector3d predictedPosition(double dt) const;
  Eigen::Vector3d positionVariance() const;
  const ConstantVelocityKalman& axis(int i) const { return axes_[static_cast<std::size_t>(i)]; }

 private:
  std::array<ConstantVelocityKalman, 3> axes_;
};

// A 3D point as three axes with the same parameters that are always predicted and measured
// together (the tracker's markers): their covariances then stay equal, so one 2x2 covariance and
// one gain serve all three - the same arithmetic as ConstantVelocityKalman3, a third of the work.
// No gate, no angles, no adaptive noise (the constructor throws std::invalid_argument for them).
class IsotropicConstantVelocityKalman3 {
 public:
  explicit IsotropicConstantVelocityKalman3(const ConstantVelocityKalmanParams& params = {});

  // P = diag(R, initial_velocity_variance) per axis. Non-finite values leave the filter not
  // initialised: predict() does nothing and update() returns NotInitialised.
  void reset(const Eigen::Vector3d& position, const Eigen::Vector3d& velocity = Eigen::Vector3d::Zero());
  bool initialised() const { return initialised_; }
  // dt >= 0 (throws std::invalid_argument otherwise).
  void predict(double dt);
  KalmanUpdateResult update(const Eigen::Vector3d& z);

  const Eigen::Vector3d& position() const { return position_; }
  const Eigen::Vector3d& velocity() const { return velocity_; }
  // Each axis' [position, velocity] covariance.
  const Eigen::Matrix2d& axisCovariance() const { return P_; }

 private:
  Eigen::Vector3d position_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d velocity_ = Eigen::Vector3d::Zero();
  Eigen::Matrix2d P_ = Eigen::Matrix2d::Identity();
  double R_;
  double q_;
  double initial_velocity_variance_;
  bool initialised_ = false;
};

}  // namespace core
}  // namespace mirror_mocap
