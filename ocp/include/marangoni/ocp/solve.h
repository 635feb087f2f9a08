// Solving the transcribed minimum-time OCP (min_time.h) with IPOPT (interior
// point, L-BFGS Hessian; the seed used fmincon's interior point with BFGS,
// Tab. 4.2). IPOPT stays private to this library: nothing of it leaks here.
// Debian's IPOPT solves its linear systems with sequential MUMPS, which is
// not thread-safe: solve() serialises every call in the process.
#pragma once

#include <Eigen/Core>
#include <string>
#include <vector>

#include "marangoni/ocp/min_time.h"

namespace marangoni::ocp {

struct SolverOptions {
  // IPOPT's max_iter (Tab. 4.2: MaxIterations = 300).
  int max_iterations = 300;
  // IPOPT's tol: the scaled NLP error (dual infeasibility, complementarity,
  // constraint violation) at a solution is below this.
  double tolerance = 1e-3;  // Tab. 4.2: OptimalityTolerance = 1e-3
  // IPOPT's constr_viol_tol on the scaled rows (positions in mm, velocities
  // in mm/s): |g_i| <= constraint_tolerance * 1e-3 in SI (Tab. 4.2 asks 1e-12).
  double constraint_tolerance = 1e-9;
  int lbfgs_memory = 10;                    // limited_memory_max_history
  double max_wall_time = 600.0;             // s (IPOPT's max_cpu_time)
  int print_level = 0;                      // IPOPT's console output (0: none)
  bool finite_difference_jacobian = false;  // the analytic Jacobian's twin instead
  // mu_strategy: "adaptive" or "monotone" (IPOPT's barrier-parameter update).
  std::string mu_strategy = "monotone";
  // IPOPT's initial barrier parameter; small, because the guess (MPC +
  // inverse dynamics) already satisfies the dynamics (measured: 0.1, the
  // default, lets the Euler stage of ocp_test wander to T = 8.6 s instead of 3.46 s).
  double mu_init = 1e-2;
  // Trapezoid only: solve the Euler transcription (4.20) on the same grid
  // first and start the trapezoid from its solution (measured here: from an
  // MPC guess the Euler NLP converges more reliably, and its optimum lies
  // close to the trapezoid's); should the trapezoid fail, both stages again
  // with the Euler stage from the guess's controls integrated by Euler
  // (SolveSummary::warm_start_fallback).
  bool euler_warm_start = true;
};

struct SolveSummary {
  enum class Termination { kConverged, kAcceptable, kMaxIterations, kInfeasible, kFailed };
  Termination termination = Termination::kFailed;
  int ipopt_status = 0;  // Ipopt::ApplicationReturnStatus
  std::string message;   // IPOPT's status in words
  int iterations = 0;
  int jacobian_evaluations = 0;
  double final_time = 0.0;  // T, s
  double objective = 0.0;
  double constraint_violation = 0.0;  // max |g_i| (SI: m or m/s)
  double wall_time = 0.0;             // s
  double jacobian_time = 0.0;         // s inside the Jacobian
  Eigen::VectorXd x;                  // the last iterate (the solution when converged)
  // With euler_warm_start: the Euler stage's T and iterations (else 0).
  double warm_start_final_time = 0.0;
  int warm_start_iterations = 0;
  // The first two-stage try did not converge and the second did: this
  // summary is the second's.
  bool warm_start_fallback = false;
  bool converged() const {
    return termination == Termination::kConverged || termination == Termination::kAcceptable;
  }
};

SolveSummary solve(const Problem& problem, const Eigen::VectorXd& guess,
                   const SolverOptions& options);

const char* termination_name(SolveSummary::Termination t);

}  // namespace marangoni::ocp
