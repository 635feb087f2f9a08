// The plant: gantry -> laser -> thermal model -> droplet (DESIGN.md data flow),
// advanced by a fixed step dt. The thermal model is any ThermalModel; the plant
// never looks inside it.
#pragma once

#include <memory>

#include "marangoni/solvers/droplet.h"
#include "marangoni/solvers/gantry.h"
#include "marangoni/solvers/thermal_model.h"

namespace marangoni::solvers {

// What a controller asks of the laser for the end of the next step.
struct LaserCommand {
  Vec2 target = Vec2::Zero();  // laser spot position, m
  double power = 0.0;          // W
};

struct PlantOptions {
  double step = 0.01;  // dt, s
  // true: the gantry follows the target under P-control (4.56)-(4.57);
  // false: the laser is placed at the target instantly.
  bool gantry_dynamics = false;
  double position_gain = 0.0;  // kappa of (4.56), 1/s; 0 means 1/dt
  DropletIntegrator integrator = DropletIntegrator::kHeun;
};

struct PlantState {
  double time = 0.0;                // s
  GantryState gantry;               // laser position = gantry.position
  Vec2 laser_target = Vec2::Zero(); // m
  double laser_power = 0.0;         // W
  DropletState droplet;
  double temperature = 0.0;         // K, rise at the droplet
  Vec2 gradient = Vec2::Zero();     // K/m, at the droplet
};

class Plant {
 public:
  // `initial` gives the gantry and droplet state at t = 0 and the laser power
  // then; the thermal model must be at rest at time 0.
  Plant(const PlantOptions& options, const GantryParameters& gantry,
        const DropletParameters& droplet, std::unique_ptr<ThermalModel> thermal,
        const PlantState& initial);

  // t_k -> t_k + dt with the laser commanded to `command` at t_k + dt. Runs
  // with flush-to-zero and denormals-are-zero set (kernels/float_env.h) and
  // restores the caller's mode on return.
  void step(const LaserCommand& command);

  // A copy owns a clone of the thermal state (ThermalModel::clone): a live
  // loop plans ahead on a copy while the original goes on.
  Plant(const Plant& other);
  Plant& operator=(const Plant& other);
  Plant(Plant&&) noexcept = default;
  Plant& operator=(Plant&&) noexcept = default;

  const PlantState& state() const { return state_; }
  // Replaces the droplet's state (an estimate fed to a controller's model) and
  // re-probes the field there; the thermal state and the time are kept.
  void set_droplet(const DropletState& droplet);
  // t_{k+1} = (k + 1) dt exactly: the time the next step() ends at.
  double next_time() const { return thermal_->time_after(options_.step); }
  const ThermalModel& thermal() const { return *thermal_; }
  const PlantOptions& options() const { return options_; }
  const GantryParameters& gantry_parameters() const { return gantry_; }
  const DropletParameters& droplet_parameters() const { return droplet_; }

 private:
  void probe_droplet();
  PlantOptions options_;
  GantryParameters gantry_;
  DropletParameters droplet_;
  std::unique_ptr<ThermalModel> thermal_;
  PlantState state_;
};

}  // namespace marangoni::solvers
