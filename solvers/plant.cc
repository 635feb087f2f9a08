#include "marangoni/solvers/plant.h"

#include "marangoni/kernels/float_env.h"

namespace marangoni::solvers {

Plant::Plant(const PlantOptions& options, const GantryParameters& gantry,
             const DropletParameters& droplet, std::unique_ptr<ThermalModel> thermal,
             const PlantState& initial)
    : options_(options), gantry_(gantry), droplet_(droplet), thermal_(std::move(thermal)),
      state_(initial) {
  state_.time = thermal_->time();
  thermal_->prepare_step(options_.step);  // the FE factor now, not inside the first step
  probe_droplet();
}

Plant::Plant(const Plant& other)
    : options_(other.options_), gantry_(other.gantry_), droplet_(other.droplet_),
      thermal_(other.thermal_->clone()), state_(other.state_) {}

Plant& Plant::operator=(const Plant& other) {
  if (this == &other) return *this;
  options_ = other.options_;
  gantry_ = other.gantry_;
  droplet_ = other.droplet_;
  thermal_ = other.thermal_->clone();
  state_ = other.state_;
  return *this;
}

void Plant::probe_droplet() {
  thermal_->probe(state_.droplet.position, &state_.temperature, &state_.gradient);
}

void Plant::set_droplet(const DropletState& droplet) {
  state_.droplet = droplet;
  probe_droplet();
}

void Plant::step(const LaserCommand& command) {
  // The whole step runs with subnormals flushed (FTZ/DAZ, float_env.h): the
  // thermal model's decayed values, CHOLMOD's solves and libm's far-pulse exp
  // never take the slow microcode path; values below 2^-1022 become 0.
  const kernels::ScopedDenormalMode flush_denormals;
  const double dt = options_.step;
  const GantryState before = state_.gantry;
  GantryState after;
  if (options_.gantry_dynamics) {
    const Vec2 current =
        p_control_current(gantry_, before, command.target, dt, options_.position_gain);
    after = gantry_step(gantry_, before, current, dt);
  } else {
    after.position = command.target;
    after.velocity = (command.target - before.position) / dt;
    after.current = Vec2::Zero();
  }

  // The laser sweeps from the old to the new spot while its power ramps.
  thermal_->step(dt, before.position, after.position, state_.laser_power, command.power);

  // grad w(t_k, z_k) is the cached probe; the end-of-step field is the stepped model's.
  const ThermalModel& field = *thermal_;
  state_.droplet = droplet_step(droplet_, options_.integrator, state_.droplet, dt,
                                state_.gradient,
                                [&field](const Vec2& x) { return field.gradient_at(x); });
  state_.gantry = after;
  state_.laser_target = command.target;
  state_.laser_power = command.power;
  state_.time = thermal_->time();
  probe_droplet();
}

}  // namespace marangoni::solvers
