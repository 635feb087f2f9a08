// Droplet dual estimation, Algorithm 4 (seed §3.4), with the parameter
// measurement fed by a thermal model's gradient (dual.h says why).
#include <cmath>

#include "marangoni/estimation/dual.h"
#include "internal/checks.h"

namespace marangoni::estimation {

namespace {

using Eigen::Matrix2d;
using Eigen::Vector2d;
using Eigen::Vector4d;

using internal::diagonal;
using internal::positive_finite;

// -drag(v): -|v| v (quadratic) or -v (linear), the regressor of c/m.
Vector2d drag_regressor(solvers::DragLaw law, const Vector2d& v) {
  return law == solvers::DragLaw::kQuadratic ? Vector2d(-v.norm() * v) : Vector2d(-v);
}

// (3.48) in the semi-implicit form: z_k = [x + dt v; v] + [dt^2; dt] [-drag(v), g] p~.
// Returns the position and velocity rows' regressors (2 x 2 each) and D.
void parameter_regression(solvers::DragLaw law, const Vector4d& z, const Vector2d& g, double dt,
                          Eigen::Matrix<double, 4, 2>* Cp, Vector4d* D) {
  Matrix2d phi;
  phi.col(0) = drag_regressor(law, z.tail<2>());
  phi.col(1) = g;
  Cp->topRows<2>() = dt * dt * phi;
  Cp->bottomRows<2>() = dt * phi;
  *D << z.head<2>() + dt * z.tail<2>(), z.tail<2>();
}

}  // namespace

std::unique_ptr<DropletDualEstimator> DropletDualEstimator::Create(
    const DropletDualOptions& options, const solvers::DropletParameters& droplet,
    const DropletPrior& prior, const Vector2d& parameter_sigma, double t0, GradientAt gradient_at,
    std::string* error) {
  auto fail = [&](const std::string& why) {
    if (error) *error = why;
    return std::unique_ptr<DropletDualEstimator>();
  };
  if (options.filter.discretisation != DropletDiscretisation::kSemiImplicitEuler) {
    return fail("droplet dual estimation needs the semi-implicit discretisation: with (3.31) the "
                "parameters reach the position one step late (C C_p = 0)");
  }
  if (!gradient_at) return fail("droplet dual estimation needs a thermal model's gradient");
  if (!(parameter_sigma.array() > 0.0).all() || !parameter_sigma.allFinite()) {
    return fail("parameter standard deviations must be > 0");
  }
  if (!options.parameter_noise.allFinite() || (options.parameter_noise.array() < 0.0).any()) {
    return fail("parameter_noise must be >= 0");
  }
  std::unique_ptr<DropletDualEstimator> e(new DropletDualEstimator);
  e->filter_ = DropletFilter::Create(options.filter, droplet, prior, t0, error);
  if (!e->filter_) return nullptr;
  if (!positive_finite(droplet.mass)) return fail("droplet mass must be > 0");
  e->options_ = options;
  e->droplet_ = droplet;
  e->gradient_at_ = std::move(gradient_at);
  const Vector2d p0(droplet.drag / droplet.mass, droplet.thermal_gain / droplet.mass);
  e->parameters_ = {p0, Matrix(parameter_sigma.array().square().matrix().asDiagonal())};
  e->joint_.mean = Vector(6);
  e->joint_.mean << prior.state.position, prior.state.velocity, p0;
  e->joint_.covariance = Matrix::Zero(6, 6);
  e->joint_.covariance.topLeftCorner(4, 4) = e->filter_->last().covariance;
  e->joint_.covariance.bottomRightCorner(2, 2) = e->parameters_.covariance;
  e->joint_time_ = t0;
  e->last_.droplet = e->filter_->last();
  e->last_.parameters = p0;
  e->last_.parameter_covariance = e->parameters_.covariance;
  return e;
}

const DropletDualEstimate& DropletDualEstimator::add_frame(double t, const Vector2d& position) {
  const bool missing = position.array().isNaN().any();
  const Matrix R =
      options_.filter.position_noise * options_.filter.position_noise * Matrix::Identity(2, 2);
  // Each half steps from the time its own state refers to: a dropped frame
  // leaves the free-input filter at the frame before it.
  const double t_prev = options_.mode == DualMode::kJoint ? joint_time_ : filter_->anchor_time();
  const double dt = t - t_prev;
  const Vector4d z_prev = filter_->full_estimate().mean.head<4>();
  const Matrix P_prev = filter_->full_estimate().covariance.topLeftCorner(4, 4);
  Innovation parameter_innovation;
  StepStatus parameter_status = StepStatus::kMissing;
  const bool step_joint = options_.mode == DualMode::kJoint && std::isfinite(t) && dt > 0.0 &&
                          (missing || position.allFinite());
  if (std::isfinite(t) && dt > 0.0 && (step_joint || (!missing && position.allFinite()))) {
    // The gradient acting over [t_{k-1}, t_k] from the model, at x^_{k-1}.
    // The joint filter linearises at its own estimate, the separate one at the UI-EKF's.
    const Vector2d x_lin = options_.mode == DualMode::kJoint ? Vector2d(joint_.mean.head<2>())
                                                             : Vector2d(z_prev.head<2>());
    const Vector2d g = gradient_at_(t_prev, x_lin);
    if (!g.allFinite()) {
      last_.status = StepStatus::kNonFinite;
      return last_;
    }
    // The state's transition and force noise under the current parameters
    // (N, and so Q_z, does not depend on the state for the semi-implicit step).
    Eigen::Matrix4d A;
    Eigen::Matrix<double, 4, 2> B;
    droplet_transition(filter_->parameters(), DropletDiscretisation::kSemiImplicitEuler, z_prev, dt,
                       &A, &B);
    const Eigen::Matrix4d Q_z =
        droplet_process_noise(B, filter_->parameters(), options_.filter.acceleration_noise, dt);
    if (options_.mode == DualMode::kSeparate) {
      // Alg. 4 lines 4-6: m_k = C (D_p + C_p p~) + noise, with R^p = R plus
      // the predicted position's uncertainty from the state estimate.
      Eigen::Matrix<double, 4, 2> Cp;
      Vector4d D;
      parameter_regression(droplet_.drag_law, z_prev, g, dt, &Cp, &D);
      const Matrix P_pred = A * P_prev * A.transpose() + Q_z;
      const Matrix Rp = R + P_pred.topLeftCorner(2, 2);
      KalmanFilter kf(options_.filter.kalman,
                      {parameters_.mean, parameters_.covariance +
                                             diagonal(options_.parameter_noise) * dt});
      parameter_status = kf.update(position, Cp.topRows<2>(), D.head<2>(), Rp, &parameter_innovation);
      if (advanced(parameter_status)) parameters_ = kf.estimate();
    } else {
      // One EKF on (x, v, c/m, b/m) with the model's gradient as a known
      // input; its Jacobian carries d(grad w)/dx (central differences over
      // 10 um, far below the beam's 1 mm scale), without which a position
      // error would not count as an acceleration error.
      Eigen::Matrix2d hessian;
      for (int j = 0; j < 2; ++j) {
        const double h = 1e-5;
        Vector2d hi = x_lin, lo = x_lin;
        hi(j) += h;
        lo(j) -= h;
        hessian.col(j) = (gradient_at_(t_prev, hi) - gradient_at_(t_prev, lo)) / (2.0 * h);
      }
      if (!hessian.allFinite()) hessian.setZero();
      const auto f = [&](const Vector& s, Matrix* J) {
        Eigen::Matrix<double, 4, 2> Cp;
        Vector4d D;
        parameter_regression(droplet_.drag_law, s.head<4>(), g, dt, &Cp, &D);
        solvers::DropletParameters p = droplet_;
        p.drag = s(4) * droplet_.mass;
        p.thermal_gain = s(5) * droplet_.mass;
        Eigen::Matrix4d As;
        Eigen::Matrix<double, 4, 2> Bs;
        const Vector4d fz = droplet_transition(p, DropletDiscretisation::kSemiImplicitEuler,
                                               s.head<4>(), dt, &As, &Bs);
        Vector out(6);
        out << fz + Bs * g, s.tail<2>();
        J->setIdentity(6, 6);
        J->topLeftCorner(4, 4) = As;
        J->topLeftCorner(4, 2) += Bs * hessian;
        J->topRightCorner(4, 2) = Cp;
        return out;
      };
      Matrix Q = Matrix::Zero(6, 6);
      Q.topLeftCorner(4, 4) = Q_z;
      Q.bottomRightCorner(2, 2) = diagonal(options_.parameter_noise) * dt;
      KalmanFilter ekf(options_.filter.kalman, joint_);
      parameter_status = ekf.predict(f, Q);
      if (advanced(parameter_status)) {
        Matrix C = Matrix::Zero(2, 6);
        C.leftCols(2).setIdentity();
        // A dropped frame (NaN) is a prediction only.
        parameter_status = ekf.update(position, C, Vector::Zero(2), R, &parameter_innovation);
        if (advanced(parameter_status)) {
          joint_ = ekf.estimate();
          joint_time_ = t;
        }
      }
      parameters_ = {Vector(joint_.mean.tail(2)), Matrix(joint_.covariance.bottomRightCorner(2, 2))};
    }
  }
  // Alg. 4 lines 1-3: the state and the gradient, with the parameters before this frame's update.
  const DropletEstimate& estimate = filter_->add_frame(t, position);
  if (!advanced(estimate.status)) {
    last_.status = estimate.status;
    return last_;
  }
  solvers::DropletParameters p = droplet_;
  p.drag = parameters_.mean(0) * droplet_.mass;
  p.thermal_gain = parameters_.mean(1) * droplet_.mass;
  if (p.drag >= 0.0 && p.thermal_gain != 0.0) filter_->set_parameters(p);
  last_.droplet = estimate;
  last_.parameters = parameters_.mean;
  last_.parameter_covariance = parameters_.covariance;
  last_.parameter_innovation = parameter_innovation;
  last_.status = estimate.status;
  return last_;
}

}  // namespace marangoni::estimation
