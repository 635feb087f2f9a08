// Liquid dual estimation, seed §3.5 Algorithm 5: a linear Kalman filter on the
// liquid's thermal state beside a small EKF on the liquid parameters
//   p~ = (alpha, beta / (rho c_p)),   alpha = k / (rho c_p) m^2/s, beta/(rho c_p) m^2 K/J.
// The seed's (3.57) writes the second one beta / (l_z c_p rho) because its load
// lacks l_z (DESIGN.md erratum 2); with the load beta l_z p_L n of the FE model
// the thickness cancels and beta / (rho c_p) is what the dynamics see (multiply by
// 1/l_z for the seed's number).
//
// Two bases for the same discrete model, (3.55)/(2.71) Crank-Nicolson or the exact
// exponential step per mode (solvers::ModalStep):
//
//  * Modal (CreateModal): the state is the kept modes a_pq of
//    solvers::SpectralThermalModel. The dynamics are diagonal,
//      a_k = D(alpha) a_{k-1} + G(alpha) p~_beta (g(x_{k-1}) p_{k-1} + g(x_k) p_k),
//    so P^- = D P D + Q is elementwise, and the measurement (the gradient at the
//    droplet, 2 rows, optionally a few temperatures) has low rank r, so the
//    Joseph update is a rank-2r correction of P. Process noise is diagonal on the
//    modes, hence the prediction is accumulated lazily over the model steps
//    between measurements (O(m) per step) and applied in one pass at the update.
//    COST: O(m^2) memory and O(m^2 r) time per measurement (plus O(m) per model
//    step), m the number of kept modes. Only the lower triangle is stored/updated.
//  * Nodal (CreateNodal): the FE state on the free nodes with a dense covariance,
//    A = (Mbar + dt/2 alpha Kbar)^-1 (Mbar - dt/2 alpha Kbar) as a dense matrix
//    (recomputed when alpha changes), P^- = A P A^T + Q and the dense Joseph
//    form. COST: O(n^2) memory and O(n^3) time per model step, n free nodes:
//    small meshes only (the naive twin of the modal filter; CN only).
//
// The parameter measurement (Alg. 5 lines 5-7) is taken in the filter's own
// discretisation, not the forward difference (3.58): the predicted gradient
// h(p~) = C w_k(p~; w^_{k-1}), w_k the model steps since the last update from the
// estimate w^_{k-1} under p~, is linear in p~_beta but not in alpha (decay
// (1 - s)/(1 + s) or e^{-alpha lambda dt}): an EKF whose Jacobian
// H = C [dw_k/dalpha, dw_k/dp~_beta] is propagated exactly with the steps
// (tangent-linear sensitivities, O(m) per step; ParameterSensitivity). Its measurement noise is, by
// default, the state filter's innovation covariance S_k = C P^- C^T + R: at the
// true p~ the parameter innovation is the state innovation, whose covariance is
// S_k, not R_k; with R_k alone (the seed's) the parameter covariance is
// overconfident by the neglected state error. Robot and droplet positions are
// known inputs, used without their uncertainties (as the seed says).
#pragma once

#include <Eigen/Core>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "marangoni/estimation/kalman.h"  // plain types only: StepStatus, Innovation, CovariancePolicy
#include "marangoni/solvers/fe_model.h"
#include "marangoni/solvers/spectral_model.h"

namespace marangoni::estimation {

// Index of each parameter in p~.
inline constexpr int kDiffusivity = 0;   // alpha, m^2/s
inline constexpr int kHeatingGain = 1;   // beta / (rho c_p), m^2 K/J

enum class ParameterNoise {
  kInnovation,   // R^p = S_k = C P^- C^T + R_k (default: consistent)
  kMeasurement,  // R^p = R_k, Algorithm 5 line 7 as printed (overconfident)
};

// How the parameter Jacobian H = C dw^-_k/dp~ is formed.
enum class ParameterSensitivity {
  // Algorithm 5 lines 5-6: only the model steps since the last update, from
  // w^_{k-1} held fixed (the sensitivities restart at 0 at every update).
  // Default: with R^p = S_k its 2-sigma bounds held in the Monte Carlo test
  // (tests/liquid_dual_test.cc: >= 95 % of runs for both parameters) at a
  // ~1 % bias on alpha.
  kOneStep,
  // dw^-_k/dp~ along the filter's whole trajectory: propagated through every
  // model step and, at each update, through the correction, ds := (I - K C) ds
  // (the recurrent derivative of the dual EKF, Wan & Nelson 2001; a recursive
  // prediction-error method). More accurate (bias ~0.2 %), but the separate
  // filters neglect the state-parameter cross-covariance and beta/(rho c_p)
  // came out slightly overconfident in the same test (85 % within 2 sigma,
  // rms normalised error 1.12).
  kTrajectory,
};

struct LiquidDualOptions {
  ParameterSensitivity sensitivity = ParameterSensitivity::kOneStep;
  // Spatially white heating-rate noise of intensity q, (K m)^2/s: on the
  // (Mbar-orthonormal) modes Q = q dt I per step, on the nodes Q = q dt Mbar^-1
  // -- the same noise in both bases (full modes).
  double process_noise = 0.0;
  // Random walk of p~: Q^p = diag(parameter_noise) dt, units^2/s.
  Eigen::Vector2d parameter_noise = Eigen::Vector2d::Zero();
  ParameterNoise parameter_measurement = ParameterNoise::kInnovation;
  // A corrected covariance that is not positive definite:
  //   kRefuse -- the correction is refused, the filter keeps its prediction
  //              (kNotPositiveDefinite);
  //   kRepair -- symmetrised, eigenvalues clipped at
  //              min_eigenvalue * max(1, lambda_max) (kRepaired; O(m^3)).
  CovariancePolicy covariance_policy = CovariancePolicy::kRefuse;
  double min_eigenvalue = 1e-15;
  // Every update checks the new diagonal (finite, > 0) before writing P: O(m).
  // Every full_check_every-th update also factorises P (LLT, O(m^3)); 0: never.
  // The nodal filter factorises at every update (it is O(n^3) anyway).
  int full_check_every = 0;
  // The parameter EKF keeps p~ >= parameter_floor * p~0 (a negative alpha
  // would make the step unstable).
  double parameter_floor = 1e-2;
  // CreateNodal refuses meshes with more free nodes (dense n x n matrices).
  std::size_t max_nodal_unknowns = 2500;
};

struct LiquidPrior {
  Eigen::Vector2d parameters = Eigen::Vector2d::Zero();       // p~0
  Eigen::Vector2d parameter_sigma = Eigen::Vector2d::Zero();  // their standard deviations
  // P0 = state_sigma^2 I on the modes (nodal: state_sigma^2 Mbar^-1), K m.
  double state_sigma = 0.0;
};

// One frame's measurements. A NaN gradient (or temperature) is missing.
struct LiquidMeasurement {
  solvers::Vec2 droplet = solvers::Vec2::Zero();  // z^_k, where the gradient is measured, m
  solvers::Vec2 gradient = solvers::Vec2::Constant(std::numeric_limits<double>::quiet_NaN());  // K/m
  Eigen::Matrix2d gradient_covariance = Eigen::Matrix2d::Identity();  // R, (K/m)^2
  std::vector<solvers::Vec2> sensors;  // temperature sensors, m
  std::vector<double> temperatures;    // K rise (one per sensor; NaN: missing)
  double temperature_variance = 1.0;   // K^2
};

struct LiquidDualSummary {
  StepStatus status = StepStatus::kOk;            // the state filter (Alg. 5 line 4)
  StepStatus parameter_status = StepStatus::kOk;  // the parameter EKF (lines 5-7)
  Innovation innovation;            // s_k, S_k = C P^- C^T + R, NIS (state filter)
  Innovation parameter_innovation;  // the same s_k with S^p = H P^p H^T + R^p
  std::string message;              // why, when the status is not kOk
};

namespace internal {
class LiquidBasis;
}

class LiquidDualEstimator {
 public:
  // The modal filter on `basis`'s kept modes, its time step rule and gradient
  // rule; the initial mean is basis.modes(). basis's own liquid properties are
  // not used (p~ comes from the prior). Returns nullptr with *error on a bad prior.
  static std::unique_ptr<LiquidDualEstimator> CreateModal(const solvers::SpectralThermalModel& basis,
                                                          const LiquidDualOptions& options,
                                                          const LiquidPrior& prior, std::string* error);
  // The dense nodal filter of the FE model (Crank-Nicolson) on this mesh, from
  // rest. Refuses more than options.max_nodal_unknowns free nodes.
  static std::unique_ptr<LiquidDualEstimator> CreateNodal(const solvers::LaserBeam& beam,
                                                          const solvers::Box& domain,
                                                          const solvers::FeOptions& fe,
                                                          const LiquidDualOptions& options,
                                                          const LiquidPrior& prior, std::string* error);
  ~LiquidDualEstimator();

  // One model step t -> t + dt under p~^, the laser moving from `from` to `to`
  // with power p0 -> p1 (W), as ThermalModel::step: the state's mean and the
  // parameter sensitivities (and, nodal, the covariance). Non-finite input:
  // kNonFinite, nothing changes.
  StepStatus predict(double dt, const solvers::Vec2& from, const solvers::Vec2& to, double p0,
                     double p1);
  // Algorithm 5 at a frame: the state KF (lines 1-4) and the parameter EKF
  // (5-7). No finite measurement: prediction only (kMissing). Non-finite
  // position or covariance: kNonFinite, nothing changes.
  const LiquidDualSummary& update(const LiquidMeasurement& measurement);
  const LiquidDualSummary& last() const { return last_; }

  // The state: modal coefficients (K m) or nodal values (K).
  const Eigen::VectorXd& state() const;
  // The full symmetric state covariance (applies a pending modal prediction). O(m^2).
  Eigen::MatrixXd state_covariance();
  // Replaces the covariance (not checked: tests, restarts).
  void set_state_covariance(const Eigen::MatrixXd& P);
  const Eigen::Vector2d& parameters() const { return parameters_; }
  const Eigen::Matrix2d& parameter_covariance() const { return parameter_covariance_; }
  std::size_t dimension() const;
  double time() const { return time_; }
  // The estimated field and its uncertainty (c^T P c: O(m^2)).
  solvers::Vec2 gradient_at(const solvers::Vec2& x) const;
  double temperature_at(const solvers::Vec2& x) const;
  Eigen::Matrix2d gradient_covariance(const solvers::Vec2& x);

 private:
  LiquidDualEstimator() = default;
  bool parameter_update(const Eigen::VectorXd& innovation, const Eigen::MatrixXd& H,
                        const Eigen::MatrixXd& noise);
  LiquidDualOptions options_;
  std::unique_ptr<internal::LiquidBasis> basis_;
  Eigen::Vector2d parameters_ = Eigen::Vector2d::Zero();
  Eigen::Matrix2d parameter_covariance_ = Eigen::Matrix2d::Zero();
  Eigen::Vector2d floor_ = Eigen::Vector2d::Zero();
  double time_ = 0.0, time_of_update_ = 0.0;
  int updates_ = 0;
  LiquidDualSummary last_;
};

// ---- Pure kernels of the modal filter (and their naive twins) --------------

// P^- = diag(t) P diag(t) + diag(n) on the lower triangle of P (m x m), and in
// the same pass U = P^- C^T with Ct = C^T (m x r). O(m^2 r), no allocation.
void modal_covariance_predict(Eigen::Ref<Eigen::MatrixXd> P, const Eigen::Ref<const Eigen::VectorXd>& t,
                              const Eigen::Ref<const Eigen::VectorXd>& n,
                              const Eigen::Ref<const Eigen::MatrixXd>& Ct, Eigen::Ref<Eigen::MatrixXd> U);
// The Joseph form for a low-rank C (r rows), any gain K (m x r):
//   P+ = (I - K C) P (I - K C)^T + K R K^T
//      = P - K U^T - W K^T + K R K^T,  U = P C^T,  W = (I - K C) P C^T = U - K (C U),
// i.e. P_ij += L_i . G_j with L = [K, -W], G = [K R - U, K] (m x 2r): a rank-2r
// correction of the lower triangle, O(m^2 r). Being the Joseph form, it is a
// congruence plus a PSD term for any K (an error dK in the gain changes P+ by
// dK S dK^T >= 0, second order); `workspace` holds L and G (m x 2r each).
void low_rank_joseph_update(Eigen::Ref<Eigen::MatrixXd> P, const Eigen::Ref<const Eigen::MatrixXd>& U,
                            const Eigen::Ref<const Eigen::MatrixXd>& K,
                            const Eigen::Ref<const Eigen::MatrixXd>& Ct,
                            const Eigen::Ref<const Eigen::MatrixXd>& R, Eigen::MatrixXd* L,
                            Eigen::MatrixXd* G);
// The two halves of low_rank_joseph_update, for a caller that checks the new
// diagonal P_jj + L_j . G_j before writing: the factors (O(m r^2)), and the
// lower-triangle update P_ij += L_i . G_j, i >= j (O(m^2 r)).
void low_rank_joseph_factors(const Eigen::Ref<const Eigen::MatrixXd>& U,
                             const Eigen::Ref<const Eigen::MatrixXd>& K,
                             const Eigen::Ref<const Eigen::MatrixXd>& Ct,
                             const Eigen::Ref<const Eigen::MatrixXd>& R, Eigen::MatrixXd* L,
                             Eigen::MatrixXd* G);
void add_low_rank_lower(Eigen::Ref<Eigen::MatrixXd> P, const Eigen::Ref<const Eigen::MatrixXd>& L,
                        const Eigen::Ref<const Eigen::MatrixXd>& G);
// Naive twins on full dense matrices: A P A^T + Q, and
// (I - K C) P (I - K C)^T + K R K^T. O(m^3).
Eigen::MatrixXd dense_covariance_predict(const Eigen::MatrixXd& A, const Eigen::MatrixXd& P,
                                         const Eigen::MatrixXd& Q);
Eigen::MatrixXd dense_joseph_update(const Eigen::MatrixXd& P, const Eigen::MatrixXd& K,
                                    const Eigen::MatrixXd& C, const Eigen::MatrixXd& R);

// The per-mode step factors under alpha: decay d, gain g (a1 = d a0 + g (f0 + f1))
// and their exact derivatives in alpha, for lambda the mode's eigenvalue (1/m^2).
struct ModalFactors {
  double decay, gain, decay_alpha, gain_alpha;
};
ModalFactors modal_factors(solvers::ModalStep rule, double alpha, double lambda, double dt);

}  // namespace marangoni::estimation
