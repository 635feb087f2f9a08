#include "marangoni/mpc/observed_controller.h"

#include <cmath>
#include <numbers>

namespace marangoni::mpc {

ObservedTrackingController::ObservedTrackingController(solvers::Plant model, const ReferencePath& path,
                                                       const solvers::Box& domain,
                                                       const TrackingMpcOptions& options,
                                                       const ObserverOptions& observer)
    : model_(std::move(model)), observer_(observer), rng_(observer.seed) {
  mpc_ = std::make_unique<TrackingMpcController>(model_, path, domain, options);
}

double ObservedTrackingController::normal() {
  auto unit = [this] { return (double(rng_() >> 11) + 0.5) * 0x1.0p-53; };  // (0, 1)
  const double u = unit(), v = unit();
  return std::sqrt(-2.0 * std::log(u)) * std::cos(2.0 * std::numbers::pi * v);
}

solvers::LaserCommand ObservedTrackingController::command(double t, const solvers::PlantState& state) {
  const Vec2 y = state.droplet.position +
                 observer_.position_noise * Vec2(normal(), normal());
  solvers::DropletState z = model_.state().droplet;  // the model's prediction z^-
  if (first_) {
    z = {y, state.droplet.velocity};  // the start is known (at rest in every scenario)
    first_ = false;
  } else {
    const Vec2 e = y - z.position;
    z.position += observer_.position_gain * e;
    z.velocity += (observer_.velocity_gain / model_.options().step) * e;
  }
  model_.set_droplet(z);
  const solvers::LaserCommand c = mpc_->command(t, model_.state());
  model_.step(c);
  return c;
}

}  // namespace marangoni::mpc
