// The minimum-time OCP (seed §4.3, App. B): every number checked here comes
// from somewhere other than the code under test: central differences of the
// constraints, a convergence order, the plant's own models (solvers::), the
// pulse-sum kernel summed by brute force, SciPy (tests/ocp_steady_reference.py).
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "marangoni/kernels/pulse_kernels.h"
#include "marangoni/ocp/min_time.h"
#include "marangoni/ocp/solve.h"
#include "marangoni/ocp/trajectory.h"

namespace marangoni::ocp {
namespace {

// Paper Tab. I (scenarios/paper_tab1_line.toml): the laser 1 mm behind the droplet.
Problem paper_problem(int nodes, Scheme scheme, FinalVelocity final_velocity) {
  Problem p;
  p.liquid.density = 997.0;
  p.liquid.specific_heat = 4186.0;
  p.liquid.conductivity = 0.609;
  p.liquid.thickness = 1e-3;
  p.liquid.absorption = 0.06;
  p.beam_radius = 0.5e-3;
  p.power = 0.5;
  p.droplet.mass = 3.351e-5;
  p.droplet.thermal_gain = -1.44e-9;
  p.droplet.drag = 7.976e-4;
  p.gantry.mass = 1.0;
  p.gantry.friction = 10.0;
  p.gantry.gain = 10.0;
  p.gantry.max_current = 1.0;
  p.gantry.max_speed = 0.5;
  p.initial.setZero();
  p.initial.segment<2>(kDropletPosition) = Vec2(1e-3, 0.0);
  p.target = Vec2(3e-3, 0.0);
  p.final_velocity = final_velocity;
  p.domain.lower = Vec2(-5e-3, -5e-3);
  p.domain.upper = Vec2(10e-3, 5e-3);
  p.nodes = nodes;
  p.scheme = scheme;
  return p;
}

// A random point of the NLP near a physical trajectory: lasers 0.2-2 mm from
// the droplets (where the gradient and its derivatives are large), velocities
// and currents of both signs.
Eigen::VectorXd random_point(const Transcription& t, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  const Layout& layout = t.layout();
  Eigen::VectorXd x(t.variables());
  x[0] = 3.0 + 2.0 * unit(rng);
  for (int k = 0; k <= layout.nodes; ++k) {
    const int o = layout.state(k);
    const Vec2 xd(1e-3 + 1e-3 * unit(rng), 0.5e-3 * unit(rng));
    x.segment<2>(o + kDropletPosition) = xd;
    x.segment<2>(o + kDropletVelocity) = Vec2(1e-3 * unit(rng), 1e-3 * unit(rng));
    x.segment<2>(o + kLaserPosition) = xd + Vec2(1e-3 * unit(rng), 1e-3 * unit(rng));
    x.segment<2>(o + kLaserVelocity) = Vec2(2e-3 * unit(rng), 2e-3 * unit(rng));
    x.segment<2>(layout.control(k)) = Vec2(unit(rng), unit(rng));
  }
  return x;
}

struct DerivativeCase {
  Scheme scheme;
  FinalVelocity final_velocity;
  double travel = 0.0;  // max_laser_travel, m
};

class OcpDerivatives : public ::testing::TestWithParam<DerivativeCase> {};

// App. B's analytic Jacobian against central differences of (4.23) at random
// points, entry by entry on the scaled NLP (what IPOPT sees): relative error
// |a - f| / max(|a|, |f|, 1e-8 max|J|) <= 1e-6.
TEST_P(OcpDerivatives, AnalyticJacobianMatchesCentralDifferences) {
  const DerivativeCase c = GetParam();
  Problem problem = paper_problem(12, c.scheme, c.final_velocity);
  problem.max_laser_travel = c.travel;
  const Transcription t(problem);
  std::mt19937_64 rng(42);
  const Eigen::VectorXd xs = t.variable_scale(), gs = t.constraint_scale();
  std::vector<int> rows, cols;
  t.jacobian_structure(&rows, &cols);
  double worst = 0.0;
  for (int trial = 0; trial < 5; ++trial) {
    const Eigen::VectorXd x = random_point(t, rng);
    std::vector<double> analytic, fd;
    t.jacobian_values(x, &analytic);
    t.jacobian_values_finite_difference(x, &fd, 1e-5);
    ASSERT_EQ(analytic.size(), rows.size());
    ASSERT_EQ(fd.size(), rows.size());
    double scale = 0.0;
    for (std::size_t e = 0; e < rows.size(); ++e)
      scale = std::max(scale, std::abs(fd[e]) * xs[cols[e]] / gs[rows[e]]);
    for (std::size_t e = 0; e < rows.size(); ++e) {
      const double a = analytic[e] * xs[cols[e]] / gs[rows[e]];
      const double f = fd[e] * xs[cols[e]] / gs[rows[e]];
      const double err = std::abs(a - f) / std::max({std::abs(a), std::abs(f), 1e-8 * scale});
      worst = std::max(worst, err);
    }
    // The structure covers every nonzero: the dense Jacobian by differences of
    // whole columns has nothing outside it.
    if (trial == 0) {
      Eigen::MatrixXd covered = t.dense_jacobian(std::vector<double>(rows.size(), 1.0));
      Eigen::VectorXd xp = x, gp, gm;
      for (int j = 0; j < t.variables(); ++j) {
        const double h = 1e-6 * std::max(std::abs(x[j]), xs[j]);
        xp[j] = x[j] + h;
        t.constraints(xp, &gp);
        xp[j] = x[j] - h;
        t.constraints(xp, &gm);
        xp[j] = x[j];
        for (int i = 0; i < t.constraints(); ++i)
          if (covered(i, j) == 0.0) {
            ASSERT_EQ(gp[i] - gm[i], 0.0) << "row " << i << " col " << j;
          }
      }
    }
  }
  RecordProperty("max_relative_error", std::to_string(worst));
  std::printf("max relative error, analytic vs central differences: %.3g\n", worst);
  EXPECT_LE(worst, 1e-6);
}

INSTANTIATE_TEST_SUITE_P(
    Schemes, OcpDerivatives,
    ::testing::Values(DerivativeCase{Scheme::kEuler, FinalVelocity::kFree},
                      DerivativeCase{Scheme::kEuler, FinalVelocity::kZero},
                      DerivativeCase{Scheme::kTrapezoid, FinalVelocity::kFree},
                      DerivativeCase{Scheme::kTrapezoid, FinalVelocity::kZero},
                      DerivativeCase{Scheme::kTrapezoid, FinalVelocity::kZero, 0.5e-3}),
    [](const ::testing::TestParamInfo<DerivativeCase>& param_info) {
      return std::string(param_info.param.scheme == Scheme::kEuler ? "Euler" : "Trapezoid") +
             (param_info.param.final_velocity == FinalVelocity::kFree ? "Free" : "Zero") +
             (param_info.param.travel > 0.0 ? "Travel" : "");
    });

// Paper Eq. 27 against central differences of Eq. 25 (weights w_u, w_v = 1).
TEST(OcpObjective, GradientMatchesCentralDifferences) {
  Problem p = paper_problem(10, Scheme::kEuler, FinalVelocity::kFree);
  p.control_weight = 1.0;
  p.velocity_weight = 1.0;
  const Transcription t(p);
  std::mt19937_64 rng(7);
  const Eigen::VectorXd x = random_point(t, rng), xs = t.variable_scale();
  Eigen::VectorXd g;
  t.objective_gradient(x, &g);
  Eigen::VectorXd xp = x;
  for (int j = 0; j < t.variables(); ++j) {
    const double h = 1e-3 * std::max(std::abs(x[j]), xs[j]);  // (25) is quadratic: exact
    xp[j] = x[j] + h;
    const double fp = t.objective(xp);
    xp[j] = x[j] - h;
    const double fm = t.objective(xp);
    xp[j] = x[j];
    EXPECT_NEAR(g[j], (fp - fm) / (2 * h), 1e-7 * std::max(1.0, std::abs(g[j]))) << j;
  }
}

// (B.20)-(B.21): moving droplet and every laser position by the same vector
// leaves the gradient unchanged, so d g / d x_D = - sum_i d g / d x_L,i.
TEST(OcpDerivatives, TranslationInvarianceB21) {
  const Transcription t(paper_problem(15, Scheme::kTrapezoid, FinalVelocity::kFree));
  std::mt19937_64 rng(3);
  const Eigen::VectorXd x = random_point(t, rng);
  const NodeGradient g = t.node_gradient(x, 11);
  Eigen::Matrix2d sum = g.d_droplet;
  for (const auto& m : g.d_laser) sum += m;
  EXPECT_LE(sum.cwiseAbs().maxCoeff(), 1e-12 * g.d_droplet.cwiseAbs().maxCoeff());
}

// Smooth currents that swing the laser past the droplet: u(t) sampled at the
// nodes (Euler holds each sample, the trapezoid ramps between them).
std::vector<Vec2> smooth_controls(int nodes, double final_time) {
  std::vector<Vec2> u(std::size_t(nodes) + 1);
  for (int k = 0; k <= nodes; ++k) {
    const double s = double(k) / nodes;
    u[std::size_t(k)] = Vec2(0.004 * std::sin(2 * std::numbers::pi * s) + 0.003,
                             0.002 * std::cos(3 * std::numbers::pi * s));
    (void)final_time;
  }
  return u;
}

Vec2 final_droplet(const Problem& p, double final_time) {
  const Transcription t(p);
  const Eigen::VectorXd x = t.forward(final_time, smooth_controls(p.nodes, final_time));
  return x.segment<2>(t.layout().state(p.nodes) + kDropletPosition);
}

// The transcription's discrete dynamics: Euler (4.20) converges at order 1,
// the trapezoid with midpoint pulses at order 2 (observed orders between
// successive halvings of dt, against a trapezoid reference at N = 1280).
TEST(OcpDiscretisation, EulerFirstOrderTrapezoidSecondOrder) {
  const double T = 3.0;
  Problem p = paper_problem(1280, Scheme::kTrapezoid, FinalVelocity::kFree);
  p.initial.segment<2>(kLaserPosition) = Vec2(0.2e-3, 0.1e-3);
  const Vec2 reference = final_droplet(p, T);
  const Vec2 start = p.initial.segment<2>(kDropletPosition);
  ASSERT_GT((reference - start).norm(), 0.2e-3)
      << "the droplet must move for the test to mean much";
  for (Scheme scheme : {Scheme::kEuler, Scheme::kTrapezoid}) {
    std::vector<double> errors;
    for (int n : {20, 40, 80, 160}) {
      Problem q = p;
      q.nodes = n;
      q.scheme = scheme;
      errors.push_back((final_droplet(q, T) - reference).norm());
    }
    const double expected = scheme == Scheme::kEuler ? 1.0 : 2.0;
    for (std::size_t i = 1; i < errors.size(); ++i) {
      const double order = std::log2(errors[i - 1] / errors[i]);
      std::printf("%s N=%d error %.3e m order %.2f\n",
                  scheme == Scheme::kEuler ? "euler" : "trapezoid", 20 << i, errors[i], order);
      EXPECT_NEAR(order, expected, 0.25);
    }
  }
}

// The transcription (trapezoid, N = 160) against the plant's own models
// stepped 8 times finer (solvers::gantry_step, PulseSumModel, droplet_step
// with Heun): the same continuous dynamics by different code.
TEST(OcpDiscretisation, TranscriptionAgreesWithPlantModels) {
  const double T = 3.0;
  Problem p = paper_problem(160, Scheme::kTrapezoid, FinalVelocity::kFree);
  p.initial.segment<2>(kLaserPosition) = Vec2(0.2e-3, 0.1e-3);
  const Transcription t(p);
  const Eigen::VectorXd x = t.forward(T, smooth_controls(p.nodes, T));
  const Resimulation r = resimulate(p, x, 8);
  for (int k : {40, 80, 160}) {
    const State chi = node_state(x, t.layout(), k);
    const Vec2 dx = r.droplet_position[std::size_t(k)] - chi.segment<2>(kDropletPosition);
    const Vec2 lx = r.laser_position[std::size_t(k)] - chi.segment<2>(kLaserPosition);
    EXPECT_LT(dx.norm(), 2e-7) << k;  // of about 1 mm travelled
    EXPECT_LT(lx.norm(), 1e-7) << k;  // the gantry, second order in the substep
  }
  // One substep: the gantry of (4.43) is the transcription's trapezoid exactly.
  const Resimulation one = resimulate(p, x, 1);
  for (int k = 0; k <= p.nodes; ++k) {
    const State chi = node_state(x, t.layout(), k);
    EXPECT_LT((one.laser_position[std::size_t(k)] - chi.segment<2>(kLaserPosition)).norm(), 1e-15)
        << k;
  }
}

// Paper Eq. 31 against SciPy's quad + brentq + bounded minimisation
// (tests/ocp_steady_reference.py, run once; its output is pasted here).
TEST(OcpSteadyPushing, OptimumMatchesScipy) {
  const Problem p = paper_problem(10, Scheme::kEuler, FinalVelocity::kFree);
  const SteadyPushing s = steady_pushing_optimum(p);
  std::printf("steady pushing: xi* = %.6e m, u* = %.6e m/s, g = %.6e K/m\n", s.offset, s.speed,
              s.gradient);
  EXPECT_NEAR(s.speed, 2.9869644860e-3, 1e-11);
  // The optimum is flat in xi (u varies as (xi - xi*)^2): xi* to 0.1 um.
  EXPECT_NEAR(s.offset, 7.431710e-5, 1e-7);
  // At xi = 0.5 mm (SciPy: 1.9028318540e-3 m/s).
  EXPECT_NEAR(steady_speed(p, 0.5e-3), 1.9028318540e-3, 1e-9);
}

// The quasi-steady gradient (30) against the pulse kernel summed by brute
// force over the ages of a laser that has moved at u for a long time.
TEST(OcpSteadyPushing, GradientMatchesBruteForcePulseSum) {
  const Problem p = paper_problem(10, Scheme::kEuler, FinalVelocity::kFree);
  kernels::PulseConstants c;
  c.diffusivity = p.liquid.diffusivity();
  c.heat_capacity = p.liquid.heat_capacity();
  c.absorption = p.liquid.absorption;
  c.beam_radius_squared = p.beam_radius * p.beam_radius;
  for (const auto& [xi, u] :
       {std::pair{0.1e-3, 3e-3}, std::pair{0.5e-3, 2e-3}, std::pair{1.5e-3, 1e-3}}) {
    // Midpoint rule over ages (j + 1/2) h, h = 0.5 ms, up to 400 s.
    const double h = 0.5e-3;
    const std::size_t n = std::size_t(400.0 / h);
    std::vector<double> xs(n), ys(n, 0.0), e(n, p.power * h), ts(n);
    for (std::size_t j = 0; j < n; ++j) {
      const double age = (double(j) + 0.5) * h;
      xs[j] = -u * age;
      ts[j] = -age;
    }
    const kernels::FieldSample f = kernels::pulse_sum_naive({xs, ys, e, ts}, c, 0.0, xi, 0.0);
    const double g = steady_gradient(p, xi, u);
    EXPECT_NEAR(g, f.gradient_x, 1e-4 * std::abs(f.gradient_x)) << xi << " " << u;
  }
}

// A small minimum-time solve (trapezoid after an Euler warm start, N = 40,
// free final velocity, 2 mm): IPOPT converges, meets the constraints to its
// tolerance, beats the guess, and the controls re-simulated by the plant's
// own models (10 substeps) bring the droplet to the target.
TEST(OcpSolve, FreeFinalVelocityConvergesAndResimulates) {
  Problem p = paper_problem(40, Scheme::kTrapezoid, FinalVelocity::kFree);
  // Guess: the laser 0.3 mm behind the droplet, accelerating at 0.1 mm/s^2 for 3.5 s
  // (the droplet gets to 2.8 mm of the 3 mm target).
  const double T_guess = 3.5;
  std::vector<Vec2> laser(std::size_t(p.nodes) + 1);
  for (int k = 0; k <= p.nodes; ++k) {
    const double t = T_guess * k / p.nodes;
    laser[std::size_t(k)] = Vec2(0.7e-3 + 0.5 * 1e-4 * t * t, 0.0);
  }
  p.initial.segment<2>(kLaserPosition) = laser[0];
  const Eigen::VectorXd guess = guess_from_laser_path(p, T_guess, laser);
  const SolveSummary s = solve(p, guess, SolverOptions{});
  std::printf("T = %.4f s (%s, %d iterations, Euler stage T = %.4f s, %.2f s, violation %.2e)\n",
              s.final_time, s.message.c_str(), s.iterations, s.warm_start_final_time, s.wall_time,
              s.constraint_violation);
  ASSERT_TRUE(s.converged()) << s.message;
  EXPECT_LE(s.constraint_violation, 1e-11);
  EXPECT_LT(s.final_time, T_guess);
  const Resimulation r = resimulate(p, s.x, 10);
  std::printf("re-simulated final position error %.3e m\n", r.final_position_error);
  EXPECT_LT(r.final_position_error, 0.01 * (p.target - p.initial.segment<2>(0)).norm());
  // The free-velocity optimum pushes all the way: the droplet arrives fast.
  EXPECT_GT(r.final_speed, 0.5e-3);
}

// validate(): every bad problem named, none accepted.
TEST(OcpProblem, ValidateRejectsBadInput) {
  const Problem good = paper_problem(10, Scheme::kEuler, FinalVelocity::kFree);
  EXPECT_EQ(validate(good), "");
  Problem p = good;
  p.target = Vec2(1.0, 0.0);
  EXPECT_NE(validate(p).find("target"), std::string::npos);
  p = good;
  p.min_final_time = 5.0;
  p.max_final_time = 1.0;
  EXPECT_NE(validate(p).find("final-time"), std::string::npos);
  p = good;
  p.nodes = 1;
  EXPECT_NE(validate(p), "");
  p = good;
  p.droplet.drag_law = solvers::DragLaw::kLinear;
  EXPECT_NE(validate(p), "");
}

}  // namespace
}  // namespace marangoni::ocp
