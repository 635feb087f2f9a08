// The estimators of estimation/ against numbers computed without them: closed
// forms (the scalar Riccati equation, chi-square quantiles), an independent
// DARE solution (the symplectic eigenvector method), Monte Carlo consistency
// (NEES / NIS inside their chi-square bounds), and the plant's own models.
#include <gtest/gtest.h>

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <cmath>
#include <random>

#include "marangoni/estimation/dual.h"
#include "marangoni/estimation/kalman.h"
#include "marangoni/estimation/unknown_input.h"
#include "marangoni/solvers/gantry.h"
#include "marangoni/solvers/plant.h"
#include "marangoni/solvers/pulse_sum_model.h"
#include "estimation_fixtures.h"

namespace {

namespace me = marangoni::estimation;
namespace ms = marangoni::solvers;
using me::Matrix;
using me::Vector;
using Eigen::Vector2d;
using Eigen::Vector4d;

using marangoni::testing::Rng;

// Two-sided 95 % bounds of the mean of `runs` chi-square(dof) variables.
std::pair<double, double> mean_chi_square_bounds(double dof, int runs) {
  return {me::chi_square_quantile(0.025, dof * runs) / runs,
          me::chi_square_quantile(0.975, dof * runs) / runs};
}

double nees(const Vector& error, const Matrix& P) { return error.dot(P.ldlt().solve(error)); }

// ---- chi-square ---------------------------------------------------------------

TEST(ChiSquare, QuantilesMatchClosedFormAndTables) {
  // dof 2: the exponential distribution, x = -2 ln(1 - p).
  for (double p : {0.01, 0.5, 0.95, 0.999}) {
    EXPECT_NEAR(me::chi_square_quantile(p, 2.0), -2.0 * std::log(1.0 - p), 1e-9);
  }
  // Tables (Abramowitz & Stegun 26.8; R's qchisq).
  EXPECT_NEAR(me::chi_square_quantile(0.95, 1.0), 3.841459, 1e-5);
  EXPECT_NEAR(me::chi_square_quantile(0.95, 10.0), 18.307038, 1e-5);
  EXPECT_NEAR(me::chi_square_quantile(0.025, 10.0), 3.246973, 1e-5);
  EXPECT_NEAR(me::chi_square_quantile(0.975, 100.0), 129.5612, 1e-3);
  EXPECT_NEAR(me::chi_square_quantile(0.025, 100.0), 74.22193, 1e-3);
  EXPECT_TRUE(std::isnan(me::chi_square_quantile(1.0, 2.0)));
}

// ---- Algorithm 1 --------------------------------------------------------------

TEST(Kalman, JosephAndSeedFormsAgreeWithTheNaiveTwin) {
  Rng rng(1);
  for (int trial = 0; trial < 20; ++trial) {
    const int n = 2 + trial % 4, m = 1 + trial % 3;
    Matrix L = Matrix::Random(n, n);
    const Matrix P = L * L.transpose() + Matrix::Identity(n, n);
    const Matrix C = Matrix::Random(m, n);
    Matrix Lr = Matrix::Random(m, m);
    const Matrix R = Lr * Lr.transpose() + 0.1 * Matrix::Identity(m, m);
    const Vector x = Vector::Random(n), s = Vector::Random(m);
    Vector xn, xj, xs;
    Matrix Pn, Pj, Ps, S;
    double nis = 0.0;
    me::kalman_correct_naive(x, P, s, C, R, &xn, &Pn);
    ASSERT_TRUE(me::kalman_correct(x, P, s, C, R, me::CovarianceUpdate::kJoseph, &xj, &Pj, &S, &nis));
    ASSERT_TRUE(me::kalman_correct(x, P, s, C, R, me::CovarianceUpdate::kSeed, &xs, &Ps, &S, &nis));
    EXPECT_LT((xj - xn).norm(), 1e-12 * (1 + xn.norm()));
    EXPECT_LT((Pj - Pn).norm(), 1e-11 * Pn.norm());
    EXPECT_LT((Ps - Pn).norm(), 1e-11 * Pn.norm());
    EXPECT_NEAR(nis, s.dot((C * P * C.transpose() + R).inverse() * s), 1e-10 * (1 + nis));
  }
}

// Scalar x_k = a x + w, y = x + v: the prior variance solves
// P = a^2 P R / (P + R) + q, i.e. P^2 + (R (1 - a^2) - q) P - q R = 0.
TEST(Kalman, ScalarCovarianceConvergesToTheRiccatiRoot) {
  const double a = 0.95, q = 0.3, r = 2.0;
  const double bq = r * (1 - a * a) - q;
  const double prior = 0.5 * (-bq + std::sqrt(bq * bq + 4 * q * r));
  me::KalmanFilter kf({}, {Vector::Zero(1), Matrix::Constant(1, 1, 100.0)});
  for (int k = 0; k < 400; ++k) {
    kf.predict(Matrix::Constant(1, 1, a), Vector::Zero(1), Matrix::Constant(1, 1, q));
    if (k == 399) {
      EXPECT_NEAR(kf.covariance()(0, 0), prior, 1e-12 * prior);
    }
    kf.update(Vector::Zero(1), Matrix::Identity(1, 1), Vector::Zero(1), Matrix::Constant(1, 1, r));
  }
}

// The constant-velocity model with position measurements, and its DARE
// solved by the stable invariant subspace of the symplectic matrix (Laub 1979),
// which shares nothing with the filter's recursion.
struct ConstantVelocity {
  double dt = 0.1, q = 0.5, r = 0.04;
  Matrix A() const { return (Matrix(2, 2) << 1, dt, 0, 1).finished(); }
  Matrix Q() const {
    return q * (Matrix(2, 2) << dt * dt * dt / 3, dt * dt / 2, dt * dt / 2, dt).finished();
  }
  Matrix C() const { return (Matrix(1, 2) << 1, 0).finished(); }
  Matrix R() const { return Matrix::Constant(1, 1, r); }
};

Matrix dare_prior_covariance(const Matrix& A, const Matrix& C, const Matrix& Q, const Matrix& R) {
  // Filter DARE = control DARE with F = A^T, G = C^T:
  //   X = F^T X F - F^T X G (R + G^T X G)^-1 G^T X F + Q.
  const Matrix F = A.transpose(), G = C.transpose();
  const Eigen::Index n = F.rows();
  const Matrix Fi_T = F.inverse().transpose();
  const Matrix GRG = G * R.inverse() * G.transpose();
  Matrix Z(2 * n, 2 * n);
  Z << F + GRG * Fi_T * Q, -GRG * Fi_T, -Fi_T * Q, Fi_T;
  Eigen::ComplexEigenSolver<Matrix> eig(Z);
  Eigen::MatrixXcd U(2 * n, n);
  int col = 0;
  for (Eigen::Index i = 0; i < 2 * n; ++i) {
    if (std::abs(eig.eigenvalues()(i)) < 1.0) U.col(col++) = eig.eigenvectors().col(i);
  }
  EXPECT_EQ(col, n);
  const Eigen::MatrixXcd X = U.bottomRows(n) * U.topRows(n).inverse();
  return X.real();
}

TEST(Kalman, CovarianceConvergesToTheDareSolution) {
  const ConstantVelocity cv;
  const Matrix X = dare_prior_covariance(cv.A(), cv.C(), cv.Q(), cv.R());
  // X solves the Riccati equation (a check on the independent solution itself).
  const Matrix F = cv.A().transpose(), G = cv.C().transpose();
  const Matrix residual = F.transpose() * X * F -
                          F.transpose() * X * G * (cv.R() + G.transpose() * X * G).inverse() *
                              G.transpose() * X * F +
                          cv.Q() - X;
  ASSERT_LT(residual.norm(), 1e-12 * X.norm());
  me::KalmanFilter kf({}, {Vector::Zero(2), 10.0 * Matrix::Identity(2, 2)});
  for (int k = 0; k < 500; ++k) {
    kf.predict(cv.A(), Vector::Zero(2), cv.Q());
    if (k == 499) {
      EXPECT_LT((kf.covariance() - X).norm(), 1e-10 * X.norm());
    }
    kf.update(Vector::Zero(1), cv.C(), Vector::Zero(1), cv.R());
  }
}

// >= 200 Monte Carlo runs: the errors' mean NEES and the innovations' mean NIS
// lie inside their 95 % bounds, and the sample covariance of the final errors
// matches the DARE's posterior covariance.
TEST(Kalman, MonteCarloErrorsMatchTheDareCovariance) {
  const ConstantVelocity cv;
  const Matrix X = dare_prior_covariance(cv.A(), cv.C(), cv.Q(), cv.R());
  const Matrix K = X * cv.C().transpose() * (cv.C() * X * cv.C().transpose() + cv.R()).inverse();
  const Matrix posterior = (Matrix::Identity(2, 2) - K * cv.C()) * X;
  const int runs = 300, steps = 150;
  double nees_sum = 0.0, nis_sum = 0.0;
  Matrix scatter = Matrix::Zero(2, 2);
  for (int run = 0; run < runs; ++run) {
    Rng rng(1000 + run);
    const Matrix P0 = Matrix::Identity(2, 2);
    Vector x = rng.normal(P0);
    me::KalmanFilter kf({}, {Vector::Zero(2), P0});
    for (int k = 0; k < steps; ++k) {
      x = cv.A() * x + rng.normal(cv.Q());
      const Vector y = cv.C() * x + rng.normal(cv.R());
      kf.predict(cv.A(), Vector::Zero(2), cv.Q());
      me::Innovation innovation;
      ASSERT_EQ(kf.update(y, cv.C(), Vector::Zero(1), cv.R(), &innovation), me::StepStatus::kOk);
      nis_sum += innovation.nis;
    }
    const Vector e = x - kf.mean();
    nees_sum += nees(e, kf.covariance());
    scatter += e * e.transpose();
  }
  const auto [nees_lo, nees_hi] = mean_chi_square_bounds(2, runs);
  EXPECT_GT(nees_sum / runs, nees_lo);
  EXPECT_LT(nees_sum / runs, nees_hi);
  const auto [nis_lo, nis_hi] = mean_chi_square_bounds(1, runs * steps);
  EXPECT_GT(nis_sum / (runs * steps), nis_lo);
  EXPECT_LT(nis_sum / (runs * steps), nis_hi);
  // Sample variances: relative standard deviation sqrt(2 / runs) ~ 8 %; allow 3 of them.
  scatter /= runs;
  for (int i = 0; i < 2; ++i) {
    EXPECT_NEAR(scatter(i, i) / posterior(i, i), 1.0, 3.0 * std::sqrt(2.0 / runs));
  }
}

TEST(Kalman, GatesOutliersAndPredictsThroughMissingFrames) {
  const ConstantVelocity cv;
  me::KalmanOptions options;
  options.gate_probability = 0.9999;
  me::KalmanFilter gated(options, {Vector::Zero(2), 0.01 * Matrix::Identity(2, 2)});
  me::KalmanFilter open({}, {Vector::Zero(2), 0.01 * Matrix::Identity(2, 2)});
  for (me::KalmanFilter* kf : {&gated, &open}) kf->predict(cv.A(), Vector::Zero(2), cv.Q());
  const Vector prior = gated.mean();
  const Vector outlier = Vector::Constant(1, 50.0 * std::sqrt(cv.r));
  me::Innovation innovation;
  EXPECT_EQ(gated.update(outlier, cv.C(), Vector::Zero(1), cv.R(), &innovation), me::StepStatus::kGated);
  EXPECT_TRUE(innovation.gated);
  EXPECT_GT(innovation.nis, me::chi_square_quantile(0.9999, 1));
  EXPECT_EQ(gated.mean(), prior);
  EXPECT_EQ(open.update(outlier, cv.C(), Vector::Zero(1), cv.R()), me::StepStatus::kOk);
  EXPECT_GT(open.mean()(0), 1.0);
  // A NaN measurement is a missing frame: prediction only.
  const Matrix before = gated.covariance();
  EXPECT_EQ(gated.update(Vector::Constant(1, std::nan("")), cv.C(), Vector::Zero(1), cv.R()),
            me::StepStatus::kMissing);
  EXPECT_EQ(gated.covariance(), before);
}

TEST(Kalman, RefusesOrRepairsACovarianceThatIsNotPositiveDefinite) {
  const Matrix bad_Q = (Matrix(2, 2) << -5.0, 0.0, 0.0, 1.0).finished();
  for (auto policy : {me::CovariancePolicy::kRefuse, me::CovariancePolicy::kRepair}) {
    me::KalmanOptions options;
    options.covariance_policy = policy;
    me::KalmanFilter kf(options, {Vector::Ones(2), Matrix::Identity(2, 2)});
    const me::StepStatus status = kf.predict(Matrix::Identity(2, 2), Vector::Zero(2), bad_Q);
    if (policy == me::CovariancePolicy::kRefuse) {
      EXPECT_EQ(status, me::StepStatus::kNotPositiveDefinite);
      EXPECT_EQ(kf.covariance(), Matrix::Identity(2, 2));
    } else {
      EXPECT_EQ(status, me::StepStatus::kRepaired);
      EXPECT_TRUE(me::is_covariance(kf.covariance()));
      EXPECT_NEAR(kf.covariance()(1, 1), 2.0, 1e-12);
    }
  }
  // NaN in the model: nothing changes, the status says why.
  me::KalmanFilter kf({}, {Vector::Ones(2), Matrix::Identity(2, 2)});
  Matrix A = Matrix::Identity(2, 2);
  A(0, 1) = std::nan("");
  EXPECT_EQ(kf.predict(A, Vector::Zero(2), Matrix::Identity(2, 2)), me::StepStatus::kNonFinite);
  EXPECT_EQ(kf.mean(), Vector::Ones(2));
  EXPECT_EQ(kf.predict(Matrix::Identity(3, 3), Vector::Zero(3), Matrix::Identity(3, 3)),
            me::StepStatus::kDimensionMismatch);
}

// ---- Algorithm 3, generic ---------------------------------------------------------

// A 3-state system with 2 measurements and 1 unknown input (one degree of
// freedom left for the innovation): unbiased for a large deterministic input,
// and consistent: mean NEES of state and input, and NIS, inside their bounds.
TEST(UnknownInput, GenericFilterIsUnbiasedAndConsistent) {
  Matrix A(3, 3), B(3, 1), C(2, 3);
  A << 0.9, 0.1, 0.0, 0.0, 0.8, 0.2, 0.1, 0.0, 0.7;
  B << 1.0, 0.5, 0.0;
  C << 1.0, 0.0, 0.0, 0.0, 1.0, 1.0;
  const Matrix Q = 0.01 * Matrix::Identity(3, 3), R = 0.04 * Matrix::Identity(2, 2);
  const int runs = 400, steps = 60;
  double state_nees = 0, input_nees = 0, nis = 0, input_bias = 0;
  for (int run = 0; run < runs; ++run) {
    Rng rng(run + 7);
    Vector x = rng.normal(Matrix::Identity(3, 3));
    Vector xhat = Vector::Zero(3);
    Matrix P = Matrix::Identity(3, 3);
    for (int k = 1; k <= steps; ++k) {
      const double d = 5.0 * std::sin(0.3 * k) + 3.0;  // anything: no prior is used
      x = A * x + B * Vector::Constant(1, d) + rng.normal(Q);
      const Vector y = C * x + rng.normal(R);
      const me::UnknownInputStep step = me::unknown_input_step(A * xhat, A, P, B, C, Q, R, y);
      ASSERT_EQ(step.status, me::StepStatus::kOk);
      ASSERT_EQ(step.innovation.dof, 1);
      xhat = step.state;
      P = step.covariance;
      if (k == steps) {
        state_nees += nees(x - xhat, P);
        const Vector ed = Vector::Constant(1, d) - step.input;
        input_nees += nees(ed, step.input_covariance);
        input_bias += ed(0);
      }
      nis += step.innovation.nis;
    }
  }
  const auto [lo3, hi3] = mean_chi_square_bounds(3, runs);
  EXPECT_GT(state_nees / runs, lo3);
  EXPECT_LT(state_nees / runs, hi3);
  const auto [lo1, hi1] = mean_chi_square_bounds(1, runs);
  EXPECT_GT(input_nees / runs, lo1);
  EXPECT_LT(input_nees / runs, hi1);
  const auto [nlo, nhi] = mean_chi_square_bounds(1, runs * steps);
  EXPECT_GT(nis / (runs * steps), nlo);
  EXPECT_LT(nis / (runs * steps), nhi);
  EXPECT_LT(std::abs(input_bias / runs), 0.2);  // vs an input of amplitude 5
}

TEST(UnknownInput, RankTestRefusesAnInputTheMeasurementCannotSee) {
  Matrix A = Matrix::Identity(2, 2), B(2, 1), C(1, 2);
  B << 0.0, 1.0;
  C << 1.0, 0.0;  // C B = 0
  const me::UnknownInputStep step = me::unknown_input_step(
      Vector::Zero(2), A, Matrix::Identity(2, 2), B, C, Matrix::Identity(2, 2),
      Matrix::Identity(1, 1), Vector::Zero(1));
  EXPECT_EQ(step.status, me::StepStatus::kRankDeficient);
}

// ---- The droplet --------------------------------------------------------------

ms::DropletParameters seed_droplet(ms::DragLaw law = ms::DragLaw::kQuadratic) {
  ms::DropletParameters p;  // Tab. 3.4
  p.drag_law = law;
  if (law == ms::DragLaw::kLinear) p.drag = 2.187e-5;
  return p;
}

TEST(DropletModel, SemiImplicitStepMatchesTheHandWrittenScheme) {
  const ms::DropletParameters p = seed_droplet();
  Vector4d z(1e-3, -2e-3, 3e-3, -1e-3);
  Eigen::Matrix4d A;
  Eigen::Matrix<double, 4, 2> B;
  const double dt = 0.125;
  const Vector4d f = me::droplet_transition(p, me::DropletDiscretisation::kSemiImplicitEuler, z, dt, &A, &B);
  const Vector2d g(2.0, -1.0);
  const Vector2d v = z.tail<2>();
  const Vector2d v1 = v + dt * (p.thermal_gain * g - p.drag * v.norm() * v) / p.mass;
  const Vector2d x1 = z.head<2>() + dt * v1;
  EXPECT_LT((f + B * g - (Vector4d() << x1, v1).finished()).norm(), 1e-15);
  // The Jacobian against central differences.
  for (int j = 0; j < 4; ++j) {
    Vector4d hi = z, lo = z;
    const double h = 1e-9;
    hi(j) += h;
    lo(j) -= h;
    Eigen::Matrix4d Ad;
    Eigen::Matrix<double, 4, 2> Bd;
    const Vector4d col = (me::droplet_transition(p, me::DropletDiscretisation::kSemiImplicitEuler, hi, dt, &Ad, &Bd) -
                          me::droplet_transition(p, me::DropletDiscretisation::kSemiImplicitEuler, lo, dt, &Ad, &Bd)) /
                         (2 * h);
    EXPECT_LT((col - A.col(j)).norm(), 1e-7);
  }
  // C B: dt^2 b/m for the semi-implicit form, 0 for (3.31).
  EXPECT_NEAR(B(0, 0), dt * dt * p.thermal_gain / p.mass, 1e-18);
  me::droplet_transition(p, me::DropletDiscretisation::kExplicitEuler, z, dt, &A, &B);
  EXPECT_EQ(B.topRows<2>().norm(), 0.0);
}

TEST(DropletFilter, ExplicitEulerFailsTheRankTestAndSaysSo) {
  me::DropletFilterOptions options;
  options.input_model = me::InputModel::kFree;
  options.discretisation = me::DropletDiscretisation::kExplicitEuler;
  std::string error;
  EXPECT_EQ(me::DropletFilter::Create(options, seed_droplet(), {}, 0.0, &error), nullptr);
  EXPECT_NE(error.find("rank test"), std::string::npos) << error;
  options.discretisation = me::DropletDiscretisation::kSemiImplicitEuler;
  ms::DropletParameters blind = seed_droplet();
  blind.thermal_gain = 0.0;
  EXPECT_EQ(me::DropletFilter::Create(options, blind, {}, 0.0, &error), nullptr);
  EXPECT_NE(error.find("rank"), std::string::npos) << error;
  EXPECT_NE(me::DropletFilter::Create(options, seed_droplet(), {}, 0.0, &error), nullptr);
}

// The gradient a droplet meets when a laser pushes it (estimation_fixtures.h):
// the tests use it as an arbitrary, realistic input sequence.

// Monte Carlo of the droplet filter on a truth that follows the filter's own
// model, driven by the pushed droplet's gradient (kFree) or by a random walk
// (kRandomWalk), with frames dropped and jittered off the 8 fps grid.
struct DropletMc {
  double state_nees = 0, input_nees = 0, nis = 0;
  int runs = 0, nis_count = 0, nis_dof = 0, state_dof = 0;
  double seed_nees = 0;  // the printed Algorithm 3's NEES of the same runs (kFree)
};

DropletMc droplet_monte_carlo(me::InputModel model, ms::DragLaw law, int runs) {
  const marangoni::testing::PushedRun input = marangoni::testing::pushed_run(20.0, false);
  const ms::DropletParameters p = seed_droplet(law);
  me::DropletFilterOptions options;
  options.input_model = model;
  options.acceleration_noise = 1e-10;
  options.input_noise = 0.5;
  DropletMc mc;
  mc.runs = runs;
  const int frames = int(input.t.size());
  for (int run = 0; run < runs; ++run) {
    Rng rng(5000 + run);
    me::DropletPrior prior;
    prior.position_sigma = options.position_noise;
    prior.velocity_sigma = 1e-3;
    prior.gradient_sigma = 2.0;
    Vector4d z;
    z << rng.normal() * prior.position_sigma, rng.normal() * prior.position_sigma,
        2e-3 + rng.normal() * prior.velocity_sigma, rng.normal() * prior.velocity_sigma;
    prior.state.velocity = Vector2d(2e-3, 0.0);
    Vector2d d = Vector2d(rng.normal(), rng.normal()) * prior.gradient_sigma;
    auto filter = me::DropletFilter::Create(options, p, prior, 0.0, nullptr);
    // The printed Algorithm 3 beside it (kFree), on the same measurements.
    Vector z_seed(4);
    z_seed << prior.state.position, prior.state.velocity;
    Matrix P_seed = filter->full_estimate().covariance;
    double t = 0.0, t_seed = 0.0;
    for (int k = 1; k < frames; ++k) {
      const double t_next = input.t[k] + 0.03 * (rng.uniform() - 0.5);  // off the grid
      const double dt = t_next - t;
      const Vector2d d_now = model == me::InputModel::kFree ? input.gradient[k - 1] : d;
      Eigen::Matrix4d A;
      Eigen::Matrix<double, 4, 2> B;
      const Vector4d f = me::droplet_transition(p, options.discretisation, z, dt, &A, &B);
      Eigen::Matrix<double, 4, 2> N = B / (p.thermal_gain / p.mass * dt);
      z = f + B * d_now + N * Vector2d(rng.normal(), rng.normal()) * std::sqrt(options.acceleration_noise * dt);
      if (model == me::InputModel::kRandomWalk) {
        d += Vector2d(rng.normal(), rng.normal()) * std::sqrt(options.input_noise * dt);
      }
      t = t_next;
      const bool drop = rng.uniform() < 0.1 && k + 1 < frames;
      const Vector2d y = z.head<2>() + options.position_noise * Vector2d(rng.normal(), rng.normal());
      const me::DropletEstimate& e =
          filter->add_frame(t, drop ? Vector2d::Constant(std::nan("")) : y);
      EXPECT_TRUE(me::advanced(e.status)) << me::to_string(e.status);
      if (!drop && model == me::InputModel::kFree) {
        // The seed's step, from its own state at its last frame.
        const double dts = t - t_seed;
        Eigen::Matrix4d As;
        Eigen::Matrix<double, 4, 2> Bs;
        const Vector4d fs = me::droplet_transition(p, options.discretisation, z_seed, dts, &As, &Bs);
        Matrix C = Matrix::Zero(2, 4);
        C.leftCols(2).setIdentity();
        const Eigen::Matrix<double, 4, 2> Ns = Bs / (p.thermal_gain / p.mass * dts);
        const me::UnknownInputStep s = me::unknown_input_step_seed(
            fs, As, P_seed, Bs, C, options.acceleration_noise * dts * Ns * Ns.transpose(),
            options.position_noise * options.position_noise * Matrix::Identity(2, 2), y);
        z_seed = s.state;
        P_seed = s.covariance;
        t_seed = t;
      }
      if (!drop && e.innovation.dof > 0) {
        mc.nis += e.innovation.nis;
        mc.nis_dof = e.innovation.dof;
        ++mc.nis_count;
      }
    }
    const me::DropletEstimate& e = filter->last();
    Vector4d xhat;
    xhat << e.state.position, e.state.velocity;
    mc.state_nees += nees(z - xhat, e.covariance);
    if (model == me::InputModel::kFree) {
      mc.input_nees += nees(input.gradient[frames - 2] - e.gradient, e.gradient_covariance);
      mc.seed_nees += nees(z.head<2>() - z_seed.head<2>(), P_seed.topLeftCorner(2, 2));
    } else {
      mc.input_nees += nees(d - e.gradient, e.gradient_covariance);
    }
  }
  return mc;
}

void expect_consistent(const DropletMc& mc, bool with_nis) {
  const auto [lo4, hi4] = mean_chi_square_bounds(4, mc.runs);
  EXPECT_GT(mc.state_nees / mc.runs, lo4);
  EXPECT_LT(mc.state_nees / mc.runs, hi4);
  const auto [lo2, hi2] = mean_chi_square_bounds(2, mc.runs);
  EXPECT_GT(mc.input_nees / mc.runs, lo2);
  EXPECT_LT(mc.input_nees / mc.runs, hi2);
  if (with_nis) {
    ASSERT_GT(mc.nis_count, 0);
    const auto [nlo, nhi] = mean_chi_square_bounds(mc.nis_dof, mc.nis_count);
    EXPECT_GT(mc.nis / mc.nis_count, nlo);
    EXPECT_LT(mc.nis / mc.nis_count, nhi);
  }
}

TEST(DropletFilter, FreeInputIsConsistentAndTheSeedsCorrectionIsNot) {
  for (auto law : {ms::DragLaw::kLinear, ms::DragLaw::kQuadratic}) {
    const DropletMc mc = droplet_monte_carlo(me::InputModel::kFree, law, 120);
    expect_consistent(mc, false);
    // Algorithm 3 as printed reuses the measurement: its position NEES is
    // about twice the 2 degrees of freedom.
    const auto [lo2, hi2] = mean_chi_square_bounds(2, mc.runs);
    EXPECT_GT(mc.seed_nees / mc.runs, hi2);
    RecordProperty(law == ms::DragLaw::kLinear ? "seed_nees_linear" : "seed_nees_quadratic",
                   std::to_string(mc.seed_nees / mc.runs));
  }
}

TEST(DropletFilter, RandomWalkInputIsConsistentWithNis) {
  for (auto law : {ms::DragLaw::kLinear, ms::DragLaw::kQuadratic}) {
    const DropletMc mc = droplet_monte_carlo(me::InputModel::kRandomWalk, law, 120);
    expect_consistent(mc, true);
    EXPECT_EQ(mc.nis_dof, 2);
  }
}

}  // namespace
