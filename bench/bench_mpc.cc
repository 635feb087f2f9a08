// MPC solve wall time per thermal backend and thread count (results/mpc.md).
//
// The Tab. 4.6/4.7 setup of scenarios/sec4_5_*.toml (T_horiz = 1 s,
// dt_MPC = T_MPC = 30 ms, <= 200 evaluations), with the plant's state taken
// after 1 s of closed loop (a history, a moving droplet). Two searches:
//   typical: the preset's options (TolX = 0.05 mm ends most solves early);
//   worst:   TolX = TolMesh = 0, so every solve spends MaxFunEvals = 200.
// Backends: pulse sum (the same liquid, beam and path), FE through CHOLMOD
// multi-RHS, FE through the spectral path. Plus the closed loop's speed:
// simulated seconds per wall second over the whole preset run.
#include <benchmark/benchmark.h>
#include <malloc.h>

#include <chrono>
#include <memory>
#include <string>

#include "marangoni/io/scenario.h"
#include "marangoni/mpc/simulation.h"
#include "marangoni/mpc/tracking_mpc.h"

namespace {

using namespace marangoni;

enum Backend { kPulseSum = 0, kFeCholmod = 1, kSpectral = 2 };
const char* kNames[] = {"pulse sum", "FE (CHOLMOD)", "FE (spectral)"};

io::Scenario scenario_for(int backend) {
  const std::string dir = MARANGONI_SOURCE_DIR "/scenarios/";
  io::Scenario s;
  io::ScenarioError e;
  const char* file = backend == kSpectral ? "sec4_5_spectral_mpc.toml" : "sec4_5_fe_mpc.toml";
  if (!io::load_scenario(dir + file, &s, &e)) throw std::runtime_error(e.what());
  if (backend == kPulseSum) s.thermal_model = io::ThermalModelType::kPulseSum;
  return s;
}

struct Setup {
  io::Scenario scenario;
  std::unique_ptr<solvers::Plant> plant;
  std::unique_ptr<mpc::TrackingMpcController> controller;
};

// The preset after `warmup` seconds of its own closed loop.
Setup warmed(int backend, int threads, bool worst, double warmup = 1.0) {
  Setup s;
  s.scenario = scenario_for(backend);
  s.scenario.mpc.threads = threads;
  if (worst) {
    s.scenario.mpc.tol_x = 0.0;
    s.scenario.mpc.tol_mesh = 0.0;
  }
  s.plant = std::make_unique<solvers::Plant>(io::make_plant(s.scenario));
  s.controller = std::make_unique<mpc::TrackingMpcController>(
      *s.plant, io::make_path(s.scenario), s.scenario.domain, io::make_mpc_options(s.scenario));
  mpc::SimulationOptions o;
  o.duration = warmup;
  mpc::simulate(*s.plant, *s.controller, o);
  return s;
}

// One MPC solve at a fixed state: the Tab. 4.6/4.7 setup.
void BM_MpcSolve(benchmark::State& state) {
  const int backend = int(state.range(0)), threads = int(state.range(1));
  const bool worst = state.range(2) != 0;
  Setup s = warmed(backend, threads, worst);
  double evaluations = 0.0, solves = 0.0;
  for (auto _ : state) {
    const auto r = s.controller->solve(s.plant->state());
    evaluations += r.evaluations;
    solves += 1.0;
    benchmark::DoNotOptimize(r.cost);
  }
  state.counters["evaluations"] = evaluations / solves;
  state.counters["N_MPC"] = io::make_mpc_options(s.scenario).steps();
  state.counters["T_MPC_ms"] = 1e3 * s.scenario.mpc.period;
  state.SetLabel(std::string(kNames[backend]) + (worst ? ", 200 evaluations" : ", preset TolX"));
}
BENCHMARK(BM_MpcSolve)
    ->ArgsProduct({{kPulseSum, kFeCholmod, kSpectral}, {1, 2}, {0, 1}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

// The whole closed loop of the preset: simulated time per wall time.
void BM_ClosedLoop(benchmark::State& state) {
  const int backend = int(state.range(0)), threads = int(state.range(1));
  double simulated = 0.0, wall = 0.0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    Setup s = warmed(backend, threads, false, 0.0);
    mpc::SimulationOptions o;
    o.duration = s.scenario.duration;
    o.droplet_bounds = s.scenario.domain;
    const mpc::ReferencePath& path = s.controller->path();
    o.finished = [&path](const solvers::Plant& p) {
      return path.project(p.state().droplet.position).s >= path.length();
    };
    const auto summary = mpc::simulate(*s.plant, *s.controller, o);
    simulated += summary.final_time;
    wall += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  state.counters["real_time_factor"] = simulated / wall;
  state.SetLabel(kNames[backend]);
}
BENCHMARK(BM_ClosedLoop)
    ->ArgsProduct({{kPulseSum, kFeCholmod, kSpectral}, {1, 2}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(1);

}  // namespace

int main(int argc, char** argv) {
  // As the marangoni program does (app/main.cc): forecasts reuse heap pages.
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
  mallopt(M_TRIM_THRESHOLD, 512 << 20);
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 2;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
