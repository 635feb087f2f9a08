#include "marangoni/solvers/gantry.h"

#include <cassert>

namespace marangoni::solvers {

GantryState gantry_step(const GantryParameters& p, const GantryState& s, const Vec2& current_next,
                        double dt) {
  // Rows of (4.43) with M_y = diag(I, m_L I), A_y = [0 I; 0 -c_L I], B_y = [0; b_L I]:
  //   (m_L + dt c_L / 2) v_k = (m_L - dt c_L / 2) v_{k-1} + dt b_L (i_k + i_{k-1}) / 2
  //   x_k = x_{k-1} + dt (v_k + v_{k-1}) / 2
  GantryState next;
  next.current = current_next;
  next.velocity = ((p.mass - 0.5 * dt * p.friction) * s.velocity +
                   0.5 * dt * p.gain * (current_next + s.current)) /
                  (p.mass + 0.5 * dt * p.friction);
  next.position = s.position + 0.5 * dt * (next.velocity + s.velocity);
  return next;
}

Box reachable_box(const GantryParameters& p, const GantryState& s, double dt) {
  // (4.48): the step with i_k = +-i_max bounds every admissible step, because x_k
  // increases monotonically with i_k on each axis.
  const Vec2 imax = Vec2::Constant(p.max_current);
  return {gantry_step(p, s, -imax, dt).position, gantry_step(p, s, imax, dt).position};
}

Vec2 p_control_current(const GantryParameters& p, const GantryState& s, const Vec2& target,
                       double dt, double position_gain) {
  const double kappa = position_gain > 0.0 ? position_gain : 1.0 / dt;
  // (4.56) target velocity, limited to the axis speed limit.
  const Vec2 v_target = (kappa * (target - s.position))
                            .cwiseMax(Vec2::Constant(-p.max_speed))
                            .cwiseMin(Vec2::Constant(p.max_speed));
  // (4.57): invert the velocity row of (4.43) for i_k, then saturate.
  const Vec2 current = 2.0 / p.gain *
                           ((p.mass / dt + 0.5 * p.friction) * v_target -
                            (p.mass / dt - 0.5 * p.friction) * s.velocity) -
                       s.current;
  return current.cwiseMax(Vec2::Constant(-p.max_current))
      .cwiseMin(Vec2::Constant(p.max_current));
}

GantryInputs inverse_dynamics_finite_difference(const GantryParameters& p,
                                                std::span<const Vec2> path, double dt) {
  const std::size_t n = path.size();
  GantryInputs out;
  out.velocity.assign(n, Vec2::Zero());
  out.current.assign(n, Vec2::Zero());
  if (n < 3) return out;
  for (std::size_t k = 0; k < n; ++k) {
    // (4.40) forward differences for k = 1..N-1; k = 0 uses the forward
    // second difference, k = N the backward first and second differences.
    const std::size_t kv = k + 1 < n ? k : k - 1;
    const std::size_t ka = k == 0 ? 1 : (k + 1 < n ? k : k - 1);
    const Vec2 v = (path[kv + 1] - path[kv]) / dt;
    const Vec2 a = (path[ka + 1] - 2.0 * path[ka] + path[ka - 1]) / (dt * dt);
    out.velocity[k] = v;
    out.current[k] = (p.friction * v + p.mass * a) / p.gain;  // (4.41)
  }
  return out;
}

GantryInputs inverse_dynamics_trapezoid(const GantryParameters& p, std::span<const Vec2> path,
                                        double dt, const Vec2& velocity0, const Vec2& current0) {
  const std::size_t n = path.size();
  GantryInputs out;
  out.velocity.assign(n, Vec2::Zero());
  out.current.assign(n, Vec2::Zero());
  if (n == 0) return out;
  out.velocity[0] = velocity0;
  out.current[0] = current0;
  for (std::size_t k = 1; k < n; ++k) {
    // Position row of (4.43) solved for v_k, velocity row solved for i_k.
    out.velocity[k] = 2.0 * (path[k] - path[k - 1]) / dt - out.velocity[k - 1];
    out.current[k] = 2.0 / p.gain *
                         ((p.mass / dt + 0.5 * p.friction) * out.velocity[k] -
                          (p.mass / dt - 0.5 * p.friction) * out.velocity[k - 1]) -
                     out.current[k - 1];
  }
  return out;
}

}  // namespace marangoni::solvers
