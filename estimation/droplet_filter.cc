// The droplet's unknown-input filter (unknown_input.h): the free-input
// Gillijns-De Moor step or the EKF with the gradient as a random walk.
#include <Eigen/SVD>
#include <cmath>

#include "marangoni/estimation/unknown_input.h"
#include "internal/checks.h"

namespace marangoni::estimation {

namespace {

using Matrix42 = Eigen::Matrix<double, 4, 2>;

using internal::positive_finite;

// One step of the (x, v, d) random-walk model: f and its Jacobian (6 x 6).
Vector random_walk_transition(const solvers::DropletParameters& p, DropletDiscretisation disc,
                              const Vector& s, double dt, Matrix* jacobian, Matrix42* B_out) {
  Eigen::Matrix4d A;
  Matrix42 B;
  const Eigen::Vector4d f = droplet_transition(p, disc, s.head<4>(), dt, &A, &B);
  Vector out(6);
  out.head<4>() = f + B * s.tail<2>();
  out.tail<2>() = s.tail<2>();
  if (jacobian) {
    jacobian->setZero(6, 6);
    jacobian->topLeftCorner<4, 4>() = A;
    jacobian->topRightCorner<4, 2>() = B;
    jacobian->bottomRightCorner<2, 2>().setIdentity();
  }
  if (B_out) *B_out = B;
  return out;
}

}  // namespace

std::unique_ptr<DropletFilter> DropletFilter::Create(const DropletFilterOptions& options,
                                                     const solvers::DropletParameters& droplet,
                                                     const DropletPrior& prior, double t0,
                                                     std::string* error) {
  auto fail = [&](const std::string& why) {
    if (error) *error = why;
    return std::unique_ptr<DropletFilter>();
  };
  if (!positive_finite(options.position_noise)) return fail("position_noise must be > 0 (m)");
  if (!(std::isfinite(options.acceleration_noise) && options.acceleration_noise >= 0.0)) {
    return fail("acceleration_noise must be >= 0 (m^2/s^3)");
  }
  if (options.input_model == InputModel::kRandomWalk && !positive_finite(options.input_noise)) {
    return fail("input_noise must be > 0 ((K/m)^2/s) for the random-walk input model");
  }
  if (!(options.kalman.gate_probability >= 0.0 && options.kalman.gate_probability < 1.0)) {
    return fail("gate probability must be in [0, 1)");
  }
  if (!positive_finite(droplet.mass) || !(std::isfinite(droplet.drag) && droplet.drag >= 0.0)) {
    return fail("droplet mass must be > 0 and drag >= 0");
  }
  if (!std::isfinite(droplet.thermal_gain) || droplet.thermal_gain == 0.0) {
    return fail("droplet thermal_gain is 0: the gradient does not reach the droplet, "
                "rank(B) = 0 < 2 (Alg. 3 line 6)");
  }
  if (!positive_finite(prior.position_sigma) || !positive_finite(prior.velocity_sigma) ||
      (options.input_model == InputModel::kRandomWalk && !positive_finite(prior.gradient_sigma))) {
    return fail("prior standard deviations must be > 0");
  }
  if (!prior.state.position.allFinite() || !prior.state.velocity.allFinite() ||
      !prior.gradient.allFinite() || !std::isfinite(t0)) {
    return fail("prior state and start time must be finite");
  }
  if (options.input_model == InputModel::kFree) {
    // The rank test (3.38) on the discretisation's C B at a unit step.
    Eigen::Matrix4d A;
    Matrix42 B;
    Eigen::Vector4d z;
    z << prior.state.position, prior.state.velocity;
    droplet_transition(droplet, options.discretisation, z, 1.0, &A, &B);
    Eigen::Matrix<double, 2, 4> C = Eigen::Matrix<double, 2, 4>::Zero();
    C.leftCols<2>().setIdentity();
    Eigen::JacobiSVD<Eigen::Matrix2d> svd(C * B);
    if (!(svd.singularValues()(1) > 1e-10 * std::abs(droplet.thermal_gain / droplet.mass))) {
      return fail(
          "the explicit-Euler discretisation (3.31) gives C B = 0 with position measurements: "
          "the gradient reaches the position one step late and Algorithm 3's rank test "
          "(line 6, (3.38)) fails; use the semi-implicit discretisation or the random-walk "
          "input model");
    }
  }
  std::unique_ptr<DropletFilter> filter(new DropletFilter);
  filter->options_ = options;
  filter->droplet_ = droplet;
  const int n = options.input_model == InputModel::kRandomWalk ? 6 : 4;
  filter->full_.mean = Vector::Zero(n);
  filter->full_.mean.head<2>() = prior.state.position;
  filter->full_.mean.segment<2>(2) = prior.state.velocity;
  Vector sigma(n);
  sigma.head<2>().setConstant(prior.position_sigma);
  sigma.segment<2>(2).setConstant(prior.velocity_sigma);
  if (n == 6) {
    filter->full_.mean.tail<2>() = prior.gradient;
    sigma.tail<2>().setConstant(prior.gradient_sigma);
  }
  filter->full_.covariance = sigma.array().square().matrix().asDiagonal();
  DropletEstimate& last = filter->last_;
  last.time = t0;
  last.input_time = t0;
  filter->anchor_time_ = t0;
  last.state = prior.state;
  last.covariance = filter->full_.covariance.topLeftCorner<4, 4>();
  if (n == 6) {
    last.gradient = prior.gradient;
    last.gradient_covariance = filter->full_.covariance.bottomRightCorner<2, 2>();
  }
  return filter;
}

DropletEstimate DropletFilter::predict_to(double t) const {
  DropletEstimate out = last_;
  const double dt = t - anchor_time_;
  if (!std::isfinite(t) || t < last_.time) {
    out.status = StepStatus::kNonFinite;
    return out;
  }
  out.time = t;
  out.innovation = Innovation{};
  out.status = StepStatus::kMissing;
  if (dt == 0.0) return out;
  if (options_.input_model == InputModel::kRandomWalk) {
    Matrix J;
    Matrix42 B;
    const Vector s =
        random_walk_transition(droplet_, options_.discretisation, full_.mean, dt, &J, &B);
    Matrix Q = Matrix::Zero(6, 6);
    Q.topLeftCorner<4, 4>() = droplet_process_noise(B, droplet_, options_.acceleration_noise, dt);
    Q.bottomRightCorner<2, 2>() = options_.input_noise * dt * Eigen::Matrix2d::Identity();
    const Matrix P = J * full_.covariance * J.transpose() + Q;
    out.state.position = s.head<2>();
    out.state.velocity = s.segment<2>(2);
    out.covariance = P.topLeftCorner<4, 4>();
    out.gradient = s.tail<2>();
    out.gradient_covariance = P.bottomRightCorner<2, 2>();
    out.input_time = t;
    return out;
  }
  // Free input: the last input estimate held over the gap, its covariance added.
  Eigen::Matrix4d A;
  Matrix42 B;
  const Eigen::Vector4d f =
      droplet_transition(droplet_, options_.discretisation, full_.mean.head<4>(), dt, &A, &B);
  const Eigen::Vector4d z = f + B * input_;
  const Eigen::Matrix4d P = A * full_.covariance * A.transpose() +
                            droplet_process_noise(B, droplet_, options_.acceleration_noise, dt) +
                            B * input_covariance_ * B.transpose();
  out.state.position = z.head<2>();
  out.state.velocity = z.tail<2>();
  out.covariance = 0.5 * (P + P.transpose());
  return out;
}

const DropletEstimate& DropletFilter::add_frame(double t, const Eigen::Vector2d& position) {
  const double dt = t - anchor_time_;
  if (!std::isfinite(t) || !(t > last_.time)) {
    last_.status = StepStatus::kNonFinite;
    return last_;
  }
  const bool missing = position.array().isNaN().any();
  if (!missing && !position.allFinite()) {
    last_.status = StepStatus::kNonFinite;
    return last_;
  }
  const Matrix R = options_.position_noise * options_.position_noise * Matrix::Identity(2, 2);
  DropletEstimate next;
  next.time = t;

  if (options_.input_model == InputModel::kFree) {
    if (missing) {
      // Nothing to spend on the input: the record is a prediction with the
      // last input held; the next frame takes the whole step from the anchor.
      last_ = predict_to(t);
      return last_;
    }
    Eigen::Matrix4d A;
    Matrix42 B;
    const Eigen::Vector4d f =
        droplet_transition(droplet_, options_.discretisation, full_.mean, dt, &A, &B);
    Matrix C = Matrix::Zero(2, 4);
    C.leftCols(2).setIdentity();
    const UnknownInputStep step =
        unknown_input_step(f, A, full_.covariance, B, C, droplet_process_noise(B, droplet_, options_.acceleration_noise, dt), R,
                           position, options_.kalman);
    if (!advanced(step.status)) {
      last_.status = step.status;
      return last_;
    }
    next.status = step.status;
    full_.mean = step.state;
    full_.covariance = step.covariance;
    input_ = step.input;
    input_covariance_ = step.input_covariance;
    next.gradient = input_;
    next.gradient_covariance = input_covariance_;
    next.input_time = anchor_time_;  // d^_{k-1} acts over [t_{k-1}, t_k]
    next.innovation = step.innovation;
  } else {
    KalmanFilter ekf(options_.kalman, full_);
    Matrix J;
    Matrix42 B;
    const Vector predicted =
        random_walk_transition(droplet_, options_.discretisation, full_.mean, dt, &J, &B);
    Matrix Q = Matrix::Zero(6, 6);
    Q.topLeftCorner<4, 4>() = droplet_process_noise(B, droplet_, options_.acceleration_noise, dt);
    Q.bottomRightCorner<2, 2>() = options_.input_noise * dt * Eigen::Matrix2d::Identity();
    // Alg. 1 lines 5, 7, 8 as the linear predict about the estimate (one transition).
    StepStatus status = ekf.predict(J, predicted - J * full_.mean, Q);
    if (!advanced(status)) {
      last_.status = status;
      return last_;
    }
    Matrix C = Matrix::Zero(2, 6);
    C.leftCols(2).setIdentity();
    const Vector y = missing ? Vector::Constant(2, std::nan("")) : Vector(position);
    const StepStatus corrected = ekf.update(y, C, Vector::Zero(2), R, &next.innovation);
    if (!advanced(corrected)) {
      last_.status = corrected;
      return last_;
    }
    next.status = status == StepStatus::kRepaired && corrected == StepStatus::kOk ? status : corrected;
    full_ = ekf.estimate();
    next.gradient = full_.mean.tail<2>();
    next.gradient_covariance = full_.covariance.bottomRightCorner<2, 2>();
    next.input_time = anchor_time_;
  }
  anchor_time_ = t;
  next.state.position = full_.mean.head<2>();
  next.state.velocity = full_.mean.segment<2>(2);
  next.covariance = full_.covariance.topLeftCorner<4, 4>();
  last_ = next;
  return last_;
}

}  // namespace marangoni::estimation
