#include "marangoni/live/loop.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <deque>
#include <optional>

#include "marangoni/mpc/spot_motion.h"
#include "solver_thread.h"

namespace marangoni::live {

using internal::Planner;
using internal::SolveRequest;
using internal::SolveResult;
using internal::SolverThread;

struct LiveLoop::Impl {
  std::unique_ptr<Planner> planner;
  std::unique_ptr<SolverThread> worker;       // wall clock, kEstimated
  std::optional<SolveResult> simulated;        // simulated clock: the solve in flight
  std::unique_ptr<estimation::DropletFilter> filter;
  double base = 0.0;  // clock time of the loop's t = 0 (after the settle)
};

LiveLoop::~LiveLoop() = default;

double LiveLoop::origin() const { return impl_->base; }

std::unique_ptr<LiveLoop> LiveLoop::Create(Parts parts, const LoopOptions& options, std::string* error) {
  auto fail = [error](const std::string& what) {
    *error = what;
    return std::unique_ptr<LiveLoop>();
  };
  if (!parts.gantry || !parts.clock || !parts.camera || !parts.model)
    return fail("the live loop needs a gantry, a clock, a camera and the controller's model");
  const double dt = parts.model->options().step, period = parts.mpc.period;
  if (!(dt > 0.0) || !(period >= dt)) return fail(fmt::format("T_MPC = {} s must be at least the step {} s", period, dt));
  if (!(options.duration > 0.0)) return fail("the loop's duration must be positive");
  if (!(options.solve_budget > 0.0 && options.solve_budget <= 1.0))
    return fail(fmt::format("solve budget {}: must be in (0, 1] of T_MPC", options.solve_budget));
  if (!(options.anytime_fraction > 0.0 && options.anytime_fraction <= 1.0))
    return fail(fmt::format("anytime fraction {}: must be in (0, 1]", options.anytime_fraction));
  if (!(options.transport >= 0.0) || !(options.simulated_solve_time >= 0.0))
    return fail("transport and simulated solve time must be >= 0");
  if (options.max_missing_frames < 1) return fail("max_missing_frames must be >= 1");
  std::unique_ptr<LiveLoop> loop(new LiveLoop());
  loop->options_ = options;
  loop->impl_ = std::make_unique<Impl>();
  mpc::TrackingMpcOptions mpc = parts.mpc;
  if (parts.clock->simulated()) {
    // No wall-clock cut in simulated time: the search ends by its own limits,
    // and the run is the same on every host.
    mpc.deadline = 0.0;
    mpc.clock = {};
  } else if (options.mode == LoopMode::kEstimated) {
    // The anytime stop counts from the launch: each request carries it on
    // the LoopClock's time (SolveRequest::anytime_deadline).
    const LoopClock* clock = parts.clock;
    mpc.clock = [clock] { return clock->now(); };
  }
  loop->impl_->planner = std::make_unique<Planner>(*parts.model, parts.path, parts.domain, mpc);
  if (!parts.clock->simulated() && options.mode == LoopMode::kEstimated)
    loop->impl_->worker = std::make_unique<SolverThread>(loop->impl_->planner.get(), parts.clock);
  loop->parts_ = std::move(parts);
  return loop;
}

LoopSummary LiveLoop::run(const std::atomic<bool>* stop, const std::function<void(double)>& progress) {
  LoopSummary summary;
  try {
    summary = run_steps(stop, progress);
  } catch (...) {
    parts_.gantry->laser_off();
    parts_.gantry->verify_laser_off(hw::Millis(3000));
    throw;
  }
  parts_.gantry->laser_off();
  const hw::LaserOffCheck off = parts_.gantry->verify_laser_off(hw::Millis(3000));
  summary.laser_off_verified = off.verified;
  summary.laser_off_evidence = off.evidence;
  summary.faults = long(parts_.gantry->faults().size());
  return summary;
}

LoopSummary LiveLoop::run_steps(const std::atomic<bool>* stop, const std::function<void(double)>& progress) {
  hw::GantryDriver& gantry = *parts_.gantry;
  LoopClock& clock = *parts_.clock;
  // The spot to its start, dark, before the loop's clock runs.
  {
    std::string ignored;
    const Vec2 start = parts_.model->state().gantry.position;
    const double end = clock.now() + options_.settle;
    for (double t = clock.now(); t < end && !(stop && stop->load()); t += 0.02) {
      gantry.retarget(start, &ignored);
      clock.wait_until(std::min(end, t + 0.02));
    }
  }
  const double base = impl_->base = clock.now();
  auto now = [&clock, base] { return clock.now() - base; };
  solvers::Plant& model = *parts_.model;
  const LoopOptions& o = options_;
  const double dt = model.options().step, period = parts_.mpc.period;
  const long total = long(std::ceil(o.duration / dt - 1e-9));
  const bool legacy = o.mode == LoopMode::kLegacy;
  const mpc::TrackingMpcOptions& mo = parts_.mpc;
  mpc::TrackingMonitor monitor(parts_.path, o.corridor, mo.progress_window, mo.progress_backtrack);
  LoopSummary s;
  std::string error;

  Vec2 target = model.state().gantry.position;
  double power = 0.0;
  struct Pending {
    double apply_at = 0.0;
    Vec2 target;
    double power = 0.0;
  };
  std::optional<Pending> pending;
  double next_solve = 0.0, last_retarget = 0.0;
  long solve_index = 0;
  int missing = 0;
  // Legacy: the latest two fixes.
  std::optional<Frame> last_fix, previous_fix;
  solvers::DropletState seen = model.state().droplet;
  std::vector<Frame> delivered;
  hw::GantryStatus last_report;
  Vec2 spot_velocity = Vec2::Zero();
  // The model's droplet after each step (kModel: a frame's estimate at its
  // capture time corrects the model's droplet by the difference then).
  std::deque<std::pair<double, solvers::DropletState>> history;
  auto correct_model = [&](const estimation::DropletEstimate& e, double captured) {
    if (o.prediction != Prediction::kModel || history.empty()) return;
    // The model's droplet at the capture time: linear between the steps around it.
    solvers::DropletState then = history.front().second;
    for (std::size_t i = 1; i < history.size(); ++i) {
      const auto& [t1, d1] = history[i];
      const auto& [t0, d0] = history[i - 1];
      if (captured > t1) {
        then = d1;
        continue;
      }
      const double u = t1 > t0 ? std::clamp((captured - t0) / (t1 - t0), 0.0, 1.0) : 1.0;
      then.position = (1.0 - u) * d0.position + u * d1.position;
      then.velocity = (1.0 - u) * d0.velocity + u * d1.velocity;
      break;
    }
    const Vec2 dx = e.state.position - then.position, dv = e.state.velocity - then.velocity;
    solvers::DropletState corrected = model.state().droplet;
    corrected.position += dx;
    corrected.velocity += dv;
    model.set_droplet(corrected);
    for (auto& [th, d] : history)
      if (th >= captured) {
        d.position += dx;
        d.velocity += dv;
      }
  };
  // One solve at a time: the result is the last cycle launched, which holds
  // the estimate at its launch.
  auto record_cycle = [&](const SolveResult& r, bool in_time) {
    CycleRecord& c = cycles_.back();
    c.due = r.due;
    c.finished = r.finished;
    c.effect = r.effect;
    c.in_time = in_time;
    c.predicted = r.predicted;
    c.spot = r.spot;
    c.target = r.record.laser;
    c.power = r.record.power;
    c.evaluations = r.record.evaluations;
    c.anytime_cut = r.record.deadline_hit;
    // Simulated time: the solve's simulated duration (the wall time would
    // make two runs of one seed differ).
    c.solve_seconds = clock.simulated() ? r.finished - r.launched : r.record.wall_time;
  };
  auto take_result = [&](SolveResult r) {
    if (impl_->worker) r.finished -= base;  // the worker read the clock
    const bool in_time = r.finished <= r.due + 1e-9;
    record_cycle(r, in_time);
    ++s.solves;
    if (!in_time) {
      ++s.missed;  // the last target stays in force
      return;
    }
    pending = Pending{r.effect - o.transport, r.record.laser, r.record.power};
  };

  {
    // The state at t = 0 opens the record.
    StepRecord first;
    first.target = target;
    first.spot = gantry.status().position;
    first.truth = parts_.rig ? parts_.rig->truth().state() : model.state();
    steps_.push_back(first);
  }
  s.why = "completed";
  for (long k = 1; k <= total; ++k) {
    const double t = double(k) * dt;
    if (stop && stop->load()) {
      s.why = "interrupted (laser switched off)";
      break;
    }
    clock.wait_until(base + t);
    const double started = now();
    // 1-2. The world, then the model with the laser where the gantry reports it.
    if (parts_.rig) parts_.rig->step();
    const hw::GantryStatus g = gantry.status();
    // The spot's velocity from consecutive reports (for its motion model).
    if (g.at != last_report.at && last_report.at != hw::Clock::time_point{}) {
      const double span = std::chrono::duration<double>(g.at - last_report.at).count();
      if (span > 0.0) spot_velocity = (g.position - last_report.position) / span;
    }
    last_report = g;
    const double applied_power = g.laser_on && gantry.healthy() ? g.power : 0.0;
    model.step({g.position, applied_power});
    history.push_back({model.state().time, model.state().droplet});
    while (history.size() > 2 && history.front().first < model.state().time - 2.0) history.pop_front();
    // 3. Frames.
    delivered.clear();
    if (!parts_.camera->poll(t, &delivered, &error)) {
      s.why = "camera: " + error;
      s.failed = true;
      break;
    }
    for (const Frame& f : delivered) {
      ++s.frames;
      const bool found = std::isfinite(f.droplet.x()) && std::isfinite(f.droplet.y());
      missing = found ? 0 : missing + 1;
      s.dropped_frames += !found;
      FrameRecord fr;
      fr.frame = f;
      if (legacy) {
        if (found) {
          previous_fix = last_fix;
          last_fix = f;
        }
      } else if (!impl_->filter && found) {
        estimation::DropletPrior prior;
        prior.state.position = f.droplet;
        prior.position_sigma = o.filter.position_noise;
        prior.velocity_sigma = o.velocity_sigma;
        prior.gradient_sigma = o.gradient_sigma;
        impl_->filter = estimation::DropletFilter::Create(o.filter, model.droplet_parameters(), prior, f.captured,
                                                          &error);
        if (!impl_->filter) {
          s.why = "estimator: " + error;
          s.failed = true;
          return s;
        }
        fr.estimate = impl_->filter->last();
        correct_model(fr.estimate, f.captured);
      } else if (impl_->filter && f.captured > impl_->filter->time()) {
        fr.estimate = impl_->filter->add_frame(f.captured, found ? f.droplet : Vec2(kNaN, kNaN));
        if (found) correct_model(fr.estimate, f.captured);
      }
      frames_.push_back(fr);
    }
    if (missing > o.max_missing_frames) {
      s.why = fmt::format("the camera found no droplet in {} frames in a row", missing);
      s.failed = true;
      break;
    }
    // 4. A finished solve.
    if (impl_->worker) {
      if (auto r = impl_->worker->take()) take_result(std::move(*r));
    } else if (impl_->simulated && impl_->simulated->finished <= now() + 1e-12) {
      take_result(std::move(*impl_->simulated));
      impl_->simulated.reset();
    }
    if (pending && t + 1e-9 >= pending->apply_at) {
      target = pending->target;
      power = pending->power;
      pending.reset();
      ++s.applied;
    }
    // 6 (legacy). The solve inline, from the latest fix, applied at once.
    const bool solve_time = t + 1e-9 >= next_solve;
    if (legacy && solve_time && last_fix) {
      next_solve += period;
      if (previous_fix && last_fix->captured > previous_fix->captured)
        seen.velocity = (last_fix->droplet - previous_fix->droplet) / (last_fix->captured - previous_fix->captured);
      seen.position = last_fix->droplet;
      SolveRequest request{solve_index++, t, t, t, model, seen, {}, {}};
      request.spot.position = g.position;
      CycleRecord c;
      c.index = request.index;
      c.launched = t;
      c.estimate = seen;
      cycles_.push_back(c);
      SolveResult r = impl_->planner->solve(std::move(request));
      r.finished = now();
      r.due = r.finished;  // inline: always "in time", however late
      take_result(std::move(r));
      target = pending->target;
      power = pending->power;
      pending.reset();
      ++s.applied;
    }
    // 5. The gantry, every step.
    const double before = now();
    s.max_retarget_gap = std::max(s.max_retarget_gap, before - last_retarget);
    last_retarget = before;
    if (!gantry.retarget(target, &error) || (power != g.power && !gantry.set_laser(power, &error))) {
      if (gantry.healthy()) {
        s.why = "gantry: " + error;
        s.failed = true;
        break;
      }
    }
    // 6. Launch the next solve.
    if (!legacy && solve_time && impl_->filter) {
      next_solve += period;
      const bool busy = impl_->worker ? impl_->worker->busy() : impl_->simulated.has_value();
      if (busy) {
        ++s.skipped;
      } else {
        estimation::DropletEstimate e = impl_->filter->predict_to(std::max(t, impl_->filter->time()));
        // kModel: the droplet the model carried from the last frame to now
        // (its own field, the laser where the gantry reported it).
        if (o.prediction == Prediction::kModel) e.state = model.state().droplet;
        const long send_steps = long(std::ceil(o.solve_budget * period / dt - 1e-9));
        const long ahead_steps = send_steps + long(std::ceil(o.transport / dt - 1e-9));
        SolveRequest request{solve_index++, t, t + o.solve_budget * period,
                             t + double(send_steps) * dt + o.transport, model, e.state, {}, {}};
        // The command in force until then: the spot where the gantry's motion
        // model takes it from its report (instant: the plant's convention,
        // at the target).
        const mpc::SpotMotionOptions& motion = parts_.mpc.motion;
        solvers::GantryState from;
        from.position = g.position;
        from.velocity = spot_velocity;
        for (long i = 1; i <= ahead_steps; ++i) {
          const Vec2 at = motion.model == mpc::SpotMotion::kInstant
                              ? target
                              : mpc::spot_after(motion, model.gantry_parameters(), from, target, double(i) * dt).position;
          request.ahead.push_back({at, power});
        }
        if (motion.model == mpc::SpotMotion::kInstant) {
          request.spot.position = target;
        } else {
          request.spot = mpc::spot_after(motion, model.gantry_parameters(), from, target, double(ahead_steps) * dt);
        }
        CycleRecord c;
        c.index = request.index;
        c.launched = t;
        c.estimate = e.state;
        c.covariance = e.covariance;
        cycles_.push_back(c);
        if (impl_->worker) {
          // On the clock the MPC reads (the LoopClock's own time, not the loop's).
          request.anytime_deadline = base + t + o.anytime_fraction * o.solve_budget * period;
          impl_->worker->submit(std::move(request));
        } else {
          const long index = request.index;
          SolveResult r = impl_->planner->solve(std::move(request));
          const bool late = std::find(o.simulated_late_solves.begin(), o.simulated_late_solves.end(), index) !=
                            o.simulated_late_solves.end();
          r.finished = t + (late ? 2.0 : o.simulated_solve_time) * period;
          impl_->simulated = std::move(r);
        }
      }
    } else if (legacy && solve_time) {
      next_solve += period;  // no fix yet
    }
    // Records and the end of the run.
    StepRecord step;
    step.t = t;
    step.lateness = clock.simulated() ? 0.0 : started - t;
    step.retargeted = before;
    step.target = target;
    step.power = power;
    step.spot = g.position;
    step.truth = parts_.rig ? parts_.rig->truth().state() : model.state();
    steps_.push_back(step);
    s.max_lateness = std::max(s.max_lateness, step.lateness);
    ++s.steps;
    s.final_time = t;
    if (progress && k % std::max<long>(1, total / 100) == 0) progress(double(k) / double(total));
    if (!gantry.healthy()) {
      const auto faults = gantry.faults();
      s.why = "gantry fault: " + (faults.empty() ? std::string("?") : faults.back().what);
      s.failed = true;
      break;
    }
    // Where the droplet is: the simulated one in the loop, the estimate on a rig.
    Vec2 where = seen.position;
    if (parts_.rig) where = parts_.rig->truth().state().droplet.position;
    else if (impl_->filter) where = impl_->filter->last().state.position;
    monitor.update(t, where);
    if (o.stop_at_path_end && monitor.reached_end()) {
      s.reached_end = true;
      s.why = "the droplet reached the end of the path";
      break;
    }
    if (!parts_.domain.contains(where)) {
      s.why = "the droplet left the domain";
      s.failed = true;
      break;
    }
  }
  s.final_s = monitor.progress();
  s.max_abs_n = monitor.status().max_abs_n;
  s.reached_end = s.reached_end || monitor.reached_end();
  return s;
}

}  // namespace marangoni::live
