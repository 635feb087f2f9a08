// State estimation with an unknown input: the seed's Algorithm 3 (§3.4,
// (3.37)-(3.47), after Gillijns & De Moor, Automatica 43 (2007) 111-116),
// generic, and applied to the droplet, whose unknown input is the thermal
// gradient d = grad w at the droplet (K/m).
//
// Model, linearised at the estimate (the extended filter):
//   x_k = f(x_{k-1}) + B_{k-1} d_{k-1} + nu_{k-1},  nu ~ N(0, Q)
//   y_k = C x_k + mu_k,                              mu ~ N(0, R)
// with d_{k-1} arbitrary (no prior). The input is estimable from y_k only when
// F = C B has full column rank, rank(C B) = rank(B) (3.38), Alg. 3 line 6.
//
// The filter (unbiased for every d, minimum variance; derived in README
// "State estimation"): with the prior x^- = f(x), P^- = A P A^T + Q and its
// innovation e = y - C x^-, Rt = C P^- C^T + R,
//   M   = (F^T Rt^-1 F)^-1 F^T Rt^-1,     d^ = M e,   P^d = (F^T Rt^-1 F)^-1
//   W   = K (I - F M) + B M,  K = P^- C^T Rt^-1,  x^ = x^- + W e
//   P   = (I - W C) P^- (I - W C)^T + W R W^T                (Joseph form)
// W is the gain of least variance among those with W F = B (unbiasedness).
// What is left of the innovation, (I - F M) e, has dim y - rank F degrees of
// freedom: none for the droplet (two positions, two gradient components), so
// its position estimate is the measurement and it has no NIS and no outlier
// gate. The seed's lines 11-17 instead correct x^- + B H (y - C x^-) with a
// second, ordinary Kalman gain on y: with F square that reuses the measurement
// the input already took, and halves the position variance it reports
// (README errata; unknown_input_step_seed is that twin, the tests show it
// inconsistent).
#pragma once

#include <memory>
#include <string>

#include "marangoni/estimation/kalman.h"
#include "marangoni/solvers/droplet.h"

namespace marangoni::estimation {

// One step of the generic filter above. x_prior = f(x_{k-1}), A = df/dx there.
struct UnknownInputStep {
  Vector state;             // x^_k
  Matrix covariance;        // P_k
  Vector input;             // d^_{k-1}
  Matrix input_covariance;  // P^d_{k-1}
  Matrix cross_covariance;  // cov(x_k - x^_k, d_{k-1} - d^_{k-1})
  Innovation innovation;    // (I - F M) e, dof = dim y - rank F
  StepStatus status = StepStatus::kOk;
};
// rank(F) is decided by F's singular values against rank_tolerance * sigma_max;
// P_k goes through apply_covariance_policy(options) (kalman.h).
UnknownInputStep unknown_input_step(const Vector& x_prior, const Matrix& A, const Matrix& P,
                                    const Matrix& B, const Matrix& C, const Matrix& Q,
                                    const Matrix& R, const Vector& y,
                                    const KalmanOptions& options = {},
                                    double rank_tolerance = 1e-10);
// Algorithm 3 lines 8-17 exactly as printed (H = F^+, prediction G x^- + B H y,
// then an ordinary correction); kept to show the erratum.
UnknownInputStep unknown_input_step_seed(const Vector& x_prior, const Matrix& A, const Matrix& P,
                                         const Matrix& B, const Matrix& C, const Matrix& Q,
                                         const Matrix& R, const Vector& y);

// ---- The droplet --------------------------------------------------------

// How the droplet ODE m dv/dt = b d - c |v| v, dx/dt = v is discretised for the filter.
enum class DropletDiscretisation {
  // v_k = v + dt (b d - c|v|v)/m, x_k = x + dt v_k: the input reaches the
  // position in the step it acts, C B = dt^2 b/m I (rank 2), and the input
  // estimate is the model's second difference centred at t_{k-1}, so d^_{k-1}
  // estimates grad w(t_{k-1}). The filter's velocity is the mean velocity over
  // the last interval (v(t_k - dt/2) to second order). The default.
  kSemiImplicitEuler,
  // (3.31): x_k = x + dt v, the input reaches the position one step late,
  // C B = 0 and the rank test fails: refused (kRankDeficient).
  kExplicitEuler,
  // (3.35) with drag frozen at z_{k-1}: C B = dt^2 b/(2 m + c|v| dt) I has
  // full rank, but the discrete system has an invariant zero at z = -1, so the
  // free-input filter is only marginally stable (its velocity variance grows
  // without bound). Offered for comparison.
  kCentral,
};

enum class InputModel {
  // No prior on d: the Gillijns-De Moor filter above (Algorithm 3).
  kFree,
  // d is a random walk, d_k = d_{k-1} + eta, eta ~ N(0, input_noise * dt I):
  // d joins the state (x, v, d) of an ordinary EKF (Algorithm 1), which then
  // has a two-dimensional innovation (NIS, gating) and smooths the gradient.
  kRandomWalk,
};

struct DropletFilterOptions {
  DropletDiscretisation discretisation = DropletDiscretisation::kSemiImplicitEuler;
  InputModel input_model = InputModel::kRandomWalk;
  // White force noise on the droplet: Q_v = acceleration_noise * dt, m^2/s^3.
  double acceleration_noise = 1e-9;
  // Random-walk intensity of the gradient, (K/m)^2/s (kRandomWalk only).
  double input_noise = 1.0;
  // Camera noise, one standard deviation per axis, m (1 px of a 640 x 480
  // view of the 90 mm dish: 90 mm / 480 px).
  double position_noise = 90e-3 / 480.0;
  KalmanOptions kalman;  // gating, covariance policy (kRandomWalk; kFree uses its policy only)
};

// Initial knowledge: position, velocity and gradient with standard deviations.
struct DropletPrior {
  solvers::DropletState state;
  double position_sigma = 90e-3 / 480.0;  // m
  double velocity_sigma = 5e-3;           // m/s
  Eigen::Vector2d gradient = Eigen::Vector2d::Zero();
  double gradient_sigma = 10.0;           // K/m (kRandomWalk)
};

// What the filter knows after a frame.
struct DropletEstimate {
  double time = 0.0;
  solvers::DropletState state;  // x^_k, v^_k
  Eigen::Matrix4d covariance;   // of (x, v), m^2, m^2/s, m^2/s^2
  // d^ and P^d: the gradient acting from `input_time` (t_{k-1} for kFree,
  // t_k for kRandomWalk: the filtered state of the random walk).
  Eigen::Vector2d gradient = Eigen::Vector2d::Zero();  // K/m
  Eigen::Matrix2d gradient_covariance = Eigen::Matrix2d::Zero();
  double input_time = 0.0;
  Innovation innovation;
  StepStatus status = StepStatus::kOk;
};

class DropletFilter {
 public:
  // Fails (returns null, *error says why) when the options are out of range or
  // the discretisation cannot estimate the input (kExplicitEuler with kFree).
  static std::unique_ptr<DropletFilter> Create(const DropletFilterOptions& options,
                                               const solvers::DropletParameters& droplet,
                                               const DropletPrior& prior, double t0,
                                               std::string* error);

  // A camera frame at time t > time(); a NaN position is a dropped frame
  // (prediction only; kFree keeps it for the next frame's longer step).
  // Frames need not be evenly spaced. t <= time() or a non-finite t: kNonFinite,
  // nothing changes.
  const DropletEstimate& add_frame(double t, const Eigen::Vector2d& position);
  // The state predicted (no measurement) to t >= time(), for a controller
  // between frames: (x, v) and its covariance; the filter is not changed.
  DropletEstimate predict_to(double t) const;

  double time() const { return last_.time; }
  const DropletEstimate& last() const { return last_; }
  const DropletFilterOptions& options() const { return options_; }
  // The parameters the model uses (a dual estimator replaces them).
  void set_parameters(const solvers::DropletParameters& droplet) { droplet_ = droplet; }
  const solvers::DropletParameters& parameters() const { return droplet_; }
  // The full filter state: (x, v) for kFree, (x, v, d) for kRandomWalk, at
  // anchor_time() (the last frame for kFree; the last frame or dropped frame
  // for kRandomWalk, which predicts through it).
  const Estimate& full_estimate() const { return full_; }
  double anchor_time() const { return anchor_time_; }

 private:
  DropletFilter() = default;
  DropletFilterOptions options_;
  solvers::DropletParameters droplet_;
  Estimate full_;             // the filter state at anchor_time_
  double anchor_time_ = 0.0;  // the last frame the state was advanced to
  Eigen::Vector2d input_ = Eigen::Vector2d::Zero();  // kFree: the last d^ and P^d
  Eigen::Matrix2d input_covariance_ = Eigen::Matrix2d::Zero();
  DropletEstimate last_;      // the last record (a prediction after a dropped frame)
};

// ---- The discrete droplet model the filters use (pure; tested alone) --------

// f(z) for one step dt without the input, and its Jacobian A (4 x 4), under
// `discretisation`; B (4 x 2) the input matrix at z (kCentral: depends on |v|).
Eigen::Vector4d droplet_transition(const solvers::DropletParameters& p,
                                   DropletDiscretisation discretisation, const Eigen::Vector4d& z,
                                   double dt, Eigen::Matrix4d* A, Eigen::Matrix<double, 4, 2>* B);

// The process noise of white force noise (acceleration_noise, m^2/s^3) over
// one step: it enters the state as the input does, so with B from
// droplet_transition, Q_z = acceleration_noise dt N N^T, N = B / (dt b/m).
Eigen::Matrix4d droplet_process_noise(const Eigen::Matrix<double, 4, 2>& B,
                                      const solvers::DropletParameters& p,
                                      double acceleration_noise, double dt);

}  // namespace marangoni::estimation
