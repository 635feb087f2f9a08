// Robot dual estimation, Algorithm 2 (seed §3.3), and its joint twin.
#include <cmath>

#include "marangoni/estimation/dual.h"
#include "internal/checks.h"

namespace marangoni::estimation {

namespace {

using Eigen::Matrix2d;
using Eigen::Matrix4d;
using Eigen::Vector2d;
using Eigen::Vector4d;

// (3.26) as y_k = A(p~) y_{k-1} + b(p~, i): the trapezoidal step per axis,
// den = 2 + (c/m) dt,
//   x_k = x + (2 dt v + (b/m) dt^2 ibar) / den
//   v_k = ((2 - (c/m) dt) v + 2 (b/m) dt ibar) / den,   ibar = (i_{k-1} + i_k)/2.
Matrix4d trapezoid_matrix(const Vector2d& p, double dt) {
  const double den = 2.0 + p(0) * dt;
  Matrix4d A = Matrix4d::Zero();
  A.topLeftCorner<2, 2>().setIdentity();
  A.topRightCorner<2, 2>() = (2.0 * dt / den) * Matrix2d::Identity();
  A.bottomRightCorner<2, 2>() = ((2.0 - p(0) * dt) / den) * Matrix2d::Identity();
  return A;
}

Vector4d trapezoid_input(const Vector2d& p, const Vector2d& i0, const Vector2d& i1, double dt) {
  const double den = 2.0 + p(0) * dt;
  const Vector2d ibar = 0.5 * (i0 + i1);
  Vector4d b;
  b << p(1) * dt * dt / den * ibar, 2.0 * p(1) * dt / den * ibar;
  return b;
}

// Force noise enters v, and x by dt/2 of it (the trapezoid): N = [dt/2 I; I].
Matrix4d gantry_process_noise(double acceleration_noise, double dt) {
  Eigen::Matrix<double, 4, 2> N;
  N << 0.5 * dt * Matrix2d::Identity(), Matrix2d::Identity();
  return acceleration_noise * dt * N * N.transpose();
}

using internal::diagonal;
using internal::positive_finite;

}  // namespace

Vector4d gantry_trapezoid_step(const Vector4d& y, const Vector2d& parameters, const Vector2d& i0,
                               const Vector2d& i1, double dt) {
  return trapezoid_matrix(parameters, dt) * y + trapezoid_input(parameters, i0, i1, dt);
}

std::unique_ptr<GantryDualEstimator> GantryDualEstimator::Create(const GantryDualOptions& options,
                                                                 const GantryPrior& prior,
                                                                 double t0, std::string* error) {
  auto fail = [&](const std::string& why) {
    if (error) *error = why;
    return std::unique_ptr<GantryDualEstimator>();
  };
  if (!positive_finite(options.position_noise)) return fail("position_noise must be > 0 (m)");
  if (!(std::isfinite(options.acceleration_noise) && options.acceleration_noise >= 0.0)) {
    return fail("acceleration_noise must be >= 0 (m^2/s^3)");
  }
  if (!options.parameter_noise.allFinite() || (options.parameter_noise.array() < 0.0).any()) {
    return fail("parameter_noise must be >= 0");
  }
  if (!positive_finite(prior.position_sigma) || !positive_finite(prior.velocity_sigma) ||
      !(prior.parameter_sigma.array() > 0.0).all() || !prior.parameter_sigma.allFinite()) {
    return fail("prior standard deviations must be > 0");
  }
  if (!prior.parameters.allFinite() || !(prior.parameters(0) >= 0.0) ||
      !prior.state.position.allFinite() || !prior.state.velocity.allFinite() ||
      !prior.state.current.allFinite() || !std::isfinite(t0)) {
    return fail("prior state, parameters (c_L/m_L >= 0) and start time must be finite");
  }
  std::unique_ptr<GantryDualEstimator> e(new GantryDualEstimator);
  e->options_ = options;
  Vector4d y;
  y << prior.state.position, prior.state.velocity;
  Vector4d sy;
  sy << Vector2d::Constant(prior.position_sigma), Vector2d::Constant(prior.velocity_sigma);
  e->state_ = {y, Matrix(sy.array().square().matrix().asDiagonal())};
  e->parameters_ = {prior.parameters,
                    Matrix(prior.parameter_sigma.array().square().matrix().asDiagonal())};
  e->joint_.mean = Vector(6);
  e->joint_.mean << y, prior.parameters;
  e->joint_.covariance = Matrix::Zero(6, 6);
  e->joint_.covariance.topLeftCorner(4, 4) = e->state_.covariance;
  e->joint_.covariance.bottomRightCorner(2, 2) = e->parameters_.covariance;
  e->anchor_ = y;
  e->current_ = prior.state.current;
  e->anchor_current_ = prior.state.current;
  e->t0_ = t0;
  e->last_.time = t0;
  e->last_.state = y;
  e->last_.state_covariance = e->state_.covariance;
  e->last_.parameters = prior.parameters;
  e->last_.parameter_covariance = e->parameters_.covariance;
  return e;
}

StepStatus GantryDualEstimator::advance(double dt, const Vector2d& current) {
  if (!positive_finite(dt) || !current.allFinite()) return StepStatus::kNonFinite;
  const Matrix Q = gantry_process_noise(options_.acceleration_noise, dt);
  const Vector2d i0 = current_;
  StepStatus status;
  if (options_.mode == DualMode::kSeparate) {
    // Alg. 2 lines 1-3 (prediction half): A^y, b^y at p^.
    KalmanFilter kf(options_.kalman, state_);
    const Vector2d p = parameters_.mean;
    status = kf.predict(trapezoid_matrix(p, dt), trapezoid_input(p, i0, current, dt), Q);
    if (!advanced(status)) return status;
    state_ = kf.estimate();
    // The parameters' random walk over the step.
    parameters_.covariance += diagonal(options_.parameter_noise) * dt;
  } else {
    KalmanFilter ekf(options_.kalman, joint_);
    const auto f = [&](const Vector& s, Matrix* J) {
      const Vector2d p = s.tail<2>();
      Vector out(6);
      out << gantry_trapezoid_step(s.head<4>(), p, i0, current, dt), p;
      J->setIdentity(6, 6);
      J->topLeftCorner(4, 4) = trapezoid_matrix(p, dt);
      for (int j = 0; j < 2; ++j) {  // d/dp~ by central differences (smooth, rational in p~)
        const double h = 1e-6 * std::max(1.0, std::abs(p(j)));
        Vector2d hi = p, lo = p;
        hi(j) += h;
        lo(j) -= h;
        J->block(0, 4 + j, 4, 1) = (gantry_trapezoid_step(s.head<4>(), hi, i0, current, dt) -
                                    gantry_trapezoid_step(s.head<4>(), lo, i0, current, dt)) /
                                   (2.0 * h);
      }
      return out;
    };
    Matrix Qj = Matrix::Zero(6, 6);
    Qj.topLeftCorner(4, 4) = Q;
    Qj.bottomRightCorner(2, 2) = diagonal(options_.parameter_noise) * dt;
    status = ekf.predict(f, Qj);
    if (!advanced(status)) return status;
    joint_ = ekf.estimate();
    state_ = {Vector(joint_.mean.head(4)), Matrix(joint_.covariance.topLeftCorner(4, 4))};
    parameters_ = {Vector(joint_.mean.tail(2)), Matrix(joint_.covariance.bottomRightCorner(2, 2))};
  }
  steps_.push_back({dt, current});
  current_ = current;
  clock_.advance(dt);
  last_.time = t0_ + clock_.now();
  last_.state = state_.mean;
  last_.state_covariance = state_.covariance;
  last_.parameters = parameters_.mean;
  last_.parameter_covariance = parameters_.covariance;
  last_.innovation = Innovation{};
  last_.status = StepStatus::kMissing;
  return status;
}

Vector2d GantryDualEstimator::replay(const Vector4d& y0, const Vector2d& parameters) const {
  Vector4d y = y0;
  Vector2d i0 = anchor_current_;
  for (const auto& [dt, i1] : steps_) {
    y = gantry_trapezoid_step(y, parameters, i0, i1, dt);
    i0 = i1;
  }
  return y.head<2>();
}

const GantryDualEstimate& GantryDualEstimator::measure(const Vector2d& position) {
  const Matrix R = options_.position_noise * options_.position_noise * Matrix::Identity(2, 2);
  Matrix C = Matrix::Zero(2, options_.mode == DualMode::kJoint ? 6 : 4);
  C.leftCols(2).setIdentity();
  if (position.array().isNaN().any()) {
    last_.status = StepStatus::kMissing;
    last_.innovation = Innovation{};
    return last_;
  }
  if (!position.allFinite()) {
    last_.status = StepStatus::kNonFinite;
    return last_;
  }
  Innovation innovation;
  StepStatus status;
  if (options_.mode == DualMode::kSeparate) {
    // Alg. 2 line 3 (correction half).
    KalmanFilter kf(options_.kalman, state_);
    status = kf.update(position, C, Vector::Zero(2), R, &innovation);
    if (advanced(status) && status != StepStatus::kGated) {
      // Lines 4-7: the parameters measured through (3.28) from the state at
      // the last measurement, replayed with the currents since. R^p is the
      // state filter's innovation covariance S = C P^- C^T + R: the seed's
      // line 6 (C Q C^T + R) leaves out the state's own uncertainty.
      KalmanFilter pkf(options_.kalman, parameters_);
      const auto h = [&](const Vector& p, Matrix* J) {
        const Vector2d p2 = p;
        J->resize(2, 2);
        for (int j = 0; j < 2; ++j) {
          const double step = 1e-6 * std::max(1.0, std::abs(p2(j)));
          Vector2d hi = p2, lo = p2;
          hi(j) += step;
          lo(j) -= step;
          J->col(j) = (replay(anchor_, hi) - replay(anchor_, lo)) / (2.0 * step);
        }
        return Vector(replay(anchor_, p2));
      };
      Innovation parameter_innovation;
      const StepStatus pstatus = pkf.update(position, h, innovation.covariance, &parameter_innovation);
      if (advanced(pstatus)) parameters_ = pkf.estimate();
      state_ = kf.estimate();
    }
  } else {
    KalmanFilter ekf(options_.kalman, joint_);
    status = ekf.update(position, C, Vector::Zero(2), R, &innovation);
    if (advanced(status)) {
      joint_ = ekf.estimate();
      state_ = {Vector(joint_.mean.head(4)), Matrix(joint_.covariance.topLeftCorner(4, 4))};
      parameters_ = {Vector(joint_.mean.tail(2)), Matrix(joint_.covariance.bottomRightCorner(2, 2))};
    }
  }
  if (!advanced(status)) {
    last_.status = status;
    return last_;
  }
  anchor_ = state_.mean;
  anchor_current_ = current_;
  steps_.clear();
  last_.state = state_.mean;
  last_.state_covariance = state_.covariance;
  last_.parameters = parameters_.mean;
  last_.parameter_covariance = parameters_.covariance;
  last_.innovation = innovation;
  last_.status = status;
  return last_;
}

}  // namespace marangoni::estimation
