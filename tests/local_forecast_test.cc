// The FE model's local forecast (issue 17 item 4; solvers/local_forecast.cc)
// and its two parts, each against a number computed without it:
//   - the beam's closed form in time (kernels::beam_schedule_field) against
//     Gauss-Legendre quadrature of the pulse kernel over the emission time
//     (its naive twin) and against the conservation of heat;
//   - the heat kernel's tail against a radial quadrature;
//   - the heat window against the closed form of a diffusing Gaussian (a
//     pulse of age a is the Gaussian of width 8 alpha a + r_L^2 at any later
//     age), its interpolation order in the lattice spacing, and its refusals
//     where its bound does not trust a probe;
//   - the whole forecast on the Gmsh dish against the CHOLMOD multi-RHS
//     forecast (the reference), away from and near the wall, and both
//     against the pulse sum (the exact field of the unbounded layer).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <numbers>
#include <random>
#include <vector>

#include "marangoni/kernels/pulse_kernels.h"
#include "marangoni/mpc/reference_path.h"
#include "marangoni/mpc/tracking_mpc.h"
#include "marangoni/solvers/heat_window.h"
#include "marangoni/solvers/mesh2d.h"
#include "marangoni/solvers/mesh_fe_model.h"
#include "marangoni/solvers/pulse_sum_model.h"

namespace mk = marangoni::kernels;
namespace ms = marangoni::solvers;
using ms::Vec2;

namespace {

const ms::LiquidProperties kWater{997.0, 4186.0, 0.6, 1.4e-3, 70.7};
const ms::LaserBeam kBeam{1.02e-3};

mk::PulseConstants constants() {
  mk::PulseConstants c;
  c.diffusivity = kWater.diffusivity();
  c.heat_capacity = kWater.heat_capacity();
  c.absorption = kWater.absorption;
  c.beam_radius_squared = kBeam.radius * kBeam.radius;
  return c;
}

// Gauss-Legendre nodes and weights on [-1, 1] (Newton on P_n).
void gauss_legendre(int n, std::vector<double>* x, std::vector<double>* w) {
  x->resize(std::size_t(n));
  w->resize(std::size_t(n));
  for (int i = 0; i < n; ++i) {
    double z = std::cos(std::numbers::pi * (i + 0.75) / (n + 0.5)), dp = 0.0;
    for (int it = 0; it < 100; ++it) {
      double p0 = 1.0, p1 = z;
      for (int k = 2; k <= n; ++k) {
        const double p2 = ((2 * k - 1) * z * p1 - (k - 1) * p0) / k;
        p0 = p1;
        p1 = p2;
      }
      dp = n * (z * p1 - p0) / (z * z - 1.0);
      const double dz = p1 / dp;
      z -= dz;
      if (std::abs(dz) < 1e-16) break;
    }
    (*x)[std::size_t(i)] = z;
    (*w)[std::size_t(i)] = 2.0 / ((1.0 - z * z) * dp * dp);
  }
}

// The naive twin: the pulse kernel integrated over the emission time by
// composite Gauss-Legendre (the emission of power p during da is a pulse of
// energy p da), on geometrically graded panels towards the young end.
mk::FieldSample quadrature_interval(const mk::PulseConstants& c, double power, double young, double old,
                                    double dx, double dy) {
  std::vector<double> x, w;
  gauss_legendre(24, &x, &w);
  mk::FieldSample sum;
  const int panels = 40;
  // Panel edges a_i = young + (old - young) * q(i / panels), q graded (t^3).
  auto edge = [&](int i) {
    const double t = double(i) / panels;
    return young + (old - young) * t * t * t;
  };
  for (int i = 0; i < panels; ++i) {
    const double a = edge(i), b = edge(i + 1);
    for (std::size_t q = 0; q < x.size(); ++q) {
      const double age = 0.5 * (a + b) + 0.5 * (b - a) * x[q];
      const mk::FieldSample f = mk::pulse_field(c, power * 0.5 * (b - a) * w[q], age, dx, dy);
      sum.temperature += f.temperature;
      sum.gradient_x += f.gradient_x;
      sum.gradient_y += f.gradient_y;
    }
  }
  return sum;
}

std::shared_ptr<const ms::Mesh2D> read_mesh(const char* name) {
  auto m = std::make_shared<ms::Mesh2D>();
  std::string error;
  EXPECT_TRUE(ms::read_gmsh(std::string(MARANGONI_SOURCE_DIR "/scenarios/meshes/") + name, 1e-3, m.get(), &error))
      << error;
  return m;
}

}  // namespace

TEST(BeamField, ClosedFormInTimeAgainstQuadratureOfThePulseKernel) {
  const mk::PulseConstants c = constants();
  const double p = 0.003;
  double worst_t = 0.0, worst_g = 0.0;
  for (double r : {0.0, 1e-9, 0.2e-3, 0.7e-3, 1.5e-3, 3e-3, 6e-3}) {
    for (auto [young, old] : {std::pair{0.0, 0.03}, {0.0, 1.0}, {0.3, 0.33}, {0.97, 1.0}, {0.1, 5.0}}) {
      const double dx = 0.6 * r, dy = -0.8 * r;
      const mk::FieldSample e = mk::beam_interval_field(c, p, young, old, dx, dy);
      const mk::FieldSample q = quadrature_interval(c, p, young, old, dx, dy);
      const double scale_t = std::abs(q.temperature), scale_g = std::hypot(q.gradient_x, q.gradient_y);
      if (scale_t > 1e-200) worst_t = std::max(worst_t, std::abs(e.temperature - q.temperature) / scale_t);
      if (scale_g > 1e-200)
        worst_g = std::max(worst_g, std::hypot(e.gradient_x - q.gradient_x, e.gradient_y - q.gradient_y) / scale_g);
      if (r == 0.0) {
        EXPECT_EQ(e.gradient_x, 0.0);
      }
    }
  }
  std::printf("closed form vs quadrature: temperature %.2e, gradient %.2e (relative)\n", worst_t, worst_g);
  EXPECT_LT(worst_t, 1e-10);
  EXPECT_LT(worst_g, 1e-10);
}

TEST(BeamField, PointSourceAgainstQuadrature) {
  // r_L = 0 observed at its youngest heat (a_young = 0): finite off the spot.
  mk::PulseConstants c = constants();
  c.beam_radius_squared = 0.0;
  for (double r : {0.3e-3, 1e-3, 2.5e-3})
    for (double old : {0.03, 1.0}) {
      const mk::FieldSample e = mk::beam_interval_field(c, 0.003, 0.0, old, r, 0.0);
      const mk::FieldSample q = quadrature_interval(c, 0.003, 0.0, old, r, 0.0);
      EXPECT_GT(e.temperature, 0.0);
      if (q.temperature < 1e-30) continue;  // 2.5 mm after 30 ms: ~1e-162 K, beyond the quadrature's resolution
      EXPECT_NEAR(e.temperature, q.temperature, 1e-9 * q.temperature) << r << " " << old;
      EXPECT_NEAR(e.gradient_x, q.gradient_x, 1e-9 * std::abs(q.gradient_x)) << r << " " << old;
    }
  EXPECT_EQ(mk::beam_interval_field(c, 0.003, 0.0, 1.0, 0.0, 0.0).temperature, 0.0);  // the spot itself
}

TEST(BeamField, ConservesTheEmittedHeat) {
  // rho c_p integral(w dA) = beta p (a_old - a_young) at any age (Lemma 2 with
  // erratum 1): a radial quadrature of the closed form.
  const mk::PulseConstants c = constants();
  const double p = 0.003, young = 0.2, old = 1.4;
  const double s_old = 8.0 * c.diffusivity * old + c.beam_radius_squared;
  const double rmax = 12.0 * std::sqrt(s_old);
  std::vector<double> x, w;
  gauss_legendre(32, &x, &w);
  double integral = 0.0;
  const int panels = 60;
  for (int i = 0; i < panels; ++i) {
    const double a = rmax * i / panels, b = rmax * (i + 1) / panels;
    for (std::size_t q = 0; q < x.size(); ++q) {
      const double r = 0.5 * (a + b) + 0.5 * (b - a) * x[q];
      integral += 0.5 * (b - a) * w[q] * 2.0 * std::numbers::pi * r *
                  mk::beam_interval_field(c, p, young, old, r, 0.0).temperature;
    }
  }
  const double expected = c.absorption * p * (old - young) / c.heat_capacity;
  EXPECT_NEAR(integral / expected, 1.0, 1e-10);
}

TEST(BeamField, ScheduleIsTheSumOfItsSteps) {
  const mk::PulseConstants c = constants();
  const std::vector<double> powers = {0.003, 0.003, 0.0, 0.002, 0.002, 0.002, 0.001};
  const double h = 0.03;
  for (double elapsed : {0.01, 0.03, 0.05, 0.09, 0.2, 0.21, 1.0}) {
    mk::FieldSample sum;
    for (std::size_t j = 0; j < powers.size(); ++j) {
      const double begin = double(j) * h;
      if (begin >= elapsed) break;
      const double young = std::max(0.0, elapsed - begin - h), old = elapsed - begin;
      const mk::FieldSample f = quadrature_interval(c, powers[j], young, old, 0.9e-3, 0.4e-3);
      sum.temperature += f.temperature;
      sum.gradient_x += f.gradient_x;
      sum.gradient_y += f.gradient_y;
    }
    const mk::FieldSample s = mk::beam_schedule_field(c, powers, h, elapsed, 0.9e-3, 0.4e-3);
    EXPECT_NEAR(s.temperature, sum.temperature, 1e-10 * std::abs(sum.temperature)) << elapsed;
    EXPECT_NEAR(s.gradient_x, sum.gradient_x, 1e-10 * std::abs(sum.gradient_x)) << elapsed;
    EXPECT_NEAR(s.gradient_y, sum.gradient_y, 1e-10 * std::abs(sum.gradient_y)) << elapsed;
  }
  // Nothing before the schedule starts or without power.
  EXPECT_EQ(mk::beam_schedule_field(c, powers, h, 0.0, 1e-3, 0.0).temperature, 0.0);
  EXPECT_EQ(mk::beam_schedule_field(c, std::vector<double>{0.0, 0.0}, h, 1.0, 1e-3, 0.0).temperature, 0.0);
}

TEST(HeatWindow, KernelTailAgainstRadialQuadrature) {
  const double alpha = kWater.diffusivity(), tau = 0.8;
  std::vector<double> x, w;
  gauss_legendre(32, &x, &w);
  for (double d : {0.0, 0.3e-3, 1e-3, 2.5e-3}) {
    double mass = 0.0, grad = 0.0;
    const double rmax = d + 20.0 * std::sqrt(4.0 * alpha * tau);
    for (int i = 0; i < 80; ++i) {
      const double a = d + (rmax - d) * i / 80, b = d + (rmax - d) * (i + 1) / 80;
      for (std::size_t q = 0; q < x.size(); ++q) {
        const double r = 0.5 * (a + b) + 0.5 * (b - a) * x[q];
        const double g = std::exp(-r * r / (4 * alpha * tau)) / (4 * std::numbers::pi * alpha * tau);
        mass += 0.5 * (b - a) * w[q] * 2 * std::numbers::pi * r * g;
        grad += 0.5 * (b - a) * w[q] * 2 * std::numbers::pi * r * g * r / (2 * alpha * tau);
      }
    }
    const ms::KernelTail t = ms::heat_kernel_tail(d, alpha, tau);
    EXPECT_NEAR(t.value, mass, 1e-12 + 1e-10 * mass) << d;
    EXPECT_NEAR(t.gradient, grad, 1e-10 * grad) << d;
  }
}

namespace {

// A pulse of energy E at x0 and age a0 (the pulse kernel), a field that the
// heat equation carries to the same pulse at age a0 + tau.
struct GaussianField {
  mk::PulseConstants c = constants();
  Vec2 x0{0.4e-3, -0.3e-3};
  double energy = 0.01, age = 0.05;
  mk::FieldSample at(const Vec2& x, double tau) const {
    return mk::pulse_field(c, energy, age + tau, x.x() - x0.x(), x.y() - x0.y());
  }
};

// Worst relative errors of the window against the closed form over random
// trusted probes at every time.
std::pair<double, double> window_errors(double spacing, int* probed) {
  const GaussianField g;
  std::vector<double> times;
  for (int k = 0; k <= 10; ++k) times.push_back(0.1 * k);
  ms::HeatWindowOptions o;
  o.spacing = spacing;
  o.tolerance = 1e-12;
  o.trusted = 3e-3;
  o.knot_interval = 0.1;  // the probes at the knots: no time interpolation
  ms::HeatWindow window;
  window.build(Vec2(0.1e-3, 0.05e-3), g.c.diffusivity, 1.0, 0.1, o, 0.0, [&](const Vec2& x, double* w, Vec2*) {
    *w = g.at(x, 0.0).temperature;
    return true;
  });
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-o.trusted, o.trusted);
  double et = 0.0, eg = 0.0;
  *probed = 0;
  for (std::size_t k = 0; k < times.size(); ++k) {
    const mk::FieldSample peak = g.at(g.x0, times[k]);
    const double gscale = 4.0 * peak.temperature / std::sqrt(8.0 * g.c.diffusivity * (g.age + times[k]) +
                                                             g.c.beam_radius_squared);
    for (int i = 0; i < 200; ++i) {
      const Vec2 x = window.centre() + Vec2(u(rng), u(rng));
      double w = 0.0;
      Vec2 grad;
      if (!window.probe(times[k], x, &w, &grad)) continue;
      ++*probed;
      const mk::FieldSample e = g.at(x, times[k]);
      et = std::max(et, std::abs(w - e.temperature) / peak.temperature);
      eg = std::max(eg, (grad - Vec2(e.gradient_x, e.gradient_y)).norm() / gscale);
    }
  }
  return {et, eg};
}

}  // namespace

TEST(HeatWindow, PropagatesAGaussianExactlyUpToEighthOrderInterpolation) {
  int probed = 0;
  const auto [t1, g1] = window_errors(0.25e-3, &probed);
  EXPECT_EQ(probed, 11 * 200);  // all trusted: no wall, inside the square
  const auto [t2, g2] = window_errors(0.125e-3, &probed);
  std::printf("h = 0.25 mm: temperature %.2e, gradient %.2e of the peak; h = 0.125 mm: %.2e, %.2e; orders %.2f, %.2f\n",
              t1, g1, t2, g2, std::log2(t1 / t2), std::log2(g1 / g2));
  // 8-point Lagrange: h^8 for the value, h^7 for its derivative (measured
  // 8.2 and 6.3 here, still pre-asymptotic); a 6-point stencil gives 6.4 and
  // 4.5 (the gradient from its derivative), and fails these.
  EXPECT_LT(t1, 3e-4);
  EXPECT_LT(g1, 8e-4);
  EXPECT_GT(std::log2(t1 / t2), 7.5);
  EXPECT_GT(std::log2(g1 / g2), 5.8);
}

// Worst errors between knots of `interval` (no step given) against the closed
// form, relative to the peak (temperature) and to the largest gradient, at
// probes off every knot, the pulse's centre among them.
std::pair<double, double> between_knots_error(double interval, double spacing, std::size_t* knots) {
  const GaussianField g;
  ms::HeatWindowOptions o;
  o.trusted = 2e-3;
  o.spacing = spacing;
  o.tolerance = 1e-12;
  o.knot_interval = interval;
  ms::HeatWindow window;
  window.build(Vec2::Zero(), g.c.diffusivity, 1.0, 0.0, o, 0.0, [&](const Vec2& x, double* w, Vec2*) {
    *w = g.at(x, 0.0).temperature;
    return true;
  });
  *knots = window.knots();
  double worst = 0.0, worst_g = 0.0;
  for (double tau : {0.017, 0.05, 0.07, 0.45, 0.55, 0.93, 0.985}) {
    const mk::FieldSample peak = g.at(g.x0, tau);
    // The largest gradient of the pulse, at r = sqrt(s / 4): 4 T0 / sqrt(e s) with s = 8 alpha a + r_L^2.
    const double s = 8.0 * g.c.diffusivity * (g.age + tau) + g.c.beam_radius_squared;
    const double gmax = 4.0 * peak.temperature / std::sqrt(std::exp(1.0) * s);
    for (const Vec2& x : {g.x0, Vec2(0.0, 0.0), Vec2(1e-3, 0.5e-3), Vec2(-1.5e-3, 1e-3), Vec2(g.x0 + Vec2(0.5e-3, 0.0))}) {
      double w = 0.0;
      Vec2 grad;
      EXPECT_TRUE(window.probe(tau, x, &w, &grad));
      const mk::FieldSample e = g.at(x, tau);
      worst = std::max(worst, std::abs(w - e.temperature) / peak.temperature);
      worst_g = std::max(worst_g, (grad - Vec2(e.gradient_x, e.gradient_y)).norm() / gmax);
    }
  }
  return {worst, worst_g};
}

TEST(HeatWindow, QuadraticInTimeBetweenKnots) {
  // The sharpest field the forecast sees (a beam-sized pulse 50 ms old: its
  // peak falls as s0 / (s0 + 8 alpha t), at ~1.1 / s). At a fine lattice (the
  // space error ~1e-7, below the time error), the quadratic through three
  // knots is third order in the knot interval: halving it divides the error
  // by ~8 once in the asymptotic range (linear interpolation: by 4).
  std::size_t knots = 0;
  const auto [e1, g1] = between_knots_error(0.25, 0.0625e-3, &knots);
  EXPECT_EQ(knots, 5u);  // 1 / 0.25 + 1
  const auto [e2, g2] = between_knots_error(0.125, 0.0625e-3, &knots);
  EXPECT_EQ(knots, 9u);
  const auto [e3, g3] = between_knots_error(0.0625, 0.0625e-3, &knots);
  // The default (0.12 s) at the default lattice, space and time together.
  const auto [as_used, as_used_g] = between_knots_error(0.12, 0.25e-3, &knots);
  EXPECT_EQ(knots, 10u);  // ceil(1 / 0.12) + 1
  std::printf("between knots: temperature %.2e, %.2e, %.2e at 0.25, 0.125, 0.0625 s (orders %.2f, %.2f); gradient "
              "%.2e, %.2e, %.2e (orders %.2f, %.2f); default (0.12 s, 0.25 mm) %.2e of the peak, %.2e of the "
              "largest gradient\n",
              e1, e2, e3, std::log2(e1 / e2), std::log2(e2 / e3), g1, g2, g3, std::log2(g1 / g2), std::log2(g2 / g3),
              as_used, as_used_g);
  EXPECT_GT(std::log2(e2 / e3), 2.7);
  EXPECT_GT(std::log2(g2 / g3), 2.7);
  EXPECT_LT(as_used, 2e-3);
  EXPECT_LT(as_used_g, 2e-3);
}

TEST(HeatWindow, RefusesProbesItsBoundDoesNotTrust) {
  const GaussianField g;
  ms::HeatWindowOptions o;
  o.trusted = 3e-3;
  const double alpha = g.c.diffusivity;
  // A wall: everything at x > 2 mm is outside the domain.
  ms::HeatWindow window;
  window.build(Vec2::Zero(), alpha, 1.0, 0.5, o, 0.0, [&](const Vec2& x, double* w, Vec2*) {
    *w = x.x() <= 2e-3 ? g.at(x, 0.0).temperature : 0.0;  // zero beyond the wall
    return x.x() <= 2e-3;
  });
  EXPECT_GT(window.outside_count(), 0u);
  double w = 0.0;
  Vec2 grad;
  const double d1 = window.required_distance(1.0);  // D at tau = 1 s
  EXPECT_GE(d1, std::sqrt(4 * alpha * 1.0 * std::log(1.0 / o.tolerance)));  // at least the value's D
  // At tau = 0 nothing has moved: trusted up to the stencil's reach (4 sqrt 2 h)
  // plus the wall's offset from the outside nodes (sqrt 2 h) from the wall.
  EXPECT_TRUE(window.probe(0.0, Vec2(2e-3 - 8 * o.spacing, 0.0), &w, &grad));
  EXPECT_EQ(window.check(0.0, Vec2(2e-3 - 6 * o.spacing, 0.0), &w, &grad), ms::HeatWindow::Trust::kWall);
  // At tau = 1 s, a probe D + 9 h from the wall is trusted (the reach, the
  // wall's offset, the probe's from its node: up to 7.6 h, and the outside
  // nodes begin within h of the wall), one D - h from it is not (not Dirichlet).
  EXPECT_TRUE(window.probe(1.0, Vec2(2e-3 - d1 - 9 * o.spacing, 0.0), &w, &grad));
  EXPECT_EQ(window.check(1.0, Vec2(2e-3 - d1 + o.spacing, 0.0), &w, &grad), ms::HeatWindow::Trust::kWall);
  EXPECT_EQ(window.check(0.0, Vec2(2.6e-3, 0.0), &w, &grad), ms::HeatWindow::Trust::kOutside);
  // Beyond the trusted square at the last time (earlier, D is smaller and
  // the bound trusts a larger square), and NaN, and past the duration.
  EXPECT_EQ(window.check(1.0, Vec2(-o.trusted - 0.5e-3, 0.0), &w, &grad), ms::HeatWindow::Trust::kEdge);
  EXPECT_TRUE(window.probe(0.5, Vec2(-o.trusted - 0.5e-3, 0.0), &w, &grad));
  EXPECT_EQ(window.check(0.5, Vec2(std::nan(""), 0.0), &w, &grad), ms::HeatWindow::Trust::kTime);
  EXPECT_EQ(window.check(1.5, Vec2::Zero(), &w, &grad), ms::HeatWindow::Trust::kTime);
}

TEST(HeatWindow, FieldBeyondTheInnerSquareStaysWithinTheBound) {
  // Heat outside the inner square (a hot ring) is tapered away; at trusted
  // probes it must not matter by more than tolerance * max|w| (plus the
  // interpolation error, measured here on a field that has none to speak of).
  const mk::PulseConstants c = constants();
  const double alpha = c.diffusivity;
  std::vector<double> times = {0.0, 0.25, 0.5, 1.0};
  ms::HeatWindowOptions o;
  o.tolerance = 1e-4;
  o.trusted = 3e-3;
  o.knot_interval = 0.25;
  ms::HeatWindow window;
  const Vec2 hot(8e-3, 0.0);  // far outside the trusted square, inside the taper/lattice
  auto far_field = [&](const Vec2& x, double tau) {
    return mk::pulse_field(c, 1.0, 0.5 + tau, x.x() - hot.x(), x.y() - hot.y());
  };
  window.build(Vec2::Zero(), alpha, 1.0, 0.25, o, 0.0, [&](const Vec2& x, double* w, Vec2*) {
    *w = far_field(x, 0.0).temperature;
    return true;
  });
  double worst = 0.0;
  for (std::size_t k = 0; k < times.size(); ++k)
    for (double y : {-3e-3, 0.0, 3e-3})
      for (double x : {-3e-3, 0.0, 3e-3}) {
        double w = 0.0;
        Vec2 grad;
        ASSERT_TRUE(window.probe(times[k], Vec2(x, y), &w, &grad));
        worst = std::max(worst, std::abs(w - far_field(Vec2(x, y), times[k]).temperature) / window.max_abs());
      }
  std::printf("far heat: worst |error| %.2e of max|w| (tolerance %.0e)\n", worst, o.tolerance);
  EXPECT_LT(worst, o.tolerance);
}

namespace {

// The dish driven along a path for a while, then both forecasts of the same
// state for random candidates whose droplets move along random straight
// lines; returns the worst gradient and temperature differences relative to
// the reference's largest values, and the window's fallbacks.
struct Comparison {
  double gradient = 0.0, temperature = 0.0;
  long probes = 0, fallbacks = 0, windows = 0, far = 0;
  bool order_independent = true;  // the same values with the candidates reversed
  // Against the pulse sum (the exact field of the unbounded layer, driven
  // alike): the gradient errors of the CHOLMOD and of the local forecast.
  double truth_cholmod = 0.0, truth_local = 0.0;
};

// hot: a spot at the droplet's end + hot (m) heated for 0.5 s before the run
// (zero: none), and a quarter of the candidates heading for it.
Comparison compare_forecasts(const char* mesh_name, const Vec2& start, const Vec2& direction, double run,
                             ms::WallCondition wall = ms::WallCondition::kDirichlet, double speed = 2e-3,
                             const Vec2& hot = Vec2::Zero()) {
  std::string error;
  ms::MeshFeOptions o;
  o.wall = wall;
  o.wall_heat_transfer = 50.0;  // W/(m^2 K), Robin only
  auto reference = ms::MeshFeThermalModel::Create(kWater, kBeam, read_mesh(mesh_name), o, &error);
  EXPECT_TRUE(reference) << error;
  o.forecast = ms::MeshFeForecastKind::kLocal;
  auto local = ms::MeshFeThermalModel::Create(kWater, kBeam, read_mesh(mesh_name), o, &error);
  EXPECT_TRUE(local) << error;
  // The laser 1.5 mm behind a droplet moving at 2 mm/s, on for 30 of every 90 ms.
  const double dt = 0.01;
  Vec2 laser = start;
  ms::PulseSumOptions po;
  po.quadrature = ms::PulseQuadrature::kMidpoint;
  ms::PulseSumModel truth(kWater, kBeam, po);
  const Vec2 end = start + direction * (2e-3 * (std::ceil(run / dt) * dt)) + 1.5e-3 * direction;
  const Vec2 spot = end + hot;
  const bool heated = hot != Vec2::Zero();
  for (int k = 0; heated && k < 50; ++k) {
    reference->step(dt, spot, spot, 0.01, 0.01);
    truth.step(dt, spot, spot, 0.01, 0.01);
  }
  for (int k = 0; k * dt < run; ++k) {
    const Vec2 next = start + direction * (2e-3 * (k + 1) * dt);
    const double p = (k % 9) < 3 ? 0.003 : 0.0;
    reference->step(dt, laser, next, p, p);
    truth.step(dt, laser, next, p, p);
    laser = next;
  }
  local->set_state(reference->state());
  const Vec2 droplet = laser + 1.5e-3 * direction;

  ms::Horizon h;
  h.step = 0.03;
  h.steps = 33;
  h.power = {0.003};
  auto fr = reference->forecast(h);
  auto fl = local->forecast(h);
  auto ft = truth.forecast(h);
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const int k_candidates = 24;
  std::vector<Vec2> lasers, velocity;
  std::vector<double> scale;
  for (int c = 0; c < k_candidates; ++c) {
    lasers.push_back(droplet + 2.5e-3 * Vec2(u(rng), u(rng)));
    const double a = std::numbers::pi * u(rng);
    velocity.push_back(speed * (0.5 + 0.5 * u(rng)) * Vec2(std::cos(a), std::sin(a)));
    if (heated && c % 4 == 0) velocity.back() = (spot - droplet) / 1.0 + 1e-3 * Vec2(u(rng), u(rng));  // there in 1 s
    scale.push_back(1.0 + 0.5 * u(rng));
  }
  auto br = fr->begin(lasers, scale), bl = fl->begin(lasers, scale), bt = ft->begin(lasers, scale);
  std::vector<Vec2> at(static_cast<std::size_t>(k_candidates)), gr(at.size()), gl(at.size()), gt(at.size());
  std::vector<double> tr(at.size()), tl(at.size()), tt(at.size());
  double truth_r = 0.0, truth_l = 0.0;
  Comparison out;
  double gmax = 0.0, tmax = 0.0, gerr = 0.0, terr = 0.0;
  for (int k = 1; k <= h.steps; ++k) {
    for (std::size_t c = 0; c < at.size(); ++c) at[c] = droplet + velocity[c] * (k * h.step);
    br->at_step(k, at, gr, tr);
    bl->at_step(k, at, gl, tl);
    bt->at_step(k, at, gt, tt);
    for (std::size_t c = 0; c < at.size(); ++c) {
      truth_r = std::max(truth_r, (gr[c] - gt[c]).norm());
      truth_l = std::max(truth_l, (gl[c] - gt[c]).norm());
      gmax = std::max(gmax, gr[c].norm());
      tmax = std::max(tmax, std::abs(tr[c]));
      gerr = std::max(gerr, (gr[c] - gl[c]).norm());
      terr = std::max(terr, std::abs(tr[c] - tl[c]));
    }
  }
  bl.reset();
  // The same forecast, the candidates in reverse order: identical values
  // (which window answers a probe does not depend on the order).
  {
    std::vector<Vec2> rl(lasers.rbegin(), lasers.rend());
    std::vector<double> rs(scale.rbegin(), scale.rend());
    auto first = fl->begin(lasers, scale), reversed = fl->begin(rl, rs);
    std::vector<Vec2> ra(at.size()), g1(at.size()), g2(at.size());
    std::vector<double> t1(at.size()), t2(at.size());
    for (int k = 1; k <= h.steps; ++k) {
      for (std::size_t c = 0; c < at.size(); ++c) {
        at[c] = droplet + velocity[c] * (k * h.step);
        ra[at.size() - 1 - c] = at[c];
      }
      reversed->at_step(k, ra, g2, t2);
      first->at_step(k, at, g1, t1);
      for (std::size_t c = 0; c < at.size(); ++c)
        if (!(g1[c] == g2[at.size() - 1 - c]) || t1[c] != t2[at.size() - 1 - c]) out.order_independent = false;
    }
  }
  out.windows = local->local_counters().windows;
  out.gradient = gerr / gmax;
  out.truth_cholmod = truth_r / gmax;
  out.truth_local = truth_l / gmax;
  out.temperature = terr / tmax;
  out.probes = local->local_counters().probes;
  out.fallbacks = local->local_counters().fallbacks;
  out.far = local->local_counters().far;
  std::printf("%s: local vs CHOLMOD forecast, %d candidates x %d steps: |d grad| %.2f%% of %.3g K/m, |dT| %.2f%% "
              "of %.3g K; %ld of %ld probes on the CHOLMOD free part, %ld 0 by the far-field bound, %ld windows; "
              "against the pulse sum (no wall): CHOLMOD %.2f%%, local %.2f%%\n",
              mesh_name, k_candidates, h.steps, 100 * out.gradient, gmax, 100 * out.temperature, tmax, out.fallbacks,
              out.probes, out.far, out.windows, 100 * out.truth_cholmod, 100 * out.truth_local);
  return out;
}

}  // namespace

TEST(LocalForecast, AgreesWithTheCholmodForecastOnTheDish) {
  // The §4.5 path's first leg in dish_sec45 (edges <= 0.2 mm along it).
  const Comparison c = compare_forecasts("dish_sec45.msh", Vec2(-5e-3, -3.5e-3), Vec2(1.0, 0.0), 2.0);
  EXPECT_EQ(c.fallbacks, 0);
  EXPECT_TRUE(c.order_independent);
  EXPECT_LT(c.gradient, 0.03);
  EXPECT_LT(c.temperature, 0.03);
  // 40 mm from the wall the pulse sum is the exact field: the difference is
  // the FE forecast's own discretisation error (h = 0.2 mm, CN steps of 30
  // ms); the local forecast, exact in time and spectral in space, is closer.
  EXPECT_LT(c.truth_local, 0.005);
  EXPECT_LT(c.truth_local, c.truth_cholmod);
}

TEST(LocalForecast, DropletsForecastToRunFarGetWindowsOfTheirOwn) {
  // Candidates whose droplets move at up to 12 mm/s leave the first window
  // (7 mm) within the horizon: windows on the cell grid answer them.
  const Comparison c = compare_forecasts("dish_sec45.msh", Vec2(-5e-3, -3.5e-3), Vec2(1.0, 0.0), 2.0,
                                         ms::WallCondition::kDirichlet, 12e-3);
  EXPECT_GT(c.windows, 1);
  EXPECT_EQ(c.fallbacks, 0);
  EXPECT_TRUE(c.order_independent);
  EXPECT_LT(c.gradient, 0.03);
  EXPECT_LT(c.truth_local, c.truth_cholmod);
}

TEST(LocalForecast, AheadOfTheHeatTheFarFieldBoundAnswersWithoutWindows) {
  // The same fast candidates: those that run into cold liquid, where the FE
  // state within D is below the bound's limit, get a free part of 0 (the
  // far-field bound, local_forecast.cc) and no window of their own.
  const Comparison c = compare_forecasts("dish_sec45.msh", Vec2(-5e-3, -3.5e-3), Vec2(1.0, 0.0), 2.0,
                                         ms::WallCondition::kDirichlet, 12e-3);
  EXPECT_GT(c.far, 0);
  EXPECT_LT(c.gradient, 0.03);
  EXPECT_LT(c.truth_local, c.truth_cholmod);
  // A hot spot 8.8 mm away on the path's second leg (in the mesh's fine
  // band), heated 2.5 s before, with candidates heading for it: the bound
  // must refuse there (its gradient is of the order of the droplet's own
  // heat), windows answer, and the forecast stays as close to the exact field
  // (the pulse sum) as without it. A bound that answered 0 there would miss
  // that gradient.
  const Comparison h = compare_forecasts("dish_sec45.msh", Vec2(-5e-3, -3.5e-3), Vec2(1.0, 0.0), 2.0,
                                         ms::WallCondition::kDirichlet, 12e-3, Vec2(4.8e-3, 7.4e-3));
  EXPECT_GT(h.windows, 1);
  EXPECT_EQ(h.fallbacks, 0);
  EXPECT_LT(h.gradient, 0.03);
  EXPECT_LT(h.truth_local, 0.01);
  EXPECT_LT(h.truth_local, h.truth_cholmod);
}

TEST(LocalForecast, NearADirichletWallDynkinsBoundTrustsTheWindow) {
  // dish_wall's path passes 3 mm from the wall at (42, 0) mm; the laser here
  // runs towards the wall and the droplet ends 2 mm from it, closer than
  // the distance D of the window's bound: at a Dirichlet wall the field the
  // window sees on the wall bounds the error (heat_window.h), and it trusts.
  const Comparison c = compare_forecasts("dish_wall.msh", Vec2(38.5e-3, 0.0), Vec2(1.0, 0.0), 1.5);
  EXPECT_EQ(c.fallbacks, 0);
  EXPECT_LT(c.gradient, 0.03);
  EXPECT_LT(c.temperature, 0.03);
}

TEST(LocalForecast, NearARobinWallFallsBackToCholmodAndStillAgrees) {
  // The same at a Robin wall (the field is not 0 there): the probes within D
  // of it read the CHOLMOD free response.
  const Comparison c =
      compare_forecasts("dish_wall.msh", Vec2(38.5e-3, 0.0), Vec2(1.0, 0.0), 1.5, ms::WallCondition::kRobin);
  EXPECT_GT(c.fallbacks, 0);
  EXPECT_LT(c.gradient, 0.03);
  EXPECT_LT(c.temperature, 0.03);
}

namespace {

// A model whose forecasts cannot leave the free response out
// (Forecast::begin_own returns nullptr): the MPC then sums its blocks' full
// forecasts and takes the surplus free responses away.
class WithoutOwnBatches final : public ms::ThermalModel {
 public:
  explicit WithoutOwnBatches(const ms::ThermalModel& inner) : inner_(inner) {}
  void step(double, const Vec2&, const Vec2&, double, double) override {}
  double time() const override { return inner_.time(); }
  double temperature_at(const Vec2& x) const override { return inner_.temperature_at(x); }
  Vec2 gradient_at(const Vec2& x) const override { return inner_.gradient_at(x); }
  void sample(const ms::Grid& grid, std::span<double> out) const override { inner_.sample(grid, out); }
  std::unique_ptr<ms::Forecast> forecast(const ms::Horizon& horizon) const override {
    struct Full final : ms::Forecast {
      std::unique_ptr<ms::Forecast> f;
      std::unique_ptr<ms::ForecastBatch> begin(std::span<const Vec2> laser,
                                               std::span<const double> scale) const override {
        return f->begin(laser, scale);
      }
    };
    auto full = std::make_unique<Full>();
    full->f = inner_.forecast(horizon);
    return full;
  }
  std::unique_ptr<ms::ThermalModel> clone() const override { return nullptr; }

 private:
  const ms::ThermalModel& inner_;
};

// The dish's FE state after the laser ran 1.5 s along the §4.5 path's first leg.
std::unique_ptr<ms::MeshFeThermalModel> heated_local_model() {
  std::string error;
  ms::MeshFeOptions o;
  o.forecast = ms::MeshFeForecastKind::kLocal;
  auto model = ms::MeshFeThermalModel::Create(kWater, kBeam, read_mesh("dish_sec45.msh"), o, &error);
  EXPECT_TRUE(model) << error;
  for (int k = 0; k < 150; ++k) {
    const Vec2 a(-5e-3 + 2e-3 * k * 0.01, -3.5e-3), b(-5e-3 + 2e-3 * (k + 1) * 0.01, -3.5e-3);
    const double p = (k % 9) < 3 ? 0.003 : 0.0;
    model->step(0.01, a, b, p, p);
  }
  return model;
}

}  // namespace

TEST(LocalForecast, OwnBatchesPlusTheDarkForecastEqualTheFullBatches) {
  // By linearity a candidate's field is the free response plus its own: the
  // batch without the free part (begin_own) plus the forecast without power
  // must equal the full batch (the two from a clone of the model, so that
  // their free part is made anew), and forecasts of one model and state
  // share one free part (its window is built once).
  auto model = heated_local_model();
  ms::Horizon h;
  h.step = 0.03;
  h.steps = 33;
  h.power = {0.003, 0.003, 0.0, 0.002};
  h.focus = Vec2(-1.5e-3, -3.5e-3);
  ms::Horizon dark = h;
  dark.power.clear();
  const long windows = model->local_counters().windows;
  auto full = model->forecast(h);
  auto shared = model->forecast(dark);
  EXPECT_EQ(model->local_counters().windows - windows, 1);  // shared
  const auto other = model->clone();
  auto own = other->forecast(h);
  auto free = other->forecast(dark);
  EXPECT_EQ(model->local_counters().windows - windows, 2);  // the clone's own (the counters are shared)
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<Vec2> laser, at(16);
  std::vector<double> scale;
  for (int c = 0; c < 16; ++c) {
    laser.push_back(h.focus + 2e-3 * Vec2(u(rng), u(rng)));
    scale.push_back(1.0 + 0.5 * u(rng));
  }
  ASSERT_TRUE(own->has_own_batches());
  auto bf = full->begin(laser, scale), bo = own->begin_own(laser, scale), bd = free->begin(laser, {});
  ASSERT_TRUE(bo);
  std::vector<Vec2> gf(16), go(16), gd(16);
  std::vector<double> tf(16), to(16), td(16);
  double worst = 0.0, scale_g = 0.0;
  for (int k = 1; k <= h.steps; ++k) {
    for (int c = 0; c < 16; ++c) at[std::size_t(c)] = h.focus + 3e-3 * double(k) / h.steps * Vec2(u(rng), u(rng));
    bf->at_step(k, at, gf, tf);
    bo->at_step(k, at, go, to);
    bd->at_step(k, at, gd, td);
    for (std::size_t c = 0; c < 16; ++c) {
      worst = std::max(worst, (gf[c] - (go[c] + gd[c])).norm());
      scale_g = std::max(scale_g, gf[c].norm());
      EXPECT_NEAR(tf[c], to[c] + td[c], 1e-12 * std::abs(tf[c]) + 1e-18);
    }
  }
  EXPECT_LE(worst, 1e-12 * scale_g);
  EXPECT_GT(scale_g, 0.0);
}

TEST(LocalForecast, TheMpcsBlocksWithOneFreeResponseEqualTheSuperposition) {
  // The tracking MPC's move blocking (3 blocks and a transit) on the local
  // forecast: its own-response batches plus one free response give the same
  // costs and trajectory, to rounding, as summing the full forecasts and
  // taking the surplus free responses away (a model without begin_own, here
  // a clone: its free part is made anew); and the free part is probed once
  // per candidate and step instead of once per block, transit step and dark.
  auto model = heated_local_model();
  const auto copy = model->clone();
  const WithoutOwnBatches classic(*copy);
  namespace mpc = marangoni::mpc;
  mpc::ReferencePath path;
  std::string error;
  ASSERT_TRUE(mpc::ReferencePath::Create(std::vector<Vec2>{{-2e-3, -3.5e-3}, {1e-3, -3.5e-3}, {5.5e-3, 4.3e-3}},
                                         1e-3, &path, &error))
      << error;
  mpc::TrackingMpcOptions o;
  o.horizon = 1.0;
  o.step = 0.03;
  o.period = 0.03;
  o.power = 0.003;
  o.parametrisation = mpc::ControlParametrisation::kBlocks;
  o.blocks = 3;
  o.curvilinear = mpc::CurvilinearUpdate::kProjection;
  o.motion.model = mpc::SpotMotion::kTrapezoid;
  o.motion.feed = 0.02;  // m/s: a slow gantry, so that the transit takes steps of its own
  o.motion.max_transit_steps = 2;
  const ms::Box box{{-45e-3, -45e-3}, {45e-3, 45e-3}};
  mpc::TrackingPredictor separate(path, ms::DropletParameters{}, box, o), summed(path, ms::DropletParameters{}, box, o);
  mpc::TrackingPredictor::Start start;
  start.droplet = {{-1.5e-3, -3.4e-3}, {1e-3, 0.1e-3}};
  model->probe(start.droplet.position, &start.temperature, &start.gradient);
  start.xi = path.project(start.droplet.position);
  start.spot.position = Vec2(-2.5e-3, -3.5e-3);
  separate.prepare(*model, start);
  summed.prepare(classic, start);
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const int n = 12, nb = separate.blocks();
  ASSERT_EQ(nb, 3);
  ASSERT_GT(separate.transit_steps(), 0);
  std::vector<Vec2> laser;
  std::vector<double> fraction;
  for (int i = 0; i < n * nb; ++i) {
    laser.push_back(start.droplet.position + 2e-3 * Vec2(u(rng), u(rng)));
    fraction.push_back(0.5 + 0.5 * u(rng));
  }
  std::vector<double> a(n), b(n);
  ms::LocalForecastCounters& counters = model->local_counters();  // shared with the clone
  const long p0 = counters.probes;
  separate.costs(laser, fraction, a);
  const long p1 = counters.probes;
  summed.costs(laser, fraction, b);
  const long p2 = counters.probes;
  // Heun: two probes per step; 3 blocks + transit steps + dark in the sum.
  EXPECT_EQ(p1 - p0, long(n) * 2 * 33);  // 33 steps
  EXPECT_EQ(p2 - p1, (p1 - p0) * (3 + separate.transit_steps() + 1));
  for (int i = 0; i < n; ++i) EXPECT_NEAR(a[std::size_t(i)], b[std::size_t(i)], 1e-9 * std::abs(b[std::size_t(i)]));
  const auto ta = separate.trajectory(std::span(laser).first(3), std::span(fraction).first(3));
  const auto tb = summed.trajectory(std::span(laser).first(3), std::span(fraction).first(3));
  ASSERT_EQ(ta.droplet.size(), tb.droplet.size());
  for (std::size_t k = 0; k < ta.droplet.size(); ++k)
    EXPECT_NEAR((ta.droplet[k].position - tb.droplet[k].position).norm(), 0.0, 1e-12);
}
