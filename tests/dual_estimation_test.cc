// Dual estimation (Algorithms 2 and 4) on truths the estimators did not
// make: the gantry by solvers::gantry_step (4.43), the droplet by the plant
// (Heun steps of 5 ms through a pulse-sum field) seen by an 8 fps camera.
// Each Monte Carlo run draws new measurement noise; the parameters must lie
// within their reported 2 sigma in >= 90 % of runs.
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <random>

#include "marangoni/estimation/dual.h"
#include "marangoni/solvers/gantry.h"
#include "marangoni/solvers/plant.h"
#include "marangoni/solvers/pulse_sum_model.h"
#include "estimation_fixtures.h"

namespace {

namespace me = marangoni::estimation;
namespace ms = marangoni::solvers;
using Eigen::Vector2d;
using Eigen::Vector4d;

using marangoni::testing::PushedRun;
using marangoni::testing::Rng;

TEST(GantryDual, TrapezoidStepIsThePlantsGantryStep) {
  const ms::GantryParameters g;  // Tab. 4.1
  ms::GantryState s;
  s.position = Vector2d(1e-3, -2e-3);
  s.velocity = Vector2d(0.01, 0.02);
  s.current = Vector2d(0.1, -0.2);
  const Vector2d next(0.3, 0.05);
  const ms::GantryState t = ms::gantry_step(g, s, next, 0.01);
  Vector4d y;
  y << s.position, s.velocity;
  const Vector4d z = me::gantry_trapezoid_step(y, Vector2d(g.friction / g.mass, g.gain / g.mass),
                                               s.current, next, 0.01);
  EXPECT_LT((z.head<2>() - t.position).norm(), 1e-15);
  EXPECT_LT((z.tail<2>() - t.velocity).norm(), 1e-15);
}

struct Coverage {
  int runs = 0, covered[2] = {0, 0};
  double sigma[2] = {0, 0}, error[2] = {0, 0}, bias[2] = {0, 0};
};

Coverage gantry_monte_carlo(me::DualMode mode, int runs) {
  const ms::GantryParameters g;  // m 1 kg, c 2 N s/m, b 10 N/A
  const Vector2d truth(g.friction / g.mass, g.gain / g.mass);
  const double dt = 0.01;
  const int steps = 1000, every = 5;  // 10 s, reports at 20 Hz
  Coverage c;
  c.runs = runs;
  for (int run = 0; run < runs; ++run) {
    Rng rng(900 + run);
    me::GantryDualOptions options;
    options.mode = mode;
    // The separate filters need force noise: it absorbs the state model's
    // error while p~ is wrong (without it the state filter diverges).
    options.acceleration_noise = mode == me::DualMode::kJoint ? 0.0 : 1e-6;
    options.position_noise = 2e-6;
    me::GantryPrior prior;
    prior.parameters = Vector2d(3.0, 7.0);
    prior.parameter_sigma = Vector2d(2.0, 5.0);
    prior.position_sigma = 1e-5;
    prior.velocity_sigma = 1e-4;
    auto estimator = me::GantryDualEstimator::Create(options, prior, 0.0, nullptr);
    ms::GantryState s;
    for (int k = 1; k <= steps; ++k) {
      const double t = k * dt;
      const Vector2d current(0.05 * std::sin(2.0 * t) + 0.02 * std::sin(7.0 * t),
                             0.04 * std::cos(3.0 * t));
      s = ms::gantry_step(g, s, current, dt);
      estimator->advance(dt, current);
      if (k % every == 0) {
        const Vector2d m = s.position + options.position_noise * Vector2d(rng.normal(), rng.normal());
        const me::GantryDualEstimate& e = estimator->measure(m);
        EXPECT_TRUE(me::advanced(e.status)) << me::to_string(e.status);
      }
    }
    const me::GantryDualEstimate& e = estimator->last();
    for (int i = 0; i < 2; ++i) {
      const double sigma = std::sqrt(e.parameter_covariance(i, i));
      c.covered[i] += std::abs(e.parameters(i) - truth(i)) <= 2.0 * sigma;
      c.sigma[i] += sigma / runs;
      c.error[i] += std::abs(e.parameters(i) - truth(i)) / runs;
    }
  }
  return c;
}

TEST(GantryDual, RecoversFrictionAndGainRatiosWithinTwoSigma) {
  for (auto mode : {me::DualMode::kSeparate, me::DualMode::kJoint}) {
    const Coverage c = gantry_monte_carlo(mode, 100);
    for (int i = 0; i < 2; ++i) {
      EXPECT_GE(c.covered[i], 0.9 * c.runs) << "mode " << int(mode) << " parameter " << i << " mean sigma "
                                  << c.sigma[i] << " mean |error| " << c.error[i];
      // And the data taught it something: the posterior is far tighter than the prior.
      EXPECT_LT(c.sigma[i], (i == 0 ? 2.0 : 5.0) / 20.0);
    }
    std::printf("gantry %s: c/m sigma %.3g |err| %.3g covered %d%%; b/m sigma %.3g |err| %.3g covered %d%%\n",
                mode == me::DualMode::kJoint ? "joint" : "separate", c.sigma[0], c.error[0],
                c.covered[0], c.sigma[1], c.error[1], c.covered[1]);
  }
}

ms::DropletParameters seed_droplet() { return {}; }

PushedRun pushed_run(double duration) { return marangoni::testing::pushed_run(duration, true); }

Coverage droplet_monte_carlo(const PushedRun& data, me::DualMode mode, me::InputModel input,
                             int runs) {
  const ms::DropletParameters p = seed_droplet();
  const Vector2d truth(p.drag / p.mass, p.thermal_gain / p.mass);
  Coverage c;
  c.runs = runs;
  for (int run = 0; run < runs; ++run) {
    Rng rng(300 + run);
    me::DropletDualOptions options;
    options.mode = mode;
    options.filter.input_model = input;
    options.filter.input_noise = 0.5;
    me::DropletPrior prior;
    prior.state = data.truth[0];
    prior.velocity_sigma = 1e-3;
    prior.gradient_sigma = 2.0;
    // The prior: its mean drawn about the truth with the stated 30 % standard
    // deviation, as a Bayesian filter assumes (then a consistent filter
    // covers the truth with its 2 sigma in ~95 % of runs).
    ms::DropletParameters start = p;
    start.drag *= std::max(0.1, 1.0 + 0.3 * rng.normal());
    start.thermal_gain *= std::max(0.1, 1.0 + 0.3 * rng.normal());
    const Vector2d sigma(0.3 * truth(0), 0.3 * std::abs(truth(1)));
    const auto gradient_at = [&](double t, const Vector2d& x) {
      const long frame = std::lround(t / data.frame_dt);
      return Vector2d(data.field.at(frame)->gradient_at(x));
    };
    auto estimator =
        me::DropletDualEstimator::Create(options, start, prior, sigma, 0.0, gradient_at, nullptr);
    EXPECT_NE(estimator, nullptr);
    if (!estimator) return c;
    for (std::size_t k = 1; k < data.t.size(); ++k) {
      const bool drop = rng.uniform() < 0.05;
      const Vector2d y = data.truth[k].position +
                         options.filter.position_noise * Vector2d(rng.normal(), rng.normal());
      const me::DropletDualEstimate& e =
          estimator->add_frame(data.t[k], drop ? Vector2d::Constant(std::nan("")) : y);
      EXPECT_TRUE(me::advanced(e.status)) << me::to_string(e.status);
    }
    const me::DropletDualEstimate& e = estimator->last();
    for (int i = 0; i < 2; ++i) {
      const double s = std::sqrt(e.parameter_covariance(i, i));
      c.covered[i] += std::abs(e.parameters(i) - truth(i)) <= 2.0 * s;
      c.sigma[i] += s / std::abs(truth(i)) / runs;
      c.error[i] += std::abs(e.parameters(i) - truth(i)) / std::abs(truth(i)) / runs;
      c.bias[i] += (e.parameters(i) - truth(i)) / truth(i) / runs;
    }
  }
  return c;
}

TEST(DropletDual, RecoversDragAndGainRatiosWithinTwoSigma) {
  const PushedRun data = pushed_run(30.0);
  std::printf("pushed droplet: %.2f mm travelled, final speed %.2f mm/s\n",
              1e3 * (data.truth.back().position - data.truth.front().position).norm(),
              1e3 * data.truth.back().velocity.norm());
  for (auto mode : {me::DualMode::kSeparate, me::DualMode::kJoint}) {
    for (auto input : {me::InputModel::kRandomWalk, me::InputModel::kFree}) {
      const Coverage c = droplet_monte_carlo(data, mode, input, 200);
      std::printf("droplet %s/%s: c/m rel sigma %.3g rel |err| %.3g covered %d%%; b/m rel sigma "
                  "%.3g rel |err| %.3g covered %d%%; rel bias %.3g %.3g\n",
                  mode == me::DualMode::kJoint ? "joint" : "separate",
                  input == me::InputModel::kFree ? "free" : "random-walk", c.sigma[0], c.error[0],
                  100 * c.covered[0] / c.runs, c.sigma[1], c.error[1], 100 * c.covered[1] / c.runs,
                  c.bias[0], c.bias[1]);
      for (int i = 0; i < 2; ++i) EXPECT_GE(c.covered[i], 0.9 * c.runs) << "parameter " << i;
      if (mode == me::DualMode::kJoint) {
        // b/m is learnt: the posterior is several times tighter than the
        // prior (0.3); c/m is not, in 30 s (drag changes the speed by ~1 %).
        EXPECT_LT(c.sigma[1], 0.15);
        EXPECT_LT(std::abs(c.bias[1]), 0.05);
      } else {
        // Algorithm 4's one-step regression cannot pile up evidence: each
        // frame's second difference (dt^2 b g/m ~ 1e-6 m) is far below the
        // camera's 0.19 mm, and the posterior stays at the prior (README).
        EXPECT_GT(c.sigma[1], 0.25);
      }
    }
  }
}

}  // namespace

namespace {

// The UI-EKF's gradient against the plant's true grad w at the droplet, in
// the same runs as differentiating the camera's positions twice (three-point
// second difference, the drag term added back; computed here).
TEST(DropletFilterOnThePlant, RandomWalkGradientBeatsDoubleDifferencedPositions) {
  const PushedRun data = pushed_run(30.0);
  const ms::DropletParameters p = seed_droplet();
  double filter_sq = 0, free_sq = 0, diff_sq = 0, truth_sq = 0;
  int n_filter = 0, n_diff = 0;
  for (int run = 0; run < 30; ++run) {
    Rng rng(70 + run);
    std::vector<Vector2d> y(data.t.size());
    me::DropletFilterOptions options;
    for (auto& m : y) m = Vector2d(rng.normal(), rng.normal()) * options.position_noise;
    for (std::size_t k = 0; k < y.size(); ++k) y[k] += data.truth[k].position;
    me::DropletPrior prior;
    prior.state = data.truth[0];
    prior.velocity_sigma = 1e-3;
    prior.gradient_sigma = 2.0;
    for (auto model : {me::InputModel::kRandomWalk, me::InputModel::kFree}) {
      options.input_model = model;
      auto filter = me::DropletFilter::Create(options, p, prior, 0.0, nullptr);
      for (std::size_t k = 1; k < y.size(); ++k) {
        const me::DropletEstimate& e = filter->add_frame(data.t[k], y[k]);
        if (data.t[k] < 2.0) continue;  // the prior's transient
        const long frame = std::lround(e.input_time / data.frame_dt);
        const Vector2d truth = data.field.at(frame)->gradient_at(data.truth[frame].position);
        const double sq = (e.gradient - truth).squaredNorm();
        if (model == me::InputModel::kRandomWalk) {
          filter_sq += sq;
          truth_sq += truth.squaredNorm();
          ++n_filter;
        } else {
          free_sq += sq;
        }
      }
    }
    const double dt = data.frame_dt, c = p.drag / p.mass, b = p.thermal_gain / p.mass;
    for (std::size_t k = 1; k + 1 < y.size(); ++k) {
      if (data.t[k] < 2.0) continue;
      const Vector2d a = (y[k + 1] - 2.0 * y[k] + y[k - 1]) / (dt * dt);
      const Vector2d v = (y[k + 1] - y[k - 1]) / (2.0 * dt);
      const Vector2d g = (a + c * v.norm() * v) / b;
      diff_sq += (g - data.field.at(long(k))->gradient_at(data.truth[k].position)).squaredNorm();
      ++n_diff;
    }
  }
  const double filter_rms = std::sqrt(filter_sq / n_filter), free_rms = std::sqrt(free_sq / n_filter);
  const double diff_rms = std::sqrt(diff_sq / n_diff), truth_rms = std::sqrt(truth_sq / n_filter);
  std::printf("gradient RMS error: random walk %.3g, free %.3g, double difference %.3g K/m "
              "(truth RMS %.3g K/m)\n", filter_rms, free_rms, diff_rms, truth_rms);
  EXPECT_LT(filter_rms, 0.5 * diff_rms);
  // The free input is the double difference with the model's drag: as noisy.
  EXPECT_NEAR(free_rms / diff_rms, 1.0, 0.25);
}

}  // namespace
