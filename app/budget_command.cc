// marangoni budget: the time budget of Eq. 4.55, T_MPC >= dt_int N_MPC N_max,
// measured on the scenario's own thermal model after a warm-up of closed loop
// (so that the pulse sum has a history and the FE field is not at rest).
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <vector>

#include "commands.h"
#include "marangoni/io/resources.h"
#include "marangoni/io/scenario.h"
#include "marangoni/mpc/simulation.h"
#include "marangoni/mpc/tracking_mpc.h"

namespace marangoni::app {
namespace {

using solvers::Vec2;
using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

struct Measured {
  double forecast = 0.0;  // s, building the forecast once per solve
  double dt_int = 0.0;    // s per candidate and horizon step
  int steps = 0;          // N_MPC
};

// Median cost of one forecast and of one batch of `batch` candidates around
// the droplet, as dt_int = t_batch / (batch N_MPC).
Measured measure(const solvers::Plant& plant, const mpc::ReferencePath& path,
                 const solvers::Box& domain, const mpc::TrackingMpcOptions& options, int batch,
                 int repeats) {
  mpc::TrackingPredictor predictor(path, plant.droplet_parameters(), domain, options);
  const solvers::PlantState& s = plant.state();
  const mpc::TrackingPredictor::Start start{s.droplet, s.gradient, s.temperature,
                                            path.project(s.droplet.position)};
  std::vector<Vec2> lasers;
  for (int i = 0; i < batch; ++i) {
    const double a = 6.283185307179586 * i / batch;
    lasers.push_back(s.droplet.position + 0.5e-3 * Vec2(std::cos(a), std::sin(a)));
  }
  std::vector<double> costs(lasers.size()), t_forecast, t_batch;
  for (int r = 0; r < repeats; ++r) {
    auto t0 = Clock::now();
    predictor.prepare(plant.thermal(), start);
    t_forecast.push_back(seconds_since(t0));
    t0 = Clock::now();
    predictor.costs(lasers, {}, costs);
    t_batch.push_back(seconds_since(t0));
  }
  Measured m;
  m.steps = options.steps();
  m.forecast = median(t_forecast);
  m.dt_int = median(t_batch) / (double(batch) * m.steps);
  return m;
}

}  // namespace

int run_budget(const BudgetArgs& args) {
  io::Scenario scenario;
  io::ScenarioError error;
  if (!io::load_scenario(args.scenario, &scenario, &error)) {
    fmt::print(stderr, "marangoni budget: {}\n", error.what());
    return kExitBadInput;
  }
  if (!scenario.has_mpc) {
    fmt::print(stderr, "marangoni budget: {}: has no [mpc] section: nothing to budget\n", args.scenario);
    return kExitBadInput;
  }
  {
    io::Scenario warmup = scenario;  // what is run: the warm-up, then single solves
    warmup.duration = std::max(warmup.step, std::min(args.warmup, scenario.duration));
    warmup.snapshot_interval = 0.0;
    if (!io::check_resources(warmup, args.scenario, io::default_resource_limits(), nullptr, &error)) {
      fmt::print(stderr, "marangoni budget: {}\n", error.what());
      return kExitBadInput;
    }
  }
  solvers::Plant plant = io::make_plant(scenario);
  const mpc::ReferencePath path = io::make_path(scenario);
  const mpc::TrackingMpcOptions options = io::make_mpc_options(scenario);
  mpc::TrackingMpcController controller(plant, path, scenario.domain, options);
  mpc::SimulationOptions so;
  so.duration = std::min(args.warmup, scenario.duration);
  if (scenario.stop_at_boundary) so.droplet_bounds = scenario.domain;
  if (scenario.stop_at_boundary) so.droplet_mesh = scenario.mesh;
  const auto warm = mpc::simulate(plant, controller, so);
  if (warm.termination == mpc::SimulationSummary::Termination::kNonFinite) {
    fmt::print(stderr, "marangoni budget: {}: the warm-up failed: {}\n", args.scenario, warm.message);
    return kExitFailure;
  }

  std::vector<double> walls, evals;
  for (const auto& r : controller.solves()) {
    walls.push_back(r.wall_time);
    evals.push_back(r.evaluations);
  }
  const int poll = options.search.poll_method == mpc::PollMethod::kGpsPositiveBasis2N ? 4 : 3;
  const Measured small = measure(plant, path, scenario.domain, options, poll, args.repeats);
  const Measured large = measure(plant, path, scenario.domain, options, 32, args.repeats);

  const double t_mpc = options.period;
  const int n_max = options.search.max_function_evaluations;
  fmt::print("scenario        {}{}\n", args.scenario, scenario.name.empty() ? "" : " (" + scenario.name + ")");
  fmt::print("thermal model   {}\n", scenario.thermal_model == io::ThermalModelType::kPulseSum ? "pulse sum"
                                     : scenario.thermal_model == io::ThermalModelType::kFe
                                         ? (scenario.fe_local_forecast ? "FE (CHOLMOD), local forecast" : "FE (CHOLMOD)")
                                     : scenario.thermal_model == io::ThermalModelType::kModal ? "FE (modal)"
                                                                                             : "FE (spectral)");
  fmt::print("warm-up         {:.2f} s of closed loop, {} solves: median {:.3f} ms (max {:.3f} ms), "
             "median {:.0f} evaluations (max {:.0f})\n",
             warm.final_time, walls.size(), walls.empty() ? 0.0 : 1e3 * median(walls),
             walls.empty() ? 0.0 : 1e3 * *std::max_element(walls.begin(), walls.end()),
             evals.empty() ? 0.0 : median(evals),
             evals.empty() ? 0.0 : *std::max_element(evals.begin(), evals.end()));
  fmt::print("threads         {}\n", options.threads);
  if (const auto* fe = dynamic_cast<const solvers::MeshFeThermalModel*>(&plant.thermal());
      fe && fe->options().forecast == solvers::MeshFeForecastKind::kLocal) {
    fmt::print("local forecast  {}\n", fe->local_counters().summary());
  }
  fmt::print("\n");

  fmt::print("Eq. 4.55: T_MPC >= dt_int N_MPC N_max  (+ one forecast per solve)\n\n");
  fmt::print("| setup | T_MPC [ms] | dt_MPC [ms] | T_horiz [s] | N_MPC | forecast [ms] | dt_int [us] (batch 4 / 32) | N_max that fits | N_max asked | fits |\n");
  fmt::print("|---|---|---|---|---|---|---|---|---|---|\n");
  auto row = [](const char* name, double period, const mpc::TrackingMpcOptions& o, const Measured& a,
                const Measured& b, int asked) {
    const double fits = (period - a.forecast) / (a.dt_int * a.steps);
    fmt::print("| {} | {:.0f} | {:.0f} | {:.3g} | {} | {:.3f} | {:.3f} / {:.3f} | {:.0f} | {} | {} |\n", name,
               1e3 * period, 1e3 * o.step, o.horizon, a.steps, 1e3 * a.forecast, 1e6 * a.dt_int,
               1e6 * b.dt_int, std::max(0.0, fits), asked,
               a.forecast + asked * a.steps * a.dt_int <= period ? "yes" : "no");
  };
  row("this scenario", t_mpc, options, small, large, n_max);

  // The seed's worked example (§4.5, below 4.55): T_MPC = 50 ms, dt_MPC = 10 ms,
  // T_horiz = 2 s, N_MPC = 200: dt_int must be 5-25 us for N_max = 50-10.
  mpc::TrackingMpcOptions example = options;
  example.period = 0.05;
  example.step = 0.01;
  example.horizon = 2.0;
  example.laser_on = 0.05;
  const Measured es = measure(plant, path, scenario.domain, example, poll, args.repeats);
  const Measured el = measure(plant, path, scenario.domain, example, 32, args.repeats);
  row("seed example, N_max = 10", 0.05, example, es, el, 10);
  row("seed example, N_max = 50", 0.05, example, es, el, 50);
  fmt::print("\nThe seed's example needs dt_int <= {:.1f} us (N_max = 10) to {:.1f} us (N_max = 50); "
             "measured {:.3f} us ({:.0f}x to {:.0f}x inside).\n",
             1e6 * 0.05 / (10 * es.steps), 1e6 * 0.05 / (50 * es.steps), 1e6 * es.dt_int,
             0.05 / (10 * es.steps) / es.dt_int, 0.05 / (50 * es.steps) / es.dt_int);
  return kExitOk;
}

}  // namespace marangoni::app
