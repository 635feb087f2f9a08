// The exact spectral (modal) solver of the FE model on the uniform rectangle
// (DESIGN.md "Exact spectral / modal"). The 1-D linear-element matrices on
// the n - 1 interior nodes, m = h/6 tridiag(1,4,1) and k = 1/h tridiag(-1,2,-1),
// are both diagonalised by the DST-I vectors v_p(i) = sin(pi p i / n):
//   k v_p = (2 - 2 cos t_p)/h v_p,  m v_p = h (4 + 2 cos t_p)/6 v_p,  t_p = pi p / n,
// so lambda_p = 6 (1 - cos t_p) / (h^2 (2 + cos t_p)), and the 2-D eigenpairs of
// Kbar phi = lambda Mbar phi are the Kronecker products phi_pq = phi_p (x) phi_q
// with lambda_pq = lambda_p + lambda_q (Mbar-orthonormal). In this basis the
// Crank-Nicolson step (2.71) is one multiply per mode, bit for bit the same
// discrete model as the CHOLMOD solver (to rounding); the exact exponential
// step is available too. Loads of a point or Gaussian beam are separable
// (f = f_x (x) f_y), so a load's modal transform costs O(n_x + n_y) per mode
// row, and a probe O(modes). Full fields go through FFTW's DST-I (RODFT00).
#pragma once

#include <array>
#include <limits>
#include <memory>
#include <vector>

#include "marangoni/solvers/fe_model.h"

namespace marangoni::solvers {

enum class ModalStep {
  kCrankNicolson,  // (2.71) per mode: the FE model's discrete dynamics
  kExponential,    // exact for a load constant over the step (its mean)
};

struct SpectralOptions {
  double element_size = 0.3e-3;  // m
  FeLoadRule load = FeLoadRule::kQuadrature;
  FeGradient gradient = FeGradient::kRecovered;
  ModalStep time_step = ModalStep::kCrankNicolson;
  // Keep the lowest modes_x x modes_y modes (0: all (nx-1) x (ny-1)).
  std::size_t modes_x = 0, modes_y = 0;
  // Decayed modes are set to zero before they turn subnormal (issue 11; with
  // the laser off, a mode decays by its factor each step and on the Tab. 4.5
  // mesh the first reach 2^-1022 after ~20 s, most after ~60 s). After every
  // step, and at every step of a forecast's free and forced parts,
  //   a_pq := 0  where  |a_pq| < max(coefficient_cutoff * |a|_max, 2^-960 K m),
  // |a|_max the largest |a_pq| before the step. A mode that small moves the
  // field by less than coefficient_cutoff times the largest mode does
  // (Mbar-orthonormal modes): 2^-600 ~ 2.4e-181 is far below any measurable
  // effect and far above 2^-1022. The floor 2^-960 ~ 1.0e-289 K m, for a state
  // that has decayed as a whole, keeps |decay * a| >= 2^-1022 for decay
  // factors >= 2^-62. The test is one compare and blend per mode in the
  // step's vectorised loop, so the result does not depend on the MXCSR.
  // 0 keeps every coefficient (the old behaviour: the state turns subnormal,
  // and only FTZ/DAZ keeps the step fast on Intel cores).
  double coefficient_cutoff = 0x1p-600;
};

class SpectralThermalModel final : public ThermalModel {
 public:
  static std::unique_ptr<SpectralThermalModel> Create(const LiquidProperties& liquid,
                                                      const LaserBeam& beam, const Box& domain,
                                                      const SpectralOptions& options,
                                                      std::string* error);

  void step(double dt, const Vec2& from, const Vec2& to, double p0, double p1) override;
  double time() const override { return clock_.now(); }
  double time_after(double dt) const override { return clock_.after(dt); }
  double temperature_at(const Vec2& x) const override;
  Vec2 gradient_at(const Vec2& x) const override;
  void sample(const Grid& grid, std::span<double> out) const override;
  std::unique_ptr<Forecast> forecast(const Horizon& horizon) const override;
  std::unique_ptr<ThermalModel> clone() const override;

  // Nodal values on the free nodes (the FE layout), by FFTW's DST-I.
  std::vector<double> nodal_field() const;
  // Sets the state to the FE field with these nodal values: a = Phi^T Mbar w
  // (modes beyond the kept ones are dropped).
  void set_nodal_state(std::span<const double> w);
  // The modal transform of the laser's load at x per watt (Phi^T f / (l_z rho c_p)),
  // and its two separable factors (modal_load = g_x (x) g_y, [q * px + p]).
  std::vector<double> modal_load(const Vec2& x) const;
  void modal_load_factors(const Vec2& x, std::vector<double>* gx, std::vector<double>* gy) const;
  // The forecast's probe: the field sum_pq (a_pq + beta_pq g_x,p g_y,q) phi_pq
  // at x, summed on the 4 x 4 nodes around x only. a_t and beta_t are stored
  // [p * stride + q] with stride = py rounded up to 8. The free part (a) of a
  // window is the same for every candidate whose droplet sits in it: `cache`
  // keeps it (per batch and step; reset it when the step changes).
  struct WindowCache {
    std::vector<std::pair<std::size_t, std::array<double, 16>>> windows;  // key i0 * (ny + 1) + j0
  };
  void probe_superposed(std::span<const double> a_t, std::span<const double> beta_t,
                        std::span<const double> gx, std::span<const double> gy, const Vec2& x,
                        double* temperature, Vec2* gradient, WindowCache* cache) const;
  std::span<const double> modes() const { return a_; }
  std::size_t modes_x() const { return px_; }
  std::size_t modes_y() const { return py_; }
  const RectMesh& mesh() const { return mesh_; }
  // Probes of any modal field (same layout as modes()).
  double value_of_modes(std::span<const double> a, const Vec2& x) const { return value(a, x); }
  Vec2 gradient_of_modes(std::span<const double> a, const Vec2& x) const { return gradient(a, x); }
  // The same probes as linear functionals of the modes: rows with
  //   value_of_modes(a, x) = c . a,  gradient_of_modes(a, x) = (c_x . a, c_y . a)
  // (zero outside the domain), built from the <= 4 x 4 nodes the probe reads:
  // O(16 modes). A Kalman filter's measurement rows C (1/m and 1/m^2 per K m).
  void value_functional(const Vec2& x, std::span<double> c) const;
  void gradient_functional(const Vec2& x, std::span<double> c_x, std::span<double> c_y) const;
  // lambda_pq = lambda_p + lambda_q of each kept mode (Kbar phi = lambda Mbar phi),
  // 1/m^2, in the layout of modes(): the step's rate is alpha lambda_pq.
  std::vector<double> eigenvalues() const;
  const LiquidProperties& liquid() const { return liquid_; }
  const SpectralOptions& options() const { return options_; }

 private:
  SpectralThermalModel() = default;
  // 1-D load per watt on the interior nodes of one axis (dense, length n - 1).
  std::vector<double> axis_load(double x, double lower, double h, std::size_t n) const;
  // Value of the modal field `a` at the free node (i, j) (1-based); O(modes).
  double node_value(std::span<const double> a, std::size_t i, std::size_t j) const;
  double value(std::span<const double> a, const Vec2& x) const;
  Vec2 gradient(std::span<const double> a, const Vec2& x) const;
  void step_factors(double dt, std::vector<double>* decay, std::vector<double>* gain) const;
  // |a_pq| below this is set to zero (SpectralOptions::coefficient_cutoff), K m.
  double cutoff_below(double largest) const;

  LiquidProperties liquid_;
  LaserBeam beam_;
  SpectralOptions options_;
  RectMesh mesh_;
  std::size_t px_ = 0, py_ = 0;            // modes kept along x and y
  std::vector<double> lambda_x_, lambda_y_;  // 1-D generalised eigenvalues, 1/m^2
  std::vector<double> phi_x_, phi_y_;      // [p * (n-1) + (i-1)]: Mbar-normalised DST vectors
  std::vector<double> a_;                  // modal state [q * px + p], K m
  double largest_ = 0.0;                   // max |a_pq|, K m: the cut-off's scale
  StepClock clock_;  // the model time t = k dt
  // Per-step caches (a workspace, not state).
  double cached_dt_ = -1.0;
  std::vector<double> decay_, gain_, load_from_;
  Vec2 cached_from_ = Vec2::Constant(std::numeric_limits<double>::quiet_NaN());
};

}  // namespace marangoni::solvers
