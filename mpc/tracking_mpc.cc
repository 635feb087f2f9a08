#include "marangoni/mpc/tracking_mpc.h"

#include <algorithm>
#include <chrono>
#include <cmath>

#include "marangoni/kernels/float_env.h"
#include "marangoni/kernels/parallel_for.h"
#include "marangoni/solvers/gantry.h"

namespace marangoni::mpc {

using solvers::Box;
using solvers::DropletState;

int TrackingMpcOptions::steps() const {
  return std::max(1, int(std::lround(horizon / step)));
}

int TrackingMpcOptions::on_steps() const {
  return std::clamp(int(std::lround(laser_on / step)), 0, steps());
}

TrackingPredictor::TrackingPredictor(const ReferencePath& path,
                                     const solvers::DropletParameters& droplet, const Box& domain,
                                     const TrackingMpcOptions& options)
    : path_(path), droplet_(droplet), domain_(domain), options_(options) {
  horizon_.step = options.step;
  horizon_.steps = options.steps();
  horizon_.power.assign(std::size_t(options.on_steps()), options.power);
}

double TrackingPredictor::target() const {
  return options_.cost.target >= 0.0 ? options_.cost.target : path_.length();
}

// prepare, costs and trajectory run the forecasts with subnormals flushed
// (FTZ/DAZ, kernels/float_env.h; ParallelFor hands the mode to its workers):
// free responses decaying over the horizon and far candidates' loads must not
// take the slow path.
void TrackingPredictor::prepare(const solvers::ThermalModel& model, const Start& start) {
  const kernels::ScopedDenormalMode flush_denormals;
  forecast_ = model.forecast(horizon_);
  start_ = start;
}

double TrackingPredictor::terminal_cost(double s) const {
  const TrackingCostOptions& c = options_.cost;
  const double l = c.target_scale;
  switch (c.objective) {
    case TrackingObjective::kProgress: return -s;  // (4.39)
    case TrackingObjective::kTargetQuadratic: {    // (4.8)
      const double e = s - target();
      return e * e / l;
    }
    case TrackingObjective::kTargetLogCosh: {  // (4.9), log cosh u = |u| + log((1 + e^{-2|u|}) / 2)
      const double u = std::abs(s - target()) / l;
      return l * (u + std::log1p(std::exp(-2.0 * u)) - std::log(2.0));
    }
  }
  return -s;
}

void TrackingPredictor::costs(std::span<const Vec2> laser, std::span<const double> fraction,
                              std::span<double> cost) const {
  const kernels::ScopedDenormalMode flush_denormals;
  // Candidates are independent: any split between threads gives the same values.
  const int threads = forecast_->concurrent_batches() ? options_.threads : 1;
  kernels::ParallelFor(laser.size(), 1, threads,
                       [&](std::size_t, std::size_t begin, std::size_t end) {
                         evaluate(laser.subspan(begin, end - begin),
                                  fraction.empty() ? fraction : fraction.subspan(begin, end - begin),
                                  cost.subspan(begin, end - begin), nullptr);
                       });
}

TrackingPredictor::Trajectory TrackingPredictor::trajectory(const Vec2& laser, double power_fraction) const {
  const kernels::ScopedDenormalMode flush_denormals;
  Trajectory t;
  double cost = 0.0;
  evaluate({&laser, 1}, {&power_fraction, 1}, {&cost, 1}, &t);
  t.cost = cost;
  return t;
}

void TrackingPredictor::evaluate(std::span<const Vec2> laser, std::span<const double> fraction,
                                 std::span<double> cost, Trajectory* record) const {
  const std::size_t n = laser.size();
  const double h = horizon_.step;
  const TrackingCostOptions& c = options_.cost;
  const solvers::DropletIntegrator integrator = options_.integrator;
  const bool one_probe = integrator == solvers::DropletIntegrator::kEuler ||
                         options_.reuse_corrector_gradient;
  auto batch = forecast_->begin(laser, fraction);

  std::vector<DropletState> z(n, start_.droplet), next(n);
  std::vector<Vec2> g(n, start_.gradient), probe_at(n), g_probe(n), position(n);
  std::vector<double> w(n, start_.temperature), w_probe(n);
  std::vector<Curvilinear> xi(n, start_.xi);
  std::vector<double> lateral(n, 0.0), hot(n, 0.0), outside(n, 0.0);
  if (record) {
    record->droplet = {start_.droplet};
    record->xi = {start_.xi};
    record->temperature = {start_.temperature};
  }

  for (int k = 1; k <= horizon_.steps; ++k) {
    for (std::size_t i = 0; i < n; ++i) probe_at[i] = solvers::droplet_probe_point(integrator, z[i], h);
    batch->at_step(k, probe_at, g_probe, w_probe);
    for (std::size_t i = 0; i < n; ++i) {
      next[i] = solvers::droplet_finish(droplet_, integrator, z[i], h, g[i], g_probe[i]);
      position[i] = next[i].position;
    }
    if (one_probe) {
      // Euler's probe point is the new position itself.
      g = g_probe;
      w = w_probe;
    } else {
      batch->probe(position, g, w);
    }
    for (std::size_t i = 0; i < n; ++i) {
      const Curvilinear xi_next = options_.curvilinear == CurvilinearUpdate::kHeun
                                      ? curvilinear_heun(path_, xi[i], z[i].velocity, next[i].velocity, h)
                                      : path_.project(next[i].position);
      lateral[i] += 0.5 * h * (xi[i].n * xi[i].n + xi_next.n * xi_next.n);  // (4.39)
      if (w[i] > c.temperature_limit) hot[i] += h * (w[i] - c.temperature_limit) * (w[i] - c.temperature_limit);
      const Vec2 clamped = next[i].position.cwiseMax(domain_.lower).cwiseMin(domain_.upper);
      outside[i] += h * (next[i].position - clamped).squaredNorm();
      xi[i] = xi_next;
      z[i] = next[i];
    }
    if (record) {
      record->droplet.push_back(z[0]);
      record->xi.push_back(xi[0]);
      record->temperature.push_back(w[0]);
    }
  }
  for (std::size_t i = 0; i < n; ++i) {
    double j = terminal_cost(xi[i].s) + c.lateral_weight * lateral[i] + c.domain_weight * outside[i];
    if (c.temperature_weight > 0.0) j += c.temperature_weight * hot[i];
    cost[i] = std::isfinite(j) ? j : std::numeric_limits<double>::infinity();
  }
}

// ---- Closed loop -------------------------------------------------------------

TrackingMpcController::TrackingMpcController(const solvers::Plant& plant, const ReferencePath& path,
                                             const Box& domain, const TrackingMpcOptions& options)
    : plant_(plant), path_(path), domain_(domain), options_(options),
      predictor_(path_, plant.droplet_parameters(), domain, options) {}

Box TrackingMpcController::laser_bounds(const solvers::PlantState& state) const {
  Box box = domain_;
  switch (options_.bounds) {
    case LaserBoundsRule::kDomain: break;
    case LaserBoundsRule::kPathBox: {
      Box p{path_.waypoints().front(), path_.waypoints().front()};
      for (const Vec2& x : path_.sample(1e-4)) {
        p.lower = p.lower.cwiseMin(x);
        p.upper = p.upper.cwiseMax(x);
      }
      box = {p.lower - Vec2::Constant(options_.bounds_margin),
             p.upper + Vec2::Constant(options_.bounds_margin)};
      break;
    }
    case LaserBoundsRule::kReach:
      if (plant_.options().gantry_dynamics) {
        // x_L* is held for T_MPC: the box (4.48) reachable over that time.
        box = solvers::reachable_box(plant_.gantry_parameters(), state.gantry, options_.period);
      } else {
        solvers::GantryState rest;
        rest.position = state.gantry.position;
        box = solvers::reachable_box(plant_.gantry_parameters(), rest, options_.period);
      }
      break;
  }
  // Always inside the domain; an empty intersection collapses onto its nearest face.
  Box out{box.lower.cwiseMax(domain_.lower), box.upper.cwiseMin(domain_.upper)};
  out.lower = out.lower.cwiseMin(domain_.upper);
  out.upper = out.upper.cwiseMax(out.lower);
  return out;
}

SolveRecord TrackingMpcController::solve(const solvers::PlantState& state) {
  const auto started = std::chrono::steady_clock::now();
  SolveRecord r;
  r.time = state.time;
  r.xi = path_.project(state.droplet.position);
  r.bounds = laser_bounds(state);
  predictor_.prepare(plant_.thermal(), {state.droplet, state.gradient, state.temperature, r.xi});

  // Variables: x_L (m) and, optionally, the power fraction u in [0, 1], whose
  // poll step is scaled so that the first one is a quarter of p_L.
  const bool with_power = options_.optimize_power;
  const Eigen::Index n = with_power ? 3 : 2;
  const BatchObjective objective = [this, with_power](std::span<const Eigen::VectorXd> x,
                                                      std::span<double> f) {
    std::vector<Vec2> laser(x.size());
    std::vector<double> fraction;
    for (std::size_t i = 0; i < x.size(); ++i) {
      laser[i] = {x[i][0], x[i][1]};
      if (with_power) fraction.push_back(x[i][2]);
    }
    predictor_.costs(laser, fraction, f);
  };
  Eigen::VectorXd x0(n), lower(n), upper(n);
  x0.head<2>() = state.droplet.position;
  lower.head<2>() = r.bounds.lower;
  upper.head<2>() = r.bounds.upper;
  if (with_power) x0[2] = 1.0, lower[2] = 0.0, upper[2] = 1.0;
  std::vector<Eigen::VectorXd> starts;
  if (options_.warm_start) {
    if (have_solution_) starts.push_back(solution_);
    Eigen::VectorXd at_laser = x0;
    at_laser.head<2>() = state.gantry.position;
    starts.push_back(at_laser);
  }
  PatternSearchOptions search = options_.search;
  if (with_power && search.scale.size() != n) {
    search.scale = Eigen::VectorXd::Ones(n);
    search.scale[2] = 0.25 / search.initial_mesh_size;
  }
  const PatternSearchSummary s = pattern_search(objective, x0, lower, upper, search, starts);
  r.laser = {s.x[0], s.x[1]};
  r.power = options_.power * (with_power ? s.x[2] : 1.0);
  r.cost = s.f;
  r.iterations = s.iterations;
  r.evaluations = s.function_evaluations;
  r.objective_calls = s.objective_calls;
  r.termination = s.termination;
  r.wall_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  r.fitted = r.wall_time <= options_.period;
  r.predicted_s = predictor_.trajectory(r.laser, with_power ? s.x[2] : 1.0).xi.back().s;
  solution_ = s.x;
  return r;
}

solvers::LaserCommand TrackingMpcController::command(double t, const solvers::PlantState& state) {
  constexpr double kSlack = 1e-9;  // s: time grids that meet to rounding
  if (state.time + kSlack >= next_solve_) {
    SolveRecord r = solve(state);
    laser_ = r.laser;
    power_ = r.power;
    have_solution_ = true;
    solved_at_ = state.time;
    next_solve_ = state.time + options_.period;
    solves_.push_back(std::move(r));
  }
  // (4.50)-(4.51): at x_L*, on for laser_on after the solve.
  const bool on = t - solved_at_ <= options_.laser_on + kSlack;
  return {laser_, on ? power_ : 0.0};
}

}  // namespace marangoni::mpc
