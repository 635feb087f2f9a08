// The finite-element thermal model (seed §2.3.2) on any Mesh2D (P1 triangles,
// Q4 quadrilaterals): the 90 mm Petri dish of Tab. 3.1, a dish with an
// obstacle, a rectangle. Crank-Nicolson (2.71) solved by CHOLMOD as
// FeThermalModel does on the rectangle:
//   (M + dt/2 K) w_{k+1} = (M - dt/2 K) w_k + dt/2 (f_k + f_{k+1}),
// M = l_z rho c_p Mbar, K = l_z (k Kbar + h_w Gbar), f = beta l_z p_L n
// (DESIGN.md erratum 2). The wall is Dirichlet (w = 0 on the boundary nodes,
// as the seed) or Robin: heat lost to the dish wall, -k dw/dn = h_w w, which
// adds h_w Gbar (Gbar = integral of N_i N_j along the wall) per unit layer
// thickness. h_w = 0 is an insulated wall.
#pragma once

#include <atomic>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "marangoni/solvers/fe_model.h"
#include "marangoni/solvers/heat_window.h"
#include "marangoni/solvers/mesh2d.h"
#include "marangoni/solvers/sparse_cholesky.h"
#include "marangoni/solvers/thermal_model.h"

namespace marangoni::solvers {

enum class WallCondition { kDirichlet, kRobin };

// The FE space on a mesh with its wall condition: the free nodes (all but the
// Dirichlet boundary), and point probes as sparse functionals of the free
// values ("stencils").
class MeshSpace {
 public:
  MeshSpace() = default;
  MeshSpace(std::shared_ptr<const Mesh2D> mesh, WallCondition wall);

  const Mesh2D& mesh() const { return *mesh_; }
  const std::shared_ptr<const Mesh2D>& shared_mesh() const { return mesh_; }
  WallCondition wall() const { return wall_; }
  std::size_t free_count() const { return node_of_.size(); }
  int free_of(std::size_t node) const { return free_of_[node]; }  // -1 on a Dirichlet wall
  int node_of(std::size_t free) const { return node_of_[free]; }

  // The field at x and its gradient as sums over free values:
  //   w(x) = sum_j value[j] w[free[j]],  grad w(x) = sum_j grad[j] w[free[j]].
  // kElement: the cell's shape functions (2.60), first order; kRecovered: the
  // recovered nodal gradients interpolated (second order on smooth meshes).
  // Empty (false) outside the mesh.
  struct Stencil {
    std::vector<int> free;
    std::vector<double> value;
    std::vector<Vec2> grad;
  };
  bool stencil(const Vec2& x, FeGradient gradient, Stencil* out) const;
  // The same evaluated on a free-node field.
  double value_at(std::span<const double> w, const Vec2& x) const;
  Vec2 gradient_at(std::span<const double> w, const Vec2& x, FeGradient gradient) const;
  // A load on all nodes restricted to the free ones.
  SparseLoad restrict(const SparseLoad& on_nodes) const;
  // The matrices on the free nodes: Mbar_ff, (Kbar + ratio Gbar)_ff where
  // ratio = h_w / k (1/m) for a Robin wall.
  void matrices(double wall_ratio, Eigen::SparseMatrix<double>* mass,
                Eigen::SparseMatrix<double>* stiffness) const;
  // The gradient recovery operators (Mesh2D::recovery_operators), all nodes x all nodes.
  using RowSparse = Eigen::SparseMatrix<double, Eigen::RowMajor>;
  const RowSparse& recovery_x() const { return gx_; }
  const RowSparse& recovery_y() const { return gy_; }
  // integral(N_i dA) on the free nodes (m^2).
  const std::vector<double>& integral_weights() const { return weights_; }

 private:
  std::shared_ptr<const Mesh2D> mesh_;
  WallCondition wall_ = WallCondition::kDirichlet;
  std::vector<int> free_of_, node_of_;
  Eigen::SparseMatrix<double, Eigen::RowMajor> gx_, gy_;  // recovery, all nodes x all nodes
  std::vector<double> weights_;
};

// How the MPC's forecast (ThermalModel::forecast) predicts the field.
enum class MeshFeForecastKind {
  // The FE model itself: the free response and every candidate's own
  // response stepped by Crank-Nicolson, one multi-RHS CHOLMOD solve per step
  // (internal/multi_rhs_forecast.h). The reference; ~0.6 ms per candidate and
  // step on the 14k-node dish.
  kMultiRhs,
  // Local and exact in time (solvers/local_forecast.cc): the free response is
  // the FE state near the droplet propagated by the heat equation of the plane
  // (HeatWindow: FFT on a lattice around the droplet); a candidate's own
  // response is the beam's closed form (kernels::beam_schedule_field). Both
  // leave the wall out; where the window's bound does not trust a probe (near
  // the wall, beyond the window) its free part comes from the CHOLMOD free
  // response instead, computed once per forecast when first needed.
  kLocal,
};

struct MeshFeOptions {
  FeLoadRule load = FeLoadRule::kQuadrature;
  FeGradient gradient = FeGradient::kRecovered;
  WallCondition wall = WallCondition::kDirichlet;
  double wall_heat_transfer = 0.0;  // h_w, W/(m^2 K), Robin only
  CholeskyOptions cholesky;
  MeshFeForecastKind forecast = MeshFeForecastKind::kMultiRhs;
  HeatWindowOptions window;  // kLocal
};

// What the local forecasts of a model (and its clones) did: probes of the free
// part, and those no window trusted (evaluated on the CHOLMOD free response),
// with the forecasts that needed that response; the windows built.
struct LocalForecastPool;  // heat windows kept for the next forecasts (solvers/local_forecast.cc)

struct LocalForecastCounters {
  // far: probes beyond the windows answered 0 by the far-field bound; states:
  // the free parts made, one per FE state forecast (solvers/local_forecast.cc).
  std::atomic<long> probes{0}, fallbacks{0}, exact_forecasts{0}, forecasts{0}, windows{0}, far{0}, states{0};
  std::string summary() const;  // one line for the CLI
};

// The nodal load per watt of absorbed power of a beam (radius 0: the point
// source) at x, on the free nodes, times beta l_z (erratum 2).
SparseLoad mesh_load(const MeshSpace& space, const LiquidProperties& liquid, const LaserBeam& beam,
                     FeLoadRule rule, const Vec2& x);

class MeshFeThermalModel final : public ThermalModel {
 public:
  // nullptr with *error: a mesh with no free node, a negative h_w.
  static std::unique_ptr<MeshFeThermalModel> Create(const LiquidProperties& liquid,
                                                    const LaserBeam& beam,
                                                    std::shared_ptr<const Mesh2D> mesh,
                                                    const MeshFeOptions& options, std::string* error);

  void step(double dt, const Vec2& from, const Vec2& to, double p0, double p1) override;
  double time() const override { return clock_.now(); }
  double time_after(double dt) const override { return clock_.after(dt); }
  double temperature_at(const Vec2& x) const override { return space_.value_at(w_, x); }
  Vec2 gradient_at(const Vec2& x) const override { return space_.gradient_at(w_, x, options_.gradient); }
  void sample(const Grid& grid, std::span<double> out) const override;
  std::unique_ptr<Forecast> forecast(const Horizon& horizon) const override;
  std::unique_ptr<ThermalModel> clone() const override;

  // k states (n x k column-major) advanced by one step of dt with loads (n x k
  // of dt/2 (f_k + f_{k+1})): one multi-RHS solve.
  void step_columns(double dt, std::span<double> states, std::span<const double> loads, int k) const;
  SparseLoad load_at(const Vec2& x) const { return mesh_load(space_, liquid_, beam_, options_.load, x); }
  // The field a + b of two free-node vectors and its gradient at x (the
  // multi-RHS forecast's probe of free part + candidate).
  using ProbeScratch = MeshSpace::Stencil;
  void probe_pair(std::span<const double> a, std::span<const double> b, const Vec2& x, ProbeScratch* scratch,
                  double* temperature, Vec2* gradient) const;
  const MeshSpace& space() const { return space_; }
  std::span<const double> state() const { return w_; }
  void set_state(std::span<const double> w) { w_.assign(w.begin(), w.end()); }
  const MeshFeOptions& options() const { return options_; }
  // l_z rho c_p integral(w dA), J.
  double heat_content() const;
  // The matrices with their physical factors (free nodes).
  const Eigen::SparseMatrix<double>& mass() const { return m_; }
  const Eigen::SparseMatrix<double>& stiffness() const { return k_; }
  const CholeskySummary& factor_summary() const { return factor_summary_; }
  const std::string& warning() const { return warning_; }
  // Factors the Crank-Nicolson matrix of dt now (the forecasts' batches may
  // then step concurrently without creating it).
  void prepare_step(double dt) const override { stepper(dt); }
  LocalForecastCounters& local_counters() const { return *local_counters_; }
  LocalForecastPool& local_pool() const { return *local_pool_; }
  const LiquidProperties& liquid() const { return liquid_; }
  const LaserBeam& beam() const { return beam_; }

 private:
  struct Stepper {
    std::shared_ptr<SparseCholesky> factor;
    Eigen::SparseMatrix<double> b;  // M - dt/2 K
    // CHOLMOD's solve reuses the factor's workspace: one solve at a time, also
    // across clones (they share steppers) and concurrent forecasts.
    mutable std::mutex mutex;
  };
  MeshFeThermalModel() = default;
  const Stepper& stepper(double dt) const;

  LiquidProperties liquid_;
  LaserBeam beam_;
  MeshFeOptions options_;
  MeshSpace space_;
  Eigen::SparseMatrix<double> m_, k_;
  mutable std::map<double, std::shared_ptr<const Stepper>> steppers_;
  mutable CholeskySummary factor_summary_;
  std::vector<double> w_;
  StepClock clock_;
  SparseLoad load_from_;
  Vec2 load_from_position_ = Vec2::Zero();
  bool load_from_valid_ = false;
  std::string warning_;
  std::shared_ptr<LocalForecastCounters> local_counters_ = std::make_shared<LocalForecastCounters>();
  std::shared_ptr<LocalForecastPool> local_pool_;  // shared by clones
};

}  // namespace marangoni::solvers
