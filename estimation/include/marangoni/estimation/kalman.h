// The (extended) Kalman filter of the seed's Algorithm 1 (§3.3), with what a
// filter fed by a real camera or a real gantry needs around it: an innovation
// record for every step (s_k, S_k, NIS), chi-square gating of outliers,
// prediction-only steps for missing measurements, and a covariance that is
// checked after every step (symmetric positive definite, finite).
//
// Model (3.20)/(3.56), time-varying, additive Gaussian noise:
//   x_k = A_{k-1} x_{k-1} + b_{k-1} + nu_{k-1},   nu ~ N(0, Q_{k-1})      (Alg. 1 line 2)
//   y_k = C_k x_k + d_k + mu_k,                  mu ~ N(0, R_k)          (Alg. 1 line 3)
// or, extended, x_k = f(x_{k-1}) + nu and y_k = h(x_k) + mu with the Jacobians
// A = df/dx, C = dh/dx evaluated at the estimate (Alg. 1 lines 5-7).
//
// The covariance correction defaults to the Joseph form
//   P_k = (I - K C) P^- (I - K C)^T + K R K^T,
// which stays symmetric positive semidefinite for any gain, where line 11's
// P_k = (I - K C) P^- loses symmetry and definiteness to rounding when the
// measurement is much more precise than the prediction (kept as kSeed, the
// naive twin the tests compare with).
#pragma once

#include <Eigen/Core>
#include <functional>
#include <string>

namespace marangoni::estimation {

using Matrix = Eigen::MatrixXd;
using Vector = Eigen::VectorXd;

enum class CovarianceUpdate {
  kJoseph,  // (I - K C) P (I - K C)^T + K R K^T: the default
  kSeed,    // (I - K C) P, Algorithm 1 line 11 as printed
};

// What a covariance that is not symmetric positive definite after a step does.
enum class CovariancePolicy {
  kRefuse,  // the step is undone and reported kNotPositiveDefinite
  kRepair,  // symmetrised and its eigenvalues clipped at min_eigenvalue; reported kRepaired
};

// A covariance whose correlation matrix has no eigenvalue below
// -kRoundingTolerance is positive semidefinite up to rounding: it is clipped
// (in the correlation scale) without being reported.
inline constexpr double kRoundingTolerance = 1e-10;

struct KalmanOptions {
  CovarianceUpdate update = CovarianceUpdate::kJoseph;
  // A measurement is rejected (the step stays a prediction) when its
  // normalised innovation squared s^T S^-1 s exceeds the chi-square quantile
  // of this probability with dim(y) degrees of freedom. 0 turns gating off.
  double gate_probability = 0.0;
  CovariancePolicy covariance_policy = CovariancePolicy::kRefuse;
  // kRepair clips eigenvalues below min_eigenvalue * max(1, largest eigenvalue).
  double min_eigenvalue = 1e-15;
};

enum class StepStatus {
  kOk,
  kMissing,              // no measurement: prediction only
  kGated,                // measurement rejected by the chi-square gate: prediction only
  kRepaired,             // covariance was not SPD and was repaired (kRepair)
  kNotPositiveDefinite,  // covariance not SPD (kRefuse): state and covariance unchanged
  kNonFinite,            // NaN or infinity in an input: state and covariance unchanged
  kRankDeficient,        // an unknown-input filter's rank test (Alg. 3 line 6) failed
  kDimensionMismatch,    // matrices of the wrong shape: state and covariance unchanged
};
const char* to_string(StepStatus status);
// Whether the filter's state advanced (kOk, kMissing, kGated, kRepaired).
bool advanced(StepStatus status);

// Every step's innovation s_k = y_k - yhat_k, its covariance S_k = C P^- C^T + R
// and the normalised innovation squared NIS = s^T S^-1 s (chi-square with
// `dof` degrees of freedom for a consistent filter). dof = 0 where no
// measurement was used (missing) or none is left after an unknown input took
// it (Algorithm 3 with rank(C B) = dim y).
struct Innovation {
  Vector innovation;
  Matrix covariance;
  double nis = 0.0;
  int dof = 0;
  bool gated = false;
};

// Gaussian estimate: mean and covariance.
struct Estimate {
  Vector mean;
  Matrix covariance;
};

// A nonlinear map and its Jacobian at x.
using NonlinearMap = std::function<Vector(const Vector& x, Matrix* jacobian)>;

class KalmanFilter {
 public:
  KalmanFilter(const KalmanOptions& options, const Estimate& initial);

  // Alg. 1 lines 2 and 8: x^- = A x + b, P^- = A P A^T + Q.
  StepStatus predict(const Matrix& A, const Vector& b, const Matrix& Q);
  // Alg. 1 lines 5, 7 and 8: x^- = f(x), P^- = A P A^T + Q with A = df/dx at x.
  StepStatus predict(const NonlinearMap& f, const Matrix& Q);
  // Alg. 1 lines 3, 9-11 with yhat = C x^- + d. A NaN anywhere in y is a
  // missing measurement (kMissing), not an error; a NaN in C, d or R is kNonFinite.
  StepStatus update(const Vector& y, const Matrix& C, const Vector& d, const Matrix& R,
                    Innovation* innovation = nullptr);
  // Lines 6, 9-11: yhat = h(x^-), C = dh/dx at x^-.
  StepStatus update(const Vector& y, const NonlinearMap& h, const Matrix& R,
                    Innovation* innovation = nullptr);

  const Vector& mean() const { return estimate_.mean; }
  const Matrix& covariance() const { return estimate_.covariance; }
  const Estimate& estimate() const { return estimate_; }
  // Replaces the estimate (e.g. a dual estimator's other half); not checked.
  void set_estimate(const Estimate& estimate) { estimate_ = estimate; }
  const KalmanOptions& options() const { return options_; }

 private:
  StepStatus correct(const Vector& y, const Vector& yhat, const Matrix& C, const Matrix& R,
                     Innovation* innovation);
  KalmanOptions options_;
  Estimate estimate_;
};

// ---- Pure helpers (used by every filter here; tested on their own) ----------

// The correction of Algorithm 1 lines 9-11 on (x^-, P^-): returns false when
// S is not positive definite. `update` picks Joseph or line 11.
bool kalman_correct(const Vector& x_prior, const Matrix& P_prior, const Vector& innovation,
                    const Matrix& C, const Matrix& R, CovarianceUpdate update, Vector* x,
                    Matrix* P, Matrix* S, double* nis);
// Naive twin of kalman_correct (explicit inverse, line 11), for the tests.
void kalman_correct_naive(const Vector& x_prior, const Matrix& P_prior, const Vector& innovation,
                          const Matrix& C, const Matrix& R, Vector* x, Matrix* P);

// KalmanOptions::covariance_policy applied to P after a step: kOk when P is
// SPD (or indefinite only to rounding, kRoundingTolerance: then clipped in
// the correlation scale), else kNotPositiveDefinite (kRefuse, or not
// repairable; P unchanged) or kRepaired (P repaired). Every filter here ends
// its steps with it.
StepStatus apply_covariance_policy(const KalmanOptions& options, Matrix* P);

// Whether P is finite, symmetric to rounding (|P - P^T| <= 1e-9 |P|) and
// positive definite (an LLT factorisation succeeds).
bool is_covariance(const Matrix& P);
// P symmetrised and its eigenvalues clipped at floor * max(1, lambda_max).
Matrix repair_covariance(const Matrix& P, double floor);
bool all_finite(const Matrix& M);

// The chi-square distribution: the regularised lower incomplete gamma
// P(k/2, x/2) (series and continued fraction, Numerical Recipes §6.2), and
// its inverse by bisection to 1e-12 relative.
double chi_square_cdf(double x, double dof);
double chi_square_quantile(double probability, double dof);

}  // namespace marangoni::estimation
