#include "marangoni/mpc/simulation.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <string>

#include <fmt/format.h>

namespace marangoni::mpc {
namespace {

// The first part of the state that is NaN or infinite ("" when all are finite):
// six checks per step, nothing next to the step itself.
std::string non_finite_part(const solvers::PlantState& s) {
  if (!s.droplet.position.allFinite()) return "droplet position";
  if (!s.droplet.velocity.allFinite()) return "droplet velocity";
  if (!std::isfinite(s.temperature)) return "temperature rise at the droplet";
  if (!s.gradient.allFinite()) return "temperature gradient at the droplet";
  if (!s.gantry.position.allFinite() || !s.gantry.velocity.allFinite()) return "laser position";
  if (!std::isfinite(s.laser_power)) return "laser power";
  return "";
}

}  // namespace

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

  if (const std::string bad = non_finite_part(plant.state()); !bad.empty()) {
    summary.termination = SimulationSummary::Termination::kNonFinite;
    summary.message = fmt::format("the {} is non-finite at t = 0", bad);
  }
  for (long k = 0; k < steps && summary.termination == SimulationSummary::Termination::kCompleted; ++k) {
    const solvers::Vec2 before = plant.state().droplet.position;
    plant.step(controller.command(plant.next_time(), plant.state()));
    summary.distance_travelled += (plant.state().droplet.position - before).norm();
    account(plant.state());
    summary.steps = k + 1;
    if (options.observe) options.observe(plant);
    if (const std::string bad = non_finite_part(plant.state()); !bad.empty()) {
      summary.termination = SimulationSummary::Termination::kNonFinite;
      summary.message = fmt::format("the {} became {} at t = {:.6g} s (step {}): the model is "
                                    "unstable or overflowed for these parameters",
                                    bad, "non-finite", plant.state().time, k + 1);
      break;
    }
    if ((options.droplet_bounds && !options.droplet_bounds->contains(plant.state().droplet.position)) ||
        (options.droplet_mesh && !options.droplet_mesh->contains(plant.state().droplet.position))) {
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
