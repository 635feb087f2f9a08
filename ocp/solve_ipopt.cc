// The only file that includes IPOPT.
#include <IpIpoptApplication.hpp>
#include <IpSolveStatistics.hpp>
#include <IpTNLP.hpp>
#include <chrono>
#include <mutex>

#include "marangoni/ocp/solve.h"

namespace marangoni::ocp {
namespace {

using Ipopt::Index;
using Ipopt::Number;

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The NLP in scaled variables y = x / s_x and rows g / s_g, so that IPOPT sees
// millimetres, mm/s, amperes and seconds (all O(1)).
class MinTimeNlp final : public Ipopt::TNLP {
 public:
  MinTimeNlp(const Transcription& t, const Eigen::VectorXd& guess, bool finite_difference)
      : t_(t), guess_(guess), fd_(finite_difference) {
    xs_ = t.variable_scale();
    gs_ = t.constraint_scale();
    t.jacobian_structure(&rows_, &cols_);
  }

  bool get_nlp_info(Index& n, Index& m, Index& nnz_jac, Index& nnz_h,
                    IndexStyleEnum& style) override {
    n = t_.variables();
    m = t_.constraints();
    nnz_jac = Index(rows_.size());
    nnz_h = 0;
    style = C_STYLE;
    return true;
  }
  bool get_bounds_info(Index n, Number* xl, Number* xu, Index m, Number* gl, Number* gu) override {
    Eigen::VectorXd lo, hi;
    t_.bounds(&lo, &hi);
    for (Index i = 0; i < n; ++i) {
      xl[i] = lo[i] / xs_[i];
      xu[i] = hi[i] / xs_[i];
    }
    Eigen::VectorXd glo, ghi;
    t_.constraint_bounds(&glo, &ghi);
    for (Index i = 0; i < m; ++i) {
      gl[i] = glo[i] / gs_[i];
      gu[i] = ghi[i] / gs_[i];
    }
    return true;
  }
  bool get_starting_point(Index n, bool init_x, Number* x, bool, Number*, Number*, Index, bool,
                          Number*) override {
    if (init_x)
      for (Index i = 0; i < n; ++i) x[i] = guess_[i] / xs_[i];
    return true;
  }
  bool eval_f(Index n, const Number* y, bool, Number& f) override {
    f = t_.objective(physical(n, y));
    return std::isfinite(f);
  }
  bool eval_grad_f(Index n, const Number* y, bool, Number* grad) override {
    Eigen::VectorXd g;
    t_.objective_gradient(physical(n, y), &g);
    for (Index i = 0; i < n; ++i) grad[i] = g[i] * xs_[i];
    return true;
  }
  bool eval_g(Index n, const Number* y, bool, Index m, Number* g) override {
    Eigen::VectorXd c;
    t_.constraints(physical(n, y), &c);
    for (Index i = 0; i < m; ++i) g[i] = c[i] / gs_[i];
    return c.allFinite();
  }
  bool eval_jac_g(Index n, const Number* y, bool, Index, Index nele, Index* irow, Index* jcol,
                  Number* values) override {
    if (!values) {
      for (Index e = 0; e < nele; ++e) {
        irow[e] = rows_[std::size_t(e)];
        jcol[e] = cols_[std::size_t(e)];
      }
      return true;
    }
    const auto t0 = std::chrono::steady_clock::now();
    std::vector<double> v;
    const Eigen::VectorXd x = physical(n, y);
    if (fd_)
      t_.jacobian_values_finite_difference(x, &v);
    else
      t_.jacobian_values(x, &v);
    for (Index e = 0; e < nele; ++e) {
      const std::size_t i = std::size_t(e);
      values[e] = v[i] * xs_[cols_[i]] / gs_[rows_[i]];
    }
    ++jacobian_evaluations;
    jacobian_time += seconds_since(t0);
    return true;
  }
  void finalize_solution(Ipopt::SolverReturn, Index n, const Number* y, const Number*,
                         const Number*, Index, const Number*, const Number*, Number obj,
                         const Ipopt::IpoptData*, Ipopt::IpoptCalculatedQuantities*) override {
    solution = physical(n, y);
    objective = obj;
  }

  Eigen::VectorXd solution;
  double objective = 0.0;
  int jacobian_evaluations = 0;
  double jacobian_time = 0.0;

 private:
  Eigen::VectorXd physical(Index n, const Number* y) const {
    Eigen::VectorXd x(n);
    for (Index i = 0; i < n; ++i) x[i] = y[i] * xs_[i];
    return x;
  }
  const Transcription& t_;
  Eigen::VectorXd guess_;
  bool fd_;
  Eigen::VectorXd xs_, gs_;
  std::vector<int> rows_, cols_;
};

std::mutex& mumps_mutex() {
  static std::mutex m;
  return m;
}

const char* status_text(Ipopt::ApplicationReturnStatus s) {
  switch (s) {
    case Ipopt::Solve_Succeeded:
      return "Solve_Succeeded";
    case Ipopt::Solved_To_Acceptable_Level:
      return "Solved_To_Acceptable_Level";
    case Ipopt::Infeasible_Problem_Detected:
      return "Infeasible_Problem_Detected";
    case Ipopt::Search_Direction_Becomes_Too_Small:
      return "Search_Direction_Becomes_Too_Small";
    case Ipopt::Diverging_Iterates:
      return "Diverging_Iterates";
    case Ipopt::User_Requested_Stop:
      return "User_Requested_Stop";
    case Ipopt::Feasible_Point_Found:
      return "Feasible_Point_Found";
    case Ipopt::Maximum_Iterations_Exceeded:
      return "Maximum_Iterations_Exceeded";
    case Ipopt::Restoration_Failed:
      return "Restoration_Failed";
    case Ipopt::Error_In_Step_Computation:
      return "Error_In_Step_Computation";
    case Ipopt::Maximum_CpuTime_Exceeded:
      return "Maximum_CpuTime_Exceeded";
    case Ipopt::Not_Enough_Degrees_Of_Freedom:
      return "Not_Enough_Degrees_Of_Freedom";
    case Ipopt::Invalid_Problem_Definition:
      return "Invalid_Problem_Definition";
    case Ipopt::Invalid_Option:
      return "Invalid_Option";
    case Ipopt::Invalid_Number_Detected:
      return "Invalid_Number_Detected";
    default:
      return "IPOPT internal error";
  }
}

}  // namespace

const char* termination_name(SolveSummary::Termination t) {
  switch (t) {
    case SolveSummary::Termination::kConverged:
      return "converged";
    case SolveSummary::Termination::kAcceptable:
      return "acceptable";
    case SolveSummary::Termination::kMaxIterations:
      return "max_iterations";
    case SolveSummary::Termination::kInfeasible:
      return "infeasible";
    case SolveSummary::Termination::kFailed:
      return "failed";
  }
  return "failed";
}

namespace {
SolveSummary solve_once(const Problem& problem, const Eigen::VectorXd& guess,
                        const SolverOptions& options);
}  // namespace

SolveSummary solve(const Problem& problem, const Eigen::VectorXd& guess,
                   const SolverOptions& options) {
  if (problem.scheme != Scheme::kTrapezoid || !options.euler_warm_start ||
      guess.size() != Layout{problem.nodes}.variables())
    return solve_once(problem, guess, options);
  Problem euler = problem;
  euler.scheme = Scheme::kEuler;
  double wall = 0.0, jacobian = 0.0;
  int evaluations = 0;
  // The Euler NLP from `start`, then the trapezoid from its optimum.
  const auto two_stages = [&](const Eigen::VectorXd& start) {
    const SolveSummary first = solve_once(euler, start, options);
    SolveSummary out = solve_once(problem, first.converged() ? first.x : guess, options);
    wall += first.wall_time + out.wall_time;
    jacobian += first.jacobian_time + out.jacobian_time;
    evaluations += first.jacobian_evaluations + out.jacobian_evaluations;
    out.warm_start_final_time = first.final_time;
    out.warm_start_iterations = first.iterations;
    return out;
  };
  SolveSummary out = two_stages(guess);
  if (!out.converged()) {
    // Second try: the Euler stage from the guess's controls integrated by the
    // Euler dynamics (4.20), which it then satisfies as the guess satisfied
    // the trapezoid's (measured: the zero-velocity preset converges so, to
    // T = 6.57 s, after the first try ended at T = 35 s).
    const Transcription t(euler);
    std::vector<Vec2> controls(std::size_t(problem.nodes) + 1);
    for (int k = 0; k <= problem.nodes; ++k)
      controls[std::size_t(k)] = node_control(guess, t.layout(), k);
    Eigen::VectorXd lower, upper;
    t.bounds(&lower, &upper);
    SolveSummary second = two_stages(t.forward(guess[0], controls).cwiseMax(lower).cwiseMin(upper));
    if (second.converged()) {
      out = std::move(second);
      out.warm_start_fallback = true;
    }
  }
  out.wall_time = wall;
  out.jacobian_time = jacobian;
  out.jacobian_evaluations = evaluations;
  return out;
}

namespace {
SolveSummary solve_once(const Problem& problem, const Eigen::VectorXd& guess,
                        const SolverOptions& options) {
  SolveSummary summary;
  const auto t0 = std::chrono::steady_clock::now();
  const Transcription transcription(problem);
  if (guess.size() != transcription.variables()) {
    summary.message = "guess has the wrong size";
    return summary;
  }
  std::lock_guard<std::mutex> lock(mumps_mutex());
  Ipopt::SmartPtr<MinTimeNlp> nlp =
      new MinTimeNlp(transcription, guess, options.finite_difference_jacobian);
  Ipopt::SmartPtr<Ipopt::IpoptApplication> app = IpoptApplicationFactory();
  app->Options()->SetIntegerValue("print_level", options.print_level);
  app->Options()->SetStringValue("sb", "yes");  // no banner
  app->Options()->SetStringValue("hessian_approximation", "limited-memory");
  app->Options()->SetIntegerValue("limited_memory_max_history", options.lbfgs_memory);
  app->Options()->SetIntegerValue("max_iter", options.max_iterations);
  app->Options()->SetNumericValue("tol", options.tolerance);
  app->Options()->SetNumericValue("constr_viol_tol", options.constraint_tolerance);
  app->Options()->SetNumericValue("max_cpu_time", options.max_wall_time);
  app->Options()->SetStringValue("mu_strategy", options.mu_strategy);
  app->Options()->SetNumericValue("mu_init", options.mu_init);
  Ipopt::ApplicationReturnStatus status = app->Initialize();
  if (status == Ipopt::Solve_Succeeded) status = app->OptimizeTNLP(nlp);
  summary.ipopt_status = int(status);
  summary.message = status_text(status);
  switch (status) {
    case Ipopt::Solve_Succeeded:
      summary.termination = SolveSummary::Termination::kConverged;
      break;
    case Ipopt::Solved_To_Acceptable_Level:
      summary.termination = SolveSummary::Termination::kAcceptable;
      break;
    case Ipopt::Maximum_Iterations_Exceeded:
    case Ipopt::Maximum_CpuTime_Exceeded:
      summary.termination = SolveSummary::Termination::kMaxIterations;
      break;
    case Ipopt::Infeasible_Problem_Detected:
      summary.termination = SolveSummary::Termination::kInfeasible;
      break;
    default:
      summary.termination = SolveSummary::Termination::kFailed;
  }
  if (Ipopt::SmartPtr<Ipopt::SolveStatistics> stats = app->Statistics(); Ipopt::IsValid(stats))
    summary.iterations = stats->IterationCount();
  summary.x = nlp->solution.size() ? nlp->solution : guess;
  summary.final_time = summary.x[0];
  summary.objective = transcription.objective(summary.x);
  Eigen::VectorXd g, glo, ghi;
  transcription.constraints(summary.x, &g);
  transcription.constraint_bounds(&glo, &ghi);
  summary.constraint_violation = (g - ghi).cwiseMax(glo - g).cwiseMax(0.0).maxCoeff();
  summary.jacobian_evaluations = nlp->jacobian_evaluations;
  summary.jacobian_time = nlp->jacobian_time;
  summary.wall_time = seconds_since(t0);
  return summary;
}
}  // namespace

}  // namespace marangoni::ocp
