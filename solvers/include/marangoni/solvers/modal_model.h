// The exact modal reduction of the FE model on any mesh (DESIGN.md "Exact
// spectral / modal", General meshes). The generalised eigenproblem
//   Kbar_w phi = lambda Mbar phi,   Kbar_w = Kbar + (h_w / k) Gbar   (free nodes)
// is solved once per mesh, Mbar-orthonormal modes Phi (n x m, Phi^T Mbar Phi = I).
// In modal coordinates a (w = Phi a) the FE model (2.71) decouples:
//   a' = -alpha lambda a + Phi^T f / (l_z rho c_p),   alpha = k / (rho c_p),
// and each mode is propagated by its own scalar: Crank-Nicolson (the FE
// model's discrete dynamics: with all modes it equals MeshFeThermalModel to
// rounding) or the exact exponential step for a load constant over the step.
//
// Truncation (the lowest m of n modes) has a computable bound: a discarded
// mode i > m obeys a_i(k+1) = r_i a_i(k) + c_i gbar_i(k) (CN: r = (1 - x)/(1 + x),
// c = dt/(1 + x), x = alpha lambda dt / 2), so the Mbar-norm of the discarded
// part of the state (the L2 norm of the field error, K m) is at most
//   E = sup_k |P_perp gbar(k)| * c_max / (1 - r_max),
// c_max, r_max over lambda in [lambda_m, lambda_max] (lambda_{m+1} >= lambda_m;
// lambda_max bounded by the largest element eigenvalue), from a state that was
// truncated exactly; |P_perp g|^2 = g^T Mbar^-1 g - |Phi^T g|^2 is one solve
// with Mbar per load. ModalThermalModel accumulates E as it steps.
//
// Eigenpairs: all of them by a dense solver (small meshes), or the lowest m
// by Spectra's shift-invert Lanczos (SymGEigsShiftSolver) through the CHOLMOD
// factor of Kbar_w - sigma Mbar. Cached on disk, keyed by a hash of the mesh,
// the wall, the count and the solver.
#pragma once

#include <Eigen/Core>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "marangoni/solvers/fe_model.h"
#include "marangoni/solvers/mesh_fe_model.h"
#include "marangoni/solvers/spectral_model.h"

namespace marangoni::solvers {

struct ModalBasis {
  Eigen::VectorXd lambda;  // ascending, 1/m^2
  // Row-major n x m: a probe or a load reads whole rows (one node's modes).
  Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> phi;
  double lambda_max = 0.0;  // an upper bound on the full problem's largest eigenvalue
  std::size_t full_size = 0;  // n: the number of modes of the complete basis
};

struct ModalBasisOptions {
  std::size_t modes = 0;  // 0: all (dense solver); else the lowest `modes`
  // The dense solver is used up to this many unknowns, whatever `modes`.
  std::size_t dense_limit = 2500;
  std::string cache_dir;  // "" : no cache
};

struct ModalBasisSummary {
  bool from_cache = false;
  std::string cache_file;
  std::string solver;     // "dense" or "spectra shift-invert"
  double seconds = 0.0;   // eigensolve (or cache read)
  double bytes = 0.0;     // memory of Phi
  long iterations = 0;    // Spectra's restarts
};

// The basis of (Kbar_w, Mbar) on the free nodes of `space`; nullptr with
// *error when the eigensolver fails or the count exceeds the unknowns.
std::shared_ptr<const ModalBasis> compute_modal_basis(const MeshSpace& space, double wall_ratio,
                                                      const ModalBasisOptions& options,
                                                      ModalBasisSummary* summary, std::string* error);

struct ModalOptions {
  FeLoadRule load = FeLoadRule::kQuadrature;
  FeGradient gradient = FeGradient::kRecovered;
  WallCondition wall = WallCondition::kDirichlet;
  double wall_heat_transfer = 0.0;  // h_w, W/(m^2 K)
  ModalStep time_step = ModalStep::kCrankNicolson;
  ModalBasisOptions basis;
  // As SpectralOptions::coefficient_cutoff (issue 11): decayed modes are set to
  // zero before they turn subnormal.
  double coefficient_cutoff = 0x1p-600;
  // Track the truncation bound E (one Mbar solve per new laser position).
  bool truncation_estimate = true;
  // The forecast's candidate loads: exact (the quadrature (2.65) transformed,
  // O(support x modes) per candidate), or interpolated linearly within the
  // laser's cell from a table of every node's modal load (O(modes), the table
  // built once per model on first use: n exact transforms). The plant's own
  // steps always use the exact load.
  bool interpolated_forecast_load = false;
};

class ModalThermalModel final : public ThermalModel {
 public:
  static std::unique_ptr<ModalThermalModel> Create(const LiquidProperties& liquid, const LaserBeam& beam,
                                                   std::shared_ptr<const Mesh2D> mesh,
                                                   const ModalOptions& options, std::string* error,
                                                   ModalBasisSummary* summary = nullptr);
  // With a basis computed already (shared between models: the MPC's and the plant's).
  static std::unique_ptr<ModalThermalModel> Create(const LiquidProperties& liquid, const LaserBeam& beam,
                                                   const MeshSpace& space,
                                                   std::shared_ptr<const ModalBasis> basis,
                                                   const ModalOptions& options, std::string* error);

  void step(double dt, const Vec2& from, const Vec2& to, double p0, double p1) override;
  double time() const override { return clock_.now(); }
  double time_after(double dt) const override { return clock_.after(dt); }
  double temperature_at(const Vec2& x) const override;
  Vec2 gradient_at(const Vec2& x) const override;
  void probe(const Vec2& x, double* temperature, Vec2* gradient) const override;
  void sample(const Grid& grid, std::span<double> out) const override;
  std::unique_ptr<Forecast> forecast(const Horizon& horizon) const override;
  std::unique_ptr<ThermalModel> clone() const override;

  // The modal load of the laser at x per watt, Phi^T f / (l_z rho c_p) (K m / (W s)).
  Eigen::VectorXd modal_load(const Vec2& x) const;
  // The nodal field on the free nodes (Phi a), and a = Phi^T Mbar w.
  std::vector<double> nodal_field() const;
  void set_nodal_state(std::span<const double> w);
  const Eigen::VectorXd& coefficients() const { return a_; }
  std::size_t modes() const { return std::size_t(a_.size()); }
  const ModalBasis& basis() const { return *basis_; }
  const std::shared_ptr<const ModalBasis>& basis_ptr() const { return basis_; }
  const MeshSpace& space() const { return space_; }
  const ModalOptions& options() const { return options_; }
  // The field and its gradient at x for modal coefficients c (the probe the
  // forecast makes): the located cell's 3 or 4 nodes, one mode row each for the
  // value and, recovered, the precomputed rows of G_x Phi and G_y Phi.
  template <class Coefficients>
  bool probe_modes(const Vec2& x, const Coefficients& c, double* temperature, Vec2* gradient) const;
  // The accumulated bound E on the Mbar-norm of the truncation error of the
  // state (K m); 0 with all modes.
  double truncation_bound() const { return bound_; }
  // The interpolated modal load (interpolated_forecast_load); the exact one
  // outside the mesh or before the table exists.
  Eigen::VectorXd interpolated_modal_load(const Vec2& x) const;
  // |P_perp g| of the laser's modal load at x per watt (0 with all modes).
  double discarded_load_norm(const Vec2& x) const;

  // Per-mode step factors for dt: a <- r a + c0 g0 p0 + c1 g1 p1.
  struct Factors {
    Eigen::VectorXd r, c0, c1;
    double bound_gain = 0.0;  // c_max / (1 - r_max) over the discarded modes
  };
  const Factors& factors(double dt) const;

 private:
  ModalThermalModel() = default;
  void cut(Eigen::VectorXd& a) const;

  LiquidProperties liquid_;
  LaserBeam beam_;
  ModalOptions options_;
  MeshSpace space_;
  std::shared_ptr<const ModalBasis> basis_;
  std::shared_ptr<SparseCholesky> mass_factor_;  // Mbar, for |P_perp g|
  Eigen::SparseMatrix<double> mbar_;
  using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  // Recovered nodal gradients of the modes on all nodes (the wall's too).
  std::shared_ptr<const RowMatrix> gx_phi_, gy_phi_;
  // Every node's modal load (all nodes x modes), built on first use.
  // (shared by clones: the MPC's copies build it once).
  struct LoadTable {
    std::once_flag once;
    RowMatrix rows;
  };
  std::shared_ptr<LoadTable> load_table_ = std::make_shared<LoadTable>();
  mutable std::map<double, std::shared_ptr<const Factors>> factors_;
  Eigen::VectorXd a_;
  StepClock clock_;
  double bound_ = 0.0;
  // The last end-of-step load and its discarded norm.
  Eigen::VectorXd g_from_;
  double perp_from_ = 0.0;
  Vec2 from_position_ = Vec2::Zero();
  bool from_valid_ = false;
};

template <class Coefficients>
bool ModalThermalModel::probe_modes(const Vec2& x, const Coefficients& c, double* temperature,
                                    Vec2* gradient) const {
  *temperature = 0.0;
  *gradient = Vec2::Zero();
  CellPoint p;
  if (!space_.mesh().locate(x, &p)) return false;
  const bool recovered = options_.gradient == FeGradient::kRecovered;
  for (int a = 0; a < p.count; ++a) {
    const auto ua = std::size_t(a);
    const int node = p.node[ua], f = space_.free_of(std::size_t(node));
    if (f >= 0) {
      const double v = basis_->phi.row(f).dot(c);
      *temperature += p.shape[ua] * v;
      if (!recovered) *gradient += p.grad[ua] * v;
    }
    if (recovered)
      *gradient += p.shape[ua] * Vec2(gx_phi_->row(node).dot(c), gy_phi_->row(node).dot(c));
  }
  return true;
}

}  // namespace marangoni::solvers
