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

solvers::LaserCommand ObservedTrackingController::command(double t, const solvers::PlantState& state) {
  // y's deviate first, then x's: the order GCC gave Vec2(normal(), normal())
  // (argument order is unspecified; clang's was the other), now fixed.
  const double noise_y = rng_.normal();
  const double noise_x = rng_.normal();
  const Vec2 y = state.droplet.position + observer_.position_noise * Vec2(noise_x, noise_y);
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
