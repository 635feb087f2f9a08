// Generalised pattern search (GPS) for bound-constrained minimisation, the
// derivative-free optimiser of the seed's MPC (§4.4.1, §4.5.1, Tab. 4.7),
// replacing MATLAB's `patternsearch` (no NOMAD in Debian). Options carry
// MATLAB's names where they mean the same thing.
//
// Every iteration evaluates its trial points as one batch: the objective
// receives all of a poll (and of a search) at once, so that it can spread them
// over SIMD lanes, threads or a GPU. The algorithm never depends on the order
// or grouping in which a batch is evaluated, so a deterministic objective
// gives the same result with any number of threads.
//
// Iteration k with incumbent x_k, f_k and mesh size Delta_k:
//   1. Search (optional): a larger pattern around x_k or a Latin-hypercube
//      sample of the box; if some point improves f_k, it is accepted and the
//      poll is skipped (MATLAB's semantics).
//   2. Poll: P_k = { proj(x_k + Delta_k s_i d_i) }, d_i from the positive basis
//      (2N: +e_1..+e_N, -e_1..-e_N; N+1: +e_1..+e_N, -(e_1+..+e_N)), s_i the
//      per-variable scale, proj the projection onto [lower, upper].
//   3. Success: x_{k+1} = the accepted point, Delta_{k+1} = expansion Delta_k;
//      failure: Delta_{k+1} = contraction Delta_k.
// "Improves" means f < f_k strictly. An incomplete poll (search) accepts the
// first improving point in poll order; a complete one the best (the first of
// equal bests).
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <limits>
#include <span>
#include <string>
#include <vector>

namespace marangoni::mpc {

// f[i] = objective(x[i]) for every point of the batch (x.size() == f.size()).
using BatchObjective =
    std::function<void(std::span<const Eigen::VectorXd> x, std::span<double> f)>;

enum class PollMethod {
  kGpsPositiveBasis2N,   // 2N directions +-e_i (MATLAB "GPSPositiveBasis2N", the default)
  kGpsPositiveBasisNp1,  // N+1 directions e_i and -sum e_i ("GPSPositiveBasisNp1")
};

enum class PollOrder {
  kConsecutive,  // the basis order, every iteration (MATLAB "Consecutive")
  kSuccess,      // the last successful direction first, then the basis order ("Success")
};

enum class SearchMethod {
  kNone,
  // The 3^N - 1 points x + search_scale * Delta * (c_1 s_1, .., c_N s_N),
  // c_i in {-1, 0, 1}, not all zero: a larger pattern that includes diagonals.
  kLargerPattern,
  // search_points points of a Latin hypercube over the bounds (which must then be
  // finite), from a generator seeded with `seed`.
  kLatinHypercube,
};

struct PatternSearchOptions {
  PollMethod poll_method = PollMethod::kGpsPositiveBasis2N;
  PollOrder poll_order = PollOrder::kConsecutive;
  // false: accept the first improving point in poll order; true: the best.
  // Either way the whole poll is one batch unless max_batch limits it.
  bool complete_poll = false;
  SearchMethod search_method = SearchMethod::kNone;
  bool complete_search = false;
  double search_scale = 2.0;     // kLargerPattern: pattern size / mesh size
  int search_points = 0;         // kLatinHypercube: points per search (0: 15 N)
  bool search_first_iteration_only = false;
  std::uint64_t seed = 1;        // kLatinHypercube's generator
  // Points evaluated per objective call when a poll or search is incomplete
  // (0: all of them at once). With a small max_batch an incomplete poll stops
  // evaluating at the first batch that improves, saving evaluations; with 0 it
  // saves none but keeps one call per poll.
  int max_batch = 0;

  double initial_mesh_size = 1.0;  // Delta_0 ("InitialMeshSize")
  double mesh_expansion = 2.0;     // after a success ("MeshExpansion")
  double mesh_contraction = 0.5;   // after a failure ("MeshContraction")
  double max_mesh_size = std::numeric_limits<double>::infinity();  // ("MaxMeshSize")
  // Per-variable scale s_i of the poll directions (empty: all 1).
  Eigen::VectorXd scale;

  // Stop when Delta_k < tol_mesh ("TolMesh" / "MeshTolerance").
  double tol_mesh = 1e-6;
  // Stop when Delta_k < tol_x and |x_k - x_{k-1}| < tol_x ("TolX" / "StepTolerance").
  double tol_x = 1e-6;
  // Stop when Delta_k < tol_fun and |f_k - f_{k-1}| < tol_fun ("TolFun").
  double tol_fun = 1e-6;
  int max_iterations = 0;        // "MaxIter" (0: 100 N)
  int max_function_evaluations = 0;  // "MaxFunEvals" (0: 2000 N); never exceeded
  // Remember every evaluated point; a trial point within cache_tolerance (max
  // norm) of a remembered one takes its value without an evaluation ("Cache").
  bool cache = false;
  double cache_tolerance = std::numeric_limits<double>::epsilon();  // ("CacheTol")

  // Anytime stop. `clock` returns seconds on any fixed origin (the MPC passes
  // the wall clock, tests a simulated one); the search ends with the best point
  // so far (kDeadline) once clock() >= deadline, and never starts a batch that
  // is predicted to end after it: the time per evaluation of the calls so far
  // (their slowest rate, batch overhead included) sizes the next batch, which
  // is cut to the points that fit. The first call (the start points) is always
  // made (at least x0 when evaluation_seconds is known). Without a clock there
  // is no deadline.
  std::function<double()> clock;
  double deadline = std::numeric_limits<double>::infinity();
  // A known time per evaluation (s; e.g. measured by an earlier stage of the
  // same solve), used to size batches before this search has timed its own.
  double evaluation_seconds = 0.0;
};

struct PatternSearchSummary {
  enum class Termination {
    kMeshTolerance,
    kStepTolerance,
    kFunctionTolerance,
    kMaxIterations,
    kMaxFunctionEvaluations,
    kInvalidInput,
    kDeadline,  // options.deadline reached (anytime stop): the best point so far
  };
  Termination termination = Termination::kInvalidInput;
  std::string message;
  Eigen::VectorXd x;            // the best point found
  double f = std::numeric_limits<double>::infinity();
  int iterations = 0;
  int function_evaluations = 0;  // objective values computed (the start point included)
  int objective_calls = 0;       // batches
  int cache_hits = 0;
  int successful_polls = 0;
  int successful_searches = 0;
  bool deadline_hit = false;    // a batch was cut or skipped for the deadline
  double mesh_size = 0.0;       // Delta at the end
  bool converged() const {
    return termination == Termination::kMeshTolerance ||
           termination == Termination::kStepTolerance ||
           termination == Termination::kFunctionTolerance;
  }
};

// Minimises the objective over lower <= x <= upper (components may be
// infinite) from x0 (projected onto the bounds). `starts` are further
// candidates evaluated in the first batch with x0 (e.g. a warm start from the
// previous MPC solve); the best of them is the first incumbent.
PatternSearchSummary pattern_search(const BatchObjective& objective, const Eigen::VectorXd& x0,
                                    const Eigen::VectorXd& lower, const Eigen::VectorXd& upper,
                                    const PatternSearchOptions& options,
                                    std::span<const Eigen::VectorXd> starts = {});

const char* to_string(PatternSearchSummary::Termination termination);

}  // namespace marangoni::mpc
