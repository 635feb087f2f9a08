// The one interface of every thermal model (pulse sum, FE, spectral); see
// DESIGN.md "Thermal models". The plant advances it in real time; the MPC asks
// it for a Forecast once per solve and evaluates batches of candidates on it.
#pragma once

#include <limits>
#include <memory>
#include <span>
#include <vector>

#include "marangoni/solvers/types.h"

namespace marangoni::solvers {

// The prediction horizon of one MPC solve: `steps` steps of `step` seconds
// starting at the model's current time; every candidate fires its laser with
// power power[k] (W) during step k (zero beyond power.size()).
struct Horizon {
  double step = 0.0;
  int steps = 0;
  std::vector<double> power;
  // Where the forecast will be probed first (the droplet now), for models
  // that forecast locally (MeshFeForecastKind::kLocal builds its window
  // there in forecast()); NaN: at the first probe.
  Vec2 focus = Vec2::Constant(std::numeric_limits<double>::quiet_NaN());
};

// Workspace for one batch of candidates; at_step must be called with k = 1, 2, ...
class ForecastBatch {
 public:
  virtual ~ForecastBatch() = default;
  // Gradient (K/m) and temperature rise (K) at time t0 + k * step, at the
  // candidates' droplet positions (one per candidate, in the order of begin()).
  virtual void at_step(int k, std::span<const Vec2> droplet, std::span<Vec2> gradient,
                       std::span<double> temperature) = 0;
  // The same field (the step of the last at_step call) at other positions:
  // a predictor-corrector integrator probes each step twice.
  virtual void probe(std::span<const Vec2> droplet, std::span<Vec2> gradient,
                     std::span<double> temperature) = 0;
};

// What one MPC solve shares: the free response of the current state.
class Forecast {
 public:
  virtual ~Forecast() = default;
  // A batch of K candidates, candidate c firing at laser[c] on the horizon's
  // schedule with its powers scaled by power_scale[c] (empty: 1 for all; each
  // candidate's own response is linear in its power).
  virtual std::unique_ptr<ForecastBatch> begin(std::span<const Vec2> laser,
                                               std::span<const double> power_scale = {}) const = 0;
  // Batches of the candidates' own response alone, without the free response
  // (the state at t0 evolving without load), where the model can leave it
  // out; nullptr where it cannot. A sum of forecasts made from one state (the
  // MPC's blocks) then takes the free response once, from a forecast without
  // power, instead of adding copies of it and taking all but one away.
  // has_own_batches: whether begin_own is supported.
  virtual bool has_own_batches() const { return false; }
  virtual std::unique_ptr<ForecastBatch> begin_own(std::span<const Vec2> laser,
                                                   std::span<const double> power_scale = {}) const {
    (void)laser;
    (void)power_scale;
    return nullptr;
  }
  // Whether batches may run concurrently in different threads (false where they
  // share a solver's workspace; then one batch of all candidates is best anyway).
  virtual bool concurrent_batches() const { return true; }
};

// Model time as a whole number of steps, t = t0 + k dt: one rounded product
// instead of a sum of k rounded terms, which drifts (500 steps of 0.01 s sum to
// 4.999999999999938 s, so a schedule at 5 s would fire one step late). A new dt
// starts a new count at the current time.
class StepClock {
 public:
  double now() const { return time_; }
  // The time after one more step of dt, exactly as advance(dt) will set it.
  double after(double dt) const {
    return dt == dt_ ? base_ + double(count_ + 1) * dt : time_ + dt;
  }
  void advance(double dt) {
    if (dt != dt_) {
      base_ = time_;
      dt_ = dt;
      count_ = 0;
    }
    ++count_;
    time_ = base_ + double(count_) * dt_;
  }

 private:
  double base_ = 0.0, dt_ = 0.0, time_ = 0.0;
  long count_ = 0;
};

class ThermalModel {
 public:
  virtual ~ThermalModel() = default;
  // t -> t + dt; the laser moves from `from` to `to` and its power ramps p0 -> p1
  // (W). Implementations state how they discretise the load.
  virtual void step(double dt, const Vec2& from, const Vec2& to, double p0, double p1) = 0;
  // Makes now what step(dt) needs once (the FE models' Crank-Nicolson
  // factor), so that the first step costs what the others do: the Plant
  // calls it at construction, outside a loop's clock. Not thread-safe: call
  // it before the model (or its clones) is shared.
  virtual void prepare_step(double /*dt*/) const {}
  virtual double time() const = 0;
  // time() after one more step(dt): what a schedule compares with (StepClock).
  virtual double time_after(double dt) const { return time() + dt; }
  virtual double temperature_at(const Vec2& x) const = 0;  // K above the boundary
  virtual Vec2 gradient_at(const Vec2& x) const = 0;       // K/m
  // Both at once (one pass where the model can).
  virtual void probe(const Vec2& x, double* temperature, Vec2* gradient) const {
    *temperature = temperature_at(x);
    *gradient = gradient_at(x);
  }
  // Temperature rise on `grid`, row-major (out[j * nx + i]).
  virtual void sample(const Grid& grid, std::span<double> out) const = 0;
  virtual std::unique_ptr<Forecast> forecast(const Horizon& horizon) const = 0;
  virtual std::unique_ptr<ThermalModel> clone() const = 0;
};

}  // namespace marangoni::solvers
