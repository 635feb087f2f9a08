// The finite-element thermal model (seed §2.3.2): Q4 elements on a rectangle,
// Dirichlet w = 0, Crank-Nicolson in time (2.71) solved by CHOLMOD:
//   (M_ff + dt/2 K_ff) w_{k+1} = (M_ff - dt/2 K_ff) w_k + dt/2 (f_k + f_{k+1})
// with M = l_z rho c_p Mbar, K = l_z k Kbar (2.62) and, DESIGN.md erratum 2,
// the load carrying the same l_z: f = beta l_z p_L n (2.64)-(2.67), so that
// l_z rho c_p integral(w dA) is the absorbed energy (the seed's f = beta fbar
// leaves the FE field 1/l_z too hot: the mismatch Appendix A reports).
#pragma once

#include <Eigen/Core>
#include <map>
#include <memory>

#include "marangoni/solvers/fe_mesh.h"
#include "marangoni/solvers/sparse_cholesky.h"
#include "marangoni/solvers/thermal_model.h"

namespace marangoni::solvers {

enum class FeLoadRule {
  kQuadrature,  // (2.65), 4x4 Gauss points per element
  kPartition,   // (2.66)-(2.67), energy-conserving nodal partition
};

enum class FeGradient {
  kRecovered,  // nodal central differences, interpolated: second order, continuous
  kElement,    // B(x) w of (2.60): first order, jumps across element edges
};

struct FeOptions {
  double element_size = 0.3e-3;  // m (Tab. 4.5)
  FeLoadRule load = FeLoadRule::kQuadrature;
  FeGradient gradient = FeGradient::kRecovered;
  CholeskyOptions cholesky;
};

struct FeSummary {
  std::size_t unknowns = 0;
  CholeskySummary factor;  // of the last factorisation
  std::string warning;     // e.g. a mesh too coarse for the beam
};

class FeThermalModel final : public ThermalModel {
 public:
  // Returns nullptr with *error on a bad mesh (element larger than half the
  // domain, non-positive size).
  static std::unique_ptr<FeThermalModel> Create(const LiquidProperties& liquid,
                                                const LaserBeam& beam, const Box& domain,
                                                const FeOptions& options, std::string* error);

  void step(double dt, const Vec2& from, const Vec2& to, double p0, double p1) override;
  double time() const override { return clock_.now(); }
  double time_after(double dt) const override { return clock_.after(dt); }
  double temperature_at(const Vec2& x) const override { return mesh_.value_at(w_, x); }
  Vec2 gradient_at(const Vec2& x) const override { return gradient_of(w_, x); }
  // The gradient of any free-node field by the configured rule.
  Vec2 gradient_of(std::span<const double> w, const Vec2& x) const {
    return options_.gradient == FeGradient::kRecovered ? mesh_.recovered_gradient_at(w, x)
                                                       : mesh_.gradient_at(w, x);
  }
  void sample(const Grid& grid, std::span<double> out) const override;
  std::unique_ptr<Forecast> forecast(const Horizon& horizon) const override;
  std::unique_ptr<ThermalModel> clone() const override;
  // Factors the Crank-Nicolson matrix of dt now.
  void prepare_step(double dt) const override { stepper(dt); }

  // Advances k states (columns of `states`, n x k column-major) by one step
  // of dt with per-column loads (n x k): one multi-RHS solve.
  void step_columns(double dt, std::span<double> states, std::span<const double> loads, int k) const;
  // The field a + b of two free-node vectors and its gradient at x (the
  // multi-RHS forecast's probe of free part + candidate).
  struct ProbeScratch {};
  void probe_pair(std::span<const double> a, std::span<const double> b, const Vec2& x, ProbeScratch*,
                  double* temperature, Vec2* gradient) const;
  // The nodal load of the laser at x per watt (beta l_z n(x) or its Gaussian form).
  SparseLoad load_at(const Vec2& x) const;

  const RectMesh& mesh() const { return mesh_; }
  std::span<const double> state() const { return w_; }
  // l_z rho c_p integral(w dA): the heat in the layer, J.
  double heat_content() const;
  const FeSummary& summary() const { return summary_; }

 private:
  struct Stepper {  // cached per dt: A = M + dt/2 K factorised (B = M - dt/2 K is the mesh stencil)
    std::shared_ptr<SparseCholesky> factor;
  };
  FeThermalModel() = default;
  const Stepper& stepper(double dt) const;

  LiquidProperties liquid_;
  LaserBeam beam_;
  FeOptions options_;
  RectMesh mesh_;
  Eigen::SparseMatrix<double> m_, k_;  // M_ff, K_ff with their physical factors
  mutable std::map<double, Stepper> steppers_;
  std::vector<double> w_;
  StepClock clock_;  // the model time t = k dt
  mutable FeSummary summary_;
  // Workspace of step(): the right-hand side and the last end-of-step load.
  Eigen::VectorXd rhs_;
  SparseLoad load_from_;
  Vec2 load_from_position_ = Vec2::Zero();
  bool load_from_valid_ = false;
};

}  // namespace marangoni::solvers
