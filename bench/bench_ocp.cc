// Seed §4.3.1 "Gradient-based optimizer": is the analytic Jacobian (App. B)
// cheaper than finite differences, and what does a whole IPOPT solve cost
// with each? Both variants run in the same binary on the same problem
// (paper Tab. I parameters, the laser 0.3 mm behind the droplet).
// results/ocp.md holds the numbers and the machine.
#include <benchmark/benchmark.h>

#include <numbers>

#include "marangoni/ocp/min_time.h"
#include "marangoni/ocp/solve.h"
#include "marangoni/ocp/trajectory.h"

namespace {

using marangoni::ocp::Problem;
using marangoni::ocp::Scheme;
using marangoni::ocp::Transcription;
using marangoni::ocp::Vec2;

Problem paper_problem(int nodes, Scheme scheme) {
  Problem p;
  p.liquid.density = 997.0;
  p.liquid.specific_heat = 4186.0;
  p.liquid.conductivity = 0.609;
  p.liquid.absorption = 0.06;
  p.beam_radius = 0.5e-3;
  p.power = 0.5;
  p.droplet.mass = 3.351e-5;
  p.droplet.thermal_gain = -1.44e-9;
  p.droplet.drag = 7.976e-4;
  p.gantry.friction = 10.0;
  p.initial.setZero();
  p.initial.segment<2>(marangoni::ocp::kDropletPosition) = Vec2(1e-3, 0.0);
  p.initial.segment<2>(marangoni::ocp::kLaserPosition) = Vec2(0.7e-3, 0.0);
  p.target = Vec2(3e-3, 0.0);
  p.domain.lower = Vec2(-5e-3, -5e-3);
  p.domain.upper = Vec2(10e-3, 5e-3);
  p.nodes = nodes;
  p.scheme = scheme;
  return p;
}

// The guess of ocp_test: the laser accelerating at 0.1 mm/s^2 behind the droplet.
Eigen::VectorXd guess(const Problem& p, double final_time) {
  std::vector<Vec2> laser(std::size_t(p.nodes) + 1);
  for (int k = 0; k <= p.nodes; ++k) {
    const double t = final_time * k / p.nodes;
    laser[std::size_t(k)] = Vec2(0.7e-3 + 0.5 * 1e-4 * t * t, 0.0);
  }
  return marangoni::ocp::guess_from_laser_path(p, final_time, laser);
}

template <bool kAnalytic>
void BM_Jacobian(benchmark::State& state) {
  const Problem p =
      paper_problem(int(state.range(0)), state.range(1) ? Scheme::kTrapezoid : Scheme::kEuler);
  const Transcription t(p);
  // Several points, so that the cache does not flatter.
  std::vector<Eigen::VectorXd> xs{guess(p, 3.0), guess(p, 3.5), guess(p, 4.0)};
  std::vector<double> values;
  std::size_t i = 0;
  for (auto _ : state) {
    if constexpr (kAnalytic)
      t.jacobian_values(xs[i++ % xs.size()], &values);
    else
      t.jacobian_values_finite_difference(xs[i++ % xs.size()], &values);
    benchmark::DoNotOptimize(values.data());
  }
  state.counters["nnz"] = double(values.size());
  state.counters["n_x"] = double(t.variables());
}
void BM_JacobianAnalytic(benchmark::State& s) { BM_Jacobian<true>(s); }
void BM_JacobianFiniteDifference(benchmark::State& s) { BM_Jacobian<false>(s); }
BENCHMARK(BM_JacobianAnalytic)->ArgsProduct({{25, 50, 100}, {0, 1}})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_JacobianFiniteDifference)
    ->ArgsProduct({{25, 50, 100}, {0, 1}})
    ->Unit(benchmark::kMillisecond);

// A whole solve (trapezoid after the Euler warm start, N = 40, as ocp_test).
template <bool kAnalytic>
void BM_Solve(benchmark::State& state) {
  const Problem p = paper_problem(40, Scheme::kTrapezoid);
  const Eigen::VectorXd x0 = guess(p, 3.5);
  marangoni::ocp::SolverOptions options;
  options.finite_difference_jacobian = !kAnalytic;
  marangoni::ocp::SolveSummary s;
  for (auto _ : state) {
    s = marangoni::ocp::solve(p, x0, options);
    benchmark::ClobberMemory();  // (DoNotOptimize on a double lvalue corrupted it here:
                                 // benchmark 1.7)
  }
  state.counters["final_time_s"] = benchmark::Counter(s.final_time);
  state.counters["iterations"] = double(s.iterations + s.warm_start_iterations);
  state.counters["converged"] = s.converged() ? 1.0 : 0.0;
  state.counters["jacobian_s"] = s.jacobian_time;
}
void BM_SolveAnalytic(benchmark::State& s) { BM_Solve<true>(s); }
void BM_SolveFiniteDifference(benchmark::State& s) { BM_Solve<false>(s); }
BENCHMARK(BM_SolveAnalytic)->Unit(benchmark::kSecond)->Iterations(1)->Repetitions(3);
BENCHMARK(BM_SolveFiniteDifference)->Unit(benchmark::kSecond)->Iterations(1)->Repetitions(3);

}  // namespace

BENCHMARK_MAIN();
