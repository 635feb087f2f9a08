// History compression: the error stays under its derived bound on random
// laser trajectories, the bound is not vacuous, merging conserves energy.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "marangoni/solvers/pulse_sum_model.h"

namespace ms = marangoni::solvers;
using ms::Vec2;

namespace {

const ms::LiquidProperties kWater{};
const ms::LaserBeam kBeam{1.02e-3};

// phi(u) = u exp(-2|u|^2) and the derivatives the bound needs, by central
// differences, sampled on [-3, 3]^2 (independently of the model's constants).
Vec2 phi(const Vec2& u) { return u * std::exp(-2.0 * u.squaredNorm()); }
template <class F>
Vec2 radial(const F& f, const Vec2& u, double h) {  // (u . grad) f
  return u.x() * (f(u + Vec2(h, 0)) - f(u - Vec2(h, 0))) / (2 * h) +
         u.y() * (f(u + Vec2(0, h)) - f(u - Vec2(0, h))) / (2 * h);
}

TEST(Compression, BoundConstantsAreTheSupsOfTheKernelDerivatives) {
  const double h = 1e-4;
  auto psi = [&](const Vec2& u) { return Vec2(-1.5 * phi(u) - 0.5 * radial(phi, u, h)); };
  auto chi = [&](const Vec2& u) { return Vec2(-2.5 * psi(u) - 0.5 * radial(psi, u, h)); };
  double c1 = 0, cyy = 0, cys = 0, css = 0;
  for (double a = -3; a <= 3; a += 0.02) {
    for (double b = -3; b <= 3; b += 0.02) {
      const Vec2 u(a, b);
      c1 = std::max(c1, phi(u).norm());
      css = std::max(css, chi(u).norm());
      for (double th = 0; th < M_PI; th += M_PI / 36) {
        const Vec2 e(std::cos(th), std::sin(th));
        cyy = std::max(cyy, ((phi(u + h * e) - 2 * phi(u) + phi(u - h * e)) / (h * h)).norm());
        cys = std::max(cys, ((psi(u + h * e) - psi(u - h * e)) / (2 * h)).norm());
      }
    }
  }
  const auto k = ms::PulseSumModel::bound_constants();
  EXPECT_NEAR(k.c1, c1, 1e-6);
  for (auto [used, sampled] : {std::pair{k.cyy, cyy}, {k.cys, cys}, {k.css, css}}) {
    EXPECT_GE(used, sampled);         // a bound
    EXPECT_LE(used, 1.05 * sampled);  // not a loose one
  }
}

// A random-walk laser at about `speed` for `duration` s, dt = 10 ms, 0.42 W.
Vec2 drive(std::uint64_t seed, double speed, double duration, std::vector<ms::PulseSumModel*> models) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> turn(0.0, 0.3);
  double heading = 0.0;
  Vec2 x(0, 0);
  const double dt = 0.01;
  for (long k = 0; k < std::lround(duration / dt); ++k) {
    heading += turn(rng);
    const Vec2 next = x + speed * dt * Vec2(std::cos(heading), std::sin(heading));
    for (auto* m : models) m->step(dt, x, next, 0.42, 0.42);
    x = next;
  }
  return x;  // the laser's last position
}

struct Trajectory {
  std::uint64_t seed;
  double speed;  // m/s
};

class CompressionError : public ::testing::TestWithParam<Trajectory> {};

TEST_P(CompressionError, StaysUnderItsBoundAtEveryProbe) {
  const Trajectory tr = GetParam();
  for (double tol : {1e-2, 1e-3}) {
    ms::PulseSumModel exact(kWater, kBeam);
    ms::PulseSumOptions o;
    o.compression_tolerance = tol;
    ms::PulseSumModel compressed(kWater, kBeam, o);
    const Vec2 laser = drive(tr.seed, tr.speed, 60.0, {&exact, &compressed});
    compressed.compress();
    // Relative error where a droplet would be: 2-5 mm from the laser.
    double at_droplet = 0.0;
    for (int i = 0; i < 16; ++i) {
      const double r = 2e-3 + 0.2e-3 * i, a = 0.7 * i;
      const Vec2 d = laser + r * Vec2(std::cos(a), std::sin(a));
      const Vec2 g = exact.gradient_at(d);
      at_droplet = std::max(at_droplet, (compressed.gradient_at(d) - g).norm() / g.norm());
    }
    const double bound = compressed.error_bound();
    EXPECT_LE(bound, tol * compressed.gradient_scale() * (1 + 1e-12));
    std::mt19937_64 rng(tr.seed + 1);
    std::uniform_real_distribution<double> u(-20e-3, 20e-3);
    double worst = 0.0;
    for (int i = 0; i < 400; ++i) {
      const Vec2 p(u(rng), u(rng));
      worst = std::max(worst, (compressed.gradient_at(p) - exact.gradient_at(p)).norm());
    }
    EXPECT_LE(worst, bound) << "tolerance " << tol;
    EXPECT_GT(worst, 0.0);
    // Merging conserves the energy (the exact sum's own rounding is ~1e-13 here).
    EXPECT_NEAR(compressed.emitted_energy(), exact.emitted_energy(), 1e-12 * exact.emitted_energy());
    std::printf("speed %.1f mm/s tol %.0e: %zu -> %zu terms (%.1fx), worst error %.3e K/m, "
                "bound %.3e K/m (tightness %.2e), at a droplet 2-5 mm away %.1e relative\n",
                1e3 * tr.speed, tol, exact.pulse_count(), compressed.pulse_count(),
                double(exact.pulse_count()) / double(compressed.pulse_count()), worst, bound,
                worst / bound, at_droplet);
  }
}

INSTANTIATE_TEST_SUITE_P(RandomTrajectories, CompressionError,
                         ::testing::Values(Trajectory{41, 0.0}, Trajectory{42, 0.5e-3},
                                           Trajectory{43, 2e-3}, Trajectory{44, 5e-3}),
                         [](const auto& param_info) {
                           return "speed_" + std::to_string(int(1e4 * param_info.param.speed)) + "e_4";
                         });

// 60 s at a fixed spot, dt = 10 ms: at least 20x fewer terms, the gradient at
// a droplet 3 mm away within 1e-3 relative.
TEST(Compression, FixedSpotSixtySecondsCompressesTwentyfold) {
  ms::PulseSumModel exact(kWater, kBeam);
  ms::PulseSumOptions o;
  o.compression_tolerance = 1e-3;
  ms::PulseSumModel compressed(kWater, kBeam, o);
  drive(7, 0.0, 60.0, {&exact, &compressed});
  compressed.compress();
  EXPECT_GE(double(exact.pulse_count()) / double(compressed.pulse_count()), 20.0);
  for (const Vec2& droplet : {Vec2(3e-3, 0), Vec2(1e-3, 1e-3), Vec2(0, -8e-3)}) {
    const Vec2 g = exact.gradient_at(droplet);
    EXPECT_LE((compressed.gradient_at(droplet) - g).norm(), 1e-3 * g.norm());
  }
}

TEST(Compression, MergingTwoPulsesKeepsEnergyCentroidAndMeanTime) {
  ms::PulseSumOptions o;
  o.compression_tolerance = 0.05;
  ms::PulseSumModel m(kWater, kBeam, o);
  m.add_pulse(Vec2(1e-3, 0), 0.003, 0.0);
  m.add_pulse(Vec2(1.1e-3, 0), 0.001, 0.01);
  m.step(100.0, Vec2::Zero(), Vec2::Zero(), 0.0, 0.0);  // age them: 100 s
  m.compress();
  ASSERT_EQ(m.pulse_count(), 1u);
  EXPECT_DOUBLE_EQ(m.pulses().energy[0], 0.004);
  EXPECT_NEAR(m.pulses().x[0], 1.025e-3, 1e-15);
  EXPECT_NEAR(m.pulses().time[0], 0.0025, 1e-15);
  EXPECT_EQ(m.emitted_pulses(), 2u);
}

}  // namespace
