#include "marangoni/estimation/kalman.h"

#include "internal/checks.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>

namespace marangoni::estimation {

namespace internal {
Matrix diagonal(const Eigen::Vector2d& v) {
  Matrix D = Matrix::Zero(2, 2);
  D(0, 0) = v(0);
  D(1, 1) = v(1);
  return D;
}
}  // namespace internal

const char* to_string(StepStatus status) {
  switch (status) {
    case StepStatus::kOk: return "ok";
    case StepStatus::kMissing: return "missing";
    case StepStatus::kGated: return "gated";
    case StepStatus::kRepaired: return "repaired";
    case StepStatus::kNotPositiveDefinite: return "not positive definite";
    case StepStatus::kNonFinite: return "non-finite input";
    case StepStatus::kRankDeficient: return "rank deficient";
    case StepStatus::kDimensionMismatch: return "dimension mismatch";
  }
  return "?";
}

bool advanced(StepStatus status) {
  return status == StepStatus::kOk || status == StepStatus::kMissing ||
         status == StepStatus::kGated || status == StepStatus::kRepaired;
}

bool all_finite(const Matrix& M) { return M.allFinite(); }

bool is_covariance(const Matrix& P) {
  if (P.rows() != P.cols() || !P.allFinite()) return false;
  const double scale = P.cwiseAbs().maxCoeff();
  if ((P - P.transpose()).cwiseAbs().maxCoeff() > 1e-9 * scale) return false;
  Eigen::LLT<Matrix> llt(0.5 * (P + P.transpose()));
  return llt.info() == Eigen::Success;
}

Matrix repair_covariance(const Matrix& P, double floor) {
  const Matrix symmetric = 0.5 * (P + P.transpose());
  Eigen::SelfAdjointEigenSolver<Matrix> eig(symmetric);
  const double largest = std::max(1.0, eig.eigenvalues().cwiseAbs().maxCoeff());
  const Vector clipped = eig.eigenvalues().cwiseMax(floor * largest);
  Matrix out = eig.eigenvectors() * clipped.asDiagonal() * eig.eigenvectors().transpose();
  return 0.5 * (out + out.transpose());
}

bool kalman_correct(const Vector& x_prior, const Matrix& P_prior, const Vector& innovation,
                    const Matrix& C, const Matrix& R, CovarianceUpdate update, Vector* x,
                    Matrix* P, Matrix* S, double* nis) {
  // Alg. 1 line 9: S = C P^- C^T + R, K = P^- C^T S^-1 (by a Cholesky solve).
  *S = C * P_prior * C.transpose() + R;
  *S = 0.5 * (*S + S->transpose());
  Eigen::LLT<Matrix> llt(*S);
  if (llt.info() != Eigen::Success) return false;
  const Matrix PCt = P_prior * C.transpose();
  const Matrix K = llt.solve(PCt.transpose()).transpose();
  *nis = innovation.dot(llt.solve(innovation));
  // Line 10.
  *x = x_prior + K * innovation;
  // Line 11, or the Joseph form.
  const Matrix I_KC = Matrix::Identity(P_prior.rows(), P_prior.cols()) - K * C;
  if (update == CovarianceUpdate::kSeed) {
    *P = I_KC * P_prior;
  } else {
    *P = I_KC * P_prior * I_KC.transpose() + K * R * K.transpose();
    *P = 0.5 * (*P + P->transpose());
  }
  return true;
}

void kalman_correct_naive(const Vector& x_prior, const Matrix& P_prior, const Vector& innovation,
                          const Matrix& C, const Matrix& R, Vector* x, Matrix* P) {
  const Matrix K = P_prior * C.transpose() * (C * P_prior * C.transpose() + R).inverse();
  *x = x_prior + K * innovation;
  *P = (Matrix::Identity(P_prior.rows(), P_prior.cols()) - K * C) * P_prior;
}

KalmanFilter::KalmanFilter(const KalmanOptions& options, const Estimate& initial)
    : options_(options), estimate_(initial) {}

StepStatus apply_covariance_policy(const KalmanOptions& options, Matrix* P) {
  if (is_covariance(*P)) return StepStatus::kOk;
  if (!P->allFinite()) return StepStatus::kNotPositiveDefinite;
  // A state measured to 1e-6 beside parameters known to 1 leaves P with a
  // condition number near 1e16, and the Cholesky test can fail on rounding
  // alone. In the correlation matrix D^-1/2 P D^-1/2 (scale free) rounding
  // shows as eigenvalues of about -1e-16: those are clipped, not reported.
  const Vector d = P->diagonal();
  if ((d.array() > 0.0).all()) {
    const Vector sqrt_d = d.array().sqrt();
    Matrix correlation = sqrt_d.cwiseInverse().asDiagonal() * (*P) * sqrt_d.cwiseInverse().asDiagonal();
    correlation = 0.5 * (correlation + correlation.transpose());
    const double smallest =
        Eigen::SelfAdjointEigenSolver<Matrix>(correlation, Eigen::EigenvaluesOnly).eigenvalues()(0);
    if (smallest > -kRoundingTolerance) {
      Matrix clipped = sqrt_d.asDiagonal() * repair_covariance(correlation, 1e-14) * sqrt_d.asDiagonal();
      clipped = 0.5 * (clipped + clipped.transpose());
      if (is_covariance(clipped)) {
        *P = std::move(clipped);
        return StepStatus::kOk;
      }
    }
  }
  if (options.covariance_policy == CovariancePolicy::kRefuse) return StepStatus::kNotPositiveDefinite;
  Matrix repaired = repair_covariance(*P, options.min_eigenvalue);
  if (!is_covariance(repaired)) return StepStatus::kNotPositiveDefinite;
  *P = std::move(repaired);
  return StepStatus::kRepaired;
}

StepStatus KalmanFilter::predict(const Matrix& A, const Vector& b, const Matrix& Q) {
  const Eigen::Index n = estimate_.mean.size();
  if (A.rows() != n || A.cols() != n || b.size() != n || Q.rows() != n || Q.cols() != n) {
    return StepStatus::kDimensionMismatch;
  }
  if (!A.allFinite() || !b.allFinite() || !Q.allFinite()) return StepStatus::kNonFinite;
  Vector x = A * estimate_.mean + b;                            // Alg. 1 line 2
  Matrix P = A * estimate_.covariance * A.transpose() + Q;      // line 8
  P = 0.5 * (P + P.transpose());
  const StepStatus status = apply_covariance_policy(options_, &P);
  if (!advanced(status)) return status;
  estimate_ = {std::move(x), std::move(P)};
  return status;
}

StepStatus KalmanFilter::predict(const NonlinearMap& f, const Matrix& Q) {
  Matrix A;
  const Vector fx = f(estimate_.mean, &A);  // Alg. 1 lines 5 and 7
  if (fx.size() != estimate_.mean.size()) return StepStatus::kDimensionMismatch;
  return predict(A, fx - A * estimate_.mean, Q);
}

StepStatus KalmanFilter::correct(const Vector& y, const Vector& yhat, const Matrix& C,
                                 const Matrix& R, Innovation* innovation) {
  const Eigen::Index n = estimate_.mean.size(), m = y.size();
  if (innovation) *innovation = Innovation{};
  if (C.rows() != m || C.cols() != n || R.rows() != m || R.cols() != m || yhat.size() != m) {
    return StepStatus::kDimensionMismatch;
  }
  if (!C.allFinite() || !R.allFinite() || !yhat.allFinite()) return StepStatus::kNonFinite;
  if (!y.allFinite()) {
    // A missing measurement: the prediction stands (documented: NaN in y, not an error).
    if (y.array().isNaN().any()) return StepStatus::kMissing;
    return StepStatus::kNonFinite;
  }
  const Vector s = y - yhat;
  Vector x;
  Matrix P, S;
  double nis = 0.0;
  if (!kalman_correct(estimate_.mean, estimate_.covariance, s, C, R, options_.update, &x, &P, &S,
                      &nis)) {
    return StepStatus::kNotPositiveDefinite;
  }
  const bool gated = options_.gate_probability > 0.0 &&
                     nis > chi_square_quantile(options_.gate_probability, double(m));
  if (innovation) *innovation = {s, S, nis, int(m), gated};
  if (gated) return StepStatus::kGated;
  const StepStatus status = apply_covariance_policy(options_, &P);
  if (!advanced(status)) return status;
  estimate_ = {std::move(x), std::move(P)};
  return status;
}

StepStatus KalmanFilter::update(const Vector& y, const Matrix& C, const Vector& d, const Matrix& R,
                                Innovation* innovation) {
  if (C.cols() != estimate_.mean.size() || d.size() != C.rows()) {
    if (innovation) *innovation = Innovation{};
    return StepStatus::kDimensionMismatch;
  }
  return correct(y, C * estimate_.mean + d, C, R, innovation);  // Alg. 1 line 3
}

StepStatus KalmanFilter::update(const Vector& y, const NonlinearMap& h, const Matrix& R,
                                Innovation* innovation) {
  Matrix C;
  const Vector yhat = h(estimate_.mean, &C);  // Alg. 1 line 6
  return correct(y, yhat, C, R, innovation);
}

// ---- chi-square ---------------------------------------------------------------

namespace {

// Regularised lower incomplete gamma P(a, x), Numerical Recipes (2nd ed.) §6.2:
// the series for x < a + 1, the continued fraction (modified Lentz) otherwise.
double gamma_p(double a, double x) {
  if (x <= 0.0) return 0.0;
  const double log_prefactor = -x + a * std::log(x) - std::lgamma(a);
  if (x < a + 1.0) {
    double term = 1.0 / a, sum = term;
    for (int n = 1; n < 10000; ++n) {
      term *= x / (a + n);
      sum += term;
      if (std::abs(term) < std::abs(sum) * 1e-16) break;
    }
    return sum * std::exp(log_prefactor);
  }
  const double tiny = 1e-300;
  double b = x + 1.0 - a, c = 1.0 / tiny, d = 1.0 / b, h = d;
  for (int i = 1; i < 10000; ++i) {
    const double an = -i * (i - a);
    b += 2.0;
    d = an * d + b;
    if (std::abs(d) < tiny) d = tiny;
    c = b + an / c;
    if (std::abs(c) < tiny) c = tiny;
    d = 1.0 / d;
    const double delta = d * c;
    h *= delta;
    if (std::abs(delta - 1.0) < 1e-16) break;
  }
  return 1.0 - std::exp(log_prefactor) * h;
}

}  // namespace

double chi_square_cdf(double x, double dof) {
  if (!(dof > 0.0) || std::isnan(x)) return std::numeric_limits<double>::quiet_NaN();
  return gamma_p(0.5 * dof, 0.5 * x);
}

double chi_square_quantile(double probability, double dof) {
  if (!(probability > 0.0 && probability < 1.0) || !(dof > 0.0)) {
    return std::numeric_limits<double>::quiet_NaN();
  }
  double lo = 0.0, hi = std::max(1.0, dof);
  while (chi_square_cdf(hi, dof) < probability) hi *= 2.0;
  for (int i = 0; i < 200 && hi - lo > 1e-12 * hi; ++i) {
    const double mid = 0.5 * (lo + hi);
    (chi_square_cdf(mid, dof) < probability ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

}  // namespace marangoni::estimation
