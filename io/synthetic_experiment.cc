#include "marangoni/io/synthetic_experiment.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "marangoni/mpc/simulation.h"

namespace marangoni::io {
namespace {

using solvers::Vec2;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Cubic Hermite interpolation on [t0, t1] of x with derivative v at the ends.
Vec2 hermite(double t0, const Vec2& x0, const Vec2& v0, double t1, const Vec2& x1, const Vec2& v1, double t) {
  const double h = t1 - t0, s = (t - t0) / h;
  const double h00 = (1 + 2 * s) * (1 - s) * (1 - s), h10 = s * (1 - s) * (1 - s);
  const double h01 = s * s * (3 - 2 * s), h11 = s * s * (s - 1);
  return h00 * x0 + h10 * h * v0 + h01 * x1 + h11 * h * v1;
}

Vec2 lerp(const Vec2& a, const Vec2& b, double w) { return (1.0 - w) * a + w * b; }

// Records a plant step into the dense, truth-carrying series.
void record(const solvers::PlantState& s, TrackedData* d) {
  d->time.push_back(s.time);
  d->laser_position.push_back(s.gantry.position);
  d->laser_power.push_back(s.laser_power);
  d->droplet_position.push_back(s.droplet.position);
  d->true_position.push_back(s.droplet.position);
  d->true_velocity.push_back(s.droplet.velocity);
  d->true_gradient.push_back(s.gradient);
  d->gantry_velocity.push_back(s.gantry.velocity);
  d->gantry_current.push_back(s.gantry.current);
}

// The scenario's controller on `plant`: its [program] or its [mpc] loop.
std::unique_ptr<mpc::Controller> controller_for(const Scenario& s, const solvers::Plant& plant) {
  if (s.has_mpc) return make_closed_loop(s, plant).controller;
  return make_program(s);
}

}  // namespace

bool sample_camera(const TrackedData& dense, const CameraOptions& o, TrackedData* frames, std::string* error) {
  if (!(std::isfinite(o.frame_rate) && o.frame_rate > 0.0)) {
    *error = fmt::format("frame rate {} fps: must be a positive number", o.frame_rate);
    return false;
  }
  if (!(std::isfinite(o.position_noise) && o.position_noise >= 0.0)) {
    *error = fmt::format("camera noise {} m: must be >= 0", o.position_noise);
    return false;
  }
  if (!(o.drop_probability >= 0.0 && o.drop_probability < 1.0)) {
    *error = fmt::format("drop probability {}: must be in [0, 1)", o.drop_probability);
    return false;
  }
  if (!dense.has_truth() || dense.true_velocity.size() != dense.size() || dense.true_gradient.size() != dense.size()) {
    *error = "the synthetic camera needs the truth (position, velocity, gradient) of every record";
    return false;
  }
  std::string why;
  if (!validate_tracked(dense, &why)) {
    *error = "the record to film: " + why;
    return false;
  }
  const std::vector<double>& t = dense.time;
  const double t0 = t.front(), t1 = t.back();
  const double spacing = (t1 - t0) / double(t.size() - 1);
  const double snap = 1e-9 * spacing;
  const bool gantry = dense.gantry_velocity.size() == dense.size() && dense.gantry_current.size() == dense.size();
  TrackedData out;
  out.source = TrackedSource::kSynthetic;
  out.file = dense.file;
  out.scenario_text = dense.scenario_text;
  out.scenario_path = dense.scenario_path;
  out.laser_power_in_watts = dense.laser_power_in_watts;
  PortableRandom rng(o.seed);
  for (long k = std::lround(std::ceil(t0 * o.frame_rate - 1e-9));; ++k) {
    const double tk = double(k) / o.frame_rate;
    if (tk > t1 + snap) break;
    // The records around t_k: lo <= t_k <= hi.
    std::size_t hi = std::size_t(std::lower_bound(t.begin(), t.end(), tk - snap) - t.begin());
    hi = std::min(hi, t.size() - 1);
    Vec2 x, v, g, lp, gv = Vec2::Zero(), gi = Vec2::Zero();
    double power;
    if (std::abs(t[hi] - tk) <= snap || hi == 0) {
      x = dense.true_position[hi], v = dense.true_velocity[hi], g = dense.true_gradient[hi];
      lp = dense.laser_position[hi], power = dense.laser_power[hi];
      if (gantry) {
        gv = dense.gantry_velocity[hi];
        gi = dense.gantry_current[hi];
      }
    } else {
      const std::size_t lo = hi - 1;
      const double w = (tk - t[lo]) / (t[hi] - t[lo]);
      x = hermite(t[lo], dense.true_position[lo], dense.true_velocity[lo], t[hi], dense.true_position[hi],
                  dense.true_velocity[hi], tk);
      v = lerp(dense.true_velocity[lo], dense.true_velocity[hi], w);
      g = lerp(dense.true_gradient[lo], dense.true_gradient[hi], w);
      lp = lerp(dense.laser_position[lo], dense.laser_position[hi], w);
      power = dense.laser_power[lo];
      if (gantry) {
        gv = lerp(dense.gantry_velocity[lo], dense.gantry_velocity[hi], w);
        gi = lerp(dense.gantry_current[lo], dense.gantry_current[hi], w);
      }
    }
    const bool dropped = rng.uniform() < o.drop_probability;
    const double nx = rng.normal(), ny = rng.normal();
    out.time.push_back(tk);
    out.laser_position.push_back(lp);
    out.laser_power.push_back(power);
    out.droplet_position.push_back(dropped ? Vec2(kNaN, kNaN) : Vec2(x + o.position_noise * Vec2(nx, ny)));
    out.true_position.push_back(x);
    out.true_velocity.push_back(v);
    out.true_gradient.push_back(g);
    if (gantry) {
      out.gantry_velocity.push_back(gv);
      out.gantry_current.push_back(gi);
    }
  }
  if (out.size() < kMinTrackedFrames) {
    *error = fmt::format("{:.4g} s at {:.4g} fps gives {} frames; at least {} are needed", t1 - t0, o.frame_rate,
                         out.size(), kMinTrackedFrames);
    return false;
  }
  *frames = std::move(out);
  return true;
}

double synthetic_step(double step, double frame_rate) {
  const double period = 1.0 / frame_rate;
  return period / std::ceil(period / step - 1e-9);
}

bool synthesize_experiment(const Scenario& scenario, const SyntheticOptions& options, TrackedData* frames,
                           std::string* error, TrackedData* dense) {
  if (!(std::isfinite(options.camera.frame_rate) && options.camera.frame_rate > 0.0)) {
    *error = fmt::format("frame rate {} fps: must be a positive number", options.camera.frame_rate);
    return false;
  }
  Scenario s = scenario;
  s.step = synthetic_step(scenario.step, options.camera.frame_rate);
  s.record_every = 1;
  solvers::Plant plant = make_plant(s);
  std::unique_ptr<mpc::Controller> controller = controller_for(s, plant);
  TrackedData record_;
  record_.source = TrackedSource::kSimulation;
  record_.file = scenario.name;
  record_.scenario_text = to_toml(scenario);
  mpc::SimulationOptions o;
  o.duration = options.duration > 0.0 ? options.duration : scenario.duration;
  if (s.stop_at_boundary) o.droplet_bounds = s.domain;
  if (s.stop_at_boundary) o.droplet_mesh = s.mesh;
  o.observe = [&record_](const solvers::Plant& p) { record(p.state(), &record_); };
  const mpc::SimulationSummary summary = mpc::simulate(plant, *controller, o);
  if (summary.termination == mpc::SimulationSummary::Termination::kNonFinite) {
    *error = summary.message;
    return false;
  }
  if (!sample_camera(record_, options.camera, frames, error)) return false;
  if (dense) *dense = std::move(record_);
  return true;
}

Vec2 gantry_report(const Vec2& truth, const GantryReportOptions& options, PortableRandom* rng) {
  const double nx = rng->normal();  // x first: the order is part of the portable sequence
  const double ny = rng->normal();
  Vec2 y = truth + options.position_noise * Vec2(nx, ny);
  if (options.quantum > 0.0) y = (y / options.quantum).array().round().matrix() * options.quantum;
  return y;
}

bool synthesize_gantry(const Scenario& scenario, const GantryReportOptions& options, GantryExperiment* out,
                       std::string* error) {
  if (!scenario.gantry_dynamics) {
    *error = fmt::format("scenario '{}' has no gantry dynamics ([gantry] dynamics = true)", scenario.name);
    return false;
  }
  if (options.report_every < 1 || !(options.quantum >= 0.0) || !(options.position_noise >= 0.0)) {
    *error = "report_every must be >= 1, quantum and position_noise >= 0";
    return false;
  }
  solvers::Plant plant = make_plant(scenario);
  std::unique_ptr<mpc::Controller> controller = controller_for(scenario, plant);
  GantryExperiment g;
  g.step = scenario.step;
  g.parameters = scenario.gantry;
  PortableRandom rng(options.seed);
  mpc::SimulationOptions o;
  o.duration = options.duration > 0.0 ? options.duration : scenario.duration;
  o.observe = [&](const solvers::Plant& p) {
    const solvers::GantryState& s = p.state().gantry;
    const std::size_t k = g.time.size();
    g.time.push_back(p.state().time);
    g.position.push_back(s.position);
    g.velocity.push_back(s.velocity);
    g.current.push_back(s.current);
    if (k % std::size_t(options.report_every) != 0) return;
    g.report_step.push_back(k);
    g.report_time.push_back(p.state().time);
    g.report_position.push_back(gantry_report(s.position, options, &rng));
  };
  const mpc::SimulationSummary summary = mpc::simulate(plant, *controller, o);
  if (summary.termination == mpc::SimulationSummary::Termination::kNonFinite) {
    *error = summary.message;
    return false;
  }
  *out = std::move(g);
  return true;
}

bool film_simulation(const CameraOptions& options, TrackedData* data, std::string* error) {
  if (data->source != TrackedSource::kSimulation) return true;
  TrackedData frames;
  if (!sample_camera(*data, options, &frames, error)) return false;
  frames.file = data->file;
  *data = std::move(frames);
  return true;
}

}  // namespace marangoni::io
