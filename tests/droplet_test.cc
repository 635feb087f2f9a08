// The droplet (seed §2.4) against its steady states, time constant and
// closed-form trajectories; the integrators' observed orders.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "marangoni/solvers/droplet.h"
#include "test_util.h"

namespace ms = marangoni::solvers;
using ms::Vec2;
using std::numbers::pi;

namespace {

// Physical parameters of §2.4 and Tab. 3.2: R = 2.9 mm, sigma_T = -0.15 mN/(m K),
// mu = 0.8 mPa s, rho = 997 kg/m^3, epsilon = 0.2, c_x = 0.04, m = 830 * 20 uL.
constexpr double kR = 2.9e-3, kSigmaT = -0.15e-3, kMu = 0.8e-3, kRho = 997.0, kEps = 0.2,
                 kCx = 0.04, kMass = 830.0 * 20e-9;
constexpr double kC1 = -2.0 * pi / 5.0;  // (2.76) with mu' = mu, alpha' = alpha

ms::DropletState run(const ms::DropletParameters& p, ms::DropletIntegrator integ,
                     ms::DropletState s, double dt, double duration,
                     const std::function<Vec2(const Vec2&)>& field) {
  const long n = std::lround(duration / dt);
  for (long k = 0; k < n; ++k) s = ms::droplet_step(p, integ, s, dt, field(s.position), field);
  return s;
}

TEST(Droplet, LinearDragSettlesAtTheSteadyVelocity2_75) {
  // (2.74): b_D = c_1 R^2 sigma_T, c_D = 3 pi mu R.
  const ms::DropletParameters p{kMass, kC1 * kR * kR * kSigmaT, 3 * pi * kMu * kR, ms::DragLaw::kLinear};
  const Vec2 g(30.0, -40.0);  // K/m
  const auto field = [&](const Vec2&) { return g; };
  const Vec2 expected = kC1 * kR * kSigmaT / (3 * pi * kMu) * g;  // (2.75)
  const double tau = kMass / p.drag;
  const auto s = run(p, ms::DropletIntegrator::kHeun, {}, 1e-3, 40 * tau, field);
  EXPECT_LT((s.velocity - expected).norm(), 1e-9 * expected.norm());
  EXPECT_LT((ms::steady_velocity(p, g) - expected).norm(), 1e-12 * expected.norm());
  // and it matches (2.73) with the same assumptions: v = -2 R sigma_T g / (3 * 5 mu)
  EXPECT_LT((expected - (-2 * kR * kSigmaT / (3.0 * 5.0 * kMu)) * g).norm(), 1e-12 * expected.norm());
}

TEST(Droplet, QuadraticDragSettlesAtTheSteadyVelocity2_87) {
  // (2.86): b_D = c_1 R^2 sigma_T, c_D = rho c_x A / 2 with A = pi eps R^2.
  const double c1 = 2.0;  // any c_1 with c_1 sigma_T |g| > 0 along the force
  const ms::DropletParameters p{kMass, c1 * kR * kR * kSigmaT, 0.5 * kRho * kCx * pi * kEps * kR * kR,
                                ms::DragLaw::kQuadratic};
  const Vec2 g(-60.0, 80.0);
  const auto field = [&](const Vec2&) { return g; };
  // Steady state of (2.86): c_1 R^2 sigma_T g = (1/2) rho c_x pi eps R^2 |v| v, i.e.
  // |v| = sqrt(2 c_1 sigma_T |g| / (pi eps rho c_x)) along sigma_T c_1 g. The
  // seed's (2.87) prints 4 instead of 2 under the root (README errata).
  const double speed = std::sqrt(2 * std::abs(c1 * kSigmaT) * g.norm() / (pi * kEps * kRho * kCx));
  const Vec2 expected = speed * (c1 * kSigmaT * g).normalized();
  const auto s = run(p, ms::DropletIntegrator::kHeun, {}, 1e-3, 30.0, field);
  EXPECT_LT((s.velocity - expected).norm(), 1e-6 * speed);
  EXPECT_LT((ms::steady_velocity(p, g) - expected).norm(), 1e-12 * speed);
  const double printed = std::sqrt(4 * std::abs(c1 * kSigmaT) * g.norm() / (pi * kEps * kRho * kCx));
  EXPECT_NEAR(printed / speed, std::sqrt(2.0), 1e-12);
}

TEST(Droplet, LinearDragTimeConstantIsMassOverDrag) {
  const ms::DropletParameters p{kMass, kC1 * kR * kR * kSigmaT, 3 * pi * kMu * kR, ms::DragLaw::kLinear};
  const double tau = p.mass / p.drag;  // (2.77)
  // (2.78) with m = V rho: 0.9-2.0 s for V = 20-30 uL, R = 2-3 mm.
  EXPECT_NEAR(tau, 20e-9 * 830.0 / (3 * pi * kMu * kR), 1e-15);
  const Vec2 g(50.0, 0.0);
  const auto s = run(p, ms::DropletIntegrator::kHeun, {}, tau / 2000, tau, [&](const Vec2&) { return g; });
  EXPECT_NEAR(s.velocity.x() / ms::steady_velocity(p, g).x(), 1 - std::exp(-1.0), 1e-7);
}

// Quadratic drag, constant gradient, from rest: v = v_inf tanh(c v_inf t / m),
// x = (m / c) ln cosh(c v_inf t / m) along the force.
double tanh_error(ms::DropletIntegrator integ, double dt) {
  const ms::DropletParameters p{kMass, -7.5e-8, 1.0e-2, ms::DragLaw::kQuadratic};
  const Vec2 g(-0.6, -0.8);  // K/m: v_inf = 2.7 mm/s along (0.6, 0.8), c v_inf / m = 1.6 1/s
  const double T = 2.0;
  const auto s = run(p, integ, {}, dt, T, [&](const Vec2&) { return g; });
  const Vec2 dir = (p.thermal_gain * g).normalized();
  const double vinf = ms::steady_velocity(p, g).norm(), a = p.drag * vinf / p.mass;
  const Vec2 v = vinf * std::tanh(a * T) * dir;
  const Vec2 x = p.mass / p.drag * std::log(std::cosh(a * T)) * dir;
  return (s.position - x).norm() / x.norm() + (s.velocity - v).norm() / v.norm();
}

// Linear drag in a linear field g = -kappa x: a damped oscillator,
// x(t) = exp(-gamma t)(x0 cos(w t) + (gamma x0 / w) sin(w t)), from rest.
double oscillator_error(ms::DropletIntegrator integ, double dt) {
  const ms::DropletParameters p{1.66e-5, 2e-9, 1.0e-5, ms::DragLaw::kLinear};
  const double kappa = 5e4;  // K/m^2
  const Vec2 x0(2e-3, -1e-3);
  const double T = 3.0, gamma = p.drag / (2 * p.mass);
  const double w = std::sqrt(p.thermal_gain * kappa / p.mass - gamma * gamma);
  const auto s = run(p, integ, {x0, Vec2::Zero()}, dt, T, [&](const Vec2& x) { return Vec2(-kappa * x); });
  const double e = std::exp(-gamma * T);
  const Vec2 x = e * (std::cos(w * T) + gamma / w * std::sin(w * T)) * x0;
  return (s.position - x).norm() / x0.norm();
}

struct OrderCase {
  ms::DropletIntegrator integrator;
  const char* name;
  double tanh_order;
  double oscillator_order;
};

class DropletOrder : public ::testing::TestWithParam<OrderCase> {};

TEST_P(DropletOrder, StepHalvingShowsTheExpectedOrder) {
  const OrderCase c = GetParam();
  const double t1 = tanh_error(c.integrator, 0.04), t2 = tanh_error(c.integrator, 0.02),
               t3 = tanh_error(c.integrator, 0.01);
  EXPECT_NEAR(marangoni::testing::observed_order(t2, t3), c.tanh_order, 0.15) << t1 << " " << t2 << " " << t3;
  const double o1 = oscillator_error(c.integrator, 0.01), o2 = oscillator_error(c.integrator, 0.005),
               o3 = oscillator_error(c.integrator, 0.0025);
  EXPECT_NEAR(marangoni::testing::observed_order(o2, o3), c.oscillator_order, 0.15) << o1 << " " << o2 << " " << o3;
}

INSTANTIATE_TEST_SUITE_P(
    Integrators, DropletOrder,
    ::testing::Values(OrderCase{ms::DropletIntegrator::kEuler, "euler", 1.0, 1.0},
                      OrderCase{ms::DropletIntegrator::kHeun, "heun", 2.0, 2.0},
                      OrderCase{ms::DropletIntegrator::kTrapezoid, "trapezoid", 2.0, 2.0},
                      // (3.35) as printed: frozen |v| (quadratic drag) and the gradient at
                      // the old position (a field that varies in space) cost an order.
                      OrderCase{ms::DropletIntegrator::kTrapezoidSeed, "trapezoid_seed", 1.0, 1.0}),
    [](const auto& param_info) { return std::string(param_info.param.name); });

}  // namespace
