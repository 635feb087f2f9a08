// Baselines of the reference models: cost per pulse term of the scalar
// pulse sum (2.45) and per plant step. The fast engine is measured against these.
#include <benchmark/benchmark.h>

#include <random>

#include "marangoni/kernels/pulse_kernels.h"
#include "marangoni/solvers/plant.h"
#include "marangoni/solvers/pulse_sum_model.h"

namespace {

using marangoni::solvers::Vec2;

marangoni::solvers::PulseSumModel make_history(std::size_t pulses, double dt) {
  marangoni::solvers::LiquidProperties liquid;
  marangoni::solvers::LaserBeam beam;
  marangoni::solvers::PulseSumModel model(liquid, beam);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-5e-3, 5e-3);
  for (std::size_t k = 0; k < pulses; ++k) {
    model.step(dt, Vec2(u(rng), u(rng)), Vec2(u(rng), u(rng)), 0.42, 0.42);
  }
  return model;
}

// ns per pulse term: the scalar reference sum at one query point.
void BM_PulseSumNaive(benchmark::State& state) {
  const auto pulses = static_cast<std::size_t>(state.range(0));
  const auto model = make_history(pulses, 0.01);
  double x = 1e-3;
  for (auto _ : state) {
    auto f = marangoni::kernels::pulse_sum_naive(model.pulses(), model.constants(), model.time(), x, 2e-3);
    benchmark::DoNotOptimize(f);
    x += 1e-9;
  }
  state.SetItemsProcessed(state.iterations() * state.range(0));
  state.counters["ns_per_term"] = benchmark::Counter(
      double(state.range(0)), benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_PulseSumNaive)->Arg(1000)->Arg(6000)->Arg(30000);

}  // namespace

BENCHMARK_MAIN();
