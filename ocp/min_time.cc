#include "marangoni/ocp/min_time.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

namespace marangoni::ocp {
namespace {

using Matrix8d = Eigen::Matrix<double, kStateSize, kStateSize>;
constexpr double kInfinity = 2e19;         // IPOPT's default nlp_upper_bound_inf is 1e19
constexpr double kExponentCutoff = 700.0;  // as kernels::pulse_field: e^-700 ~ 1e-304

bool finite_vec(const Vec2& v) { return std::isfinite(v.x()) && std::isfinite(v.y()); }

// d(|v| v)/dv = |v| I + v v^T / |v| (continuous, 0 at v = 0). The seed's (B.10)
// prints 2 |v| I, exact only for v along an axis.
Eigen::Matrix2d quadratic_drag_jacobian(const Vec2& v) {
  const double speed = v.norm();
  if (speed == 0.0) return Eigen::Matrix2d::Zero();
  return speed * Eigen::Matrix2d::Identity() + v * v.transpose() / speed;
}

}  // namespace

double final_time(const Eigen::VectorXd& x) { return x[0]; }
State node_state(const Eigen::VectorXd& x, const Layout& layout, int k) {
  return x.segment<kStateSize>(layout.state(k));
}
Vec2 node_control(const Eigen::VectorXd& x, const Layout& layout, int k) {
  return x.segment<kControlSize>(layout.control(k));
}

std::string validate(const Problem& p) {
  const auto positive = [](double v) { return std::isfinite(v) && v > 0.0; };
  if (p.nodes < 2 || p.nodes > 2000) return fmt::format("nodes N = {} outside [2, 2000]", p.nodes);
  if (!positive(p.power)) return "laser power must be > 0";
  if (!(std::isfinite(p.beam_radius) && p.beam_radius >= 0.0)) return "beam radius must be >= 0";
  if (!positive(p.droplet.mass) || !positive(p.droplet.drag) ||
      !std::isfinite(p.droplet.thermal_gain))
    return "droplet mass and drag must be > 0, thermal gain finite";
  if (p.droplet.drag_law != solvers::DragLaw::kQuadratic)
    return "the OCP uses quadratic drag (2.88), as the seed's 4.17";
  if (!positive(p.gantry.mass) || !positive(p.gantry.gain) || !(p.gantry.friction >= 0.0) ||
      !positive(p.gantry.max_current) || !positive(p.gantry.max_speed))
    return "gantry mass, gain, max_current, max_speed must be > 0 and friction >= 0";
  if (!(std::isfinite(p.max_laser_travel) && p.max_laser_travel >= 0.0))
    return "max_laser_travel must be >= 0";
  if (!(p.min_final_time > 0.0 && p.min_final_time < p.max_final_time &&
        std::isfinite(p.max_final_time)))
    return fmt::format("final-time bounds [{}, {}] s: need 0 < min < max < inf", p.min_final_time,
                       p.max_final_time);
  if (!(p.control_weight >= 0.0 && p.velocity_weight >= 0.0 && std::isfinite(p.control_weight) &&
        std::isfinite(p.velocity_weight)))
    return "cost weights must be finite and >= 0";
  if (!p.initial.allFinite()) return "initial state not finite";
  const Vec2 xd = p.initial.segment<2>(kDropletPosition), xl = p.initial.segment<2>(kLaserPosition);
  if (!p.domain.contains(xd)) return "the droplet starts outside the domain";
  if (!p.domain.contains(xl)) return "the laser starts outside the domain";
  if (!finite_vec(p.target) || !p.domain.contains(p.target))
    return "the target lies outside the domain";
  const Vec2 vl = p.initial.segment<2>(kLaserVelocity);
  if (vl.cwiseAbs().maxCoeff() > p.gantry.max_speed)
    return "the laser's initial speed exceeds max_speed";
  return "";
}

Transcription::Transcription(const Problem& problem) : problem_(problem) {
  layout_.nodes = problem.nodes;
  constants_.diffusivity = problem.liquid.diffusivity();
  constants_.heat_capacity = problem.liquid.heat_capacity();
  constants_.absorption = problem.liquid.absorption;
  constants_.beam_radius_squared = problem.beam_radius * problem.beam_radius;
  dtau_ = 1.0 / double(problem.nodes);
}

State Transcription::rate(const State& chi, const Vec2& control, const Vec2& gradient) const {
  const auto& d = problem_.droplet;
  const auto& g = problem_.gantry;
  const Vec2 vd = chi.segment<2>(kDropletVelocity), vl = chi.segment<2>(kLaserVelocity);
  State f;
  f.segment<2>(kDropletPosition) = vd;
  f.segment<2>(kDropletVelocity) = (d.thermal_gain * gradient - d.drag * vd.norm() * vd) / d.mass;
  f.segment<2>(kLaserPosition) = vl;
  f.segment<2>(kLaserVelocity) = (g.gain * control - g.friction * vl) / g.mass;
  return f;
}

// (4.13)/(B.16) at node k, droplet at `droplet`; with `out` also (B.17)-(B.19).
// Euler: pulses j < k at x_L,j, age (k - j) dt; trapezoid: at the midpoints
// (x_L,j + x_L,j+1)/2, age (k - j - 1/2) dt. Each carries E = p dt.
static Vec2 pulse_gradient(const Transcription& t, const kernels::PulseConstants& c,
                           const Eigen::VectorXd& x, int k, const Vec2& droplet,
                           NodeGradient* out) {
  const Problem& p = t.problem();
  const Layout& layout = t.layout();
  const double T = x[0];
  const double dt = T / double(p.nodes);
  const double energy = p.power * dt;
  const double amplitude = (8.0 / std::numbers::pi) * c.absorption * energy / c.heat_capacity;
  const bool midpoint = p.scheme == Scheme::kTrapezoid;
  Vec2 sum = Vec2::Zero();
  if (out) {
    out->d_droplet.setZero();
    out->d_final_time.setZero();
    out->d_laser.assign(std::size_t(k) + 1, Eigen::Matrix2d::Zero());
  }
  for (int j = 0; j < k; ++j) {
    const Vec2 xl = x.segment<2>(layout.state(j) + kLaserPosition);
    Vec2 source = xl;
    double age = double(k - j) * dt;
    if (midpoint) {
      source = 0.5 * (xl + x.segment<2>(layout.state(j + 1) + kLaserPosition));
      age -= 0.5 * dt;
    }
    const Vec2 d = droplet - source;
    const double r2 = d.squaredNorm();
    const double s = 8.0 * c.diffusivity * age + c.beam_radius_squared;
    if (!(s > 0.0)) continue;  // point source at age 0 (not reached: ages > 0)
    const double exponent = 2.0 * r2 / s;
    if (exponent > kExponentCutoff) continue;
    const double q = amplitude * std::exp(-exponent) / (s * s);
    const Vec2 term = -q * d;  // one pulse's gradient
    sum += term;
    if (!out) continue;
    // dG/dd = -q (I - 4 d d^T / s)  (B.18 per pulse; B.19 = -this)
    const Eigen::Matrix2d dd = -q * (Eigen::Matrix2d::Identity() - (4.0 / s) * d * d.transpose());
    out->d_droplet += dd;
    if (midpoint) {
      out->d_laser[std::size_t(j)] -= 0.5 * dd;
      out->d_laser[std::size_t(j) + 1] -= 0.5 * dd;
    } else {
      out->d_laser[std::size_t(j)] -= dd;
    }
    // (B.17): E and s - r_L^2 are both proportional to T.
    const Vec2 ds = -q * d * (2.0 * r2 / (s * s) - 2.0 / s);
    out->d_final_time += (term + ds * (s - c.beam_radius_squared)) / T;
  }
  if (out) out->gradient = sum;
  return sum;
}

Vec2 Transcription::gradient_at_node(const Eigen::VectorXd& x, int k) const {
  return pulse_gradient(*this, constants_, x, k, x.segment<2>(layout_.state(k) + kDropletPosition),
                        nullptr);
}

NodeGradient Transcription::node_gradient(const Eigen::VectorXd& x, int k) const {
  NodeGradient g;
  pulse_gradient(*this, constants_, x, k, x.segment<2>(layout_.state(k) + kDropletPosition), &g);
  return g;
}

double Transcription::objective(const Eigen::VectorXd& x) const {
  double running = 0.0;
  for (int k = 0; k <= problem_.nodes; ++k) {
    const Vec2 u = node_control(x, layout_, k);
    const Vec2 vl = x.segment<2>(layout_.state(k) + kLaserVelocity);
    running += 0.5 * problem_.control_weight * u.squaredNorm() +
               0.5 * problem_.velocity_weight * vl.squaredNorm();
  }
  return x[0] * (1.0 + dtau_ * running);
}

void Transcription::objective_gradient(const Eigen::VectorXd& x, Eigen::VectorXd* g) const {
  g->setZero(x.size());
  double running = 0.0;
  const double T = x[0];
  for (int k = 0; k <= problem_.nodes; ++k) {
    const Vec2 u = node_control(x, layout_, k);
    const int vl_index = layout_.state(k) + kLaserVelocity;
    const Vec2 vl = x.segment<2>(vl_index);
    running += 0.5 * problem_.control_weight * u.squaredNorm() +
               0.5 * problem_.velocity_weight * vl.squaredNorm();
    g->segment<2>(layout_.control(k)) = T * dtau_ * problem_.control_weight * u;
    g->segment<2>(vl_index) = T * dtau_ * problem_.velocity_weight * vl;
  }
  (*g)[0] = 1.0 + dtau_ * running;
}

void Transcription::residual_block(const Eigen::VectorXd& x, int k, State* r) const {
  const double dt = x[0] * dtau_;
  const State chi0 = node_state(x, layout_, k), chi1 = node_state(x, layout_, k + 1);
  const State f0 = rate(chi0, node_control(x, layout_, k), gradient_at_node(x, k));
  if (problem_.scheme == Scheme::kEuler) {
    *r = chi1 - chi0 - dt * f0;
  } else {
    const State f1 = rate(chi1, node_control(x, layout_, k + 1), gradient_at_node(x, k + 1));
    *r = chi1 - chi0 - 0.5 * dt * (f0 + f1);
  }
}

void Transcription::constraints(const Eigen::VectorXd& x, Eigen::VectorXd* g) const {
  g->resize(constraints());
  g->segment<kStateSize>(0) = node_state(x, layout_, 0) - problem_.initial;
  const State chin = node_state(x, layout_, problem_.nodes);
  g->segment<2>(kStateSize) = chin.segment<2>(kDropletPosition) - problem_.target;
  if (problem_.final_velocity == FinalVelocity::kZero)
    g->segment<2>(kStateSize + 2) =
        chin.segment<2>(kDropletVelocity) - problem_.final_droplet_velocity;
  for (int k = 0; k < problem_.nodes; ++k) {
    State r;
    residual_block(x, k, &r);
    g->segment<kStateSize>(layout_.dynamics_row(problem_.final_velocity, k)) = r;
  }
  if (problem_.max_laser_travel > 0.0) {
    const double l2 = problem_.max_laser_travel * problem_.max_laser_travel;
    for (int k = 0; k < problem_.nodes; ++k) {
      const Vec2 d = x.segment<2>(layout_.state(k + 1) + kLaserPosition) -
                     x.segment<2>(layout_.state(k) + kLaserPosition);
      (*g)[layout_.travel_row(problem_.final_velocity, k)] = d.squaredNorm() / l2 - 1.0;
    }
  }
}

void Transcription::constraint_bounds(Eigen::VectorXd* lower, Eigen::VectorXd* upper) const {
  lower->setZero(constraints());
  upper->setZero(constraints());
  for (int i = equality_constraints(); i < constraints(); ++i) (*lower)[i] = -kInfinity;
}

// Entries in a fixed order, shared by structure and values:
//   initial rows (8), final rows (2 or 4), then per residual k:
//   dT (8 rows), d chi_k (8x8), d chi_{k+1} (8x8), d u_k (rows v_L, 2x2),
//   [trapezoid: d u_{k+1}], d x_L,i for i < k (rows v_D, 2x2 each);
//   then the travel rows (d x_L,k and d x_L,k+1, 2 + 2 entries each).
void Transcription::jacobian_structure(std::vector<int>* rows, std::vector<int>* cols) const {
  rows->clear();
  cols->clear();
  const auto add = [&](int r, int c) {
    rows->push_back(r);
    cols->push_back(c);
  };
  for (int i = 0; i < kStateSize; ++i) add(i, layout_.state(0) + i);
  const int final_rows = layout_.final_rows(problem_.final_velocity);
  for (int i = 0; i < final_rows; ++i) add(kStateSize + i, layout_.state(problem_.nodes) + i);
  const bool trapezoid = problem_.scheme == Scheme::kTrapezoid;
  for (int k = 0; k < problem_.nodes; ++k) {
    const int row = layout_.dynamics_row(problem_.final_velocity, k);
    for (int i = 0; i < kStateSize; ++i) add(row + i, 0);
    for (int node = k; node <= k + 1; ++node)
      for (int i = 0; i < kStateSize; ++i)
        for (int j = 0; j < kStateSize; ++j) add(row + i, layout_.state(node) + j);
    for (int node = k; node <= (trapezoid ? k + 1 : k); ++node)
      for (int i = 0; i < 2; ++i)
        for (int j = 0; j < 2; ++j) add(row + kLaserVelocity + i, layout_.control(node) + j);
    for (int h = 0; h < k; ++h)
      for (int i = 0; i < 2; ++i)
        for (int j = 0; j < 2; ++j)
          add(row + kDropletVelocity + i, layout_.state(h) + kLaserPosition + j);
  }
  if (problem_.max_laser_travel > 0.0)
    for (int k = 0; k < problem_.nodes; ++k)
      for (int node = k; node <= k + 1; ++node)
        for (int j = 0; j < 2; ++j)
          add(layout_.travel_row(problem_.final_velocity, k),
              layout_.state(node) + kLaserPosition + j);
}

void Transcription::jacobian_values(const Eigen::VectorXd& x, std::vector<double>* values) const {
  values->clear();
  const Problem& p = problem_;
  const double T = x[0];
  const double dt = T * dtau_;
  const double bd = p.droplet.thermal_gain / p.droplet.mass;
  const double cd = p.droplet.drag / p.droplet.mass;
  const double bl = p.gantry.gain / p.gantry.mass;
  const double cl = p.gantry.friction / p.gantry.mass;
  const bool trapezoid = p.scheme == Scheme::kTrapezoid;
  const int N = p.nodes;

  // Per node: the gradient's derivatives, f_n and its local Jacobian
  // (B.10 with the corrected drag term; the x_L,n column of d_laser included).
  std::vector<NodeGradient> grads(std::size_t(N) + 1);
  std::vector<State> rates(std::size_t(N) + 1);
  std::vector<Matrix8d> local(std::size_t(N) + 1);
  std::vector<State> rate_dT(std::size_t(N) + 1);
  const int last_node = trapezoid ? N : N - 1;
  for (int n = 0; n <= last_node; ++n) {
    NodeGradient& g = grads[std::size_t(n)];
    g = node_gradient(x, n);
    const State chi = node_state(x, layout_, n);
    rates[std::size_t(n)] = rate(chi, node_control(x, layout_, n), g.gradient);
    Matrix8d a = Matrix8d::Zero();
    a.block<2, 2>(kDropletPosition, kDropletVelocity).setIdentity();
    a.block<2, 2>(kDropletVelocity, kDropletPosition) = bd * g.d_droplet;
    a.block<2, 2>(kDropletVelocity, kDropletVelocity) =
        -cd * quadratic_drag_jacobian(chi.segment<2>(kDropletVelocity));
    a.block<2, 2>(kDropletVelocity, kLaserPosition) = bd * g.d_laser[std::size_t(n)];
    a.block<2, 2>(kLaserPosition, kLaserVelocity).setIdentity();
    a.block<2, 2>(kLaserVelocity, kLaserVelocity) = -cl * Eigen::Matrix2d::Identity();
    local[std::size_t(n)] = a;
    State fT = State::Zero();
    fT.segment<2>(kDropletVelocity) = bd * g.d_final_time;
    rate_dT[std::size_t(n)] = fT;
  }

  for (int i = 0; i < kStateSize; ++i) values->push_back(1.0);
  const int final_rows = layout_.final_rows(p.final_velocity);
  for (int i = 0; i < final_rows; ++i) values->push_back(1.0);

  for (int k = 0; k < N; ++k) {
    const std::size_t a = std::size_t(k), b = a + 1;
    // r_k = chi_{k+1} - chi_k - sum_n w_n f_n, w = dt (Euler) or dt/2, dt/2.
    const double w0 = trapezoid ? 0.5 * dt : dt;
    const double w1 = trapezoid ? 0.5 * dt : 0.0;
    State dT = -(w0 / T) * rates[a] - w0 * rate_dT[a];
    if (trapezoid) dT += -(w1 / T) * rates[b] - w1 * rate_dT[b];
    for (int i = 0; i < kStateSize; ++i) values->push_back(dT[i]);

    Matrix8d d0 = -Matrix8d::Identity() - w0 * local[a];
    Matrix8d d1 = Matrix8d::Identity();
    if (trapezoid) {
      d0.block<2, 2>(kDropletVelocity, kLaserPosition) -= w1 * bd * grads[b].d_laser[a];
      d1 -= w1 * local[b];
    }
    for (const Matrix8d* m : {&d0, &d1})
      for (int i = 0; i < kStateSize; ++i)
        for (int j = 0; j < kStateSize; ++j) values->push_back((*m)(i, j));

    const double du0 = -w0 * bl;
    for (int i = 0; i < 2; ++i)
      for (int j = 0; j < 2; ++j) values->push_back(i == j ? du0 : 0.0);
    if (trapezoid) {
      const double du1 = -w1 * bl;
      for (int i = 0; i < 2; ++i)
        for (int j = 0; j < 2; ++j) values->push_back(i == j ? du1 : 0.0);
    }
    for (int h = 0; h < k; ++h) {
      Eigen::Matrix2d m = -w0 * bd * grads[a].d_laser[std::size_t(h)];
      if (trapezoid) m -= w1 * bd * grads[b].d_laser[std::size_t(h)];
      for (int i = 0; i < 2; ++i)
        for (int j = 0; j < 2; ++j) values->push_back(m(i, j));
    }
  }
  if (p.max_laser_travel > 0.0) {
    const double l2 = p.max_laser_travel * p.max_laser_travel;
    for (int k = 0; k < N; ++k) {
      const Vec2 d = x.segment<2>(layout_.state(k + 1) + kLaserPosition) -
                     x.segment<2>(layout_.state(k) + kLaserPosition);
      for (int j = 0; j < 2; ++j) values->push_back(-2.0 * d[j] / l2);
      for (int j = 0; j < 2; ++j) values->push_back(2.0 * d[j] / l2);
    }
  }
}

Eigen::VectorXd Transcription::variable_scale() const {
  Eigen::VectorXd s(variables());
  s[0] = 1.0;  // s
  for (int k = 0; k <= problem_.nodes; ++k) {
    const int o = layout_.state(k);
    s.segment<2>(o + kDropletPosition).setConstant(1e-3);                       // m
    s.segment<2>(o + kDropletVelocity).setConstant(1e-3);                       // m/s
    s.segment<2>(o + kLaserPosition).setConstant(1e-3);                         // m
    s.segment<2>(o + kLaserVelocity).setConstant(1e-3);                         // m/s
    s.segment<2>(layout_.control(k)).setConstant(problem_.gantry.max_current);  // A
  }
  return s;
}

Eigen::VectorXd Transcription::constraint_scale() const {
  Eigen::VectorXd s(constraints());
  s.setConstant(1e-3);  // every equality row is a position (m) or a velocity (m/s)
  s.tail(constraints() - equality_constraints()).setConstant(1.0);  // travel rows: dimensionless
  return s;
}

void Transcription::bounds(Eigen::VectorXd* lower, Eigen::VectorXd* upper) const {
  lower->setConstant(variables(), -kInfinity);
  upper->setConstant(variables(), kInfinity);
  (*lower)[0] = problem_.min_final_time;
  (*upper)[0] = problem_.max_final_time;
  const solvers::Box& box = problem_.domain;
  for (int k = 0; k <= problem_.nodes; ++k) {
    const int o = layout_.state(k);
    for (int off : {kDropletPosition, kLaserPosition}) {
      lower->segment<2>(o + off) = box.lower;
      upper->segment<2>(o + off) = box.upper;
    }
    lower->segment<2>(o + kLaserVelocity).setConstant(-problem_.gantry.max_speed);
    upper->segment<2>(o + kLaserVelocity).setConstant(problem_.gantry.max_speed);
    lower->segment<2>(layout_.control(k)).setConstant(-problem_.gantry.max_current);
    upper->segment<2>(layout_.control(k)).setConstant(problem_.gantry.max_current);
  }
}

void Transcription::jacobian_values_finite_difference(const Eigen::VectorXd& x,
                                                      std::vector<double>* values,
                                                      double relative_step) const {
  std::vector<int> rows, cols;
  jacobian_structure(&rows, &cols);
  // entries of each column
  std::vector<std::vector<std::size_t>> by_column(static_cast<std::size_t>(variables()));
  for (std::size_t e = 0; e < cols.size(); ++e) by_column[std::size_t(cols[e])].push_back(e);
  values->assign(rows.size(), 0.0);
  const Eigen::VectorXd scale = variable_scale();
  Eigen::VectorXd xp = x, gp, gm;
  for (int j = 0; j < variables(); ++j) {
    if (by_column[std::size_t(j)].empty()) continue;
    const double h = relative_step * std::max(std::abs(x[j]), scale[j]);
    xp[j] = x[j] + h;
    constraints(xp, &gp);
    xp[j] = x[j] - h;
    constraints(xp, &gm);
    xp[j] = x[j];
    for (std::size_t e : by_column[std::size_t(j)])
      (*values)[e] = (gp[rows[e]] - gm[rows[e]]) / (2.0 * h);
  }
}

Eigen::MatrixXd Transcription::dense_jacobian(const std::vector<double>& values) const {
  std::vector<int> rows, cols;
  jacobian_structure(&rows, &cols);
  Eigen::MatrixXd j = Eigen::MatrixXd::Zero(constraints(), variables());
  for (std::size_t e = 0; e < rows.size(); ++e) j(rows[e], cols[e]) += values[e];
  return j;
}

Eigen::VectorXd Transcription::forward(double final_time_value,
                                       const std::vector<Vec2>& controls) const {
  const Problem& p = problem_;
  const int N = p.nodes;
  Eigen::VectorXd x = Eigen::VectorXd::Zero(variables());
  x[0] = final_time_value;
  for (int k = 0; k <= N; ++k) x.segment<2>(layout_.control(k)) = controls.at(std::size_t(k));
  x.segment<kStateSize>(layout_.state(0)) = p.initial;
  const double dt = final_time_value * dtau_;
  const double h = 0.5 * dt;
  const double bd = p.droplet.thermal_gain / p.droplet.mass, cd = p.droplet.drag / p.droplet.mass;
  const double bl = p.gantry.gain / p.gantry.mass, cl = p.gantry.friction / p.gantry.mass;
  for (int k = 0; k < N; ++k) {
    const State chi0 = node_state(x, layout_, k);
    const Vec2 u0 = controls[std::size_t(k)];
    const Vec2 g0 = gradient_at_node(x, k);
    const State f0 = rate(chi0, u0, g0);
    const int o1 = layout_.state(k + 1);
    if (p.scheme == Scheme::kEuler) {
      x.segment<kStateSize>(o1) = chi0 + dt * f0;  // (4.20)
      continue;
    }
    // Trapezoid: the gantry part is linear (4.43), solved exactly.
    const Vec2 u1 = controls[std::size_t(k) + 1];
    const Vec2 vl0 = chi0.segment<2>(kLaserVelocity);
    const Vec2 vl1 = (vl0 * (1.0 - h * cl) + h * bl * (u0 + u1)) / (1.0 + h * cl);
    x.segment<2>(o1 + kLaserVelocity) = vl1;
    x.segment<2>(o1 + kLaserPosition) = chi0.segment<2>(kLaserPosition) + h * (vl0 + vl1);
    // The droplet's implicit step by fixed-point iteration from Euler's predictor.
    const Vec2 xd0 = chi0.segment<2>(kDropletPosition), vd0 = chi0.segment<2>(kDropletVelocity);
    const Vec2 a0 = f0.segment<2>(kDropletVelocity);
    Vec2 xd1 = xd0 + dt * vd0, vd1 = vd0 + dt * a0;
    for (int it = 0; it < 200; ++it) {
      x.segment<2>(o1 + kDropletPosition) = xd1;
      const Vec2 g1 = gradient_at_node(x, k + 1);
      const Vec2 a1 = bd * g1 - cd * vd1.norm() * vd1;
      const Vec2 vd_next = vd0 + h * (a0 + a1);
      const Vec2 xd_next = xd0 + h * (vd0 + vd_next);
      const double change = std::max((vd_next - vd1).cwiseAbs().maxCoeff() / 1e-3,
                                     (xd_next - xd1).cwiseAbs().maxCoeff() / 1e-3);
      vd1 = vd_next;
      xd1 = xd_next;
      if (change < 1e-14) break;
    }
    x.segment<2>(o1 + kDropletPosition) = xd1;
    x.segment<2>(o1 + kDropletVelocity) = vd1;
  }
  return x;
}

}  // namespace marangoni::ocp
