#include "marangoni/ocp/trajectory.h"

#include "marangoni/kernels/moving_source.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <functional>
#include <numbers>

#include "marangoni/mpc/reference_path.h"
#include "marangoni/solvers/plant.h"
#include "marangoni/solvers/pulse_sum_model.h"

namespace marangoni::ocp {
namespace {

solvers::LaserBeam beam_of(const Problem& p) {
  solvers::LaserBeam beam;
  beam.radius = p.beam_radius;
  return beam;
}

Vec2 interpolate(const std::vector<double>& t, const std::vector<Vec2>& v, double at) {
  if (at <= t.front()) return v.front();
  if (at >= t.back()) return v.back();
  const auto it = std::upper_bound(t.begin(), t.end(), at);
  const std::size_t i = std::size_t(it - t.begin());
  const double w = (at - t[i - 1]) / (t[i] - t[i - 1]);
  return (1.0 - w) * v[i - 1] + w * v[i];
}

}  // namespace

Eigen::VectorXd guess_from_laser_path(const Problem& problem, double final_time,
                                      const std::vector<Vec2>& laser_path) {
  const int N = problem.nodes;
  const double dt = final_time / N;
  const auto& g = problem.gantry;
  std::vector<Vec2> current(std::size_t(N) + 1, Vec2::Zero());
  // Paper Eq. 28 (finite differences) for both schemes; for Euler it is the
  // exact inverse of the discrete gantry x_{k+1} = x_k + dt v_k,
  // v_{k+1} = v_k + dt (b i_k - c v_k) / m. (The exact trapezoid inverse,
  // solvers::inverse_dynamics_trapezoid, rings at +-2 u when the path's speed
  // does not match v_0; Transcription::forward absorbs the difference.)
  std::vector<Vec2> v(std::size_t(N) + 1);
  v[0] = problem.initial.segment<2>(kLaserVelocity);
  for (int k = 1; k < N; ++k)
    v[std::size_t(k)] = (laser_path[std::size_t(k) + 1] - laser_path[std::size_t(k)]) / dt;
  v[std::size_t(N)] = v[std::size_t(N) - 1];
  for (int k = 0; k < N; ++k)
    current[std::size_t(k)] = (g.mass * (v[std::size_t(k) + 1] - v[std::size_t(k)]) / dt +
                               g.friction * v[std::size_t(k)]) /
                              g.gain;
  current[std::size_t(N)] = current[std::size_t(N) - 1];
  for (Vec2& c : current) c = c.cwiseMax(-g.max_current).cwiseMin(g.max_current);
  const Transcription t(problem);
  Eigen::VectorXd x = t.forward(final_time, current);
  // Keep the guess inside the box bounds (IPOPT would push it in anyway).
  Eigen::VectorXd lo, hi;
  t.bounds(&lo, &hi);
  return x.cwiseMax(lo).cwiseMin(hi);
}

MpcGuess mpc_guess(const Problem& problem_in, const MpcGuessOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  MpcGuess out;
  Problem problem = problem_in;
  const Vec2 start = problem.initial.segment<2>(kDropletPosition);
  const std::vector<Vec2> line{start, problem.target};
  mpc::ReferencePath path;
  std::string error;
  if (!mpc::ReferencePath::Create(line, 0.0, &path, &error)) {
    out.message = "straight path to the target: " + error;
    return out;
  }
  solvers::PulseSumOptions pulse;
  pulse.quadrature = solvers::PulseQuadrature::kLeft;
  solvers::PlantOptions plant_options;
  plant_options.step = options.step;
  plant_options.gantry_dynamics = false;
  plant_options.integrator = solvers::DropletIntegrator::kHeun;
  solvers::PlantState initial;
  initial.gantry.position = problem.initial.segment<2>(kLaserPosition);
  initial.laser_target = initial.gantry.position;
  initial.laser_power = problem.power;
  initial.droplet.position = start;
  initial.droplet.velocity = problem.initial.segment<2>(kDropletVelocity);
  solvers::Plant plant(
      plant_options, problem.gantry, problem.droplet,
      std::make_unique<solvers::PulseSumModel>(problem.liquid, beam_of(problem), pulse), initial);
  mpc::TrackingMpcOptions mpc_options = options.mpc;
  mpc_options.power = problem.power;
  mpc::TrackingMpcController controller(plant, path, problem.domain, mpc_options);
  const long max_steps = long(std::ceil(options.max_duration / options.step));
  const auto record = [&] {
    out.time.push_back(plant.state().time);
    out.laser.push_back(plant.state().gantry.position);
    out.droplet.push_back(plant.state().droplet.position);
  };
  record();
  bool arrived = false;
  for (long k = 0; k < max_steps && !arrived; ++k) {
    solvers::LaserCommand c = controller.command(plant.state().time, plant.state());
    c.power = problem.power;  // the OCP's constant power (App. B)
    plant.step(c);
    record();
    const Vec2 xd = plant.state().droplet.position;
    if (!xd.allFinite() || !problem.domain.contains(xd)) {
      out.message =
          fmt::format("the MPC guess lost the droplet at t = {:.2f} s", plant.state().time);
      return out;
    }
    arrived = (xd - problem.target).norm() <= options.arrival_tolerance ||
              path.project(xd).s >= path.length();
  }
  if (!arrived) {
    out.message = fmt::format(
        "the MPC guess did not bring the droplet to the target within {:.1f} s (closest "
        "{:.3f} mm): the target is unreachable for this laser and droplet",
        options.max_duration, 1e3 * (out.droplet.back() - problem.target).norm());
    return out;
  }
  out.final_time = out.time.back();
  out.nodes = options.nodes > 0 ? options.nodes
                                : std::max(2, int(std::lround(out.final_time / options.step)));
  problem.nodes = out.nodes;
  std::vector<Vec2> laser_nodes(std::size_t(out.nodes) + 1);
  for (int k = 0; k <= out.nodes; ++k)
    laser_nodes[std::size_t(k)] = interpolate(out.time, out.laser, out.final_time * k / out.nodes);
  out.x = guess_from_laser_path(problem, out.final_time, laser_nodes);
  out.ok = true;
  out.wall_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

Resimulation resimulate(const Problem& problem, const Eigen::VectorXd& x, int substeps) {
  const Layout layout{problem.nodes};
  const double T = x[0];
  const int N = problem.nodes;
  const double dt = T / (double(N) * substeps);
  solvers::PulseSumOptions pulse;
  pulse.quadrature = solvers::PulseQuadrature::kMidpoint;
  solvers::PulseSumModel field(problem.liquid, beam_of(problem), pulse);
  solvers::GantryState gantry;
  gantry.position = problem.initial.segment<2>(kLaserPosition);
  gantry.velocity = problem.initial.segment<2>(kLaserVelocity);
  gantry.current = node_control(x, layout, 0);
  solvers::DropletState droplet{problem.initial.segment<2>(kDropletPosition),
                                problem.initial.segment<2>(kDropletVelocity)};
  Resimulation out;
  const auto record = [&](double t) {
    double temperature = 0.0;
    Vec2 gradient;
    field.probe(droplet.position, &temperature, &gradient);
    out.time.push_back(t);
    out.droplet_position.push_back(droplet.position);
    out.droplet_velocity.push_back(droplet.velocity);
    out.laser_position.push_back(gantry.position);
    out.laser_velocity.push_back(gantry.velocity);
    out.current.push_back(gantry.current);
    out.temperature.push_back(temperature);
    out.gradient.push_back(gradient);
  };
  record(0.0);
  for (int k = 0; k < N; ++k) {
    const Vec2 u0 = node_control(x, layout, k), u1 = node_control(x, layout, k + 1);
    if (problem.scheme == Scheme::kEuler) gantry.current = u0;  // piecewise constant
    for (int m = 0; m < substeps; ++m) {
      const double w = double(m + 1) / substeps;
      const Vec2 next = problem.scheme == Scheme::kEuler ? u0 : Vec2((1.0 - w) * u0 + w * u1);
      const solvers::GantryState after = solvers::gantry_step(problem.gantry, gantry, next, dt);
      const Vec2 gradient_start = field.gradient_at(droplet.position);
      field.step(dt, gantry.position, after.position, problem.power, problem.power);
      droplet = solvers::droplet_step(problem.droplet, solvers::DropletIntegrator::kHeun, droplet,
                                      dt, gradient_start,
                                      [&field](const Vec2& p) { return field.gradient_at(p); });
      gantry = after;
    }
    record(T * (k + 1) / N);
  }
  out.final_position_error = (droplet.position - problem.target).norm();
  out.final_speed = droplet.velocity.norm();
  return out;
}

double steady_gradient(const Problem& p, double offset, double speed) {
  kernels::PulseConstants c;
  c.diffusivity = p.liquid.diffusivity();
  c.heat_capacity = p.liquid.heat_capacity();
  c.absorption = p.liquid.absorption;
  c.beam_radius_squared = p.beam_radius * p.beam_radius;
  return kernels::moving_gaussian_source_gradient(c, p.power, speed, offset);
}

double steady_speed(const Problem& p, double offset) {
  const double bd = p.droplet.thermal_gain, cd = p.droplet.drag;
  const auto balance = [&](double u) { return bd * steady_gradient(p, offset, u) - cd * u * u; };
  if (!(balance(0.0) > 0.0)) return 0.0;
  double lo = 0.0, hi = 1e-3;
  while (balance(hi) > 0.0 && hi < 10.0) {
    lo = hi;
    hi *= 2.0;
  }
  for (int i = 0; i < 100 && hi - lo > 1e-14; ++i) {
    const double mid = 0.5 * (lo + hi);
    (balance(mid) > 0.0 ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

SteadyPushing steady_pushing_optimum(const Problem& p) {
  // Coarse scan of xi in (0, 4 r_L + 1 mm], then golden section around the best.
  const double span = 4.0 * p.beam_radius + 1e-3;
  constexpr int kScan = 40;
  int best = 1;
  double best_speed = -1.0;
  for (int i = 1; i <= kScan; ++i) {
    const double u = steady_speed(p, span * i / kScan);
    if (u > best_speed) {
      best_speed = u;
      best = i;
    }
  }
  double a = span * (best - 1) / kScan, b = span * (best + 1) / kScan;
  const double golden = 0.5 * (std::sqrt(5.0) - 1.0);
  double c = b - golden * (b - a), d = a + golden * (b - a);
  double fc = steady_speed(p, c), fd = steady_speed(p, d);
  while (b - a > 1e-9) {
    if (fc > fd) {
      b = d;
      d = c;
      fd = fc;
      c = b - golden * (b - a);
      fc = steady_speed(p, c);
    } else {
      a = c;
      c = d;
      fc = fd;
      d = a + golden * (b - a);
      fd = steady_speed(p, d);
    }
  }
  SteadyPushing out;
  out.offset = 0.5 * (a + b);
  out.speed = steady_speed(p, out.offset);
  out.gradient = steady_gradient(p, out.offset, out.speed);
  return out;
}

}  // namespace marangoni::ocp
