// Pulse kernels against the closed forms of seed §2.3.1 and the laws they obey.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <string>
#include <limits>
#include <numbers>
#include <random>

#include "marangoni/kernels/distance_transform.h"
#include "marangoni/kernels/exponential_integral.h"
#include "marangoni/kernels/pulse_kernels.h"

namespace mk = marangoni::kernels;
using std::numbers::pi;

namespace {

// Tab. 3.2 water: rho = 997, c_p = 4186, k = 0.6; beta = 70.7 1/m.
constexpr double kRho = 997.0, kCp = 4186.0, kK = 0.6, kBeta = 70.7;
constexpr double kAlpha = kK / (kRho * kCp);

mk::PulseConstants constants(double beam_radius) {
  return {kAlpha, kRho * kCp, kBeta, beam_radius * beam_radius};
}

// Lemma 1 (2.20), typed from the seed.
double lemma1(double E, double t, double r) {
  return kBeta * E / (4.0 * pi * kK) / t * std::exp(-r * r / (4.0 * kAlpha * t));
}
// Lemma 2 with erratum 1 applied (exponent -2 r^2 / s, as in 2.42-2.45).
double lemma2(double E, double t, double r, double rl) {
  const double s = 8.0 * kAlpha * t + rl * rl;
  return kBeta * E / (pi * kRho * kCp) * 2.0 / s * std::exp(-2.0 * r * r / s);
}

// rho c_p * integral(w dA) on [-L, L]^2 by the trapezoid rule (spectrally
// accurate for a Gaussian that has decayed at the edges).
double heat_content(const std::function<double(double, double)>& w, double L, int n) {
  const double h = 2.0 * L / n;
  double sum = 0.0;
  for (int i = 0; i <= n; ++i) {
    for (int j = 0; j <= n; ++j) {
      const double wi = (i == 0 || i == n) ? 0.5 : 1.0;
      const double wj = (j == 0 || j == n) ? 0.5 : 1.0;
      sum += wi * wj * w(-L + i * h, -L + j * h);
    }
  }
  return kRho * kCp * sum * h * h;
}

TEST(PulseKernels, PointPulseIsLemma1AtRandomPointsAndAges) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> age(1e-3, 100.0), pos(-5e-3, 5e-3), energy(1e-4, 1.0);
  const auto c = constants(0.0);
  for (int n = 0; n < 1000; ++n) {
    const double t = age(rng), dx = pos(rng), dy = pos(rng), E = energy(rng);
    const auto f = mk::pulse_field(c, E, t, dx, dy);
    const double expected = lemma1(E, t, std::hypot(dx, dy));
    EXPECT_NEAR(f.temperature, expected, 1e-13 * lemma1(E, t, 0.0));
  }
}

TEST(PulseKernels, GaussianPulseIsCorrectedLemma2AtRandomPointsAndAges) {
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> age(1e-3, 100.0), pos(-5e-3, 5e-3), energy(1e-4, 1.0),
      radius(0.1e-3, 2e-3);
  for (int n = 0; n < 1000; ++n) {
    const double t = age(rng), dx = pos(rng), dy = pos(rng), E = energy(rng), rl = radius(rng);
    const auto f = mk::pulse_field(constants(rl), E, t, dx, dy);
    EXPECT_NEAR(f.temperature, lemma2(E, t, std::hypot(dx, dy), rl),
                1e-13 * lemma2(E, t, 0.0, rl));
  }
}

// The kernel solves the heat equation dw/dt = alpha lap(w) (2.30) away from t = 0:
// central differences in t and x, y; the residual is small against dw/dt.
TEST(PulseKernels, GaussianPulseSolvesTheHeatEquation) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> age(0.05, 20.0), pos(-3e-3, 3e-3);
  const auto c = constants(1e-3);
  for (int n = 0; n < 50; ++n) {
    const double t = age(rng), x = pos(rng), y = pos(rng);
    auto w = [&](double tt, double xx, double yy) {
      return mk::pulse_field(c, 1.0, tt, xx, yy).temperature;
    };
    const double ht = 1e-4 * t, hx = 2e-6;
    const double dwdt = (w(t + ht, x, y) - w(t - ht, x, y)) / (2 * ht);
    const double lap = (w(t, x + hx, y) + w(t, x - hx, y) + w(t, x, y + hx) + w(t, x, y - hx) -
                        4 * w(t, x, y)) / (hx * hx);
    const double scale = std::abs(dwdt) + std::abs(kAlpha * lap) + 1e-3 * w(t, 0, 0) / t;
    EXPECT_LT(std::abs(dwdt - kAlpha * lap), 1e-4 * scale) << "t=" << t << " x=" << x;
  }
}

// (2.40): as t -> 0+ the Gaussian pulse is the absorbed energy density of (2.29).
TEST(PulseKernels, GaussianPulseStartsAsTheBeamProfile) {
  const double rl = 1e-3, E = 0.01;
  const auto c = constants(rl);
  for (double r : {0.0, 0.3e-3, 1e-3, 2e-3}) {
    const double initial = 2.0 * kBeta * E / (pi * rl * rl * kRho * kCp) * std::exp(-2 * r * r / (rl * rl));
    EXPECT_NEAR(mk::pulse_field(c, E, 1e-12, r, 0.0).temperature, initial, 1e-7 * initial + 1e-300);
  }
}

// rho c_p integral(w dA) = beta E at every age (the energy balance 2.36), to
// 1e-6; with the exponent as printed in (2.32) it would be 2 beta E.
TEST(PulseKernels, AbsorbedEnergyIsConservedAtEveryAge) {
  const double E = 0.42 * 0.01;
  for (double rl : {0.0, 0.25e-3, 1.02e-3}) {
    const auto c = constants(rl);
    for (double t : {1e-3, 1e-2, 0.1, 1.0, 10.0, 100.0}) {
      const double s = 8 * kAlpha * t + rl * rl;
      const double L = 6.0 * std::sqrt(s);
      const double q = heat_content(
          [&](double x, double y) { return mk::pulse_field(c, E, t, x, y).temperature; }, L, 400);
      EXPECT_NEAR(q / (kBeta * E), 1.0, 1e-6) << "r_L=" << rl << " t=" << t;
      if (rl > 0) {
        const double printed = heat_content(
            [&](double x, double y) {
              return kBeta * E / (pi * kRho * kCp) * 2 / s * std::exp(-(x * x + y * y) / s);
            },
            2 * L, 400);
        EXPECT_NEAR(printed / (kBeta * E), 2.0, 1e-6) << "erratum 1: (2.32) as printed";
      }
    }
  }
}

TEST(PulseKernels, GradientIsTheDerivativeOfTemperature) {
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> age(0.01, 30.0), pos(-4e-3, 4e-3);
  const auto c = constants(0.5e-3);
  for (int n = 0; n < 200; ++n) {
    const double t = age(rng), x = pos(rng), y = pos(rng), h = 1e-7;
    const auto f = mk::pulse_field(c, 1.0, t, x, y);
    const double gx = (mk::pulse_field(c, 1.0, t, x + h, y).temperature -
                       mk::pulse_field(c, 1.0, t, x - h, y).temperature) / (2 * h);
    const double gy = (mk::pulse_field(c, 1.0, t, x, y + h).temperature -
                       mk::pulse_field(c, 1.0, t, x, y - h).temperature) / (2 * h);
    const double scale = std::hypot(gx, gy) + 1e-6 * f.temperature / std::sqrt(kAlpha * t);
    EXPECT_NEAR(f.gradient_x, gx, 1e-5 * scale);
    EXPECT_NEAR(f.gradient_y, gy, 1e-5 * scale);
  }
}

// r_L -> 0: the Gaussian kernel tends to the point kernel, at rate r_L^2.
TEST(PulseKernels, GaussianTendsToPointSourceAsRadiusVanishes) {
  const double t = 0.5, x = 0.4e-3, y = -0.2e-3;
  const auto point = mk::pulse_field(constants(0.0), 1.0, t, x, y);
  double previous = 0.0;
  for (double rl = 0.1e-3; rl > 1e-6; rl /= 2) {
    const auto g = mk::pulse_field(constants(rl), 1.0, t, x, y);
    const double error = std::abs(g.temperature - point.temperature) / point.temperature;
    if (previous > 0.0) {
      EXPECT_NEAR(previous / error, 4.0, 0.15) << "r_L=" << rl;
    }
    previous = error;
  }
  EXPECT_LT(previous, 1e-5);
}

// Erratum 3: a pulse acts only after its emission; the naive sum skips it.
TEST(PulseKernels, FuturePulsesDoNotContribute) {
  const auto c = constants(1e-3);
  std::vector<double> x{0.0, 1e-3}, y{0.0, 0.0}, e{1e-3, 5e-3}, t{0.0, 2.0};
  const mk::PulseView both{x, y, e, t};
  const mk::PulseView first{std::span(x).first(1), std::span(y).first(1), std::span(e).first(1),
                            std::span(t).first(1)};
  for (double now : {1.0, 2.0}) {
    const auto a = mk::pulse_sum_naive(both, c, now, 0.5e-3, 0.2e-3);
    const auto b = mk::pulse_sum_naive(first, c, now, 0.5e-3, 0.2e-3);
    EXPECT_EQ(a.temperature, b.temperature);
    EXPECT_EQ(a.gradient_x, b.gradient_x);
  }
  EXPECT_GT(mk::pulse_sum_naive(both, c, 2.5, 0.5e-3, 0.2e-3).temperature,
            mk::pulse_sum_naive(first, c, 2.5, 0.5e-3, 0.2e-3).temperature);
}

}  // namespace

#include "marangoni/kernels/moving_source.h"
#include "marangoni/kernels/pulse_simd.h"

namespace {

// Lemma 3 against a long pulse sum (2.44) of point pulses emitted along the
// path at 1 ms (midpoint rule), away from the source, App. A's u = 5 mm/s.
TEST(MovingSource, Lemma3AgreesWithALongExactPulseSum) {
  const auto c = constants(0.0);
  const double u = 5e-3, p = 0.5, dt = 1e-3, T = 12.0;
  std::vector<double> x, y, e, t;
  for (int k = 0; k * dt < T; ++k) {
    x.push_back(u * (k + 0.5) * dt);
    y.push_back(0.0);
    e.push_back(p * dt);
    t.push_back((k + 0.5) * dt);
  }
  const mk::PulseView pulses{x, y, e, t};
  const double source = u * T;
  for (auto [xi, eta] : {std::pair{-3e-3, 0.5e-3}, {-1e-3, 0.3e-3}, {1e-3, 0.2e-3}, {0.5e-3, -1e-3},
                         {-6e-3, 0.0}, {0.0, 2e-3}}) {
    const auto lemma = mk::moving_point_source(c, p, u, xi, eta);
    double w = 0, gx = 0, gy = 0;
    const double qx = source + xi, qy = eta;
    mk::pulse_sum_direct(pulses, c, T, {&qx, 1}, {&qy, 1}, {{&w, 1}, {&gx, 1}, {&gy, 1}});
    EXPECT_NEAR(w / lemma.temperature, 1.0, 2e-3) << xi << " " << eta;
    EXPECT_NEAR(gx, lemma.gradient_x, 3e-3 * std::hypot(lemma.gradient_x, lemma.gradient_y));
    EXPECT_NEAR(gy, lemma.gradient_y, 3e-3 * std::hypot(lemma.gradient_x, lemma.gradient_y));
  }
}

// (3.11) on the axis is the derivative of (2.49).
TEST(MovingSource, GradientIsTheDerivativeOfLemma3) {
  const auto c = constants(0.0);
  for (auto [xi, eta] : {std::pair{-2e-3, 0.4e-3}, {1e-3, -0.7e-3}, {-0.3e-3, 0.0}}) {
    const double h = 1e-8;
    const auto f = mk::moving_point_source(c, 0.5, 5e-3, xi, eta);
    const double gx = (mk::moving_point_source(c, 0.5, 5e-3, xi + h, eta).temperature -
                       mk::moving_point_source(c, 0.5, 5e-3, xi - h, eta).temperature) / (2 * h);
    EXPECT_NEAR(f.gradient_x, gx, 1e-6 * std::abs(gx) + 1e-9);
    if (eta != 0.0) {
      const double gy = (mk::moving_point_source(c, 0.5, 5e-3, xi, eta + h).temperature -
                         mk::moving_point_source(c, 0.5, 5e-3, xi, eta - h).temperature) / (2 * h);
      EXPECT_NEAR(f.gradient_y, gy, 1e-6 * std::abs(gy));
    }
  }
}

}  // namespace

// The distance transform against its brute-force twin on random seed
// patterns (sparse to dense, odd shapes), and against the closed form of one
// seed and of a wall of seeds (a column: the distance is |i - a|).
TEST(DistanceTransform, EqualsBruteForceOnRandomSeeds) {
  std::mt19937_64 rng(20261224);
  for (int trial = 0; trial < 60; ++trial) {
    const int nx = 1 + int(rng() % 40), ny = 1 + int(rng() % 40);
    const double density = std::pow(10.0, -3.0 * double(rng() % 1000) / 1000.0);
    std::vector<char> seed(std::size_t(nx * ny));
    for (char& s : seed) s = double(rng() % 100000) / 100000.0 < density ? 1 : 0;
    std::vector<double> fast(seed.size()), naive(seed.size());
    marangoni::kernels::squared_distance_transform(seed, nx, ny, fast);
    marangoni::kernels::squared_distance_transform_naive(seed, nx, ny, naive);
    for (std::size_t i = 0; i < seed.size(); ++i) ASSERT_EQ(fast[i], naive[i]) << "trial " << trial << " node " << i;
  }
}

TEST(DistanceTransform, ClosedForms) {
  const int nx = 23, ny = 17;
  std::vector<char> seed(std::size_t(nx * ny), 0);
  std::vector<double> d(seed.size());
  marangoni::kernels::squared_distance_transform(seed, nx, ny, d);
  for (double v : d) EXPECT_EQ(v, marangoni::kernels::kNoSeed);
  seed[std::size_t(5 * nx + 7)] = 1;
  marangoni::kernels::squared_distance_transform(seed, nx, ny, d);
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) EXPECT_EQ(d[std::size_t(j * nx + i)], double((i - 7) * (i - 7) + (j - 5) * (j - 5)));
  std::fill(seed.begin(), seed.end(), 0);
  for (int j = 0; j < ny; ++j) seed[std::size_t(j * nx + 19)] = 1;
  marangoni::kernels::squared_distance_transform(seed, nx, ny, d);
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) EXPECT_EQ(d[std::size_t(j * nx + i)], double((i - 19) * (i - 19)));
  std::vector<double> wrong(3);
  EXPECT_THROW(marangoni::kernels::squared_distance_transform(seed, nx, ny, wrong), std::invalid_argument);
}

namespace {

// E1 computed apart from the code under test, in long double: the series
// A&S 5.1.11 below 2 (80 terms); above, the continued fraction A&S 5.1.22 in
// its even form, e^-x / (x + 1 - 1^2 / (x + 3 - 2^2 / (x + 5 - ...))), by
// Lentz's method.
long double e1_independent(long double x) {
  if (x < 2.0L) {
    long double sum = 0.0L, power = 1.0L, factorial = 1.0L;
    for (int n = 1; n <= 80; ++n) {
      power *= x;
      factorial *= n;
      sum += (n % 2 == 1 ? 1.0L : -1.0L) * power / (n * factorial);
    }
    return -std::numbers::egamma_v<long double> - std::log(x) + sum;
  }
  const long double tiny = 1e-300L;
  long double b = x + 1.0L, c = 1.0L / tiny, d = 1.0L / b, f = d;
  for (int i = 1; i < 10000; ++i) {
    const long double a = -static_cast<long double>(i) * static_cast<long double>(i);
    b += 2.0L;
    d = 1.0L / (a * d + b);
    c = b + a / c;
    const long double delta = c * d;
    f *= delta;
    if (std::abs(delta - 1.0L) < 1e-21L) break;
  }
  return f * std::exp(-x);
}

}  // namespace

TEST(ExponentialIntegral, MatchesTheTableOfAbramowitzAndStegun) {
  // A&S Table 5.1 and DLMF 6.3, relative 1e-14 (the fast version's bound).
  EXPECT_NEAR(mk::exponential_integral_e1(0.5) / 0.5597735947761608, 1.0, 1e-14);
  EXPECT_NEAR(mk::exponential_integral_e1(1.0) / 0.2193839343955203, 1.0, 1e-14);
  EXPECT_NEAR(mk::exponential_integral_e1(2.0) / 0.04890051070806112, 1.0, 1e-14);
  EXPECT_NEAR(mk::exponential_integral_e1(5.0) / 1.148295591275326e-3, 1.0, 1e-14);
  EXPECT_NEAR(mk::exponential_integral_e1(10.0) / 4.156968929685324e-6, 1.0, 1e-14);
  EXPECT_EQ(mk::exponential_integral_e1(0.0), std::numeric_limits<double>::infinity());
  EXPECT_TRUE(std::isnan(mk::exponential_integral_e1(-1.0)));
  EXPECT_TRUE(std::isnan(mk::exponential_integral_e1(std::numeric_limits<double>::quiet_NaN())));
  EXPECT_EQ(mk::exponential_integral_e1(700.0), 0.0);
}

TEST(ExponentialIntegral, FastAndNaiveEqualAnIndependentEvaluationAtRandomPoints) {
  // Log-uniform in [1e-6, 700): every segment of the fast version, and the
  // naive twin (std::expint; the asymptotic series from 100) with it.
  std::mt19937_64 rng(5111);
  std::uniform_real_distribution<double> log_x(std::log(1e-6), std::log(699.9));
  double worst_fast = 0.0, worst_naive = 0.0;
  for (int i = 0; i < 20000; ++i) {
    const double x = std::exp(log_x(rng));
    const long double ref = e1_independent(x);
    worst_fast = std::max(worst_fast, double(std::abs((mk::exponential_integral_e1(x) - ref) / ref)));
    worst_naive = std::max(worst_naive, double(std::abs((mk::exponential_integral_e1_naive(x) - ref) / ref)));
  }
  EXPECT_LT(worst_fast, 3e-14);
  EXPECT_LT(worst_naive, 3e-14);
  // Every segment's ends and middle, on both sides of every octave boundary.
  for (int e = 0; e <= 10; ++e)
    for (double m : {0.5, 0.5625, 0.625, 0.6875, 0.75, 0.8125, 0.875, 0.9375, std::nextafter(1.0, 0.0)}) {
      const double x = std::ldexp(m, e);
      if (x >= 700.0) continue;
      const long double ref = e1_independent(x);
      EXPECT_LT(std::abs((mk::exponential_integral_e1(x) - ref) / ref), 3e-14) << "x = " << x;
    }
}

TEST(ExponentialIntegral, MatchesScipyAtItsCommittedPoints) {
  // A peer: scipy.special.exp1 at 240 random points and every segment
  // boundary (tests/data/make_e1_scipy.py wrote tests/data/e1_scipy.csv once).
  std::ifstream in(MARANGONI_SOURCE_DIR "/tests/data/e1_scipy.csv");
  ASSERT_TRUE(in) << "tests/data/e1_scipy.csv";
  std::string line;
  int rows = 0;
  double worst = 0.0;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    const std::size_t comma = line.find(',');
    const double x = std::stod(line.substr(0, comma)), e1 = std::stod(line.substr(comma + 1));
    worst = std::max(worst, std::abs(mk::exponential_integral_e1(x) - e1) / e1);
    ++rows;
  }
  EXPECT_EQ(rows, 284);
  EXPECT_LT(worst, 3e-14);
}

