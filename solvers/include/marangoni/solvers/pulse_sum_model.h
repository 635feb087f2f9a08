// The pulse-sum thermal model (seed §2.3.1, Eqs 2.44-2.46) on an unbounded
// layer: the state is the list of past pulses; the field is their sum,
// evaluated by the SIMD kernels (kernels/pulse_simd.h).
//
// History compression (optional): a pulse of age a is a Gaussian of width
// s = 8 alpha a + r_L^2, so neighbouring old pulses can be merged into one
// energy-weighted pulse (energy sum E, centroid x̄, mean emission time t̄).
// Merging a group G changes the gradient anywhere by at most (2nd-order
// Taylor remainder in (x_j, s_j) about (x̄, s̄); the first order cancels
// because x̄ and t̄ are energy-weighted means):
//   B_G = K/2 [C_yy S_x s_-^(-5/2) + 2 C_ys sqrt(S_x S_s) s_-^(-3) + C_ss S_s s_-^(-7/2)]
// with K = (8/pi) beta / (rho c_p), S_x = sum E_j |x_j - x̄|^2, S_s = (8 alpha)^2
// sum E_j (t_j - t̄)^2, s_- the smallest width in the group and C_* the sups
// of the normalised kernel's derivatives (pulse_sum_model.cc). A group is
// merged only while B_G <= tolerance * R_G, R_G = K E C_1 s̄^(-3/2) being the
// largest gradient the merged pulse produces anywhere; B_G / R_G only falls
// as the group ages, so a merge stays within tolerance forever. Hence at
// every point and time
//   |grad w_compressed - grad w_exact| <= error_bound() <= tolerance * sum_G R_G.
// Nothing is ever truncated: in 2-D an old pulse decays only like 1/t.
#pragma once

#include <memory>
#include <vector>

#include "marangoni/kernels/pulse_kernels.h"
#include "marangoni/kernels/pulse_simd.h"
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
  // Relative merge tolerance (see above); 0 keeps every pulse (exact mode).
  double compression_tolerance = 0.0;
  // Compress the history every this many steps.
  int compress_every = 32;
  kernels::KernelOptions kernel;  // ISA, vector exp, threads of the sums
};

class PulseSumModel final : public ThermalModel {
 public:
  PulseSumModel(const LiquidProperties& liquid, const LaserBeam& beam,
                const PulseSumOptions& options = {});

  void step(double dt, const Vec2& from, const Vec2& to, double p0, double p1) override;
  double time() const override { return clock_.now(); }
  double time_after(double dt) const override { return clock_.after(dt); }
  double temperature_at(const Vec2& x) const override;
  Vec2 gradient_at(const Vec2& x) const override;
  void probe(const Vec2& x, double* temperature, Vec2* gradient) const override;
  void sample(const Grid& grid, std::span<double> out) const override;
  std::unique_ptr<Forecast> forecast(const Horizon& horizon) const override;
  std::unique_ptr<ThermalModel> clone() const override;

  // Temperature rise (K) and gradient (K/m) at points, in one pass.
  void field_at(std::span<const double> x, std::span<const double> y, kernels::FieldOut out) const;

  // Adds one pulse of energy E (J) at `position` emitted at `time` (s).
  void add_pulse(const Vec2& position, double energy, double time);
  // Merges old pulses now (step() calls it every compress_every steps).
  void compress();

  std::size_t pulse_count() const { return x_.size(); }      // terms in the sum
  std::size_t emitted_pulses() const { return emitted_; }    // pulses ever added
  double emitted_energy() const;                             // sum of E_j, J
  // The bound on |grad w_compressed - grad w_exact| anywhere at the current
  // time (K/m): sum over merged groups of B_G. Zero in exact mode.
  double error_bound() const;
  // sum_G R_G: the reference the tolerance is relative to (K/m).
  double gradient_scale() const;

  // The sups C_1, C_yy, C_ys, C_ss the bound uses (see above).
  struct BoundConstants {
    double c1, cyy, cys, css;
  };
  static BoundConstants bound_constants();

  kernels::PulseView pulses() const { return {x_, y_, energy_, time_of_}; }
  const kernels::PulseConstants& constants() const { return constants_; }
  const PulseSumOptions& options() const { return options_; }

 private:
  struct Group;  // moments of one (merged) entry
  Group group(std::size_t i) const;
  double merge_ratio(const Group& g) const;
  double bound_of(const Group& g) const;
  double reference_of(const Group& g) const;

  kernels::PulseConstants constants_;
  PulseSumOptions options_;
  StepClock clock_;  // the model time t = k dt
  std::size_t emitted_ = 0;
  int steps_since_compression_ = 0;
  // Structure of arrays; entries are pulses or merged groups, oldest first.
  std::vector<double> x_, y_, energy_, time_of_;
  std::vector<double> spread_x_;   // S_x = sum E |x_j - x̄|^2, J m^2
  std::vector<double> spread_t_;   // sum E (t_j - t̄)^2, J s^2
  std::vector<double> youngest_;   // latest original emission time in the group, s
};

}  // namespace marangoni::solvers
