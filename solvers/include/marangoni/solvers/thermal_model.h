// The one interface of every thermal model (pulse sum, FE, spectral); see
// DESIGN.md "Thermal models". The plant advances it in real time; the MPC asks
// it for a Forecast once per solve and evaluates batches of candidates on it.
#pragma once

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
  // Whether batches may run concurrently in different threads (false where they
  // share a solver's workspace; then one batch of all candidates is best anyway).
  virtual bool concurrent_batches() const { return true; }
};

class ThermalModel {
 public:
  virtual ~ThermalModel() = default;
  // t -> t + dt; the laser moves from `from` to `to` and its power ramps p0 -> p1
  // (W). Implementations state how they discretise the load.
  virtual void step(double dt, const Vec2& from, const Vec2& to, double p0, double p1) = 0;
  virtual double time() const = 0;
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
