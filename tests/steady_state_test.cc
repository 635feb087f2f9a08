// Steady-state identification (seed §3.2.3): the steady gradient of a moving
// point source against Lemma 3's kernel (kernels/moving_source.h, written
// apart), the Gaussian beam's against the long run of the pulse-sum model and
// its point-source limit, (3.16) on a steady segment of the plant, the Monte
// Carlo's non-Gaussian spread, bad segments.
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include "identification_fixtures.h"
#include "marangoni/identification/steady_state.h"
#include "marangoni/kernels/moving_source.h"
#include "marangoni/solvers/pulse_sum_model.h"

namespace {

namespace id = marangoni::identification;
namespace io = marangoni::io;
namespace mt = marangoni::testing;
namespace solvers = marangoni::solvers;
using solvers::Vec2;

solvers::LiquidProperties water() { return {}; }  // Tab. 3.2

TEST(SteadyState, PointSourceGradientIsLemma3) {
  const solvers::LiquidProperties l = water();
  marangoni::kernels::PulseConstants c;
  c.diffusivity = l.diffusivity();
  c.heat_capacity = l.heat_capacity();
  c.absorption = l.absorption;
  for (double v : {0.2e-3, 0.5e-3, 2e-3})
    for (double xi : {-3e-3, 0.5e-3, 2.7e-3, 8e-3}) {
      const double g = id::steady_gradient(l, 1e-3, 0.0, v, xi);
      const marangoni::kernels::FieldSample k = marangoni::kernels::moving_point_source(c, 1e-3, v, xi, 0.0);
      EXPECT_NEAR(l.absorption * g / k.gradient_x, 1.0, 1e-12) << v << " " << xi;
    }
}

TEST(SteadyState, GaussianBeamTendsToThePointSource) {
  const solvers::LiquidProperties l = water();
  for (double xi : {1e-3, 3e-3, -2e-3}) {
    const double point = id::steady_gradient(l, 1e-3, 0.0, 0.5e-3, xi);
    // The beam changes the field by O((r_L / xi)^2): 1e-8 at r_L = 0.1 um.
    EXPECT_NEAR(id::steady_gradient(l, 1e-3, 1e-7, 0.5e-3, xi) / point, 1.0, 1e-7) << xi;
  }
}

TEST(SteadyState, GaussianBeamMatchesScipy) {
  // The same integral by scipy.integrate.quad (epsrel 1e-12), 1 mW, r_L = 1 mm,
  // Tab. 3.2's water:
  //   g = -(8/pi)(p/(rho c_p)) quad(lambda a: (xi+v a)/s^2 exp(-2 (xi+v a)^2/s), 0, inf),
  //   s = 8 alpha a + r_L^2.
  // Near the spot the beam's spread matters: 4.5x the point source at 1.5 mm
  // ahead at 0.5 mm/s (the heat is laid down ~r_L closer to the droplet).
  struct Case {
    double speed, xi, g;
  };
  const Case cases[] = {
      {0.0005, 0.0015, -1.823379355564768e-02}, {0.0005, 0.0027, -2.273653636601942e-04},
      {0.0001, 0.008, -5.916402126283089e-04},  {0.0001, 0.005, -6.190978625833224e-03},
      {0.0005, -0.002, 3.070415742595767e-02},  {0.002, 0.0005, -4.748404341440911e-02},
  };
  for (const Case& c : cases)
    EXPECT_NEAR(id::steady_gradient(water(), 1e-3, 1e-3, c.speed, c.xi) / c.g, 1.0, 1e-9) << c.speed << " " << c.xi;
}

TEST(SteadyState, GaussianBeamIsTheLongRunOfAMovingPulseSum) {
  // The pulse-sum model with the laser moving at v for 40 s (midpoint rule,
  // second order): the field ahead of the spot at the end.
  const solvers::LiquidProperties l = water();
  solvers::LaserBeam beam;
  beam.radius = 1e-3;
  solvers::PulseSumOptions o;
  o.quadrature = solvers::PulseQuadrature::kMidpoint;
  solvers::PulseSumModel m(l, beam, o);
  const double v = 0.5e-3, dt = 0.005, p = 1e-3;
  const int steps = 8000;
  for (int k = 0; k < steps; ++k) m.step(dt, Vec2(0, v * dt * k), Vec2(0, v * dt * (k + 1)), p, p);
  const double y_laser = v * dt * steps;
  for (double xi : {1.5e-3, 2.7e-3, 5e-3}) {
    const double simulated = m.gradient_at(Vec2(0, y_laser + xi)).y();
    const double steady = l.absorption * id::steady_gradient(l, p, beam.radius, v, xi);
    // 40 s is ~70 time constants 4 alpha / v^2 of the approach to steady state.
    EXPECT_NEAR(simulated / steady, 1.0, 2e-3) << xi;
  }
}

// id_steady's frames without noise and the steady segment 35-60 s with the true beam.
struct SteadyCase {
  io::Scenario s = mt::load_identification_scenario("id_steady");
  id::Experiment e = mt::replicate(mt::exact_frames(s), s.max_power, 0.0, 0.0, 1);
  id::SteadyStateOptions options() const {
    id::SteadyStateOptions o;
    o.start = 35.0;
    o.end = 60.0;
    o.radius = s.beam.radius;
    return o;
  }
};

TEST(SteadyState, SteadySegmentGivesTheRatioOfThePlant) {
  const SteadyCase c;
  const io::Scenario& s = c.s;
  const id::Experiment& e = c.e;
  id::SteadyStateOptions o = c.options();
  o.noise = mt::kCameraNoise;
  o.replicates = 500;
  const id::SteadyStateSummary r = id::steady_state_identify(e, s.liquid, o);
  ASSERT_TRUE(r.ok) << r.message;
  const double truth = s.droplet.drag / (s.droplet.thermal_gain * s.liquid.absorption);
  EXPECT_NEAR(r.ratio / truth, 1.0, 5e-3);
  EXPECT_NEAR(r.distance_drift, 0.0, 1e-7);
  EXPECT_NEAR(r.lateral, 0.0, 1e-9);
  // (3.16) as printed (the point source) misses the Gaussian beam's ratio.
  id::SteadyStateOptions point = o;
  point.radius = 0.0;
  const id::SteadyStateSummary rp = id::steady_state_identify(e, s.liquid, point);
  ASSERT_TRUE(rp.ok);
  EXPECT_GT(std::abs(rp.ratio / truth - 1.0), 0.05);
  // The map (Fig. 3.5) passes through the measured point.
  const std::size_t mid = r.map_speeds.size() / 2;
  EXPECT_NEAR(r.map_ratio[mid * r.map_speeds.size() + mid] / r.ratio, 1.0, 1e-12);
}

TEST(SteadyState, NoiseGivesANonGaussianSpread) {
  // The seed's warning: (3.16) is nonlinear in xi_ss, so Gaussian noise on the
  // positions gives a skewed ratio. With small noise the Monte Carlo's spread
  // is the delta method's; with large noise the interval is lopsided.
  const SteadyCase c;
  const io::Scenario& s = c.s;
  const id::Experiment& e = c.e;
  id::SteadyStateOptions o = c.options();
  o.replicates = 4000;
  o.noise = 0.02e-3;
  const id::SteadyStateSummary small = id::steady_state_identify(e, s.liquid, o);
  ASSERT_TRUE(small.ok);
  EXPECT_NEAR(0.5 * (small.upper - small.lower) / 1.96 / small.linear_sigma, 1.0, 0.1);
  o.noise = 3e-3;
  const id::SteadyStateSummary large = id::steady_state_identify(e, s.liquid, o);
  ASSERT_TRUE(large.ok);
  const double below = large.median - large.lower, above = large.upper - large.median;
  EXPECT_GT(std::max(below, above) / std::min(below, above), 1.2);
  EXPECT_GT(std::abs(large.skewness), 0.3);
}

TEST(SteadyState, BadSegmentsAreRefused) {
  const io::Scenario s = mt::load_identification_scenario("id_steady");
  const io::TrackedData exact = mt::exact_frames(s);
  id::Experiment e = mt::replicate(exact, s.max_power, 0.0, 0.0, 1);
  id::SteadyStateOptions o;
  o.start = 35.0;
  o.end = 35.3;
  EXPECT_NE(id::steady_state_identify(e, s.liquid, o).message.find("at least 5"), std::string::npos);
  o.end = 60.0;
  id::Experiment dark = e;
  dark.power[300] = 0.0;
  EXPECT_NE(id::steady_state_identify(dark, s.liquid, o).message.find("off"), std::string::npos);
  id::Experiment still = e;
  for (auto& x : still.laser) x = Vec2::Zero();
  EXPECT_NE(id::steady_state_identify(still, s.liquid, o).message.find("does not move"), std::string::npos);
  o.bias = 5e-3;
  EXPECT_NE(id::steady_state_identify(e, s.liquid, o).message.find("not ahead"), std::string::npos);
}

}  // namespace
