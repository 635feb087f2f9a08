// The minimum-time optimal control problem of seed §4.3 (Problem TOCP, 4.3) by
// direct transcription, with the analytical strategy: the liquid's state is the
// pulse sum of the laser's past (4.13), so the dynamics are ODEs in the
// gantry and droplet states only, with memory.
//
// Time is normalised, t = T tau (4.10); the grid is tau_k = k / N (4.19),
// dt = T / N. The NLP variables are (4.22)
//   x = [T, chi_0 .. chi_N, u_0 .. u_N],  chi = [x_D, v_D, x_L, v_L] (B.8), u = i_L,
// n_x = 1 + 10 (N + 1) (Tab. 4.3). The constraints are (4.23):
//   chi_0 - chi^i = 0                  (8 rows)
//   B_T chi_N - chi_B^f = 0            (x_D, and v_D for a zero final velocity)
//   r_k(x) = 0, k = 0 .. N-1           (8 rows each, the discrete dynamics)
// and, beyond the seed, N inequality rows on the spot's travel per interval
// (Problem::max_laser_travel).
// The continuous model (4.14)/(4.17): dx_D/dt = v_D,
//   m_D dv_D/dt = b_D g_w - c_D |v_D| v_D,  dx_L/dt = v_L,  m_L dv_L/dt = b_L i - c_L v_L.
// Two transcriptions (`Scheme`):
//   kEuler      (4.20): r_k = chi_{k+1} - chi_k - dt f(chi_k, u_k, g_k), u piecewise
//               constant; g_k sums the pulses j < k, emitted with energy p dt at x_L,j
//               at t_j (2.46, left rule; DESIGN erratum 3: a pulse acts only after
//               it is emitted). First order.
//   kTrapezoid  r_k = chi_{k+1} - chi_k - dt/2 [f(chi_k, u_k, g_k) + f(chi_{k+1}, u_{k+1},
//               g_{k+1})], u piecewise linear (the gantry part is then exactly 4.43);
//               g_k sums midpoint pulses j < k: energy p dt at (x_L,j + x_L,j+1)/2 at
//               (j + 1/2) dt. Second order (ocp_test measures both orders).
// Cost (paper Eq. 25): J = T [1 + dtau sum_{k=0}^{N} (w_u/2 |u_k|^2 + w_v/2 |v_L,k|^2)];
// w_u = w_v = 0 is the thesis' pure J = T (4.1).
//
// The Jacobian of the constraints is analytic (App. B, B.7-B.21, with the
// drag derivative corrected: d(|v| v)/dv = |v| I + v v^T / |v|, not the
// printed 2 |v| I of B.10, which holds only for v along an axis; README errata).
// A finite-difference twin is kept beside it and the tests compare them.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "marangoni/kernels/pulse_kernels.h"
#include "marangoni/solvers/droplet.h"
#include "marangoni/solvers/gantry.h"
#include "marangoni/solvers/types.h"

namespace marangoni::ocp {

using solvers::Vec2;

enum class Scheme { kEuler, kTrapezoid };
enum class FinalVelocity { kFree, kZero };

// Offsets inside one node's state chi (B.8).
inline constexpr int kStateSize = 8;    // n_chi
inline constexpr int kControlSize = 2;  // n_u (constant laser power, App. B)
inline constexpr int kDropletPosition = 0, kDropletVelocity = 2, kLaserPosition = 4,
                     kLaserVelocity = 6;

using State = Eigen::Matrix<double, kStateSize, 1>;

struct Problem {
  solvers::LiquidProperties liquid;
  double beam_radius = 0.5e-3;         // r_L, m (0: point source)
  double power = 0.5;                  // p_L, W, constant on [0, T]
  solvers::DropletParameters droplet;  // quadratic drag (2.88) only
  solvers::GantryParameters gantry;    // max_current and max_speed bound u and v_L
  State initial = State::Zero();       // chi^i
  Vec2 target = Vec2::Zero();          // x_D(T), m
  FinalVelocity final_velocity = FinalVelocity::kFree;
  // v_D(T) imposed when final_velocity = kZero: zero for the seed's problem;
  // solve_min_time's continuation passes through nonzero values (solve.h).
  Vec2 final_droplet_velocity = Vec2::Zero();
  solvers::Box domain;  // x_D and x_L stay inside, m
  int nodes = 100;      // N
  Scheme scheme = Scheme::kEuler;
  double control_weight = 0.0;   // w_u, s/A^2 (paper Eq. 19)
  double velocity_weight = 0.0;  // w_v, s^3/m^2
  // The laser's travel per interval, |x_L,k+1 - x_L,k| <= this (m; 0: no
  // limit). Beyond the seed: the pulse sum puts each interval's energy at one
  // point (a node, or the segment's midpoint), a fair model of the swept
  // spot only while the segment is short against r_L. Without the limit the
  // optimiser can jump the spot across the droplet between two nodes, and
  // the re-simulated droplet goes elsewhere (measured on the zero-velocity
  // case: 2.9 mm off). Rows h_k = |dx_L|^2 / travel^2 - 1 <= 0.
  double max_laser_travel = 0.0;
  double min_final_time = 1e-2;  // T bounds, s
  double max_final_time = 100.0;
};

// Checks a problem before any work: "" when fine, else what is wrong.
std::string validate(const Problem& problem);

// x = [T, chi_0..chi_N, u_0..u_N] (4.22).
struct Layout {
  int nodes = 0;
  int variables() const { return 1 + (nodes + 1) * (kStateSize + kControlSize); }
  int state(int k) const { return 1 + k * kStateSize; }
  int control(int k) const { return 1 + (nodes + 1) * kStateSize + k * kControlSize; }
  int final_rows(FinalVelocity v) const { return v == FinalVelocity::kZero ? 4 : 2; }
  int constraints(FinalVelocity v) const { return kStateSize + final_rows(v) + nodes * kStateSize; }
  int travel_row(FinalVelocity v, int k) const {
    return constraints(v) + k;
  }  // after the equalities
  int dynamics_row(FinalVelocity v, int k) const {
    return kStateSize + final_rows(v) + k * kStateSize;
  }
};

// The temperature gradient at the droplet at node k (4.13 / B.16) and its
// derivatives: d g / d x_D,k (2x2), d g / dT (2), d g / d x_L,i for i = 0..k (2x2 each;
// i < k for kEuler).
struct NodeGradient {
  Vec2 gradient = Vec2::Zero();  // K/m
  Eigen::Matrix2d d_droplet = Eigen::Matrix2d::Zero();
  Vec2 d_final_time = Vec2::Zero();
  std::vector<Eigen::Matrix2d> d_laser;  // size k + 1
};

class Transcription {
 public:
  explicit Transcription(const Problem& problem);
  const Problem& problem() const { return problem_; }
  const Layout& layout() const { return layout_; }
  int variables() const { return layout_.variables(); }
  // Equality rows (4.23), then N travel rows when max_laser_travel > 0.
  int equality_constraints() const { return layout_.constraints(problem_.final_velocity); }
  int constraints() const {
    return equality_constraints() + (problem_.max_laser_travel > 0.0 ? problem_.nodes : 0);
  }
  // g_l <= g(x) <= g_u: 0 for the equalities, (-inf, 0] for the travel rows.
  void constraint_bounds(Eigen::VectorXd* lower, Eigen::VectorXd* upper) const;

  // f (4.17 without T): dchi/dt at a node, given the gradient there.
  State rate(const State& chi, const Vec2& control, const Vec2& gradient) const;
  // The gradient at node k of the trajectory in x, without derivatives (g_k).
  Vec2 gradient_at_node(const Eigen::VectorXd& x, int k) const;
  NodeGradient node_gradient(const Eigen::VectorXd& x, int k) const;

  double objective(const Eigen::VectorXd& x) const;                             // (25)
  void objective_gradient(const Eigen::VectorXd& x, Eigen::VectorXd* g) const;  // (27)
  void constraints(const Eigen::VectorXd& x, Eigen::VectorXd* g) const;         // (4.23)

  // The Jacobian's sparsity (fixed for a problem) and its values in that order.
  void jacobian_structure(std::vector<int>* rows, std::vector<int>* cols) const;
  void jacobian_values(const Eigen::VectorXd& x, std::vector<double>* values) const;
  // The same entries by central differences of constraints() (step h_j =
  // relative_step * max(|x_j|, scale_j)): the analytic Jacobian's twin.
  void jacobian_values_finite_difference(const Eigen::VectorXd& x, std::vector<double>* values,
                                         double relative_step = 1e-6) const;
  // Dense Jacobian from the values (tests, small N).
  Eigen::MatrixXd dense_jacobian(const std::vector<double>& values) const;

  // A typical magnitude of each variable (m, m/s, A, s), used to scale the NLP
  // and the finite-difference steps.
  Eigen::VectorXd variable_scale() const;
  Eigen::VectorXd constraint_scale() const;  // likewise, per row

  // Bounds x_l <= x <= x_u: T in [min, max], x_D and x_L in the domain,
  // |v_L| <= max_speed, |u| <= max_current.
  void bounds(Eigen::VectorXd* lower, Eigen::VectorXd* upper) const;

  // Integrates the discrete dynamics (the chosen scheme) forward from
  // problem.initial with final time T and controls u_0..u_N: the states that
  // make every r_k vanish. The trapezoid's implicit droplet step is solved by
  // fixed-point iteration to rounding. Returns x = [T, chi.., u..].
  Eigen::VectorXd forward(double final_time, const std::vector<Vec2>& controls) const;

 private:
  void residual_block(const Eigen::VectorXd& x, int k, State* r) const;
  Problem problem_;
  Layout layout_;
  kernels::PulseConstants constants_;
  double dtau_ = 0.0;
};

// Reads the trajectory out of x.
double final_time(const Eigen::VectorXd& x);
State node_state(const Eigen::VectorXd& x, const Layout& layout, int k);
Vec2 node_control(const Eigen::VectorXd& x, const Layout& layout, int k);

}  // namespace marangoni::ocp
