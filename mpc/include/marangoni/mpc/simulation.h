// The open (or closed) loop: a Controller drives the Plant for a duration.
#pragma once

#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "marangoni/mpc/controller.h"
#include "marangoni/solvers/mesh2d.h"

namespace marangoni::mpc {

struct SimulationOptions {
  double duration = 1.0;  // s; the run takes round(duration / dt) steps
  // Called with the plant at t = 0 and after every step (archive recording).
  std::function<void(const solvers::Plant&)> observe;
  // Called about every 1% of the run with the fraction done; return false to stop.
  std::function<bool(double)> progress;
  // When set, the run ends once the droplet leaves this box (the dish wall).
  std::optional<solvers::Box> droplet_bounds;
  // A mesh domain (the dish): the run also ends when the droplet leaves it.
  std::shared_ptr<const solvers::Mesh2D> droplet_mesh;
  // When set, the run ends once this returns true after a step (e.g. the end
  // of the reference path reached), with `finished_message`.
  std::function<bool(const solvers::Plant&)> finished;
  std::string finished_message = "finished";
};

struct SimulationSummary {
  // kNonFinite: a NaN or an infinity appeared in the state (message says where);
  // the run stops at that step.
  enum class Termination { kCompleted, kStopped, kLeftDomain, kFinished, kNonFinite };
  Termination termination = Termination::kCompleted;
  long steps = 0;
  double final_time = 0.0;                       // s
  solvers::Vec2 final_position = solvers::Vec2::Zero();  // droplet, m
  double distance_travelled = 0.0;              // droplet path length, m
  double peak_temperature = 0.0;                // max rise at the droplet, K
  double peak_laser_distance = 0.0;             // max laser-droplet distance, m
  double wall_time = 0.0;                       // s
  std::string message;
};

SimulationSummary simulate(solvers::Plant& plant, Controller& controller,
                           const SimulationOptions& options);

}  // namespace marangoni::mpc
