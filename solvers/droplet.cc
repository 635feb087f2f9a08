#include "marangoni/solvers/droplet.h"

#include <cmath>

namespace marangoni::solvers {
namespace {

// The drag coefficient of the velocity row of A_z (2.90): c_D |v| or c_D.
double drag_coefficient(const DropletParameters& p, const Vec2& velocity) {
  return p.drag_law == DragLaw::kQuadratic ? p.drag * velocity.norm() : p.drag;
}

// The trapezoidal step (3.35) for frozen drag coefficient c and gradient d:
//   (m_D + dt c / 2) v_k = (m_D - dt c / 2) v_{k-1} + dt b_D d
//   x_k = x_{k-1} + dt (v_k + v_{k-1}) / 2
DropletState trapezoid(const DropletParameters& p, const DropletState& s, double dt, double c,
                       const Vec2& d) {
  DropletState next;
  next.velocity = ((p.mass - 0.5 * dt * c) * s.velocity + dt * p.thermal_gain * d) /
                  (p.mass + 0.5 * dt * c);
  next.position = s.position + 0.5 * dt * (s.velocity + next.velocity);
  return next;
}

}  // namespace

Vec2 droplet_acceleration(const DropletParameters& p, const Vec2& v, const Vec2& g) {
  return (p.thermal_gain * g - drag_coefficient(p, v) * v) / p.mass;
}

DropletState droplet_step(const DropletParameters& p, DropletIntegrator integrator,
                          const DropletState& s, double dt, const Vec2& g0,
                          const GradientField& gradient_end) {
  const Vec2 a0 = droplet_acceleration(p, s.velocity, g0);
  switch (integrator) {
    case DropletIntegrator::kEuler:  // (3.31)
      return {s.position + dt * s.velocity, s.velocity + dt * a0};
    case DropletIntegrator::kHeun: {
      const Vec2 x_pred = s.position + dt * s.velocity;
      const Vec2 v_pred = s.velocity + dt * a0;
      const Vec2 a1 = droplet_acceleration(p, v_pred, gradient_end(x_pred));
      return {s.position + 0.5 * dt * (s.velocity + v_pred), s.velocity + 0.5 * dt * (a0 + a1)};
    }
    case DropletIntegrator::kTrapezoid: {
      const Vec2 v_mid = s.velocity + 0.5 * dt * a0;
      const Vec2 x_end = s.position + dt * s.velocity;
      const Vec2 d = 0.5 * (g0 + gradient_end(x_end));
      return trapezoid(p, s, dt, drag_coefficient(p, v_mid), d);
    }
    case DropletIntegrator::kTrapezoidSeed: {
      // (4.45): B(z_{k-1}) (w_k + w_{k-1}) / 2 and A_z(z_{k-1}).
      const Vec2 d = 0.5 * (g0 + gradient_end(s.position));
      return trapezoid(p, s, dt, drag_coefficient(p, s.velocity), d);
    }
  }
  return s;
}

Vec2 steady_velocity(const DropletParameters& p, const Vec2& g) {
  const Vec2 force = p.thermal_gain * g;  // N
  if (p.drag_law == DragLaw::kLinear) return force / p.drag;
  const double f = force.norm();
  if (f == 0.0) return Vec2::Zero();
  // c_D |v|^2 = |b_D g|  =>  |v| = sqrt(|b_D g| / c_D), along the force.
  return std::sqrt(f / p.drag) * force / f;
}

}  // namespace marangoni::solvers
