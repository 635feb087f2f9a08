// The tracking MPC on a model that is not the plant: the controller predicts
// with its own plant (other droplet and laser parameters, its own thermal
// state advanced by the commands it sends) and sees the droplet only through
// noisy position measurements, one per plant step, which an alpha-beta
// observer around the model's own prediction turns into a position and a
// velocity:
//   z^-_k = the model's droplet step from z_{k-1} (its own field),
//   e_k = y_k - z^{x-}_k,  z^x_k = z^{x-}_k + alpha e_k,  z^v_k = z^{v-}_k + (beta / dt) e_k,
// with y_k = z^x_k(plant) + N(0, sigma^2 I). alpha = 1, beta = 0 and sigma = 0
// with a model equal to the plant is full state feedback. (A Kalman filter with
// covariances is the estimation library's; this is the suite's camera.)
#pragma once

#include <cstdint>
#include <memory>

#include "marangoni/kernels/portable_random.h"
#include "marangoni/mpc/tracking_mpc.h"

namespace marangoni::mpc {

struct ObserverOptions {
  double position_noise = 0.0;   // sigma, m
  std::uint64_t seed = 1;
  double position_gain = 0.5;    // alpha in (0, 1]
  double velocity_gain = 0.2;    // beta
};

class ObservedTrackingController final : public Controller {
 public:
  // `model` starts in the plant's initial state (its own parameters).
  ObservedTrackingController(solvers::Plant model, const ReferencePath& path, const solvers::Box& domain,
                             const TrackingMpcOptions& options, const ObserverOptions& observer);
  solvers::LaserCommand command(double t, const solvers::PlantState& state) override;

  TrackingMpcController& mpc() { return *mpc_; }
  const TrackingMpcController& mpc() const { return *mpc_; }
  const solvers::Plant& model() const { return model_; }

 private:
  solvers::Plant model_;
  std::unique_ptr<TrackingMpcController> mpc_;
  ObserverOptions observer_;
  kernels::PortableRandom rng_;
  bool first_ = true;
};

}  // namespace marangoni::mpc
