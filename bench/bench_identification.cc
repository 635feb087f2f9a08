// Cost of the identification (results/identification.md): one forward
// simulation of the reduced Problem (3.4) on id_exp1 (30 s, 241 frames, 964
// model steps) with the pulse sum and with the FE model, and one whole
// identification (global stage and Ceres, all eight parameters, a noisy
// replicate) on 1 and 2 threads, its stages' wall times as counters.
#include <benchmark/benchmark.h>

#include <string>

#include "marangoni/identification/identification.h"
#include "marangoni/io/identification_io.h"
#include "marangoni/io/scenario.h"
#include "marangoni/io/synthetic_experiment.h"
#include "marangoni/kernels/portable_random.h"

namespace {

namespace id = marangoni::identification;
namespace io = marangoni::io;

struct Setup {
  io::Scenario scenario;
  id::Experiment experiment;
  id::ParameterVector truth{};
};

const Setup& setup() {
  static const Setup s = [] {
    Setup out;
    io::ScenarioError error;
    io::load_scenario(std::string(MARANGONI_SOURCE_DIR) + "/scenarios/id_exp1.toml", &out.scenario, &error);
    io::SyntheticOptions o;
    o.camera.position_noise = 90e-3 / 480.0;
    io::TrackedData frames;
    std::string why;
    io::synthesize_experiment(out.scenario, o, &frames, &why);
    out.experiment = io::to_experiment(frames, out.scenario.max_power);
    out.truth = io::identification_guess(out.scenario, out.experiment, 0.0);
    return out;
  }();
  return s;
}

void BM_Simulate(benchmark::State& state, bool fe) {
  const Setup& s = setup();
  io::Scenario sc = s.scenario;
  if (fe) {
    sc.thermal_model = io::ThermalModelType::kFe;
    sc.domain = {{-5e-3, -4e-3}, {5e-3, 21e-3}};
    sc.fe.element_size = 0.25e-3;
  }
  const id::ModelSetup m = io::identification_setup(sc, s.experiment);
  for (auto _ : state) {
    const id::Prediction p = id::simulate(s.experiment, m, s.truth);
    benchmark::DoNotOptimize(p.droplet.data());
  }
  state.counters["steps"] = double(m.substeps) * double(s.experiment.size() - 1);
  state.counters["simulations_per_s"] = benchmark::Counter(1.0, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK_CAPTURE(BM_Simulate, pulse_sum, false)->Unit(benchmark::kMillisecond);
BENCHMARK_CAPTURE(BM_Simulate, fe, true)->Unit(benchmark::kMillisecond);

void BM_Identify(benchmark::State& state) {
  const Setup& s = setup();
  const id::ModelSetup m = io::identification_setup(s.scenario, s.experiment);
  id::IdentificationOptions o;
  o.residual = id::Residual::kPosition;
  o.free.fill(true);
  o.threads = int(state.range(0));
  o.initial = s.truth;
  o.initial[id::kGain] *= 2.0;
  o.initial[id::kDrag] *= 0.5;
  o.initial[id::kRadius] *= 1.4;
  o.initial[id::kBias] = 0.5e-3;
  id::default_bounds(o.initial, &o.lower, &o.upper);
  double global = 0.0, local = 0.0, gsims = 0.0, lsims = 0.0;
  for (auto _ : state) {
    const id::IdentificationSummary r = id::identify(s.experiment, m, o);
    benchmark::DoNotOptimize(r.estimate.data());
    global += r.global.seconds;
    local += r.local.seconds;
    gsims += double(r.global.simulations);
    lsims += double(r.local.simulations);
  }
  const double n = double(state.iterations());
  state.counters["global_s"] = global / n;
  state.counters["ceres_s"] = local / n;
  state.counters["global_simulations"] = gsims / n;
  state.counters["ceres_simulations"] = lsims / n;
  state.counters["global_simulations_per_s"] = gsims / global;
  state.counters["ceres_simulations_per_s"] = lsims / local;
}
BENCHMARK(BM_Identify)->Arg(1)->Arg(2)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
