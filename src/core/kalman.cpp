#include "mirror_mocap/core/kalman.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace mirror_mocap {
namespace core {

namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

void requirePositive(double value, const char* name) {
  if (!std::isfinite(value) || value <= 0.0) {
    throw std::invalid_argument(std::string("ConstantVelocityKalmanParams.") + name + " must be finite and > 0, got " +
                                std::to_string(value));
  }
}

// Both filters' predict(): a time step must be finite and not negative.
void requireTimeStep(double dt, const char* filter) {
  if (!std::isfinite(dt) || dt < 0.0) {
    throw std::invalid_argument(std::string(filter) + "::predict: dt must be finite and >= 0, got " + std::to_string(dt));
  }
}

void validate(const ConstantVelocityKalmanParams& p) {
  requirePositive(p.measurement_variance, "measurement_variance");
  requirePositive(p.process_noise_density, "process_noise_density");
  requirePositive(p.initial_velocity_variance, "initial_velocity_variance");
  if (!std::isfinite(p.gate_sigma)) throw std::invalid_argument("ConstantVelocityKalmanParams.gate_sigma must be finite");
  const AdaptiveNoiseParams& a = p.adaptive;
  if (a.enabled) {
    if (!(a.forgetting > 0.0 && a.forgetting <= 1.0))
      throw std::invalid_argument("AdaptiveNoiseParams.forgetting must be in (0, 1], got " + std::to_string(a.forgetting));
    if (a.warmup < 0) throw std::invalid_argument("AdaptiveNoiseParams.warmup must be >= 0");
    requirePositive(a.min_scale, "adaptive.min_scale");
    requirePositive(a.max_scale, "adaptive.max_scale");
    if (a.min_scale > a.max_scale) throw std::invalid_argument("AdaptiveNoiseParams.min_scale must be <= max_scale");
  }
}
}  // namespace

const char* kalmanUpdateResultName(KalmanUpdateResult r) {
  switch (r) {
    case KalmanUpdateResult::Accepted: return "accepted";
    case KalmanUpdateResult::RejectedNonFinite: return "rejected (non-finite)";
    case KalmanUpdateResult::RejectedGate: return "rejected (gate)";
    case KalmanUpdateResult::NotInitialised: return "not initialised";
  }
  return "unknown";
}

double wrapAngle(double a) {
  if (!std::isfinite(a)) return a;
  a = std::remainder(a, 2.0 * M_PI);  // [-pi, pi]
  return a <= -M_PI ? a + 2.0 * M_PI : a;
}

// ---- ConstantVelocityKalman -----------------------------------------------------------------

ConstantVelocityKalman::ConstantVelocityKalman(const ConstantVelocityKalmanParams& params)
    : params_(params), R_(params.measurement_variance), q_(params.process_noise_density), last_nu_(kNaN), last_S_(kNaN) {
  validate(params_);
}

Eigen::Matrix2d ConstantVelocityKalman::transition(double dt) {
  Eigen::Matrix2d F;
  F << 1.0, dt, 0.0, 1.0;
  return F;
}

Eigen::Matrix2d ConstantVelocityKalman::processNoise(double q, double dt) {
  const double dt2 = dt * dt;
  Eigen::Matrix2d Q;
  Q << dt2 * dt / 3.0, dt2 / 2.0, dt2 / 2.0, dt;
  return q * Q;
}

void ConstantVelocityKalman::reset(double position, double velocity) {
  State x(position, velocity);
  Covariance P = Covariance::Zero();
  P(0, 0) = params_.measurement_variance;
  P(1, 1) = params_.initial_velocity_variance;
  reset(x, P);
}

void ConstantVelocityKalman::reset(const State& state, const Covariance& covariance) {
  x_ = state;
  P_ = covariance;
  R_ = params_.measurement_variance;
  q_ = params_.process_noise_density;
  accepted_ = 0;
  since_update_ = 0.0;
  history_ = 0;
  samples_ = 0;
  d_run_ = 0;
  e_samples_ = 0;
  mean_d2_ = mean_e2_ = mean_dt_ = 0.0;
  last_nu_ = kNaN;
  last_S_ = kNaN;
  initialised_ = x_.allFinite() && P_.allFinite();
}

void ConstantVelocityKalman::restart(double position, double velocity) {
  const double R = R_, q = q_;
  reset(position, velocity);
  R_ = R;
  q_ = q;
  P_(0, 0) = R;
}

void ConstantVelocityKalman::clear() {
  initialised_ = false;
  x_.setZero();
  P_.setIdentity();
  last_nu_ = kNaN;
  last_S_ = kNaN;
}

void ConstantVelocityKalman::predict(double dt) {
  requireTimeStep(dt, "ConstantVelocityKalman");
  if (!initialised_) return;
  x_(0) += dt * x_(1);
  predictCovariance(&P_, q_, dt);
  since_update_ += dt;
  if (params_.angular) x_(0) = wrapAngle(x_(0));
}

void ConstantVelocityKalman::predictCovariance(Covariance* P, double q, double dt) {
  // P^- = F P F^T + Q with F = [1 dt; 0 1], written out (once per marker and frame: the tracker's
  // most frequent call).
  const Eigen::Matrix2d Q = processNoise(q, dt);
  Covariance& p = *P;
  const double p00 = p(0, 0), p01 = 0.5 * (p(0, 1) + p(1, 0)), p11 = p(1, 1);
  const double c01 = p01 + dt * p11 + Q(0, 1);
  p(0, 0) = p00 + dt * (2.0 * p01 + dt * p11) + Q(0, 0);
  p(0, 1) = c01;
  p(1, 0) = c01;
  p(1, 1) = p11 + Q(1, 1);
}

Eigen::Vector2d ConstantVelocityKalman::updateCovariance(Covariance* P, double R) {
  const double S = (*P)(0, 0) + R;          // S = H P^- H^T + R
  const Eigen::Vector2d K = P->col(0) / S;  // K = P^- H^T S^-1
  // Joseph form: P^+ = (I - K H) P^- (I - K H)^T + K R K^T
  Eigen::Matrix2d IKH = Eigen::Matrix2d::Identity();
  IKH.col(0) -= K;
  const Eigen::Matrix2d P_joseph = IKH * (*P) * IKH.transpose() + K * R * K.transpose();
  *P = 0.5 * (P_joseph + P_joseph.transpose());
  return K;
}

double ConstantVelocityKalman::innovation(double z) const {
  const double nu = z - x_(0);
  return params_.angular ? wrapAngle(nu) : nu;
}

double ConstantVelocityKalman::mahalanobisSquared(double z) const {
  const double nu = innovation(z);
  return nu * nu / (P_(0, 0) + R_);
}

KalmanUpdateResult ConstantVelocityKalman::update(double z) { return updateImpl(z, true); }

KalmanUpdateResult ConstantVelocityKalman::updateImpl(double z, bool apply_gate) {
  if (!initialised_) return KalmanUpdateResult::NotInitialised;
  if (!std::isfinite(z)) return KalmanUpdateResult::RejectedNonFinite;

  const double nu = innovation(z);    // nu = z - H x^-
  const double prior_var = P_(0, 0);  // H P^- H^T
  const double S = prior_var + R_;    // S = H P^- H^T + R
  if (apply_gate && params_.gate_sigma > 0.0 && nu * nu > params_.gate_sigma * params_.gate_sigma * S) {
    last_nu_ = nu;
    last_S_ = S;
    return KalmanUpdateResult::RejectedGate;
  }

  x_ += updateCovariance(&P_, R_) * nu;
  if (params_.angular) x_(0) = wrapAngle(x_(0));

  last_nu_ = nu;
  last_S_ = S;
  ++accepted_;

  if (params_.adaptive.enabled) adapt(z);
  since_update_ = 0.0;
  return KalmanUpdateResult::Accepted;
}

void ConstantVelocityKalman::adapt(double z) {
  const AdaptiveNoiseParams& a = params_.adaptive;
  const double dt = since_update_;
  auto diff = [this](double u, double w) { return params_.angular ? wrapAngle(u - w) : u - w; };
  // The difference statistics assume uniform steps: restart the history on a jump in dt.
  if (history_ >= 1 && (dt <= 0.0 || (history_ >= 2 && (dt > 1.5 * dt1_ || dt < dt1_ / 1.5)))) {
    history_ = 0;
    d_run_ = 0;
  }
  if (history_ >= 2) {
    const double d = diff(z, z1_) - diff(z1_, z2_);  // prediction error of z_k = 2 z_{k-1} - z_{k-2}
    const double w = samples_ == 0 ? 1.0 : a.forgetting;
    mean_d2_ += w * (d * d - mean_d2_);
    mean_dt_ += w * (dt - mean_dt_);
    ++samples_;
    if (d_run_ >= 1) {
      const double e = d - d1_;  // third difference
      mean_e2_ += (e_samples_ == 0 ? 1.0 : a.forgetting) * (e * e - mean_e2_);
      ++e_samples_;
    }
    d1_ = d;
    ++d_run_;
    if (samples_ > a.warmup && e_samples_ > 0) {
      const double R0 = params_.measurement_variance;
      const double q0 = params_.process_noise_density;
      // E[d^2] = 2/3 q dt^3 + 6 R and E[e^2] = q dt^3 + 20 R  =>  R = (2 E[e^2] - 3 E[d^2]) / 22.
      R_ = std::clamp((2.0 * mean_e2_ - 3.0 * mean_d2_) / 22.0, R0 * a.min_scale, R0 * a.max_scale);
      const double dt3 = mean_dt_ * mean_dt_ * mean_dt_;
      const double q_est = dt3 > 0.0 ? 1.5 * (mean_d2_ - 6.0 * R_) / dt3 : q0;
      q_ = std::clamp(q_est, q0 * a.min_scale, q0 * a.max_scale);
    }
  }
  z2_ = z1_;
  z1_ = z;
  dt1_ = dt;
  history_ = std::min(history_ + 1, 2);
}

// ---- ConstantVelocityKalman3 ----------------------------------------------------------------

ConstantVelocityKalman3::ConstantVelocityKalman3(const ConstantVelocityKalmanParams& params)
    : axes_{ConstantVelocityKalman(params), ConstantVelocityKalman(params), ConstantVelocityKalman(params)} {}

ConstantVelocityKalman3::ConstantVelocityKalman3(const std::array<ConstantVelocityKalmanParams, 3>& params)
    : axes_{ConstantVelocityKalman(params[0]), ConstantVelocityKalman(params[1]), ConstantVelocityKalman(params[2])} {}

void ConstantVelocityKalman3::reset(const Eigen::Vector3d& position, const Eigen::Vector3d& velocity) {
  for (int i = 0; i < 3; ++i) axes_[static_cast<std::size_t>(i)].reset(position(i), velocity(i));
}

void ConstantVelocityKalman3::clear() {
  for (auto& a : axes_) a.clear();
}

void ConstantVelocityKalman3::predict(double dt) {
  for (auto& a : axes_) a.predict(dt);
}

double ConstantVelocityKalman3::mahalanobisSquared(const Eigen::Vector3d& z) const {
  double d2 = 0.0;
  for (int i = 0; i < 3; ++i) d2 += axes_[static_cast<std::size_t>(i)].mahalanobisSquared(z(i));
  return d2;
}

KalmanUpdateResult ConstantVelocityKalman3::update(const Eigen::Vector3d& z, double gate_sigma) {
  if (!initialised()) return KalmanUpdateResult::NotInitialised;
  if (!z.allFinite()) return KalmanUpdateResult::RejectedNonFinite;
  if (gate_sigma > 0.0 && mahalanobisSquared(z) > gate_sigma * gate_sigma) return KalmanUpdateResult::RejectedGate;
  for (int i = 0; i < 3; ++i) axes_[static_cast<std::size_t>(i)].updateImpl(z(i), false);
  return KalmanUpdateResult::Accepted;
}

Eigen::Vector3d ConstantVelocityKalman3::position() const {
  return {axes_[0].position(), axes_[1].position(), axes_[2].position()};
}

Eigen::Vector3d ConstantVelocityKalman3::velocity() const {
  return {axes_[0].velocity(), axes_[1].velocity(), axes_[2].velocity()};
}

Eigen::Vector3d ConstantVelocityKalman3::predictedPosition(double dt) const {
  return {axes_[0].predictedPosition(dt), axes_[1].predictedPosition(dt), axes_[2].predictedPosition(dt)};
}

Eigen::Vector3d ConstantVelocityKalman3::positionVariance() const {
  return {axes_[0].positionVariance(), axes_[1].positionVariance(), axes_[2].positionVariance()};
}

// ---- IsotropicConstantVelocityKalman3 --------------------------------------------------------

IsotropicConstantVelocityKalman3::IsotropicConstantVelocityKalman3(const ConstantVelocityKalmanParams& params)
    : R_(params.measurement_variance), q_(params.process_noise_density),
      initial_velocity_variance_(params.initial_velocity_variance) {
  validate(params);
  if (params.gate_sigma != 0.0 || params.angular || params.adaptive.enabled) {
    throw std::invalid_argument("IsotropicConstantVelocityKalman3: no gate, angles or adaptive noise");
  }
}

void IsotropicConstantVelocityKalman3::reset(const Eigen::Vector3d& position, const Eigen::Vector3d& velocity) {
  position_ = position;
  velocity_ = velocity;
  P_ << R_, 0.0, 0.0, initial_velocity_variance_;
  initialised_ = position.allFinite() && velocity.allFinite();
}

void IsotropicConstantVelocityKalman3::predict(double dt) {
  requireTimeStep(dt, "IsotropicConstantVelocityKalman3");
  if (!initialised_) return;
  position_ += dt * velocity_;
  ConstantVelocityKalman::predictCovariance(&P_, q_, dt);
}

KalmanUpdateResult IsotropicConstantVelocityKalman3::update(const Eigen::Vector3d& z) {
  if (!initialised_) return KalmanUpdateResult::NotInitialised;
  if (!z.allFinite()) return KalmanUpdateResult::RejectedNonFinite;
  const Eigen::Vector3d nu = z - position_;
  const Eigen::Vector2d K = ConstantVelocityKalman::updateCovariance(&P_, R_);
  position_ += K(0) * nu;
  velocity_ += K(1) * nu;
  return KalmanUpdateResult::Accepted;
}

}  // namespace core
}  // namespace mirror_mocap
