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

Vec2 droplet_probe_point(DropletIntegrator integrator, const DropletState& s, double dt) {
  switch (integrator) {
    case DropletIntegrator::kEuler:      // needs none; the end point is x_k exactly
    case DropletIntegrator::kHeun:       // the predictor x + dt v
    case DropletIntegrator::kTrapezoid:  // the predicted end point
      return s.position + dt * s.velocity;
    case DropletIntegrator::kTrapezoidSeed:  // (4.45): B(z_{k-1})
      return s.position;
  }
  return s.position;
}

DropletState droplet_finish(const DropletParameters& p, DropletIntegrator integrator,
                            const DropletState& s, double dt, const Vec2& g0, const Vec2& g1) {
  const Vec2 a0 = droplet_acceleration(p, s.velocity, g0);
  switch (integrator) {
    case DropletIntegrator::kEuler:  // (3.31)
      return {s.position + dt * s.velocity, s.velocity + dt * a0};
    case DropletIntegrator::kHeun: {
      const Vec2 v_pred = s.velocity + dt * a0;
      const Vec2 a1 = droplet_acceleration(p, v_pred, g1);
      return {s.position + 0.5 * dt * (s.velocity + v_pred), s.velocity + 0.5 * dt * (a0 + a1)};
    }
    case DropletIntegrator::kTrapezoid: {
      const Vec2 v_mid = s.velocity + 0.5 * dt * a0;
      return trapezoid(p, s, dt, drag_coefficient(p, v_mid), 0.5 * (g0 + g1));
    }
    case DropletIntegrator::kTrapezoidSeed:  // (4.45): B(z_{k-1}) (w_k + w_{k-1}) / 2 and A_z(z_{k-1}).
      return trapezoid(p, s, dt, drag_coefficient(p, s.velocity), 0.5 * (g0 + g1));
  }
  return s;
}

DropletState droplet_step(const DropletParameters& p, DropletIntegrator integrator,
                          const DropletState& s, double dt, const Vec2& g0,
                          const GradientField& gradient_end) {
  const Vec2 g1 = integrator == DropletIntegrator::kEuler
                      ? Vec2(Vec2::Zero())
                      : gradient_end(droplet_probe_point(integrator, s, dt));
  return droplet_finish(p, integrator, s, dt, g0, g1);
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
