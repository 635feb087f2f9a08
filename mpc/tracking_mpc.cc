#include "marangoni/mpc/tracking_mpc.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numeric>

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

int TrackingMpcOptions::control_blocks() const {
  return parametrisation == ControlParametrisation::kBlocks ? std::max(1, blocks) : 1;
}

int TrackingMpcOptions::block_steps() const {
  const int n = steps(), nc = control_blocks();
  if (block_length > 0.0) return std::clamp(int(std::lround(block_length / step)), 1, n);
  return std::max(1, (n + nc - 1) / nc);
}

int TrackingMpcOptions::variables() const {
  const int nc = control_blocks();
  if (parametrisation == ControlParametrisation::kBlocks) return 2 * nc + (block_power ? nc : 0);
  return optimize_power ? 3 : 2;
}

int TrackingMpcOptions::transit_steps() const {
  if (motion.model == SpotMotion::kInstant) return 0;
  // Block 0's steps with power: the seed's laser_on (kSingle) or the first block.
  const int powered = parametrisation == ControlParametrisation::kSingle
                          ? on_steps()
                          : std::min(steps(), block_steps());
  return std::clamp(motion.max_transit_steps, 0, powered);
}

TrackingPredictor::TrackingPredictor(const ReferencePath& path,
                                     const solvers::DropletParameters& droplet, const Box& domain,
                                     const TrackingMpcOptions& options,
                                     const solvers::GantryParameters& gantry)
    : path_(path), droplet_(droplet), domain_(domain), options_(options), gantry_(gantry),
      chooser_(kernels::ThreadChooserOptions{.max_threads = std::max(1, options.threads)}) {
  // Options are validated by the scenario; bad ones leave no speed terms.
  std::string error;
  if (!SpeedProfile::Create(path, options.speed, &speed_, &error)) speed_ = SpeedProfile();
  const int n = options.steps();
  if (options.parametrisation == ControlParametrisation::kSingle) {
    solvers::Horizon h;
    h.step = options.step;
    h.steps = n;
    h.power.assign(std::size_t(options.on_steps()), options.power);
    horizons_.push_back(std::move(h));
  } else {
    // Block j fires throughout steps [j B, (j + 1) B) of the horizon.
    const int nc = options.control_blocks(), b = options.block_steps();
    for (int j = 0; j < nc; ++j) {
      solvers::Horizon h;
      h.step = options.step;
      h.steps = n;
      h.power.assign(std::size_t(std::min(n, (j + 1) * b)), 0.0);
      for (int k = j * b; k < std::min(n, (j + 1) * b); ++k) h.power[std::size_t(k)] = options.power;
      horizons_.push_back(std::move(h));
    }
  }
  // The transit: step k < K_t of block 0 as a forecast of its own, and block 0
  // without those steps (none left: no forecast for it).
  const int transit = options.transit_steps();
  held_ = horizons_.front();
  for (int k = 0; k < transit; ++k) {
    solvers::Horizon step_k = held_;
    step_k.power.assign(std::size_t(k + 1), 0.0);
    step_k.power[std::size_t(k)] = held_.power[std::size_t(k)];
    held_.power[std::size_t(k)] = 0.0;
    transit_.push_back(std::move(step_k));
  }
  if (std::all_of(held_.power.begin(), held_.power.end(), [](double p) { return p == 0.0; }) &&
      transit > 0)
    held_.power.clear();
  const bool block0 = transit == 0 || !held_.power.empty();
  superposed_ = int(horizons_.size()) - (block0 ? 0 : 1) + transit;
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
  for (solvers::Horizon& h : horizons_) h.focus = start.droplet.position;
  for (solvers::Horizon& h : transit_) h.focus = start.droplet.position;
  held_.focus = start.droplet.position;
  forecasts_.clear();
  for (std::size_t j = 0; j < horizons_.size(); ++j) {
    const bool transit = j == 0 && !transit_.empty();
    if (!transit) forecasts_.push_back(model.forecast(horizons_[j]));
    else forecasts_.push_back(held_.power.empty() ? nullptr : model.forecast(held_));
  }
  transit_forecasts_.clear();
  for (const solvers::Horizon& h : transit_) transit_forecasts_.push_back(model.forecast(h));
  free_.reset();
  if (superposed_ > 1) {
    solvers::Horizon dark = horizons_.front();
    dark.power.clear();
    free_ = model.forecast(dark);
  }
  // Forecasts that leave the free response out of a batch on request add it once.
  auto separable = [](const std::unique_ptr<solvers::Forecast>& f) { return !f || f->has_own_batches(); };
  separate_ = free_ && std::all_of(forecasts_.begin(), forecasts_.end(), separable) &&
              std::all_of(transit_forecasts_.begin(), transit_forecasts_.end(), separable);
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
    case TrackingObjective::kHold: return 0.0;
  }
  return -s;
}

void TrackingPredictor::costs(std::span<const Vec2> laser, std::span<const double> fraction,
                              std::span<double> cost) const {
  const kernels::ScopedDenormalMode flush_denormals;
  const std::size_t nb = horizons_.size();
  // Candidates are independent: any split between threads gives the same values.
  auto range = [&](std::size_t, std::size_t begin, std::size_t end) {
    evaluate(laser.subspan(begin * nb, (end - begin) * nb),
             fraction.empty() ? fraction : fraction.subspan(begin * nb, (end - begin) * nb),
             cost.subspan(begin, end - begin), nullptr);
  };
  const solvers::Forecast& any = forecasts_.back() ? *forecasts_.back() : *transit_forecasts_.front();
  if (!any.concurrent_batches() || options_.threads <= 1) {
    kernels::ParallelFor(cost.size(), 1, 1, range);
    last_threads_ = 1;
  } else {
    const double work = double(cost.size()) * double(superposed_ + (superposed_ > 1)) * horizons_.front().steps;
    last_threads_ = kernels::ParallelFor(cost.size(), 1, chooser_, work, range);
  }
}

TrackingPredictor::Trajectory TrackingPredictor::trajectory(std::span<const Vec2> laser,
                                                            std::span<const double> fraction) const {
  const kernels::ScopedDenormalMode flush_denormals;
  Trajectory t;
  double cost = 0.0;
  evaluate(laser, fraction, {&cost, 1}, &t);
  t.cost = cost;
  return t;
}

TrackingPredictor::Trajectory TrackingPredictor::trajectory(const Vec2& laser, double power_fraction) const {
  const std::vector<Vec2> l(horizons_.size(), laser);
  const std::vector<double> f(horizons_.size(), power_fraction);
  return trajectory(l, f);
}

void TrackingPredictor::evaluate(std::span<const Vec2> laser, std::span<const double> fraction,
                                 std::span<double> cost, Trajectory* record) const {
  const std::size_t n = cost.size(), nb = horizons_.size();
  const double h = horizons_.front().step;
  const TrackingCostOptions& c = options_.cost;
  const bool hold = c.objective == TrackingObjective::kHold;
  const solvers::DropletIntegrator integrator = options_.integrator;
  const bool one_probe = integrator == solvers::DropletIntegrator::kEuler ||
                         options_.reuse_corrector_gradient;
  // One batch per block and per transit step; their sum counts the free
  // response superposed_ times (separate_: none, their own responses alone,
  // and the free response once, from the dark forecast).
  std::vector<std::unique_ptr<solvers::ForecastBatch>> batches;
  auto open = [&](const solvers::Forecast& f, std::span<const Vec2> at, std::span<const double> u) {
    return separate_ ? f.begin_own(at, u) : f.begin(at, u);
  };
  {
    std::vector<Vec2> at(n);
    std::vector<double> u(fraction.empty() ? 0 : n);
    for (std::size_t j = 0; j < nb; ++j) {
      if (!forecasts_[j]) continue;
      for (std::size_t i = 0; i < n; ++i) at[i] = laser[i * nb + j];
      for (std::size_t i = 0; i < u.size(); ++i) u[i] = fraction[i * nb + j];
      batches.push_back(open(*forecasts_[j], at, u));
    }
    // Transit step k at the spot's midpoint position on its way to block 0,
    // at block 0's power fraction.
    for (std::size_t i = 0; i < u.size(); ++i) u[i] = fraction[i * nb];
    for (std::size_t k = 0; k < transit_forecasts_.size(); ++k) {
      const double t = (double(k) + 0.5) * h;
      for (std::size_t i = 0; i < n; ++i)
        at[i] = spot_after(options_.motion, gantry_, start_.spot, laser[i * nb], t).position;
      batches.push_back(open(*transit_forecasts_[k], at, u));
    }
    if (free_) batches.push_back(free_->begin(at, {}));
  }
  const std::size_t superposed = std::size_t(superposed_);
  std::vector<Vec2> gj(n), g_part(n);
  std::vector<double> wj(n), w_part(n);
  // The field of the candidates at positions x: sum_j F_j - (superposed - 1) F_free
  // (separate_: the own parts' sum plus F_free).
  auto field = [&](int k, std::span<const Vec2> x, std::span<Vec2> g, std::span<double> w) {
    for (std::size_t b = 0; b < batches.size(); ++b) {
      const bool first = b == 0;
      std::span<Vec2> go = first ? g : std::span<Vec2>(g_part);
      std::span<double> wo = first ? w : std::span<double>(w_part);
      if (k > 0) batches[b]->at_step(k, x, go, wo);
      else batches[b]->probe(x, go, wo);
      if (first) continue;
      const double sign = separate_ || b < superposed ? 1.0 : -double(superposed - 1);
      for (std::size_t i = 0; i < n; ++i) {
        g[i] += sign * g_part[i];
        w[i] += sign * w_part[i];
      }
    }
  };

  std::vector<DropletState> z(n, start_.droplet), next(n);
  std::vector<Vec2> g(n, start_.gradient), probe_at(n), g_probe(n), position(n);
  std::vector<double> w(n, start_.temperature), w_probe(n);
  std::vector<Curvilinear> xi(n, start_.xi);
  std::vector<double> lateral(n, 0.0), hot(n, 0.0), outside(n, 0.0), corridor(n, 0.0),
      over(n, 0.0), under(n, 0.0), sideways(n, 0.0), sdot(n, 0.0);
  // An off-path start: the corridor is the distance at the solve until it is inside.
  const double n_max = std::max(c.corridor - c.corridor_margin, std::abs(start_.xi.n));
  const Vec2 p = c.hold_point;
  // The projection near the last abscissa, no lower than the tracker's floor
  // (ProgressTracker's rule, so that prediction and tracking agree).
  const double window = options_.progress_window, floor = start_.s_floor;
  // A closed path goes on past L into its next lap (s stays unwrapped: the
  // progress term keeps counting), not along the end tangent.
  const double length = path_.length();
  const bool closed = path_.closed();
  auto project_forward = [&](double s, const Vec2& x) {
    const double lo = std::min(s, std::max(s - window, floor)), hi = s + window;
    Curvilinear near = path_.project_near(x, 0.5 * (lo + hi), 0.5 * (hi - lo));
    if (closed && hi > length) {
      Curvilinear lap = path_.project_near(x, 0.5 * (lo + hi) - length, 0.5 * (hi - lo));
      lap.s += length;
      if (std::abs(lap.n) < std::abs(near.n)) near = lap;
    }
    return near;
  };
  auto on_path = [&](const Curvilinear& q) {  // the abscissa on the path's geometry
    return closed && q.s > length ? Curvilinear{q.s - length, q.n} : q;
  };
  auto hold_error = [&p](const DropletState& d) { return (d.position - p).squaredNorm(); };
  if (record) {
    record->droplet = {start_.droplet};
    record->xi = {start_.xi};
    record->temperature = {start_.temperature};
  }

  for (int k = 1; k <= horizons_.front().steps; ++k) {
    for (std::size_t i = 0; i < n; ++i) probe_at[i] = solvers::droplet_probe_point(integrator, z[i], h);
    field(k, probe_at, g_probe, w_probe);
    for (std::size_t i = 0; i < n; ++i) {
      next[i] = solvers::droplet_finish(droplet_, integrator, z[i], h, g[i], g_probe[i]);
      position[i] = next[i].position;
    }
    if (one_probe) {
      // Euler's probe point is the new position itself.
      g = g_probe;
      w = w_probe;
    } else {
      field(0, position, g, w);
    }
    for (std::size_t i = 0; i < n; ++i) {
      if (w[i] > c.temperature_limit) hot[i] += h * (w[i] - c.temperature_limit) * (w[i] - c.temperature_limit);
      const Vec2 clamped = next[i].position.cwiseMax(domain_.lower).cwiseMin(domain_.upper);
      outside[i] += h * (next[i].position - clamped).squaredNorm();
      if (hold) {
        lateral[i] += 0.5 * h * (hold_error(z[i]) + hold_error(next[i]));
        over[i] += h * next[i].velocity.squaredNorm();
        z[i] = next[i];
        continue;
      }
      const Curvilinear xi_next =
          options_.curvilinear == CurvilinearUpdate::kHeun
              ? curvilinear_heun(path_, xi[i], z[i].velocity, next[i].velocity, h)
              : project_forward(xi[i].s, next[i].position);
      lateral[i] += 0.5 * h * (xi[i].n * xi[i].n + xi_next.n * xi_next.n);  // (4.39)
      corridor[i] += h * std::max(0.0, std::abs(xi_next.n) - n_max);
      const Curvilinear geometry = on_path(xi_next);
      const Eigen::Vector2d rate = path_.velocity_map(geometry) * next[i].velocity;  // (4.33)
      sdot[i] = rate.x();
      const double v_ref = speed_.speed(geometry.s);
      const double excess = std::max(0.0, rate.x() - v_ref), deficit = std::max(0.0, v_ref - rate.x());
      over[i] += h * excess * excess;
      under[i] += h * deficit * deficit;
      sideways[i] += h * rate.y() * rate.y();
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
    double j = c.lateral_weight * lateral[i] + c.domain_weight * outside[i] + c.speed_weight * over[i];
    if (hold) {
      j += c.terminal_speed_weight * z[i].velocity.squaredNorm();
    } else {
      const double terminal_excess = std::max(0.0, sdot[i] - speed_.speed(on_path(xi[i]).s));
      j += terminal_cost(xi[i].s) + c.corridor_weight * corridor[i] + c.heading_weight * sideways[i] +
           c.slow_weight * under[i] +
           c.terminal_speed_weight * terminal_excess * terminal_excess;
    }
    if (c.temperature_weight > 0.0) j += c.temperature_weight * hot[i];
    cost[i] = std::isfinite(j) ? j : std::numeric_limits<double>::infinity();
  }
}

// ---- Closed loop -------------------------------------------------------------

namespace {

// The P-controlled spot is the plant's own gantry: its step and gain.
TrackingMpcOptions with_plant_gantry(TrackingMpcOptions options, const solvers::Plant& plant) {
  if (options.motion.model == SpotMotion::kPControl) {
    options.motion.control_step = plant.options().step;
    options.motion.position_gain = plant.options().position_gain;
  }
  return options;
}

}  // namespace

TrackingMpcController::TrackingMpcController(const solvers::Plant& plant, const ReferencePath& path,
                                             const Box& domain, const TrackingMpcOptions& options)
    : plant_(plant), path_(path), domain_(domain), options_(with_plant_gantry(options, plant)),
      predictor_(path_, plant.droplet_parameters(), domain, options_, plant.gantry_parameters()),
      tracker_(path_, options.progress_window, options.progress_backtrack) {
  if (options_.parametrisation == ControlParametrisation::kBlocks &&
      options_.bounds == LaserBoundsRule::kReach) {
    // (4.48) over one block from rest: how far block j may lie from block j - 1.
    const Box reach = solvers::reachable_box(plant.gantry_parameters(), solvers::GantryState{},
                                             options_.block_steps() * options_.step);
    block_reach_ = reach.upper.cwiseMax(-reach.lower);
  }
  // One forecast now, so that what a model sets up on first use (the CHOLMOD
  // factor of the forecast's step, FFTW's plans, a window's buffers) is paid
  // before the first solve and not inside its T_MPC.
  solvers::Horizon warm;
  warm.step = options_.step;
  warm.steps = options_.steps();
  warm.power.assign(1, options_.power);
  warm.focus = plant.state().droplet.position;
  if (warm.step > 0.0 && warm.steps > 0) {
    const kernels::ScopedDenormalMode flush_denormals;
    auto forecast = plant.thermal().forecast(warm);
    const Vec2 at = warm.focus, laser = at + Vec2(1e-3, 0.0);
    Vec2 gradient;
    double temperature = 0.0;
    forecast->begin(std::span<const Vec2>(&laser, 1))->at_step(1, std::span<const Vec2>(&at, 1),
                                                                  std::span<Vec2>(&gradient, 1),
                                                                  std::span<double>(&temperature, 1));
  }
}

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

TrackingMonitor::TrackingMonitor(const ReferencePath& path, double corridor, double window,
                                 double backtrack)
    : path_(&path), corridor_(corridor), tracker_(path, window, backtrack) {}

Curvilinear TrackingMonitor::update(double t, const Vec2& droplet) {
  const Curvilinear xi = tracker_.update(droplet);
  if (!status_.approached && std::abs(xi.n) <= corridor_) {
    status_.approached = true;
    status_.approach_time = t;
    status_.approach_s = xi.s;
  }
  // Past the end the path's extension is no longer the path: n there is no error.
  if (status_.approached && xi.s <= path_->length()) {
    status_.max_abs_n = std::max(status_.max_abs_n, std::abs(xi.n));
    if (std::abs(xi.n) > corridor_ && !status_.lost) {
      status_.lost = true;
      status_.lost_time = t;
      status_.lost_n = xi.n;
    }
  }
  return xi;
}

void TrackingMpcController::unpack(const Eigen::VectorXd& x, std::span<Vec2> laser,
                                   std::span<double> fraction) const {
  const int nb = options_.control_blocks();
  if (options_.parametrisation == ControlParametrisation::kSingle) {
    laser[0] = {x[0], x[1]};
    fraction[0] = options_.optimize_power ? x[2] : 1.0;
    return;
  }
  for (int j = 0; j < nb; ++j) {
    Vec2 p(x[2 * j], x[2 * j + 1]);
    // Each block within the gantry's reach of the one before (4.48).
    if (j > 0) p = laser[std::size_t(j - 1)] + (p - laser[std::size_t(j - 1)]).cwiseMax(-block_reach_).cwiseMin(block_reach_);
    laser[std::size_t(j)] = p;
    fraction[std::size_t(j)] = options_.block_power ? x[2 * nb + j] : 1.0;
  }
}

Eigen::VectorXd TrackingMpcController::shifted_solution(const Eigen::VectorXd& lower,
                                                        const Eigen::VectorXd& upper) const {
  // The previous plan one T_MPC later: blocks move up by the share of a block
  // that T_MPC is (whole blocks when T_MPC >= a block, else kept).
  Eigen::VectorXd x = solution_;
  const int nb = options_.control_blocks();
  const int shift = int(std::floor(options_.period / (options_.block_steps() * options_.step) + 1e-9));
  if (options_.parametrisation == ControlParametrisation::kBlocks && shift > 0) {
    for (int j = 0; j < nb; ++j) {
      const int from = std::min(nb - 1, j + shift);
      x.segment<2>(2 * j) = solution_.segment<2>(2 * from);
      if (options_.block_power) x[2 * nb + j] = solution_[2 * nb + from];
    }
  }
  return x.cwiseMax(lower).cwiseMin(upper);
}

void TrackingMpcController::global_candidates(const solvers::PlantState& state, const Curvilinear& xi,
                                              const Eigen::VectorXd& lower, const Eigen::VectorXd& upper,
                                              std::vector<Eigen::VectorXd>* out) const {
  const GlobalStageOptions& g = options_.global;
  const Vec2 z = state.droplet.position;
  // The path's frame at the droplet (kHold: towards the point).
  Vec2 t(std::cos(path_.heading_at(xi.s)), std::sin(path_.heading_at(xi.s)));
  if (options_.cost.objective == TrackingObjective::kHold) {
    const Vec2 d = options_.cost.hold_point - z;
    t = d.norm() > 1e-9 ? Vec2(d / d.norm()) : Vec2(1.0, 0.0);
  }
  const Vec2 nrm(-t.y(), t.x());
  std::vector<Vec2> points;
  const int rings = std::max(1, g.rings), angles = std::max(1, g.angles);
  const double ratio = rings > 1 ? std::pow(g.outer_radius / g.inner_radius, 1.0 / (rings - 1)) : 1.0;
  for (int r = 0; r < rings; ++r) {
    const double radius = g.inner_radius * std::pow(ratio, r);
    for (int a = 0; a < angles; ++a) {
      const double phi = 2.0 * M_PI * (a + 0.5 * (r % 2)) / angles;
      points.push_back(z + radius * Vec2(std::cos(phi), std::sin(phi)));
    }
  }
  // Behind (pushes forward), behind-beside (pushes forward and back to the
  // path), beside and ahead (brakes), at a few distances.
  for (double d : {0.4e-3, 0.8e-3, 1.5e-3, 2.5e-3}) {
    points.push_back(z - d * t);
    points.push_back(z + d * t);
    for (double side : {-1.0, 1.0}) {
      points.push_back(z - d * t + side * 0.5 * d * nrm);
      points.push_back(z + side * d * nrm);
    }
  }
  const int nv = options_.variables(), nb = options_.control_blocks();
  const bool blocks = options_.parametrisation == ControlParametrisation::kBlocks;
  for (const Vec2& p : points) {
    Eigen::VectorXd x = Eigen::VectorXd::Ones(nv);
    for (int j = 0; j < (blocks ? nb : 1); ++j) x.segment<2>(2 * j) = p;
    out->push_back(x.cwiseMax(lower).cwiseMin(upper));
    if (blocks && have_solution_ && nb > 1) {
      // Push now, then the previous plan's later blocks.
      Eigen::VectorXd y = shifted_solution(lower, upper);
      y.segment<2>(0) = p;
      out->push_back(y.cwiseMax(lower).cwiseMin(upper));
    }
  }
  if (options_.variables() > 2 * nb) {
    // The laser dark (a droplet that coasts well needs no push).
    Eigen::VectorXd dark = out->front();
    dark.tail(options_.variables() - 2 * nb).setZero();
    out->push_back(dark);
  }
}

SolveRecord TrackingMpcController::solve(const solvers::PlantState& state, double given_deadline) {
  const auto wall_start = std::chrono::steady_clock::now();
  const std::function<double()> clock =
      options_.clock ? options_.clock : [] {
        return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
      };
  const double started = clock();
  const double deadline = !std::isnan(given_deadline) ? given_deadline
                          : options_.deadline > 0.0    ? started + options_.deadline * options_.period
                                                       : std::numeric_limits<double>::infinity();
  SolveRecord r;
  r.time = state.time;
  r.xi = track(state.droplet.position);
  r.bounds = laser_bounds(state);
  predictor_.prepare(plant_.thermal(), {state.droplet, state.gradient, state.temperature, r.xi,
                                        tracker_.furthest() - options_.progress_backtrack,
                                        state.gantry});

  const int nb = options_.control_blocks();
  const Eigen::Index n = options_.variables();
  const BatchObjective objective = [this, nb](std::span<const Eigen::VectorXd> x, std::span<double> f) {
    std::vector<Vec2> laser(x.size() * std::size_t(nb));
    std::vector<double> fraction(laser.size());
    for (std::size_t i = 0; i < x.size(); ++i)
      unpack(x[i], std::span<Vec2>(laser).subspan(i * nb, nb), std::span<double>(fraction).subspan(i * nb, nb));
    predictor_.costs(laser, fraction, f);
  };
  // Bounds: every block in the solve's box (kReach: block 0 only; later ones
  // in the domain, chained by the reach); fractions in [0, 1].
  Eigen::VectorXd x0 = Eigen::VectorXd::Ones(n), lower = Eigen::VectorXd::Zero(n),
                  upper = Eigen::VectorXd::Ones(n);
  for (int j = 0; j < nb; ++j) {
    const Box& b = j == 0 || options_.bounds != LaserBoundsRule::kReach ? r.bounds : domain_;
    x0.segment<2>(2 * j) = state.droplet.position;
    lower.segment<2>(2 * j) = b.lower;
    upper.segment<2>(2 * j) = b.upper;
  }
  std::vector<Eigen::VectorXd> starts;
  if (options_.warm_start) {
    if (have_solution_) starts.push_back(shifted_solution(lower, upper));
    Eigen::VectorXd at_laser = x0;
    for (int j = 0; j < nb; ++j) at_laser.segment<2>(2 * j) = state.gantry.position;
    starts.push_back(at_laser);
  }
  PatternSearchOptions search = options_.search;
  if (n > 2 * nb && search.scale.size() != n) {
    // Power fractions' poll steps are a quarter of p_L at the first mesh size.
    search.scale = Eigen::VectorXd::Ones(n);
    search.scale.tail(n - 2 * nb).setConstant(0.25 / search.initial_mesh_size);
  }
  search.clock = clock;
  search.deadline = deadline;

  // Global stage: one batch over the admissible region, the starts included.
  std::vector<Eigen::VectorXd> first;
  if (options_.global.enabled) {
    first.push_back(x0.cwiseMax(lower).cwiseMin(upper));
    first.insert(first.end(), starts.begin(), starts.end());
    global_candidates(state, r.xi, lower, upper, &first);
    if (std::isfinite(deadline) && evaluation_seconds_ > 0.0) {
      // Half the time budget at most, sized by the last solves' rate.
      const double fit = std::floor(0.5 * (deadline - clock()) / evaluation_seconds_);
      first.resize(std::size_t(std::clamp(fit, 1.0 + double(starts.size()), double(first.size()))));
    }
  }
  PatternSearchSummary best;
  int evaluations = 0, iterations = 0, calls = 0;
  bool deadline_hit = false;
  if (!first.empty()) {
    std::vector<double> f(first.size());
    const double before = clock();
    objective(first, f);
    const double rate = (clock() - before) / double(first.size());
    evaluation_seconds_ = rate;
    r.global_evaluations = int(first.size());
    evaluations += int(first.size());
    calls += 1;
    // The best few distinct points start a pattern search each.
    std::vector<std::size_t> order(first.size());
    std::iota(order.begin(), order.end(), 0);
    std::stable_sort(order.begin(), order.end(), [&f](std::size_t a, std::size_t b) { return f[a] < f[b]; });
    std::vector<std::size_t> chosen;
    for (std::size_t i : order) {
      if (int(chosen.size()) >= std::max(1, options_.global.starts)) break;
      bool distinct = true;
      for (std::size_t c : chosen)
        distinct = distinct && (first[i] - first[c]).lpNorm<Eigen::Infinity>() > search.initial_mesh_size;
      if (distinct) chosen.push_back(i);
    }
    best.x = first[order[0]];
    best.f = f[order[0]];
    best.termination = PatternSearchSummary::Termination::kMaxIterations;
    const int budget_total = search.max_function_evaluations > 0 ? search.max_function_evaluations : int(2000 * n);
    const int per_start = std::max(1, budget_total / int(chosen.size()));
    for (std::size_t c : chosen) {
      if (clock() >= deadline) {
        deadline_hit = true;
        break;
      }
      PatternSearchOptions local = search;
      local.max_function_evaluations = per_start;
      local.evaluation_seconds = rate;
      const PatternSearchSummary s = pattern_search(objective, first[c], lower, upper, local);
      evaluations += s.function_evaluations;
      iterations += s.iterations;
      calls += s.objective_calls;
      deadline_hit = deadline_hit || s.deadline_hit;
      if (s.f < best.f) {
        const auto termination = s.termination;
        best = s;
        best.termination = termination;
      } else if (&c == &chosen.front()) {
        best.termination = s.termination;
      }
    }
  } else {
    best = pattern_search(objective, x0, lower, upper, search, starts);
    evaluations = best.function_evaluations;
    iterations = best.iterations;
    calls = best.objective_calls;
    deadline_hit = best.deadline_hit;
  }
  std::vector<Vec2> laser(static_cast<std::size_t>(nb));
  std::vector<double> fraction(static_cast<std::size_t>(nb));
  unpack(best.x, laser, fraction);
  r.laser = laser[0];
  r.power = options_.power * fraction[0];
  r.plan = nb > 1 ? laser : std::vector<Vec2>{};
  r.cost = best.f;
  r.iterations = iterations;
  r.evaluations = evaluations;
  r.objective_calls = calls;
  r.termination = deadline_hit ? PatternSearchSummary::Termination::kDeadline : best.termination;
  r.deadline_hit = deadline_hit;
  r.threads = predictor_.threads_used();
  r.wall_time = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall_start).count();
  r.fitted = r.wall_time <= options_.period;
  r.predicted_s = predictor_.trajectory(laser, fraction).xi.back().s;
  solution_ = best.x;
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
  } else {
    track(state.droplet.position);
  }
  // (4.50)-(4.51): at x_L*, on for laser_on after the solve (kBlocks: throughout).
  const bool on = options_.parametrisation == ControlParametrisation::kBlocks ||
                  t - solved_at_ <= options_.laser_on + kSlack;
  return {laser_, on ? power_ : 0.0};
}

}  // namespace marangoni::mpc
