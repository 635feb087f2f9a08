#include "marangoni/mpc/simulation.h"

#include <algorithm>
#include <chrono>
#include <cmath>

namespace marangoni::mpc {

SimulationSummary simulate(solvers::Plant& plant, Controller& controller,
                           const SimulationOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  const double dt = plant.options().step;
  const long steps = std::lround(options.duration / dt);
  const long report_every = std::max(1L, steps / 100);

  SimulationSummary summary;
  auto account = [&summary](const solvers::PlantState& s) {
    summary.peak_temperature = std::max(summary.peak_temperature, s.temperature);
    summary.peak_laser_distance = std::max(
        summary.peak_laser_distance, (s.gantry.position - s.droplet.position).norm());
  };
  if (options.observe) options.observe(plant);
  account(plant.state());

  for (long k = 0; k < steps; ++k) {
    const solvers::Vec2 before = plant.state().droplet.position;
    plant.step(controller.command(plant.state().time + dt, plant.state()));
    summary.distance_travelled += (plant.state().droplet.position - before).norm();
    account(plant.state());
    summary.steps = k + 1;
    if (options.observe) options.observe(plant);
    if (options.droplet_bounds && !options.droplet_bounds->contains(plant.state().droplet.position)) {
      summary.termination = SimulationSummary::Termination::kLeftDomain;
      summary.message = "the droplet left the domain";
      break;
    }
    if (options.finished && options.finished(plant)) {
      summary.termination = SimulationSummary::Termination::kFinished;
      summary.message = options.finished_message;
      break;
    }
    if (options.progress && ((k + 1) % report_every == 0 || k + 1 == steps) &&
        !options.progress(double(k + 1) / double(steps))) {
      summary.termination = SimulationSummary::Termination::kStopped;
      summary.message = "stopped by the caller";
      break;
    }
  }
  summary.final_time = plant.state().time;
  summary.final_position = plant.state().droplet.position;
  summary.wall_time =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  if (summary.message.empty()) summary.message = "completed";
  return summary;
}

}  // namespace marangoni::mpc
