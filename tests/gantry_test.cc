// The gantry (seed §2.1, §4.4-4.5) against its closed forms and its own inverse.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "marangoni/solvers/gantry.h"
#include "test_util.h"

namespace ms = marangoni::solvers;
using ms::Vec2;

namespace {

const ms::GantryParameters kTab41{};  // m_L = 1, c_L = 2, b_L = 10, i_max = 1, v_max = 0.5

// Velocity and position after a current step i applied at t = 0 from rest:
//   v(t) = (b i / c)(1 - exp(-c t / m)),  x(t) = (b i / c)(t - (m / c)(1 - exp(-c t / m))).
std::pair<double, double> step_response(const ms::GantryParameters& p, double i, double t) {
  const double vinf = p.gain * i / p.friction, tau = p.mass / p.friction;
  return {vinf * (1 - std::exp(-t / tau)), vinf * (t - tau * (1 - std::exp(-t / tau)))};
}

double step_error(double dt) {
  ms::GantryState s;
  const Vec2 i(0.3, -0.7);
  s.current = i;  // the current is switched on at t = 0+
  const int n = static_cast<int>(std::lround(2.0 / dt));
  double worst = 0.0;
  for (int k = 1; k <= n; ++k) {
    s = ms::gantry_step(kTab41, s, i, dt);
    for (int a = 0; a < 2; ++a) {
      const auto [v, x] = step_response(kTab41, i[a], k * dt);
      worst = std::max({worst, std::abs(s.velocity[a] - v), std::abs(s.position[a] - x)});
    }
  }
  return worst;
}

TEST(Gantry, StepResponseMatchesTheFirstOrderClosedFormAtOrderTwo) {
  const double e1 = step_error(0.02), e2 = step_error(0.01), e3 = step_error(0.005);
  EXPECT_LT(e3, 2e-5);  // m/s and m over 2 s (x reaches 8 m at i = 0.7 A)
  EXPECT_NEAR(marangoni::testing::observed_order(e1, e2), 2.0, 0.1);
  EXPECT_NEAR(marangoni::testing::observed_order(e2, e3), 2.0, 0.1);
}

std::vector<Vec2> smooth_path(double dt, double duration) {
  std::vector<Vec2> path;
  for (int k = 0; k * dt <= duration + 1e-12; ++k) {
    const double t = k * dt;
    path.emplace_back(5e-3 * std::sin(1.3 * t) + 1e-3 * t, 3e-3 * (1 - std::cos(0.9 * t)));
  }
  return path;
}

// Feeding currents back through (4.43) from the path's first sample.
std::vector<Vec2> replay(const ms::GantryParameters& p, const std::vector<Vec2>& path,
                         const ms::GantryInputs& in, double dt) {
  ms::GantryState s{path[0], in.velocity[0], in.current[0]};
  std::vector<Vec2> out{s.position};
  for (std::size_t k = 1; k < path.size(); ++k) {
    s = ms::gantry_step(p, s, in.current[k], dt);
    out.push_back(s.position);
  }
  return out;
}

TEST(Gantry, TrapezoidInverseDynamicsReproducesThePathToRounding) {
  const double dt = 0.01;
  const auto path = smooth_path(dt, 5.0);
  const Vec2 v0(5e-3 * 1.3 + 1e-3, 0.0);
  const auto in = ms::inverse_dynamics_trapezoid(kTab41, path, dt, v0, Vec2(0.1, 0.0));
  const auto back = replay(kTab41, path, in, dt);
  for (std::size_t k = 0; k < path.size(); ++k) EXPECT_LT((back[k] - path[k]).norm(), 1e-15);
}

// The seed's (4.40)-(4.41) finite-difference inverse is only consistent: fed
// back through (4.43) it reproduces a smooth path with an error that falls
// with dt (order about 1).
double fd_replay_error(double dt) {
  const auto path = smooth_path(dt, 2.0);
  const auto in = ms::inverse_dynamics_finite_difference(kTab41, path, dt);
  const auto back = replay(kTab41, path, in, dt);
  double worst = 0.0;
  for (std::size_t k = 0; k < path.size(); ++k) worst = std::max(worst, (back[k] - path[k]).norm());
  return worst;
}

TEST(Gantry, SeedFiniteDifferenceInverseDynamicsConvergesToThePath) {
  const double e1 = fd_replay_error(0.004), e2 = fd_replay_error(0.002), e3 = fd_replay_error(0.001);
  EXPECT_LT(e3, 2e-5);
  EXPECT_GT(marangoni::testing::observed_order(e1, e2), 0.8);
  EXPECT_GT(marangoni::testing::observed_order(e2, e3), 0.8);
}

TEST(Gantry, EveryOneStepPositionLiesInTheReachableBox) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int n = 0; n < 200; ++n) {
    const ms::GantryState s{Vec2(u(rng), u(rng)) * 1e-2, Vec2(u(rng), u(rng)) * 0.1,
                            Vec2(u(rng), u(rng)) * kTab41.max_current};
    const double dt = 0.005 + 0.05 * (u(rng) + 1);
    const ms::Box box = ms::reachable_box(kTab41, s, dt);
    for (int m = 0; m < 50; ++m) {
      const Vec2 i = Vec2(u(rng), u(rng)) * kTab41.max_current;
      const Vec2 x = ms::gantry_step(kTab41, s, i, dt).position;
      EXPECT_TRUE((x.array() >= box.lower.array() - 1e-15).all() &&
                  (x.array() <= box.upper.array() + 1e-15).all());
    }
    // The corners are the steps at -i_max and +i_max.
    const Vec2 imax = Vec2::Constant(kTab41.max_current);
    EXPECT_EQ(ms::gantry_step(kTab41, s, imax, dt).position, box.upper);
    EXPECT_EQ(ms::gantry_step(kTab41, s, -imax, dt).position, box.lower);
  }
}

TEST(Gantry, PControlReachesTheTargetVelocityOrSaturates) {
  const double dt = 0.01;
  ms::GantryState s{Vec2(1e-3, 2e-3), Vec2(1e-3, -2e-3), Vec2(0.05, -0.02)};
  // A target 10 um away asks v* = 1 mm/s: unsaturated, (4.57) makes v_k = v* exactly.
  const Vec2 target = s.position + Vec2(1e-5, -0.5e-5);
  const Vec2 i = ms::p_control_current(kTab41, s, target, dt);
  ASSERT_LT(i.cwiseAbs().maxCoeff(), kTab41.max_current);
  const Vec2 v = ms::gantry_step(kTab41, s, i, dt).velocity;
  EXPECT_NEAR((v - (target - s.position) / dt).norm(), 0.0, 1e-15);
  // A far target saturates at i_max.
  const Vec2 far = ms::p_control_current(kTab41, s, Vec2(0.5, -0.5), dt);
  EXPECT_DOUBLE_EQ(far.x(), kTab41.max_current);
  EXPECT_DOUBLE_EQ(far.y(), -kTab41.max_current);
}

}  // namespace
