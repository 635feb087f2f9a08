// Dual estimation: a state filter and a parameter filter side by side, each
// using the other's latest estimate and neither its covariance (seed §3.3
// Algorithm 2, §3.4 Algorithm 4). kJoint instead estimates state and
// parameters in one EKF on the augmented state, which keeps their
// correlation; README "State estimation" compares the two.
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "marangoni/estimation/kalman.h"
#include "marangoni/estimation/unknown_input.h"
#include "marangoni/solvers/gantry.h"
#include "marangoni/solvers/thermal_model.h"

namespace marangoni::estimation {

enum class DualMode {
  kSeparate,  // Algorithms 2 and 4: two filters, no cross-covariance
  kJoint,     // one EKF on (state, parameters)
};

// ---- The gantry (Algorithm 2) -----------------------------------------------
// State y = (x, v) of both axes (4), parameters p~ = (c_L/m_L, b_L/m_L)
// (3.23): only the ratios are identifiable. The state prediction is (3.26),
// the trapezoidal step with the current ramping over the step -- the same
// discrete model as solvers::gantry_step (4.43). The parameters are measured
// through the positions by (3.28), the exact trapezoidal step, which is
// nonlinear in p~ (an EKF update, Alg. 1 line 6): (3.23)'s forward-difference
// form is linear but, with positions only (C_y = [I 0]), its C^p is zero --
// the parameters reach the position one step later -- so it cannot be used.

struct GantryDualOptions {
  DualMode mode = DualMode::kSeparate;
  // Position measurement noise per axis, m (GRBL reports 0.001 mm: the
  // quantisation's standard deviation is 1 um / sqrt(12)).
  double position_noise = 1e-6 / 3.4641016151377544;
  // White force noise on each axis: Q_v = acceleration_noise * dt, m^2/s^3.
  double acceleration_noise = 1e-8;
  // Random-walk intensity of each parameter, (1/s)^2/s and (N/(A kg))^2/s.
  Eigen::Vector2d parameter_noise = Eigen::Vector2d::Zero();
  KalmanOptions kalman;
};

struct GantryPrior {
  solvers::GantryState state;       // position, velocity, and the current at t0
  double position_sigma = 1e-6;     // m
  double velocity_sigma = 1e-3;     // m/s
  Eigen::Vector2d parameters = {2.0, 10.0};        // p~0 = (c_L/m_L, b_L/m_L), Tab. 4.1
  Eigen::Vector2d parameter_sigma = {1.0, 5.0};    // their standard deviations
};

struct GantryDualEstimate {
  double time = 0.0;
  Eigen::Vector4d state = Eigen::Vector4d::Zero();  // (x_x, x_y, v_x, v_y)
  Eigen::Matrix4d state_covariance = Eigen::Matrix4d::Zero();
  Eigen::Vector2d parameters = Eigen::Vector2d::Zero();
  Eigen::Matrix2d parameter_covariance = Eigen::Matrix2d::Zero();
  Innovation innovation;            // of the position measurement (state filter)
  StepStatus status = StepStatus::kOk;
};

class GantryDualEstimator {
 public:
  static std::unique_ptr<GantryDualEstimator> Create(const GantryDualOptions& options,
                                                     const GantryPrior& prior, double t0,
                                                     std::string* error);
  // The model step t -> t + dt with the commanded current ramping from the
  // last one to `current` (A), as the gantry executes it.
  StepStatus advance(double dt, const Eigen::Vector2d& current);
  // A position measurement (m) at the current time; NaN: missing.
  const GantryDualEstimate& measure(const Eigen::Vector2d& position);
  const GantryDualEstimate& last() const { return last_; }
  double time() const { return last_.time; }

 private:
  GantryDualEstimator() = default;
  // Position after the recorded steps from the state at the last measurement under p~.
  Eigen::Vector2d replay(const Eigen::Vector4d& y0, const Eigen::Vector2d& parameters) const;
  GantryDualOptions options_;
  Estimate state_, parameters_, joint_;
  Eigen::Vector4d anchor_ = Eigen::Vector4d::Zero();  // state estimate at the last measurement
  solvers::StepClock clock_;  // time since t0 as k dt, without a sum's drift
  double t0_ = 0.0;
  Eigen::Vector2d current_ = Eigen::Vector2d::Zero();
  Eigen::Vector2d anchor_current_ = Eigen::Vector2d::Zero();
  std::vector<std::pair<double, Eigen::Vector2d>> steps_;  // (dt, current) since the anchor
  GantryDualEstimate last_;
};

// The trapezoidal step (3.28)/(4.43) of one axis pair under p~ = (c/m, b/m):
// y = (x_x, x_y, v_x, v_y), current ramping from i0 to i1.
Eigen::Vector4d gantry_trapezoid_step(const Eigen::Vector4d& y, const Eigen::Vector2d& parameters,
                                      const Eigen::Vector2d& i0, const Eigen::Vector2d& i1,
                                      double dt);

// ---- The droplet (Algorithm 4) ----------------------------------------------
// The UI-EKF of unknown_input.h for the state and the gradient, beside a
// linear KF on p~ = (c_D/m_D, b_D/m_D) with the measurement (3.48)-(3.50)
// in the filter's discretisation:
//   m_k = x_{k-1} + dt v_{k-1} + dt^2 [-|v|v, g] p~ (semi-implicit Euler).
// The gradient g in it cannot be the UI-EKF's own estimate, as Algorithm 4
// prints it: that estimate is computed with b/m^ so that the measurement is
// met exactly, the residual is zero whatever the data and p~ never moves (b/m
// and an unknown gradient are not separately identifiable; README errata).
// It comes from a thermal model driven by the known laser program
// (`gradient_at`), whose absorption beta is folded into b/m: the estimate is
// b_D beta / (beta_model m_D).

// grad w (K/m) at time t and position x from a model of the liquid; called
// with non-decreasing t.
using GradientAt = std::function<Eigen::Vector2d(double t, const Eigen::Vector2d& x)>;

struct DropletDualOptions {
  DualMode mode = DualMode::kSeparate;
  DropletFilterOptions filter;
  // Random-walk intensity of each parameter, per second.
  Eigen::Vector2d parameter_noise = Eigen::Vector2d::Zero();
};

struct DropletDualEstimate {
  DropletEstimate droplet;
  Eigen::Vector2d parameters = Eigen::Vector2d::Zero();  // (c/m 1/m or 1/s, b/m m^2/(s^2 K))
  Eigen::Matrix2d parameter_covariance = Eigen::Matrix2d::Zero();
  Innovation parameter_innovation;
  StepStatus status = StepStatus::kOk;
};

class DropletDualEstimator {
 public:
  // parameters0/sigma: the prior on p~ (mass from `droplet`).
  static std::unique_ptr<DropletDualEstimator> Create(
      const DropletDualOptions& options, const solvers::DropletParameters& droplet,
      const DropletPrior& prior, const Eigen::Vector2d& parameter_sigma, double t0,
      GradientAt gradient_at, std::string* error);
  const DropletDualEstimate& add_frame(double t, const Eigen::Vector2d& position);
  const DropletDualEstimate& last() const { return last_; }

 private:
  DropletDualEstimator() = default;
  DropletDualOptions options_;
  solvers::DropletParameters droplet_;
  std::unique_ptr<DropletFilter> filter_;
  Estimate parameters_, joint_;
  double joint_time_ = 0.0;  // the time joint_ refers to
  GradientAt gradient_at_;
  DropletDualEstimate last_;
};

}  // namespace marangoni::estimation
