// The reference pulse-sum model (2.44)-(2.46) behind the ThermalModel interface.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "marangoni/solvers/plant.h"
#include "marangoni/solvers/pulse_sum_model.h"
#include "test_util.h"

namespace ms = marangoni::solvers;
using ms::Vec2;

namespace {

const ms::LiquidProperties kWater{};  // Tab. 3.2, beta = 70.7 1/m
const ms::LaserBeam kBeam{0.5e-3};

ms::PulseSumOptions with(ms::PulseQuadrature q) {
  ms::PulseSumOptions o;
  o.quadrature = q;
  return o;
}

// The gradient (2.43) of a laser moving at constant velocity u from x0 with
// constant power p, integrated over the emission time by composite
// Gauss-Legendre (written here, independently of the model).
Vec2 exact_gradient(double t, const Vec2& x, const Vec2& x0, const Vec2& u, double p) {
  const double alpha = kWater.diffusivity(), rl2 = kBeam.radius * kBeam.radius;
  const double nodes[5] = {-0.9061798459386640, -0.5384693101056831, 0.0, 0.5384693101056831, 0.9061798459386640};
  const double weights[5] = {0.2369268850561891, 0.4786286704993665, 0.5688888888888889, 0.4786286704993665, 0.2369268850561891};
  Vec2 sum = Vec2::Zero();
  const int panels = 20000;
  const double h = t / panels;
  for (int i = 0; i < panels; ++i) {
    for (int q = 0; q < 5; ++q) {
      const double tau = (i + 0.5) * h + 0.5 * h * nodes[q];
      const double s = 8 * alpha * (t - tau) + rl2;
      const Vec2 d = x - (x0 + u * tau);
      sum += 0.5 * h * weights[q] * p / (s * s) * std::exp(-2 * d.squaredNorm() / s) * d;
    }
  }
  return -(8.0 / std::numbers::pi) * kWater.absorption / kWater.heat_capacity() * sum;
}

double moving_line_error(ms::PulseQuadrature q, double dt) {
  ms::PulseSumModel model(kWater, kBeam, with(q));
  const Vec2 x0(0.0, 0.0), u(5e-3, 0.0);  // App. A: u = 5 mm/s
  const double p = 0.5, T = 2.0;
  const long n = std::lround(T / dt);
  for (long k = 0; k < n; ++k) model.step(dt, x0 + u * (double(k) * dt), x0 + u * (double(k + 1) * dt), p, p);
  const Vec2 probe(12e-3, 1.5e-3);
  const Vec2 exact = exact_gradient(T, probe, x0, u, p);
  return (model.gradient_at(probe) - exact).norm() / exact.norm();
}

TEST(PulseSumModel, LeftQuadratureIsFirstOrderAndMidpointSecondOrder) {
  const double l1 = moving_line_error(ms::PulseQuadrature::kLeft, 0.02);
  const double l2 = moving_line_error(ms::PulseQuadrature::kLeft, 0.01);
  const double m1 = moving_line_error(ms::PulseQuadrature::kMidpoint, 0.04);
  const double m2 = moving_line_error(ms::PulseQuadrature::kMidpoint, 0.02);
  EXPECT_NEAR(marangoni::testing::observed_order(l1, l2), 1.0, 0.2) << l1 << " " << l2;
  EXPECT_NEAR(marangoni::testing::observed_order(m1, m2), 2.0, 0.15) << m1 << " " << m2;
  EXPECT_LT(m2, 1e-3);
}

TEST(PulseSumModel, EmittedEnergyIsPowerTimesStep) {
  ms::PulseSumModel model(kWater, kBeam);
  double expected = 0.0;
  for (int k = 0; k < 100; ++k) {
    const double p = 0.1 + 0.003 * k;
    model.step(0.01, Vec2(1e-4 * k, 0), Vec2(1e-4 * (k + 1), 0), p, p + 0.003);
    expected += p * 0.01;  // (2.46)
  }
  EXPECT_NEAR(model.emitted_energy(), expected, 1e-15);
  EXPECT_EQ(model.pulse_count(), 100u);
  EXPECT_NEAR(model.time(), 1.0, 1e-12);
}

TEST(PulseSumModel, SampleAgreesWithPointQueries) {
  ms::PulseSumModel model(kWater, kBeam);
  for (int k = 0; k < 50; ++k) model.step(0.02, Vec2(0, 1e-4 * k), Vec2(0, 1e-4 * (k + 1)), 0.4, 0.4);
  ms::Grid grid{{Vec2(-3e-3, -2e-3), Vec2(3e-3, 4e-3)}, 13, 7};
  std::vector<double> out(grid.nx * grid.ny);
  model.sample(grid, out);
  for (std::size_t j = 0; j < grid.ny; ++j)
    for (std::size_t i = 0; i < grid.nx; ++i)
      EXPECT_NEAR(out[j * grid.nx + i], model.temperature_at(grid.point(i, j)),
                  1e-12 * model.temperature_at(grid.point(i, j)));
}

// A prediction through the Forecast interface equals stepping a copy of the
// model with the candidate's laser, for every candidate and step.
class ForecastTest : public ::testing::TestWithParam<ms::PulseQuadrature> {};

TEST_P(ForecastTest, BatchEqualsSteppingACopiedModel) {
  ms::PulseSumModel model(kWater, kBeam, with(GetParam()));
  for (int k = 0; k < 200; ++k)
    model.step(0.01, Vec2(2e-5 * k, 0), Vec2(2e-5 * (k + 1), 0), 0.42, 0.42);
  ms::Horizon horizon{0.03, 20, {0.42, 0.42, 0.42, 0.42, 0.0, 0.42}};
  const std::vector<Vec2> laser{Vec2(4e-3, 1e-3), Vec2(5e-3, -1e-3), Vec2(3e-3, 0.0)};
  const std::vector<Vec2> droplet{Vec2(6e-3, 1.5e-3), Vec2(7e-3, -0.5e-3), Vec2(5e-3, 0.3e-3)};
  auto forecast = model.forecast(horizon);
  auto batch = forecast->begin(laser);
  std::vector<std::unique_ptr<ms::ThermalModel>> copies;
  for (std::size_t c = 0; c < laser.size(); ++c) copies.push_back(model.clone());
  std::vector<Vec2> gradient(laser.size());
  std::vector<double> temperature(laser.size());
  for (int k = 1; k <= horizon.steps; ++k) {
    for (std::size_t c = 0; c < laser.size(); ++c) {
      const double p = k - 1 < int(horizon.power.size()) ? horizon.power[std::size_t(k - 1)] : 0.0;
      copies[c]->step(horizon.step, laser[c], laser[c], p, p);
    }
    batch->at_step(k, droplet, gradient, temperature);
    for (std::size_t c = 0; c < laser.size(); ++c) {
      const Vec2 g = copies[c]->gradient_at(droplet[c]);
      EXPECT_LT((gradient[c] - g).norm(), 1e-12 * g.norm()) << "k=" << k << " c=" << c;
      EXPECT_NEAR(temperature[c], copies[c]->temperature_at(droplet[c]),
                  1e-12 * temperature[c]);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Quadratures, ForecastTest,
                         ::testing::Values(ms::PulseQuadrature::kLeft, ms::PulseQuadrature::kMidpoint));

// With b_D < 0 the droplet is pushed away from a fixed spot (§2.4).
TEST(Plant, DropletMovesAwayFromAFixedSpot) {
  ms::PlantOptions options;
  options.step = 0.01;
  ms::PlantState initial;
  initial.laser_power = 0.42;
  initial.droplet.position = Vec2(1.5e-3, 1.0e-3);
  ms::DropletParameters droplet{1.66e-5, -1.585e-9, 2.187e-5, ms::DragLaw::kLinear};
  ms::Plant plant(options, {}, droplet, std::make_unique<ms::PulseSumModel>(kWater, ms::LaserBeam{1.02e-3}),
                  initial);
  double previous = initial.droplet.position.norm();
  for (int k = 0; k < 1000; ++k) {
    plant.step({Vec2::Zero(), 0.42});
    const double d = plant.state().droplet.position.norm();
    EXPECT_GE(d, previous - 1e-12);
    previous = d;
  }
  EXPECT_GT(previous, 2.0 * initial.droplet.position.norm());
  // The motion is radial: the direction of the start is kept.
  const Vec2 dir = plant.state().droplet.position.normalized();
  EXPECT_LT((dir - initial.droplet.position.normalized()).norm(), 1e-9);
}

}  // namespace
