#include "marangoni/estimation/unknown_input.h"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>

namespace marangoni::estimation {

namespace {

int numerical_rank(const Matrix& F, double tolerance) {
  if (F.size() == 0) return 0;
  Eigen::JacobiSVD<Matrix> svd(F);
  const Vector& sigma = svd.singularValues();
  if (sigma.size() == 0 || !(sigma(0) > 0.0)) return 0;
  int rank = 0;
  for (Eigen::Index i = 0; i < sigma.size(); ++i) rank += sigma(i) > tolerance * sigma(0);
  return rank;
}

// r^T S^+ r over the eigen-directions of S above tol * lambda_max: the NIS of
// a residual confined to a subspace.
double pseudo_nis(const Vector& r, const Matrix& S, int dof) {
  if (dof <= 0) return 0.0;
  Eigen::SelfAdjointEigenSolver<Matrix> eig(0.5 * (S + S.transpose()));
  const Vector& lambda = eig.eigenvalues();
  const double largest = lambda.cwiseAbs().maxCoeff();
  double nis = 0.0;
  // The dof largest eigenvalues carry the residual.
  for (Eigen::Index i = lambda.size() - dof; i < lambda.size(); ++i) {
    if (lambda(i) <= 1e-14 * largest) continue;
    const double c = eig.eigenvectors().col(i).dot(r);
    nis += c * c / lambda(i);
  }
  return nis;
}

}  // namespace

UnknownInputStep unknown_input_step(const Vector& x_prior, const Matrix& A, const Matrix& P,
                                    const Matrix& B, const Matrix& C, const Matrix& Q,
                                    const Matrix& R, const Vector& y, const KalmanOptions& options,
                                    double rank_tolerance) {
  UnknownInputStep out;
  const Eigen::Index n = x_prior.size(), m = y.size(), p = B.cols();
  if (A.rows() != n || A.cols() != n || P.rows() != n || P.cols() != n || B.rows() != n ||
      C.rows() != m || C.cols() != n || Q.rows() != n || Q.cols() != n || R.rows() != m ||
      R.cols() != m) {
    out.status = StepStatus::kDimensionMismatch;
    return out;
  }
  if (!x_prior.allFinite() || !A.allFinite() || !P.allFinite() || !B.allFinite() ||
      !C.allFinite() || !Q.allFinite() || !R.allFinite() || !y.allFinite()) {
    out.status = StepStatus::kNonFinite;
    return out;
  }
  // Alg. 3 line 6, (3.38): rank(C B) = rank(B) = n_d.
  const Matrix F = C * B;
  const int rank_F = numerical_rank(F, rank_tolerance);
  if (rank_F < p || numerical_rank(B, rank_tolerance) < p) {
    out.status = StepStatus::kRankDeficient;
    return out;
  }
  // The prior and its innovation.
  Matrix P_prior = A * P * A.transpose() + Q;
  P_prior = 0.5 * (P_prior + P_prior.transpose());
  const Vector e = y - C * x_prior;
  Matrix Rt = C * P_prior * C.transpose() + R;
  Rt = 0.5 * (Rt + Rt.transpose());
  Eigen::LLT<Matrix> Rt_llt(Rt);
  if (Rt_llt.info() != Eigen::Success) {
    out.status = StepStatus::kNotPositiveDefinite;
    return out;
  }
  // Input: M = (F^T Rt^-1 F)^-1 F^T Rt^-1, d^ = M e, P^d = (F^T Rt^-1 F)^-1.
  const Matrix Rt_inv_F = Rt_llt.solve(F);
  Matrix information = F.transpose() * Rt_inv_F;
  information = 0.5 * (information + information.transpose());
  Eigen::LLT<Matrix> info_llt(information);
  if (info_llt.info() != Eigen::Success) {
    out.status = StepStatus::kRankDeficient;
    return out;
  }
  const Matrix P_d = info_llt.solve(Matrix::Identity(p, p));
  const Matrix M = P_d * Rt_inv_F.transpose();
  out.input = M * e;
  out.input_covariance = 0.5 * (P_d + P_d.transpose());
  // State: W = K (I - F M) + B M, the least-variance gain with W F = B.
  const Matrix K = Rt_llt.solve(C * P_prior).transpose();
  const Matrix I_FM = Matrix::Identity(m, m) - F * M;
  const Matrix W = K * I_FM + B * M;
  out.state = x_prior + W * e;
  const Matrix I_WC = Matrix::Identity(n, n) - W * C;
  out.covariance = I_WC * P_prior * I_WC.transpose() + W * R * W.transpose();
  out.covariance = 0.5 * (out.covariance + out.covariance.transpose());
  out.cross_covariance =
      -I_WC * P_prior * C.transpose() * M.transpose() + W * R * M.transpose();
  // What the input left of the innovation.
  const int dof = int(m) - rank_F;
  out.innovation.innovation = I_FM * e;
  out.innovation.covariance = I_FM * Rt * I_FM.transpose();
  out.innovation.dof = dof;
  out.innovation.nis = pseudo_nis(out.innovation.innovation, out.innovation.covariance, dof);
  out.status = apply_covariance_policy(options, &out.covariance);
  return out;
}

UnknownInputStep unknown_input_step_seed(const Vector& x_prior, const Matrix& A, const Matrix& P,
                                         const Matrix& B, const Matrix& C, const Matrix& Q,
                                         const Matrix& R, const Vector& y) {
  UnknownInputStep out;
  const Eigen::Index n = x_prior.size();
  const Matrix F = C * B;
  if (numerical_rank(F, 1e-10) < B.cols()) {  // line 6
    out.status = StepStatus::kRankDeficient;
    return out;
  }
  const Matrix H = (F.transpose() * F).inverse() * F.transpose();  // line 8, footnote 9
  out.input = H * (y - C * x_prior);                                 // line 9
  out.input_covariance = H *
                         (C * A * P * A.transpose() * C.transpose() + C * Q * C.transpose() + R) *
                         H.transpose();  // line 10
  const Matrix G = Matrix::Identity(n, n) - B * H * C;                              // line 11
  const Vector x_pred = G * x_prior + B * H * y;                                    // line 12
  const Matrix P_pred = G * A * P * A.transpose() * G.transpose() + G * Q * G.transpose() +
                        B * H * R * H.transpose() * B.transpose();                  // line 14
  const Matrix S = C * P_pred * C.transpose() + R;
  const Matrix K = P_pred * C.transpose() * S.inverse();                            // line 15
  out.state = x_pred + K * (y - C * x_pred);                                        // line 16
  out.covariance = (Matrix::Identity(n, n) - K * C) * P_pred;                       // line 17
  out.innovation.innovation = y - C * x_pred;
  out.innovation.covariance = S;
  out.innovation.dof = int(y.size());
  out.innovation.nis = out.innovation.innovation.dot(S.inverse() * out.innovation.innovation);
  return out;
}

Eigen::Vector4d droplet_transition(const solvers::DropletParameters& p,
                                   DropletDiscretisation discretisation, const Eigen::Vector4d& z,
                                   double dt, Eigen::Matrix4d* A, Eigen::Matrix<double, 4, 2>* B) {
  using Eigen::Matrix2d;
  using Eigen::Vector2d;
  const Vector2d x = z.head<2>(), v = z.tail<2>();
  const double speed = v.norm();
  const bool quadratic = p.drag_law == solvers::DragLaw::kQuadratic;
  const double kappa = p.drag / p.mass;       // c/m: 1/m (quadratic) or 1/s (linear)
  const double gain = p.thermal_gain / p.mass;  // b/m, m^2/(s^2 K)
  // drag(v) = |v| v or v, and its Jacobian.
  const Vector2d drag = quadratic ? Vector2d(speed * v) : v;
  Matrix2d drag_jacobian = Matrix2d::Identity();
  if (quadratic) {
    drag_jacobian = speed * Matrix2d::Identity();
    if (speed > 0.0) drag_jacobian += v * v.transpose() / speed;
  }
  const Matrix2d I = Matrix2d::Identity();
  Eigen::Vector4d out;
  A->setZero();
  B->setZero();
  switch (discretisation) {
    case DropletDiscretisation::kSemiImplicitEuler: {
      // v_k = v + dt (b d - c drag)/m, x_k = x + dt v_k.
      const Vector2d v_next = v - dt * kappa * drag;
      const Matrix2d dv = I - dt * kappa * drag_jacobian;
      out << x + dt * v_next, v_next;
      A->topLeftCorner<2, 2>() = I;
      A->topRightCorner<2, 2>() = dt * dv;
      A->bottomRightCorner<2, 2>() = dv;
      B->topRows<2>() = dt * dt * gain * I;
      B->bottomRows<2>() = dt * gain * I;
      break;
    }
    case DropletDiscretisation::kExplicitEuler: {
      // (3.31): x_k = x + dt v, v_k = v + dt (b d - c drag)/m.
      out << x + dt * v, v - dt * kappa * drag;
      A->topLeftCorner<2, 2>() = I;
      A->topRightCorner<2, 2>() = dt * I;
      A->bottomRightCorner<2, 2>() = I - dt * kappa * drag_jacobian;
      B->bottomRows<2>() = dt * gain * I;
      break;
    }
    case DropletDiscretisation::kCentral: {
      // (3.35) with the drag coefficient gamma = c|v| (or c) frozen at z_{k-1}:
      // m' v_k = (m - dt gamma/2) v + dt b d,  x_k = x + dt (v + v_k)/2.
      const double gamma_over_m = quadratic ? kappa * speed : kappa;
      const double m_ratio = 1.0 + 0.5 * dt * gamma_over_m;  // m'/m
      const double r = (1.0 - 0.5 * dt * gamma_over_m) / m_ratio;
      const Vector2d v_next = r * v;
      out << x + 0.5 * dt * (v + v_next), v_next;
      Matrix2d dv = r * I;
      if (quadratic && speed > 0.0) {
        // dr/dgamma = -dt m/m'^2 (per unit mass), dgamma/dv = c v/|v|.
        const double dr_dgamma = -dt / (m_ratio * m_ratio);
        dv += dr_dgamma * kappa * v * v.transpose() / speed;
      }
      A->topLeftCorner<2, 2>() = I;
      A->topRightCorner<2, 2>() = 0.5 * dt * (I + dv);
      A->bottomRightCorner<2, 2>() = dv;
      B->topRows<2>() = 0.5 * dt * dt * gain / m_ratio * I;
      B->bottomRows<2>() = dt * gain / m_ratio * I;
      break;
    }
  }
  return out;
}

Eigen::Matrix4d droplet_process_noise(const Eigen::Matrix<double, 4, 2>& B,
                                      const solvers::DropletParameters& p,
                                      double acceleration_noise, double dt) {
  const Eigen::Matrix<double, 4, 2> N = B / (p.thermal_gain / p.mass * dt);
  return acceleration_noise * dt * (N * N.transpose());
}

}  // namespace marangoni::estimation
