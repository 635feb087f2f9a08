// The laser gantry (seed §2.1): two equal, independent axes
//   m_L dv/dt = b_L i - c_L v,  dx/dt = v                       (2.3)-(2.6)
// discretised by the trapezoidal rule (4.43), with the seed's P-control of a
// position target (4.56)-(4.57) and the one-step reachable box (4.48).
#pragma once

#include <span>
#include <vector>

#include "marangoni/solvers/types.h"

namespace marangoni::solvers {

struct GantryParameters {  // defaults: Tab. 4.1
  double mass = 1.0;          // m_L, kg
  double friction = 2.0;      // c_L, N s/m
  double gain = 10.0;         // b_L, N/A
  double max_current = 1.0;   // i_max, A (each axis)
  double max_speed = 0.5;     // v_L^max, m/s (each axis); bounds the P-control's target speed
  bool operator==(const GantryParameters&) const = default;
};

struct GantryState {
  Vec2 position = Vec2::Zero();  // y^x, m
  Vec2 velocity = Vec2::Zero();  // y^v, m/s
  Vec2 current = Vec2::Zero();   // i, A (the input during the last step ends at this value)
};

// (4.43): one trapezoidal step of length dt with the current ramping from
// state.current to current_next (both axes independently).
GantryState gantry_step(const GantryParameters& p, const GantryState& state,
                        const Vec2& current_next, double dt);

// (4.48): every position reachable in one step with |i| <= i_max lies in this box.
Box reachable_box(const GantryParameters& p, const GantryState& state, double dt);

// (4.56)-(4.57): the current that makes the next velocity kappa (target - y^x),
// kappa = position_gain (1/s; 0 means 1/dt), with the target speed limited to
// max_speed and the current saturated at +-max_current.
Vec2 p_control_current(const GantryParameters& p, const GantryState& state, const Vec2& target,
                       double dt, double position_gain = 0.0);

// Inverse dynamics of a sampled laser path x_0..x_N at step dt.
struct GantryInputs {
  std::vector<Vec2> velocity;  // v_k, m/s
  std::vector<Vec2> current;   // i_k, A
};
// (4.40)-(4.41) as in the seed: finite-difference velocity and acceleration
// (forward differences inside, backward at the last sample).
GantryInputs inverse_dynamics_finite_difference(const GantryParameters& p,
                                                std::span<const Vec2> path, double dt);
// The exact inverse of the discrete model (4.43): feeding `current` back
// through gantry_step from (x_0, v_0, i_0) reproduces the path to rounding.
GantryInputs inverse_dynamics_trapezoid(const GantryParameters& p, std::span<const Vec2> path,
                                        double dt, const Vec2& velocity0 = Vec2::Zero(),
                                        const Vec2& current0 = Vec2::Zero());

}  // namespace marangoni::solvers
