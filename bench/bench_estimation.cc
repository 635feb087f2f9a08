// Per-step cost of the estimators (results/estimation.md): one camera frame
// of the droplet filters (free input, random-walk input), of the droplet
// dual (separate, joint; with a closed-form field so that the filter's own
// cost is what is timed), one report of the gantry dual, and one generic
// Kalman update. The 30 ms budget is the MPC period of Tab. 4.6; the seed's
// camera gives a frame every 125 ms (Tab. 3.1).
#include <benchmark/benchmark.h>

#include <cmath>
#include <vector>

#include "marangoni/estimation/dual.h"
#include "marangoni/estimation/kalman.h"
#include "marangoni/estimation/unknown_input.h"

namespace {

namespace me = marangoni::estimation;
namespace ms = marangoni::solvers;
using Eigen::Vector2d;

// A droplet on a slow circle, sampled at 8 fps with a fixed pseudo-noise;
// several buffers so that the cache does not flatter.
std::vector<Vector2d> frames(int n, int buffer) {
  std::vector<Vector2d> out(n);
  for (int k = 0; k < n; ++k) {
    const double t = 0.125 * k;
    const double jitter = 1e-4 * std::sin(12.9898 * (k + 1000 * buffer));
    out[k] = 5e-3 * Vector2d(std::cos(0.2 * t), std::sin(0.2 * t)) + Vector2d(jitter, -jitter);
  }
  return out;
}

template <me::InputModel kModel>
void BM_DropletFilterFrame(benchmark::State& state) {
  me::DropletFilterOptions options;
  options.input_model = kModel;
  me::DropletPrior prior;
  prior.state.position = Vector2d(5e-3, 0.0);
  const int n = 4096;
  std::vector<std::vector<Vector2d>> data = {frames(n, 0), frames(n, 1), frames(n, 2)};
  auto filter = me::DropletFilter::Create(options, {}, prior, 0.0, nullptr);
  long k = 0;
  for (auto _ : state) {
    const auto& e = filter->add_frame(0.125 * double(k + 1), data[k % 3][k % n]);
    benchmark::DoNotOptimize(e.gradient.data());
    if (++k % n == 0) {
      state.PauseTiming();
      filter = me::DropletFilter::Create(options, {}, prior, 0.0, nullptr);
      k = 0;
      state.ResumeTiming();
    }
  }
}
BENCHMARK(BM_DropletFilterFrame<me::InputModel::kFree>)->Name("BM_DropletFilterFrame/free");
BENCHMARK(BM_DropletFilterFrame<me::InputModel::kRandomWalk>)->Name("BM_DropletFilterFrame/random_walk");

template <me::DualMode kMode>
void BM_DropletDualFrame(benchmark::State& state) {
  me::DropletDualOptions options;
  options.mode = kMode;
  me::DropletPrior prior;
  prior.state.position = Vector2d(5e-3, 0.0);
  const ms::DropletParameters droplet;
  // A Gaussian bump's gradient (K/m): the field a laser leaves, in closed form.
  const auto gradient_at = [](double, const Vector2d& x) {
    return Vector2d(-2.0 * x / 1e-6 * std::exp(-x.squaredNorm() / 1e-6) * 1e-3);
  };
  const int n = 4096;
  const std::vector<Vector2d> data = frames(n, 0);
  auto make = [&] {
    return me::DropletDualEstimator::Create(options, droplet, prior, Vector2d(0.5, 2e-3), 0.0,
                                            gradient_at, nullptr);
  };
  auto estimator = make();
  long k = 0;
  for (auto _ : state) {
    const auto& e = estimator->add_frame(0.125 * double(k + 1), data[k % n]);
    benchmark::DoNotOptimize(e.parameters.data());
    if (++k % n == 0) {
      state.PauseTiming();
      estimator = make();
      k = 0;
      state.ResumeTiming();
    }
  }
}
BENCHMARK(BM_DropletDualFrame<me::DualMode::kSeparate>)->Name("BM_DropletDualFrame/separate");
BENCHMARK(BM_DropletDualFrame<me::DualMode::kJoint>)->Name("BM_DropletDualFrame/joint");

// One 10 ms plant step and one position report (a GRBL status report per step).
template <me::DualMode kMode>
void BM_GantryDualReport(benchmark::State& state) {
  me::GantryDualOptions options;
  options.mode = kMode;
  options.acceleration_noise = 1e-6;
  me::GantryPrior prior;
  auto estimator = me::GantryDualEstimator::Create(options, prior, 0.0, nullptr);
  long k = 0;
  for (auto _ : state) {
    const double t = 0.01 * double(k);
    const Vector2d current(0.05 * std::sin(2.0 * t), 0.04 * std::cos(3.0 * t));
    estimator->advance(0.01, current);
    const auto& e = estimator->measure(Vector2d(1e-3 * std::sin(t), 1e-3 * std::cos(t)));
    benchmark::DoNotOptimize(e.parameters.data());
    ++k;
  }
}
BENCHMARK(BM_GantryDualReport<me::DualMode::kSeparate>)->Name("BM_GantryDualReport/separate");
BENCHMARK(BM_GantryDualReport<me::DualMode::kJoint>)->Name("BM_GantryDualReport/joint");

// Algorithm 1, predict + update, on an n-state system with 2 measurements.
void BM_KalmanStep(benchmark::State& state) {
  const int n = int(state.range(0));
  me::Matrix A = me::Matrix::Identity(n, n) * 0.99, Q = 1e-4 * me::Matrix::Identity(n, n);
  me::Matrix C = me::Matrix::Zero(2, n);
  C(0, 0) = C(1, 1) = 1.0;
  const me::Matrix R = 1e-2 * me::Matrix::Identity(2, 2);
  me::KalmanFilter kf({}, {me::Vector::Zero(n), me::Matrix::Identity(n, n)});
  const me::Vector b = me::Vector::Zero(n), d = me::Vector::Zero(2);
  me::Vector y = me::Vector::Zero(2);
  long k = 0;
  for (auto _ : state) {
    y(0) = std::sin(0.1 * double(k++));
    kf.predict(A, b, Q);
    kf.update(y, C, d, R);
    benchmark::DoNotOptimize(kf.mean().data());
  }
}
BENCHMARK(BM_KalmanStep)->Arg(4)->Arg(6)->Arg(16);

}  // namespace

BENCHMARK_MAIN();
