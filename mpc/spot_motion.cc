#include "marangoni/mpc/spot_motion.h"

#include <algorithm>
#include <cassert>
#include <cmath>

namespace marangoni::mpc {
namespace {

using solvers::GantryState;

// The time-optimal trapezoid (triangle when the line is too short to reach
// the feed) along the straight line, in the line's abscissa 0 <= s <= d.
GantryState trapezoid_after(const SpotMotionOptions& motion, const GantryState& start,
                            const Vec2& target, double t) {
  assert(motion.feed > 0.0 && motion.acceleration > 0.0);
  GantryState at_rest;
  at_rest.position = target;
  const Vec2 line = target - start.position;
  const double d = line.norm();
  if (!(d > 0.0)) return at_rest;
  const Vec2 u = line / d;
  const double a = motion.acceleration;
  const double v0 =
      std::min({std::max(0.0, start.velocity.dot(u)), motion.feed, std::sqrt(2.0 * a * d)});
  // Peak speed: the feed if accelerating to it and braking from it fit in d,
  // else where the two parabolas meet: (v_p^2 - v_0^2) / 2a + v_p^2 / 2a = d.
  double peak = motion.feed;
  if ((2.0 * peak * peak - v0 * v0) / (2.0 * a) > d) peak = std::sqrt(a * d + 0.5 * v0 * v0);
  const double t_accel = (peak - v0) / a, t_brake = peak / a;
  const double d_accel = 0.5 * (v0 + peak) * t_accel, d_brake = 0.5 * peak * t_brake;
  const double t_cruise = std::max(0.0, d - d_accel - d_brake) / peak;
  double s = 0.0, speed = 0.0;
  if (t <= 0.0) {
    return start;
  } else if (t < t_accel) {
    s = v0 * t + 0.5 * a * t * t;
    speed = v0 + a * t;
  } else if (t < t_accel + t_cruise) {
    s = d_accel + peak * (t - t_accel);
    speed = peak;
  } else if (t < t_accel + t_cruise + t_brake) {
    const double left = t_accel + t_cruise + t_brake - t;  // s before arrival
    s = d - 0.5 * a * left * left;
    speed = a * left;
  } else {
    return at_rest;
  }
  GantryState out;
  out.position = start.position + std::min(s, d) * u;
  out.velocity = speed * u;
  return out;
}

// The plant's recursion (solvers/plant.cc with gantry dynamics): (4.56)-(4.57)
// then one trapezoidal step (4.43) per plant step, the spot linear in between.
GantryState p_control_after(const SpotMotionOptions& motion,
                            const solvers::GantryParameters& gantry, const GantryState& start,
                            const Vec2& target, double t) {
  assert(motion.control_step > 0.0);
  const double dt = motion.control_step;
  if (t <= 0.0) return start;
  // Whole plant steps before t (a time on the plant's grid to rounding is on it).
  const double steps = t / dt;
  const long whole = long(std::floor(steps + 1e-9));
  const double fraction = std::max(0.0, steps - double(whole));
  GantryState s = start;
  for (long k = 0; k < whole; ++k)
    s = solvers::gantry_step(
        gantry, s, solvers::p_control_current(gantry, s, target, dt, motion.position_gain), dt);
  if (fraction <= 1e-9) return s;
  const GantryState next = solvers::gantry_step(
      gantry, s, solvers::p_control_current(gantry, s, target, dt, motion.position_gain), dt);
  GantryState out;
  out.position = s.position + fraction * (next.position - s.position);
  out.velocity = s.velocity + fraction * (next.velocity - s.velocity);
  out.current = next.current;  // the input of the step under way
  return out;
}

}  // namespace

solvers::GantryState spot_after(const SpotMotionOptions& motion,
                                const solvers::GantryParameters& gantry,
                                const solvers::GantryState& start, const Vec2& target, double t) {
  switch (motion.model) {
    case SpotMotion::kInstant:
      break;
    case SpotMotion::kTrapezoid:
      return trapezoid_after(motion, start, target, t);
    case SpotMotion::kPControl:
      return p_control_after(motion, gantry, start, target, t);
  }
  GantryState at_target;
  at_target.position = target;
  return at_target;
}

}  // namespace marangoni::mpc
