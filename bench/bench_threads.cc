// Is the default thread count ever slower than one thread (results/threads.md)?
//
// One batch of the MPC's objective, TrackingPredictor::costs on the complete
// 2N poll (4 candidates at Delta_0 = 0.5 mm around the droplet), after 1 s of
// the preset's closed loop: the unit of work that the pattern search hands to
// the threads, 5-40 times per solve. Three ways to run it:
//   threads = 1, threads = 2, and kernels::ThreadChooser (max 2 threads),
// which times every batch and keeps the faster count, as the MPC would.
// Counters: the median and max of a batch in us, the chooser's mean count.
// BM_Solve: the solve's pattern search itself (the preset's options, from the
// droplet's position, within the solve's bounds, no warm start: ~4x the
// evaluations of the closed loop's median solve) at that fixed state, every
// batch routed the same three ways; the median and max of a solve in ms.
// Run with a busy process beside it: bench/threads_busy.sh.
#include <benchmark/benchmark.h>
#include <malloc.h>

#include <algorithm>
#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include "marangoni/io/scenario.h"
#include "marangoni/kernels/parallel_for.h"
#include "marangoni/mpc/simulation.h"
#include "marangoni/mpc/tracking_mpc.h"

namespace {

using namespace marangoni;
using solvers::Vec2;

enum Preset { kPulseSum = 0, kSpectral = 1 };
const char* kFiles[] = {"sec4_4_pulse_sum_mpc.toml", "sec4_5_spectral_mpc.toml"};
const char* kNames[] = {"pulse sum", "spectral"};
constexpr int kChooser = 0;  // the mode argument: 1, 2 threads, or the chooser

struct Setup {
  io::Scenario scenario;
  std::unique_ptr<solvers::Plant> plant;
  std::unique_ptr<mpc::TrackingMpcController> controller;
  std::vector<std::unique_ptr<mpc::TrackingPredictor>> predictor;  // [threads], 1 and 2
  std::vector<Vec2> poll;
  mpc::TrackingPredictor::Start start;
};

Setup warmed(int preset) {
  Setup s;
  io::ScenarioError e;
  const std::string file = std::string(MARANGONI_SOURCE_DIR "/scenarios/") + kFiles[preset];
  if (!io::load_scenario(file, &s.scenario, &e)) throw std::runtime_error(e.what());
  s.scenario.mpc.threads = 1;
  s.plant = std::make_unique<solvers::Plant>(io::make_plant(s.scenario));
  s.controller = std::make_unique<mpc::TrackingMpcController>(
      *s.plant, io::make_path(s.scenario), s.scenario.domain, io::make_mpc_options(s.scenario));
  mpc::SimulationOptions o;
  o.duration = 1.0;
  mpc::simulate(*s.plant, *s.controller, o);

  const solvers::PlantState& state = s.plant->state();
  const mpc::ReferencePath& path = s.controller->path();
  s.start = {state.droplet, state.gradient, state.temperature,
             path.project(state.droplet.position)};
  s.predictor.resize(3);
  for (int threads : {1, 2}) {
    mpc::TrackingMpcOptions options = s.controller->options();
    options.threads = threads;
    auto& p = s.predictor[std::size_t(threads)];
    p = std::make_unique<mpc::TrackingPredictor>(path, s.plant->droplet_parameters(),
                                                 s.scenario.domain, options);
    p->prepare(s.plant->thermal(), s.start);
  }
  const Vec2 x = state.droplet.position;
  const double mesh = 0.5e-3;  // Delta_0 of both presets, m
  s.poll = {x + Vec2(mesh, 0.0), x + Vec2(0.0, mesh), x - Vec2(mesh, 0.0), x - Vec2(0.0, mesh)};
  return s;
}

double median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + std::ptrdiff_t(v.size() / 2), v.end());
  return v[v.size() / 2];
}

void BM_PollBatch(benchmark::State& state) {
  const int preset = int(state.range(0)), mode = int(state.range(1));
  Setup s = warmed(preset);
  kernels::ThreadChooserOptions options;
  options.max_threads = 2;
  kernels::ThreadChooser chooser(options);
  const double work = double(s.poll.size()) * s.predictor[1]->horizon().steps;
  std::vector<double> cost(s.poll.size()), seconds;
  double threads_sum = 0.0;
  for (auto _ : state) {
    const int threads = mode == kChooser ? chooser.threads_for(work) : mode;
    const auto t0 = std::chrono::steady_clock::now();
    s.predictor[std::size_t(threads)]->costs(s.poll, {}, cost);
    const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (mode == kChooser) chooser.record(threads, work, dt);
    seconds.push_back(dt);
    threads_sum += threads;
    benchmark::DoNotOptimize(cost.data());
  }
  state.counters["median_us"] = 1e6 * median(seconds);
  state.counters["max_us"] = 1e6 * *std::max_element(seconds.begin(), seconds.end());
  state.counters["threads"] = threads_sum / double(seconds.size());
  state.SetLabel(std::string(kNames[preset]) + (mode == kChooser
                                                    ? ", ThreadChooser"
                                                    : ", " + std::to_string(mode) + " thread(s)"));
}
BENCHMARK(BM_PollBatch)
    ->ArgsProduct({{kPulseSum, kSpectral}, {1, 2, kChooser}})
    ->Unit(benchmark::kMicrosecond)
    ->UseRealTime();

void BM_Solve(benchmark::State& state) {
  const int preset = int(state.range(0)), mode = int(state.range(1));
  Setup s = warmed(preset);
  kernels::ThreadChooserOptions options;
  options.max_threads = 2;
  kernels::ThreadChooser chooser(options);
  const int steps = s.predictor[1]->horizon().steps;
  double batches = 0.0, candidates = 0.0, threads_sum = 0.0;
  const mpc::BatchObjective objective = [&](std::span<const Eigen::VectorXd> x,
                                            std::span<double> f) {
    std::vector<Vec2> laser(x.size());
    for (std::size_t i = 0; i < x.size(); ++i) laser[i] = {x[i][0], x[i][1]};
    const double work = double(x.size()) * steps;
    const int threads = mode == kChooser ? chooser.threads_for(work) : mode;
    const auto t0 = std::chrono::steady_clock::now();
    s.predictor[std::size_t(threads)]->costs(laser, {}, f);
    const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (mode == kChooser) chooser.record(threads, work, dt);
    batches += 1.0;
    candidates += double(x.size());
    threads_sum += threads;
  };
  const solvers::Box bounds = s.controller->laser_bounds(s.plant->state());
  const Eigen::Vector2d x0 = s.start.droplet.position;
  std::vector<double> seconds;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    const auto r = mpc::pattern_search(objective, x0, bounds.lower, bounds.upper,
                                       s.controller->options().search);
    seconds.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    benchmark::DoNotOptimize(r.f);
  }
  state.counters["median_ms"] = 1e3 * median(seconds);
  state.counters["max_ms"] = 1e3 * *std::max_element(seconds.begin(), seconds.end());
  state.counters["batches"] = batches / double(seconds.size());
  state.counters["candidates"] = candidates / batches;
  state.counters["threads"] = threads_sum / batches;
  state.SetLabel(std::string(kNames[preset]) + (mode == kChooser
                                                    ? ", ThreadChooser"
                                                    : ", " + std::to_string(mode) + " thread(s)"));
}
BENCHMARK(BM_Solve)
    ->ArgsProduct({{kPulseSum, kSpectral}, {1, 2, kChooser}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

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
