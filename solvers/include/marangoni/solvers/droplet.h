// The droplet as a point mass driven by the thermocapillary force (seed §2.4):
//   m_D dv/dt = b_D grad w(x) - c_D |v| v      quadratic drag (2.88)
//   m_D dv/dt = b_D grad w(x) - c_D v          linear drag (2.84)
// b_D < 0 for the lens-shaped droplets of the experiments: they are pushed
// down the gradient, away from the laser.
#pragma once

#include <functional>

#include "marangoni/solvers/types.h"

namespace marangoni::solvers {

enum class DragLaw { kQuadratic, kLinear };

enum class DropletIntegrator {
  kEuler,          // explicit Euler (3.31); order 1
  kTrapezoid,      // approximate trapezoid (3.35) with its frozen coefficients taken at
                   // the predicted midpoint (drag) and predicted end point (gradient); order 2
  kTrapezoidSeed,  // (3.35)/(4.45) exactly as printed: drag frozen at z_{k-1}, gradient
                   // operator B(z_{k-1}); order 1 for quadratic drag or a non-uniform field
  kHeun,           // Heun's predictor-corrector (footnote 8); order 2
};

struct DropletParameters {
  double mass = 1.66e-5;           // m_D, kg (rho' V, Tab. 3.2 and 3.1)
  double thermal_gain = -7.51e-8;  // b_D, N m/K (b_D beta = -5.31e-6 N/K, Tab. 3.4)
  double drag = 1.27e-5;           // c_D: kg/m (quadratic) or kg/s (linear)
  DragLaw drag_law = DragLaw::kQuadratic;
  bool operator==(const DropletParameters&) const = default;
};

struct DropletState {
  Vec2 position = Vec2::Zero();  // z^x, m
  Vec2 velocity = Vec2::Zero();  // z^v, m/s
};

// The temperature gradient (K/m) of the field at the end of the step.
using GradientField = std::function<Vec2(const Vec2&)>;

// dv/dt (m/s^2) at velocity v under gradient g.
Vec2 droplet_acceleration(const DropletParameters& p, const Vec2& velocity, const Vec2& gradient);

// One step t -> t + dt. `gradient_start` is grad w(t, x(t)); `gradient_end`
// evaluates grad w(t + dt, .) wherever the integrator needs it.
DropletState droplet_step(const DropletParameters& p, DropletIntegrator integrator,
                          const DropletState& state, double dt, const Vec2& gradient_start,
                          const GradientField& gradient_end);

// droplet_step in two halves, for callers that evaluate gradients in batches
// (the MPC's predictor): every integrator needs grad w(t + dt, .) at one
// point, droplet_probe_point; droplet_finish completes the step from the
// gradient there. droplet_step == droplet_finish(.., gradient_end(probe point)).
Vec2 droplet_probe_point(DropletIntegrator integrator, const DropletState& state, double dt);
DropletState droplet_finish(const DropletParameters& p, DropletIntegrator integrator,
                            const DropletState& state, double dt, const Vec2& gradient_start,
                            const Vec2& gradient_at_probe);

// The velocity the droplet settles at under a constant gradient g:
// linear drag b_D g / c_D (2.75 with b_D = c_1 R^2 sigma_T, c_D = 3 pi mu R);
// quadratic drag sqrt(|b_D g| / c_D) along b_D g (2.87, see README errata).
Vec2 steady_velocity(const DropletParameters& p, const Vec2& gradient);

}  // namespace marangoni::solvers
