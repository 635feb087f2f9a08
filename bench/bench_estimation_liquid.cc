// Does one liquid-filter period (Algorithm 5) fit the 30 ms MPC period
// (Tab. 4.6) at the Tab. 4.5 mesh ([0, 16] x [0, 12] mm, 0.3 mm Q4: 52 x 39
// modes)? One period = 3 model steps of 10 ms (O(m) each) + one update with
// the gradient at the droplet (O(m^2)). Modal: all modes and truncated; the
// counters grad_err_K/m, grad_max_K/m: the truncated model's gradient error at
// the droplet against all modes (same laser program, 1 s). Nodal dense: O(n^3)
// per step on small meshes. Run with OMP_NUM_THREADS=1 (Eigen's GEMM would
// otherwise spin OpenMP threads on a shared host). Results:
// results/estimation_liquid.md.
#include <benchmark/benchmark.h>

#include <cmath>

#include "marangoni/estimation/liquid_dual.h"

namespace {

using marangoni::estimation::LiquidDualEstimator;
using marangoni::estimation::LiquidDualOptions;
using marangoni::estimation::LiquidMeasurement;
using marangoni::estimation::LiquidPrior;
namespace solvers = marangoni::solvers;
using solvers::Vec2;

const solvers::Box kTab45{Vec2(0.0, 0.0), Vec2(16e-3, 12e-3)};
constexpr double kDt = 0.01;  // the model step of Tab. 4.6, s

Vec2 laser(double t) { return Vec2(8e-3 + 3e-3 * std::cos(2.0 * t), 6e-3 + 2e-3 * std::sin(2.0 * t)); }
Vec2 droplet(double t) { return Vec2(8e-3 + 0.5e-3 * std::sin(t), 6e-3); }

std::unique_ptr<solvers::SpectralThermalModel> spectral(std::size_t mx, std::size_t my) {
  solvers::SpectralOptions o;
  o.element_size = 0.3e-3;
  o.modes_x = mx;
  o.modes_y = my;
  std::string error;
  return solvers::SpectralThermalModel::Create({}, solvers::LaserBeam{}, kTab45, o, &error);
}

LiquidPrior prior() {
  const solvers::LiquidProperties l;
  return {{1.2 * l.diffusivity(), 0.8 * l.absorption / l.heat_capacity()},
          {0.3 * l.diffusivity(), 0.3 * l.absorption / l.heat_capacity()}, 1e-6};
}

// The truncated model's gradient error at the droplet against all modes over
// 1 s of the laser program at 0.42 W (Tab. 3.1), K/m: the largest absolute
// error, and the largest |grad w| for scale. (A relative error is meaningless
// where the heat has not arrived yet: sqrt(alpha t) is 0.4 mm after 1 s, and the
// truncated modes ring at ~1 K/m where the full field is ~0.)
void truncation_error(std::size_t mx, std::size_t my, double* worst, double* largest) {
  *worst = *largest = 0.0;
  if (mx == 0) return;
  auto full = spectral(0, 0), cut = spectral(mx, my);
  double t = 0.0;
  for (int k = 0; k < 100; ++k, t += kDt) {
    full->step(kDt, laser(t), laser(t + kDt), 0.42, 0.42);
    cut->step(kDt, laser(t), laser(t + kDt), 0.42, 0.42);
    const Vec2 g = full->gradient_at(droplet(t + kDt));
    *worst = std::max(*worst, (cut->gradient_at(droplet(t + kDt)) - g).norm());
    *largest = std::max(*largest, g.norm());
  }
}

void BM_ModalFilterPeriod(benchmark::State& state) {
  const auto mx = std::size_t(state.range(0)), my = std::size_t(state.range(1));
  auto basis = spectral(mx, my);
  LiquidDualOptions o;
  o.process_noise = 1e-9;
  std::string error;
  auto filter = LiquidDualEstimator::CreateModal(*basis, o, prior(), &error);
  if (!filter) {
    state.SkipWithError(error.c_str());
    return;
  }
  double t = 0.0;
  LiquidMeasurement z;
  z.gradient_covariance = 4.0 * Eigen::Matrix2d::Identity();
  for (auto _ : state) {
    for (int s = 0; s < 3; ++s, t += kDt) filter->predict(kDt, laser(t), laser(t + kDt), 0.42, 0.42);
    z.droplet = droplet(t);
    z.gradient = Vec2(1.0, -0.5);
    benchmark::DoNotOptimize(filter->update(z).innovation.nis);
  }
  state.counters["modes"] = double(filter->dimension());
  double worst, largest;
  truncation_error(mx, my, &worst, &largest);
  state.counters["grad_err_K/m"] = worst;
  state.counters["grad_max_K/m"] = largest;
}
BENCHMARK(BM_ModalFilterPeriod)->Args({0, 0})->Args({32, 32})->Args({16, 16})->Unit(benchmark::kMillisecond);

// The dense nodal filter: one model step + one update, O(n^3), on
// [0, 6] x [0, 4.8] mm with elements of 0.6, 0.4, 0.3 and 0.24 mm.
void BM_NodalFilterStep(benchmark::State& state) {
  const double h = double(state.range(0)) * 1e-5;
  solvers::FeOptions fe;
  fe.element_size = h;
  const solvers::Box box{Vec2(0.0, 0.0), Vec2(6e-3, 4.8e-3)};
  std::string error;
  LiquidDualOptions o;
  o.process_noise = 1e-9;
  auto filter = LiquidDualEstimator::CreateNodal(solvers::LaserBeam{}, box, fe, o, prior(), &error);
  if (!filter) {
    state.SkipWithError(error.c_str());
    return;
  }
  double t = 0.0;
  LiquidMeasurement z;
  z.gradient_covariance = 4.0 * Eigen::Matrix2d::Identity();
  for (auto _ : state) {
    const Vec2 a(3e-3 + 1e-3 * std::cos(t), 2.4e-3), b(3e-3 + 1e-3 * std::cos(t + kDt), 2.4e-3);
    filter->predict(kDt, a, b, 0.42, 0.42);
    t += kDt;
    z.droplet = Vec2(2e-3, 2.4e-3);
    z.gradient = Vec2(1.0, -0.5);
    benchmark::DoNotOptimize(filter->update(z).innovation.nis);
  }
  state.counters["n"] = double(filter->dimension());
}
BENCHMARK(BM_NodalFilterStep)->Arg(60)->Arg(40)->Arg(30)->Arg(24)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
