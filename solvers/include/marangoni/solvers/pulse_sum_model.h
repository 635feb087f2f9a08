// The reference pulse-sum thermal model (seed §2.3.1, Eqs 2.44-2.46) on an
// unbounded layer: the state is the list of past pulses, the field at any
// point is their exact sum (scalar kernels, no compression).
#pragma once

#include <memory>
#include <vector>

#include "marangoni/kernels/pulse_kernels.h"
#include "marangoni/solvers/thermal_model.h"

namespace marangoni::solvers {

enum class PulseQuadrature {
  // (2.46) as printed: the step [t, t+dt] emits E = p0 dt at `from` at time t.
  kLeft,
  // Midpoint rule: E = (p0 + p1) dt / 2 at (from + to) / 2 at time t + dt/2.
  // Second order in dt for a moving laser, where kLeft is first order.
  kMidpoint,
};

struct PulseSumOptions {
  PulseQuadrature quadrature = PulseQuadrature::kLeft;
};

class PulseSumModel final : public ThermalModel {
 public:
  PulseSumModel(const LiquidProperties& liquid, const LaserBeam& beam,
                const PulseSumOptions& options = {});

  void step(double dt, const Vec2& from, const Vec2& to, double p0, double p1) override;
  double time() const override { return time_; }
  double temperature_at(const Vec2& x) const override;
  Vec2 gradient_at(const Vec2& x) const override;
  void sample(const Grid& grid, std::span<double> out) const override;
  std::unique_ptr<Forecast> forecast(const Horizon& horizon) const override;
  std::unique_ptr<ThermalModel> clone() const override;

  // Adds one pulse of energy E (J) at `position` emitted at `time` (s).
  void add_pulse(const Vec2& position, double energy, double time);
  std::size_t pulse_count() const { return x_.size(); }
  double emitted_energy() const;  // sum of E_j, J
  kernels::PulseView pulses() const { return {x_, y_, energy_, time_of_}; }
  const kernels::PulseConstants& constants() const { return constants_; }

 private:
  kernels::PulseConstants constants_;
  PulseSumOptions options_;
  double time_ = 0.0;
  std::vector<double> x_, y_, energy_, time_of_;  // structure of arrays
};

}  // namespace marangoni::solvers
