// Liquid dual estimation (seed §3.5, Algorithm 5) on the modal and nodal bases.
// Every reference number is computed here independently of the filter: dense
// FE matrices assembled by the mesh and multiplied out, finite differences,
// closed-form eigenvalues, and a Monte Carlo against the real spectral model.
#include "marangoni/estimation/liquid_dual.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/LU>
#include <Eigen/SparseCore>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>

namespace marangoni::estimation {
namespace {

using Eigen::MatrixXd;
using Eigen::VectorXd;
using solvers::Vec2;

solvers::Box small_domain() { return {Vec2(0.0, 0.0), Vec2(6e-3, 4.8e-3)}; }  // 10 x 8 elements of 0.6 mm

std::unique_ptr<solvers::SpectralThermalModel> spectral(const solvers::Box& domain, double h,
                                                        std::size_t modes_x = 0, std::size_t modes_y = 0,
                                                        solvers::ModalStep rule = solvers::ModalStep::kCrankNicolson,
                                                        const solvers::LiquidProperties& liquid = {}) {
  solvers::SpectralOptions o;
  o.element_size = h;
  o.modes_x = modes_x;
  o.modes_y = modes_y;
  o.time_step = rule;
  std::string error;
  auto m = solvers::SpectralThermalModel::Create(liquid, solvers::LaserBeam{}, domain, o, &error);
  EXPECT_TRUE(m) << error;
  return m;
}

Eigen::Vector2d true_parameters(const solvers::LiquidProperties& l = {}) {
  return {l.diffusivity(), l.absorption / l.heat_capacity()};
}

TEST(SpectralFunctionals, MatchTheProbesAndTheClosedFormEigenvalues) {
  auto model = spectral(small_domain(), 0.6e-3);
  const std::size_t m = model->modes().size();
  std::mt19937 rng(7);
  std::normal_distribution<double> normal;
  std::vector<double> a(m);
  for (double& v : a) v = normal(rng);
  std::vector<double> c(m), cx(m), cy(m);
  for (const Vec2& x : {Vec2(1.1e-3, 2.3e-3), Vec2(0.1e-3, 0.2e-3), Vec2(5.95e-3, 4.7e-3), Vec2(3e-3, 2.4e-3)}) {
    model->value_functional(x, c);
    model->gradient_functional(x, cx, cy);
    double v = 0.0, gx = 0.0, gy = 0.0;
    for (std::size_t i = 0; i < m; ++i) v += c[i] * a[i], gx += cx[i] * a[i], gy += cy[i] * a[i];
    const Vec2 g = model->gradient_of_modes(a, x);
    EXPECT_NEAR(v, model->value_of_modes(a, x), 1e-12 * (1.0 + std::abs(v)) * 1e3);
    EXPECT_NEAR(gx, g.x(), 1e-12 * g.norm() + 1e-6);
    EXPECT_NEAR(gy, g.y(), 1e-12 * g.norm() + 1e-6);
  }
  // lambda_pq = lambda_p + lambda_q, lambda_p = 6 (1 - cos t) / (h^2 (2 + cos t)), t = pi p / n.
  const auto lambda = model->eigenvalues();
  const double h = 0.6e-3;
  auto one = [&](std::size_t p, std::size_t n) {
    const double t = std::numbers::pi * double(p) / double(n);
    return 6.0 * (1.0 - std::cos(t)) / (h * h * (2.0 + std::cos(t)));
  };
  for (std::size_t q = 0; q < model->modes_y(); ++q)
    for (std::size_t p = 0; p < model->modes_x(); ++p)
      EXPECT_NEAR(lambda[q * model->modes_x() + p], one(p + 1, 10) + one(q + 1, 8), 1e-9 * lambda.back());
}

TEST(ModalFactors, DerivativesMatchFiniteDifferences) {
  for (auto rule : {solvers::ModalStep::kCrankNicolson, solvers::ModalStep::kExponential})
    for (double lambda : {1e5, 3e7, 4e8}) {
      const double alpha = 1.44e-7, dt = 0.0125, d = 1e-6 * alpha;
      const auto f = modal_factors(rule, alpha, lambda, dt);
      const auto up = modal_factors(rule, alpha + d, lambda, dt), dn = modal_factors(rule, alpha - d, lambda, dt);
      EXPECT_NEAR(f.decay_alpha, (up.decay - dn.decay) / (2 * d), 1e-6 * std::abs(f.decay_alpha) + 1e-9);
      EXPECT_NEAR(f.gain_alpha, (up.gain - dn.gain) / (2 * d), 1e-6 * std::abs(f.gain_alpha) + 1e-9 * dt / alpha);
    }
}

TEST(Kernels, ModalPredictionAndLowRankJosephMatchDenseProducts) {
  const int m = 37, r = 3;
  std::mt19937 rng(3);
  std::normal_distribution<double> normal;
  auto random = [&](int rows, int cols) {
    MatrixXd x(rows, cols);
    for (int j = 0; j < cols; ++j)
      for (int i = 0; i < rows; ++i) x(i, j) = normal(rng);
    return x;
  };
  const MatrixXd B = random(m, m);
  const MatrixXd P0 = B * B.transpose() + MatrixXd::Identity(m, m);
  VectorXd t(m), n(m);
  for (int i = 0; i < m; ++i) t[i] = std::exp(-0.1 * i), n[i] = 0.01 * (1 + i);
  const MatrixXd Ct = random(m, r);
  // Dense reference: A P A^T + Q with A = diag(t), Q = diag(n).
  const MatrixXd prior = dense_covariance_predict(t.asDiagonal(), P0, n.asDiagonal());
  MatrixXd P = P0, U(m, r);
  modal_covariance_predict(P, t, n, Ct, U);
  const MatrixXd full = P.selfadjointView<Eigen::Lower>();
  EXPECT_LE((full - prior).norm(), 1e-13 * prior.norm());
  EXPECT_LE((U - prior * Ct).norm(), 1e-13 * (prior * Ct).norm());
  // Joseph with the optimal gain: equals P - U S^-1 U^T; with any gain: the dense Joseph product.
  const MatrixXd Rm = 0.5 * MatrixXd::Identity(r, r) + 0.1 * MatrixXd::Ones(r, r);
  const MatrixXd S = Ct.transpose() * U + Rm;
  const MatrixXd K = U * S.inverse();
  for (const MatrixXd& gain : {K, MatrixXd(K + 0.05 * random(m, r))}) {
    MatrixXd Pj = P, L, G;
    low_rank_joseph_update(Pj, U, gain, Ct, Rm, &L, &G);
    const MatrixXd got = Pj.selfadjointView<Eigen::Lower>();
    const MatrixXd want = dense_joseph_update(prior, gain, Ct.transpose(), Rm);
    EXPECT_LE((got - want).norm(), 1e-12 * want.norm());
  }
  MatrixXd Pj = P, L, G;
  low_rank_joseph_update(Pj, U, K, Ct, Rm, &L, &G);
  const MatrixXd closed = prior - U * S.inverse() * U.transpose();
  EXPECT_LE((MatrixXd(Pj.selfadjointView<Eigen::Lower>()) - closed).norm(), 1e-12 * closed.norm());
}

// The nodal gradient rows of the FE mesh, probed with unit fields (independent
// of the filters' window logic).
MatrixXd nodal_gradient_rows(const solvers::RectMesh& mesh, const Vec2& x) {
  const std::size_t n = mesh.free_count();
  MatrixXd Ct(Eigen::Index(n), 2);
  std::vector<double> e(n, 0.0);
  for (std::size_t k = 0; k < n; ++k) {
    e[k] = 1.0;
    const Vec2 g = mesh.recovered_gradient_at(e, x);
    e[k] = 0.0;
    Ct(Eigen::Index(k), 0) = g.x();
    Ct(Eigen::Index(k), 1) = g.y();
  }
  return Ct;
}

// The modal filter's P^- (mapped to the gradient at a few points) equals the
// dense FE recursion P = A P A^T + Q, A = (Mbar + dt/2 a Kbar)^-1 (Mbar - dt/2 a Kbar),
// Q = q dt Mbar^-1, P0 = s^2 Mbar^-1, built here from the assembled matrices.
TEST(LiquidDual, ModalCovarianceEqualsDenseFeRecursion) {
  auto basis = spectral(small_domain(), 0.6e-3);
  const auto& mesh = basis->mesh();
  const double alpha = 1.44e-7, dt = 0.05, q = 2.0e-6, sigma = 1e-3;
  LiquidDualOptions o;
  o.process_noise = q;
  LiquidPrior prior{{alpha, 1.7e-5}, {1e-8, 1e-6}, sigma};
  std::string error;
  auto filter = LiquidDualEstimator::CreateModal(*basis, o, prior, &error);
  ASSERT_TRUE(filter) << error;
  const MatrixXd M = MatrixXd(mesh.mass()), K = MatrixXd(mesh.stiffness());
  const MatrixXd Minv = M.inverse();
  const MatrixXd A = (M + 0.5 * dt * alpha * K).inverse() * (M - 0.5 * dt * alpha * K);
  MatrixXd P = sigma * sigma * Minv;
  for (int k = 0; k < 7; ++k) {
    filter->predict(dt, Vec2(3e-3, 2e-3), Vec2(3.2e-3, 2e-3), 0.1, 0.1);
    P = A * P * A.transpose() + q * dt * Minv;
  }
  for (const Vec2& x : {Vec2(1.3e-3, 2.1e-3), Vec2(4.4e-3, 3.9e-3)}) {
    const MatrixXd Ct = nodal_gradient_rows(mesh, x);
    const MatrixXd want = Ct.transpose() * P * Ct;
    const Eigen::Matrix2d got = filter->gradient_covariance(x);
    EXPECT_LE((got - want).norm(), 1e-9 * want.norm()) << got << "\n vs \n" << want;
  }
}

// Drives both filters with the same inputs and measurements.
struct Drive {
  double dt = 0.025;
  int substeps = 5;  // 8 frames/s
  Vec2 laser(double t) const {
    return Vec2(3e-3 + 1.5e-3 * std::cos(0.8 * t), 2.4e-3 + 1.2e-3 * std::sin(0.8 * t));
  }
  Vec2 droplet(double t) const { return Vec2(3e-3 + 0.5e-3 * std::sin(0.3 * t), 2.4e-3); }
};

TEST(LiquidDual, ModalAndDenseNodalFiltersAgree) {
  auto basis = spectral(small_domain(), 0.6e-3);
  LiquidDualOptions o;
  o.process_noise = 1e-7;
  LiquidPrior prior{{1.2 * 1.4377e-7, 0.8 * 1.694e-5}, {0.4e-7, 0.5e-5}, 1e-4};
  std::string error;
  auto modal = LiquidDualEstimator::CreateModal(*basis, o, prior, &error);
  ASSERT_TRUE(modal) << error;
  solvers::FeOptions fe;
  fe.element_size = 0.6e-3;
  auto nodal = LiquidDualEstimator::CreateNodal(solvers::LaserBeam{}, small_domain(), fe, o, prior, &error);
  ASSERT_TRUE(nodal) << error;
  auto truth = spectral(small_domain(), 0.6e-3);
  Drive drive;
  std::mt19937 rng(11);
  std::normal_distribution<double> normal;
  double t = 0.0;
  for (int frame = 0; frame < 40; ++frame) {
    for (int s = 0; s < drive.substeps; ++s) {
      const Vec2 from = drive.laser(t), to = drive.laser(t + drive.dt);
      truth->step(drive.dt, from, to, 0.3, 0.3);
      EXPECT_EQ(modal->predict(drive.dt, from, to, 0.3, 0.3), StepStatus::kOk);
      EXPECT_EQ(nodal->predict(drive.dt, from, to, 0.3, 0.3), StepStatus::kOk);
      t += drive.dt;
    }
    LiquidMeasurement z;
    z.droplet = drive.droplet(t);
    z.gradient = truth->gradient_at(z.droplet) + Vec2(normal(rng), normal(rng));
    z.gradient_covariance = Eigen::Matrix2d::Identity();
    z.sensors = {Vec2(1e-3, 1e-3)};
    z.temperatures = {frame % 3 == 0 ? truth->temperature_at(z.sensors[0]) + 0.01 * normal(rng) : NAN};
    z.temperature_variance = 1e-4;
    const auto& a = modal->update(z);
    const auto& b = nodal->update(z);
    ASSERT_EQ(a.status, StepStatus::kOk) << a.message;
    ASSERT_EQ(b.status, StepStatus::kOk) << b.message;
    EXPECT_NEAR(a.innovation.nis, b.innovation.nis, 1e-6 * (1 + b.innovation.nis));
  }
  for (const Vec2& x : {Vec2(1.3e-3, 2.1e-3), Vec2(3.1e-3, 2.5e-3)}) {
    const Vec2 gm = modal->gradient_at(x), gn = nodal->gradient_at(x);
    EXPECT_LE((gm - gn).norm(), 1e-7 * gn.norm()) << gm.transpose() << " vs " << gn.transpose();
    EXPECT_NEAR(modal->temperature_at(x), nodal->temperature_at(x), 1e-7 * std::abs(nodal->temperature_at(x)));
    const Eigen::Matrix2d cm = modal->gradient_covariance(x), cn = nodal->gradient_covariance(x);
    EXPECT_LE((cm - cn).norm(), 1e-7 * cn.norm());
  }
  EXPECT_LE(((modal->parameters() - nodal->parameters()).array() / nodal->parameters().array()).abs().maxCoeff(), 1e-7);
  EXPECT_LE((modal->parameter_covariance() - nodal->parameter_covariance()).norm(),
            1e-6 * nodal->parameter_covariance().norm());
}

TEST(LiquidDual, ModalMeanIsTheSpectralModelsStep) {
  for (auto rule : {solvers::ModalStep::kCrankNicolson, solvers::ModalStep::kExponential}) {
    auto truth = spectral(small_domain(), 0.6e-3, 0, 0, rule);
    LiquidPrior prior{true_parameters(), {1e-8, 1e-6}, 0.0};
    std::string error;
    auto filter = LiquidDualEstimator::CreateModal(*truth, {}, prior, &error);
    Drive drive;
    double t = 0.0;
    for (int k = 0; k < 50; ++k, t += drive.dt) {
      truth->step(drive.dt, drive.laser(t), drive.laser(t + drive.dt), 0.2, 0.25);
      filter->predict(drive.dt, drive.laser(t), drive.laser(t + drive.dt), 0.2, 0.25);
    }
    const Vec2 x(2.2e-3, 2.9e-3);
    EXPECT_LE((filter->gradient_at(x) - truth->gradient_at(x)).norm(), 1e-12 * truth->gradient_at(x).norm());
  }
}

TEST(LiquidDual, RobustnessNaNMissingAndIndefiniteCovariance) {
  auto basis = spectral(small_domain(), 0.6e-3);
  LiquidPrior prior{true_parameters(), {1e-8, 1e-6}, 1e-3};
  std::string error;
  auto filter = LiquidDualEstimator::CreateModal(*basis, {}, prior, &error);
  ASSERT_TRUE(filter);
  EXPECT_EQ(filter->predict(0.01, Vec2(NAN, 0.0), Vec2(1e-3, 1e-3), 0.1, 0.1), StepStatus::kNonFinite);
  EXPECT_EQ(filter->predict(0.01, Vec2(1e-3, 1e-3), Vec2(1e-3, 1e-3), NAN, 0.1), StepStatus::kNonFinite);
  EXPECT_FALSE(filter->last().message.empty());
  ASSERT_EQ(filter->predict(0.01, Vec2(2e-3, 2e-3), Vec2(2e-3, 2e-3), 0.1, 0.1), StepStatus::kOk);
  const VectorXd before = filter->state();
  LiquidMeasurement z;
  z.droplet = Vec2(3e-3, 2e-3);
  // Missing (NaN gradient): prediction only.
  EXPECT_EQ(filter->update(z).status, StepStatus::kMissing);
  // NaN droplet position or R: a clear status, nothing changes.
  z.gradient = Vec2(0.1, 0.2);
  z.droplet = Vec2(NAN, 2e-3);
  EXPECT_EQ(filter->update(z).status, StepStatus::kNonFinite);
  z.droplet = Vec2(3e-3, 2e-3);
  z.gradient_covariance(0, 1) = z.gradient_covariance(1, 0) = NAN;
  EXPECT_EQ(filter->update(z).status, StepStatus::kNonFinite);
  EXPECT_EQ(filter->state(), before);
  EXPECT_TRUE(filter->state().allFinite());
  // An indefinite covariance is detected. Diagonal negative: the O(m) check.
  z.gradient_covariance = 1e-2 * Eigen::Matrix2d::Identity();
  const std::size_t n = filter->dimension();
  MatrixXd bad = 1e-6 * MatrixXd::Identity(Eigen::Index(n), Eigen::Index(n));
  bad(0, 0) = -1.0;
  filter->set_state_covariance(bad);
  const auto& refused = filter->update(z);
  EXPECT_EQ(refused.status, StepStatus::kNotPositiveDefinite) << refused.message;
  EXPECT_FALSE(refused.message.empty());
  EXPECT_TRUE(filter->parameters().allFinite());
  // Positive diagonal but indefinite: the LLT check (full_check_every = 1) refuses or repairs.
  for (auto policy : {CovariancePolicy::kRefuse, CovariancePolicy::kRepair}) {
    LiquidDualOptions o;
    o.full_check_every = 1;
    o.covariance_policy = policy;
    auto f = LiquidDualEstimator::CreateModal(*basis, o, prior, &error);
    MatrixXd indefinite = 1e-6 * MatrixXd::Identity(Eigen::Index(n), Eigen::Index(n));
    indefinite(n - 1, n - 2) = indefinite(n - 2, n - 1) = 1.001e-6;  // a 2x2 minor < 0: eigenvalue -1e-9
    f->set_state_covariance(indefinite);
    const auto& s = f->update(z);
    if (policy == CovariancePolicy::kRefuse) {
      EXPECT_EQ(s.status, StepStatus::kNotPositiveDefinite) << s.message;
      EXPECT_EQ(f->state_covariance()(Eigen::Index(n) - 1, Eigen::Index(n) - 2), 1.001e-6);
    } else {
      EXPECT_EQ(s.status, StepStatus::kRepaired) << s.message;
      EXPECT_EQ(Eigen::LLT<MatrixXd>(f->state_covariance()).info(), Eigen::Success);
    }
  }
  // A bad prior is refused at creation.
  LiquidPrior negative = prior;
  negative.parameters[kDiffusivity] = -1.0;
  EXPECT_FALSE(LiquidDualEstimator::CreateModal(*basis, {}, negative, &error));
  EXPECT_FALSE(error.empty());
}

// Monte Carlo: truth = the real SpectralThermalModel with the true liquid,
// the filter starts from wrong parameters; each parameter's final estimate
// must lie within its reported 2 sigma in >= 90 % of the runs.
struct Coverage {
  int inside[2];
  double bias[2];
};

Coverage monte_carlo(ParameterSensitivity sensitivity) {
  const solvers::Box domain{Vec2(0.0, 0.0), Vec2(16e-3, 12e-3)};
  const double h = 1e-3;
  const std::size_t px = 12, py = 9;  // truncated: truth and filter keep the same modes
  auto truth0 = spectral(domain, h, px, py);
  const Eigen::Vector2d p_true = true_parameters();
  const double sigma_g = 2.0;  // K/m, the droplet filter's gradient noise
  const int runs = 100, frames = 160, substeps = 5;
  const double dt = 0.025;      // 8 frames/s
  const double power = 0.42;    // W, Tab. 3.1
  LiquidDualOptions o;
  o.process_noise = 1e-9;
  o.sensitivity = sensitivity;
  std::mt19937 rng(2024);
  std::normal_distribution<double> normal;
  std::uniform_real_distribution<double> uniform(-1.0, 1.0);
  int inside[2] = {0, 0}, nees_count = 0;
  double nees_sum = 0.0, bias[2] = {0, 0}, max_gradient = 0.0, min_gradient = 1e30, z2[2] = {0, 0};
  for (int run = 0; run < runs; ++run) {
    auto truth = spectral(domain, h, px, py);
    // Wrong start: up to +-30 % on each, prior sigma 30 % of the true value.
    LiquidPrior prior;
    prior.parameters = p_true.cwiseProduct(Eigen::Vector2d(1.0 + 0.3 * uniform(rng), 1.0 + 0.3 * uniform(rng)));
    prior.parameter_sigma = 0.3 * p_true;
    prior.state_sigma = 1e-6;
    std::string error;
    auto filter = LiquidDualEstimator::CreateModal(*truth0, o, prior, &error);
    EXPECT_TRUE(filter) << error;
    if (!filter) return {};
    const double phase = 6.283 * uniform(rng);
    auto laser = [&](double t) {
      return Vec2(8e-3 + 3e-3 * std::cos(0.9 * t + phase), 6e-3 + 2.5e-3 * std::sin(0.9 * t + phase));
    };
    double t = 0.0;
    for (int frame = 0; frame < frames; ++frame) {
      for (int s = 0; s < substeps; ++s, t += dt) {
        truth->step(dt, laser(t), laser(t + dt), power, power);
        filter->predict(dt, laser(t), laser(t + dt), power, power);
      }
      LiquidMeasurement z;
      z.droplet = Vec2(8e-3 + 1e-3 * std::sin(0.2 * t), 6e-3);
      const Vec2 g = truth->gradient_at(z.droplet);
      if (run == 0) max_gradient = std::max(max_gradient, g.norm()), min_gradient = std::min(min_gradient, g.norm());
      z.gradient = g + sigma_g * Vec2(normal(rng), normal(rng));
      z.gradient_covariance = sigma_g * sigma_g * Eigen::Matrix2d::Identity();
      const auto& summary = filter->update(z);
      EXPECT_EQ(summary.status, StepStatus::kOk) << summary.message;
    }
    const Eigen::Vector2d e = filter->parameters() - p_true;
    for (int i = 0; i < 2; ++i) {
      if (std::abs(e[i]) <= 2.0 * std::sqrt(filter->parameter_covariance()(i, i))) ++inside[i];
      bias[i] += e[i] / p_true[i] / runs;
      z2[i] += e[i] * e[i] / filter->parameter_covariance()(i, i) / runs;
    }
    // NEES of the modal state, dof = m.
    VectorXd ea = filter->state() - Eigen::Map<const VectorXd>(truth->modes().data(), Eigen::Index(truth->modes().size()));
    const MatrixXd P = filter->state_covariance();
    nees_sum += ea.dot(Eigen::LLT<MatrixXd>(P).solve(ea));
    ++nees_count;
  }
  std::printf("[liquid MC, %s] %d runs, %d frames: alpha within 2 sigma %d %%, beta/(rho c_p) %d %%; "
              "mean relative error alpha %+.3e, beta/(rho c_p) %+.3e; mean NEES %.1f (dof %zu); "
              "|grad w| at the droplet (run 0) %.3g..%.3g K/m\n",
              sensitivity == ParameterSensitivity::kOneStep ? "one-step (Alg. 5)" : "trajectory", runs,
              frames, inside[0], inside[1], bias[0], bias[1], nees_sum / nees_count, px * py,
              min_gradient, max_gradient);
  std::printf("[liquid MC] rms normalised parameter error: alpha %.2f, beta/(rho c_p) %.2f (1 if consistent)\n",
              std::sqrt(z2[0]), std::sqrt(z2[1]));
  return {{inside[0], inside[1]}, {bias[0], bias[1]}};
}

TEST(LiquidDual, MonteCarloRecoversParametersWithinTwoSigma) {
  const Coverage c = monte_carlo(ParameterSensitivity::kOneStep);
  EXPECT_GE(c.inside[0], 90);
  EXPECT_GE(c.inside[1], 90);
  EXPECT_LE(std::abs(c.bias[0]), 0.03);
  EXPECT_LE(std::abs(c.bias[1]), 0.03);
}

// The trajectory sensitivities: less bias; their coverage is printed (the
// separate filters' neglected cross-covariance makes it fall short of 90 %
// for beta/(rho c_p), see ParameterSensitivity).
TEST(LiquidDual, MonteCarloTrajectorySensitivities) {
  const Coverage c = monte_carlo(ParameterSensitivity::kTrajectory);
  EXPECT_GE(c.inside[0], 80);
  EXPECT_GE(c.inside[1], 75);
  EXPECT_LE(std::abs(c.bias[0]), 0.01);
  EXPECT_LE(std::abs(c.bias[1]), 0.01);
}

}  // namespace
}  // namespace marangoni::estimation
