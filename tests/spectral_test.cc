// The spectral (modal) solver: the same discrete model as the CHOLMOD
// Crank-Nicolson solver to rounding, its FFT and direct transforms agree,
// truncation and the exponential step behave as stated, and its forecast
// equals stepping copies.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "marangoni/solvers/fe_model.h"
#include "marangoni/solvers/spectral_model.h"

namespace ms = marangoni::solvers;
using ms::Vec2;

namespace {

const ms::LiquidProperties kWater{997.0, 4186.0, 0.6, 1.4e-3, 70.7};
const ms::Box kTab45{{0, 0}, {16e-3, 12e-3}};  // Tab. 4.5

std::unique_ptr<ms::SpectralThermalModel> spectral(double radius, ms::SpectralOptions o = {}) {
  std::string error;
  auto m = ms::SpectralThermalModel::Create(kWater, ms::LaserBeam{radius}, kTab45, o, &error);
  EXPECT_TRUE(m) << error;
  return m;
}

double max_abs(std::span<const double> v) {
  double m = 0;
  for (double x : v) m = std::max(m, std::abs(x));
  return m;
}

class SameDiscreteModel : public ::testing::TestWithParam<double> {};

TEST_P(SameDiscreteModel, SpectralCrankNicolsonEqualsCholmodToRounding) {
  const double radius = GetParam();
  ms::FeOptions fo;
  std::string error;
  auto fe = ms::FeThermalModel::Create(kWater, ms::LaserBeam{radius}, kTab45, fo, &error);
  ASSERT_TRUE(fe) << error;
  auto sp = spectral(radius);
  std::mt19937_64 rng(17);
  std::uniform_real_distribution<double> ux(2e-3, 14e-3), uy(2e-3, 10e-3), up(0.0, 0.42);
  Vec2 x(ux(rng), uy(rng));
  double p = up(rng);
  for (int k = 0; k < 60; ++k) {
    const Vec2 next(ux(rng), uy(rng));  // random jumps: random loads
    const double q = up(rng);
    const double dt = k % 3 == 0 ? 0.01 : 0.03;
    fe->step(dt, x, next, p, q);
    sp->step(dt, x, next, p, q);
    x = next;
    p = q;
  }
  const auto w = sp->nodal_field();
  const auto ref = fe->state();
  double diff = 0.0;
  for (std::size_t i = 0; i < w.size(); ++i) diff = std::max(diff, std::abs(w[i] - ref[i]));
  EXPECT_LT(diff, 1e-10 * max_abs(ref)) << "max |w| " << max_abs(ref);
  for (const Vec2& probe : {Vec2(8e-3, 6e-3), Vec2(3.1e-3, 9.7e-3)}) {
    EXPECT_NEAR(sp->temperature_at(probe), fe->temperature_at(probe), 1e-10 * max_abs(ref));
    EXPECT_LT((sp->gradient_at(probe) - fe->gradient_at(probe)).norm(), 1e-9 * max_abs(ref) / 1e-3);
  }
}

INSTANTIATE_TEST_SUITE_P(PointAndGaussian, SameDiscreteModel, ::testing::Values(0.0, 0.5e-3, 1.02e-3));

TEST(Spectral, FftAndDirectTransformsAgree) {
  auto sp = spectral(0.5e-3);
  sp->step(0.05, Vec2(5e-3, 4e-3), Vec2(9e-3, 8e-3), 0.42, 0.42);
  const auto w = sp->nodal_field();
  const auto& mesh = sp->mesh();
  for (std::size_t j = 1; j < mesh.ny(); j += 7)
    for (std::size_t i = 1; i < mesh.nx(); i += 5)
      EXPECT_NEAR(w[(j - 1) * (mesh.nx() - 1) + (i - 1)], sp->temperature_at(mesh.node(i, j)),
                  1e-12 * max_abs(w));
}

TEST(Spectral, TruncationErrorFallsWithTheModesKept) {
  auto full = spectral(1.02e-3);
  for (int k = 0; k < 100; ++k) full->step(0.03, Vec2(8e-3, 6e-3), Vec2(8e-3, 6e-3), 0.42, 0.42);
  const Vec2 droplet(10e-3, 6.5e-3);
  const Vec2 g = full->gradient_at(droplet);
  double previous = 1e300;
  for (std::size_t m : {8, 16, 32}) {
    ms::SpectralOptions o;
    o.modes_x = m;
    o.modes_y = m;
    auto cut = spectral(1.02e-3, o);
    for (int k = 0; k < 100; ++k) cut->step(0.03, Vec2(8e-3, 6e-3), Vec2(8e-3, 6e-3), 0.42, 0.42);
    const double error = (cut->gradient_at(droplet) - g).norm() / g.norm();
    std::printf("%zu x %zu of %zu x %zu modes: gradient error at the droplet %.2e\n", m, m,
                full->modes_x(), full->modes_y(), error);
    EXPECT_LT(error, previous);
    previous = error;
  }
  EXPECT_LT(previous, 2e-2);
}

// For a constant load the exponential step is exact in time: one step of
// 3 s equals 3000 CN steps of 1 ms to CN's O(dt^2).
TEST(Spectral, ExponentialStepIsExactForAConstantLoad) {
  ms::SpectralOptions o;
  o.time_step = ms::ModalStep::kExponential;
  auto ex = spectral(0.5e-3, o);
  auto cn = spectral(0.5e-3);
  ex->step(3.0, Vec2(8e-3, 6e-3), Vec2(8e-3, 6e-3), 0.42, 0.42);
  for (int k = 0; k < 3000; ++k) cn->step(1e-3, Vec2(8e-3, 6e-3), Vec2(8e-3, 6e-3), 0.42, 0.42);
  const Vec2 probe(9e-3, 6.4e-3);
  EXPECT_NEAR(ex->temperature_at(probe) / cn->temperature_at(probe), 1.0, 1e-5);
}

TEST(Spectral, ForecastBatchEqualsSteppingCopies) {
  auto sp = spectral(1.02e-3);
  for (int k = 0; k < 10; ++k) sp->step(0.03, Vec2(4e-3, 6e-3), Vec2(4e-3, 6e-3), 0.42, 0.42);
  ms::Horizon h{0.03, 8, {0.42, 0.42, 0.42}};
  const std::vector<Vec2> laser{Vec2(6e-3, 6e-3), Vec2(5e-3, 7e-3), Vec2(9e-3, 3e-3)};
  const std::vector<Vec2> droplet{Vec2(8e-3, 6.5e-3), Vec2(7e-3, 8e-3), Vec2(10e-3, 4e-3)};
  auto forecast = sp->forecast(h);
  auto batch = forecast->begin(laser);
  std::vector<std::unique_ptr<ms::ThermalModel>> copies;
  for (std::size_t c = 0; c < laser.size(); ++c) copies.push_back(sp->clone());
  std::vector<Vec2> g(3);
  std::vector<double> w(3);
  for (int k = 1; k <= h.steps; ++k) {
    const double p = k - 1 < 3 ? 0.42 : 0.0;
    for (std::size_t c = 0; c < laser.size(); ++c) copies[c]->step(h.step, laser[c], laser[c], p, p);
    batch->at_step(k, droplet, g, w);
    if (k > 3) continue;  // the copies ramp the power down over step 4 (trapezoidal load)
    for (std::size_t c = 0; c < laser.size(); ++c) {
      EXPECT_LT((g[c] - copies[c]->gradient_at(droplet[c])).norm(), 1e-11 * g[c].norm());
      EXPECT_NEAR(w[c], copies[c]->temperature_at(droplet[c]), 1e-11 * w[c]);
    }
  }
}

}  // namespace

namespace {
TEST(Spectral, SetNodalStateInvertsNodalField) {
  auto sp = spectral(0.5e-3);
  sp->step(0.2, Vec2(5e-3, 4e-3), Vec2(9e-3, 8e-3), 0.42, 0.42);
  const auto w = sp->nodal_field();
  auto copy = spectral(0.5e-3);
  copy->set_nodal_state(w);
  const auto back = copy->nodal_field();
  for (std::size_t i = 0; i < w.size(); i += 13) EXPECT_NEAR(back[i], w[i], 1e-12 * max_abs(w));
}
}  // namespace
