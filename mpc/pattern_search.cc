#include "marangoni/mpc/pattern_search.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <random>

namespace marangoni::mpc {
namespace {

using Eigen::VectorXd;
using Termination = PatternSearchSummary::Termination;

// The positive basis, in MATLAB's order.
std::vector<VectorXd> poll_basis(PollMethod method, Eigen::Index n) {
  std::vector<VectorXd> d;
  for (Eigen::Index i = 0; i < n; ++i) d.push_back(VectorXd::Unit(n, i));
  if (method == PollMethod::kGpsPositiveBasis2N) {
    for (Eigen::Index i = 0; i < n; ++i) d.push_back(-VectorXd::Unit(n, i));
  } else {
    d.push_back(-VectorXd::Ones(n));
  }
  return d;
}

// The objective with the evaluation budget, the cache and the counters.
class Evaluator {
 public:
  Evaluator(const BatchObjective& objective, const PatternSearchOptions& options, int budget,
            PatternSearchSummary* summary)
      : objective_(objective), options_(options), budget_(budget), summary_(summary),
        seconds_per_evaluation_(std::max(0.0, options.evaluation_seconds)) {}

  int remaining() const {
    return summary_->deadline_hit ? 0 : budget_ - summary_->function_evaluations;
  }

  // How many of `wanted` evaluations fit before the deadline (all without a
  // clock or before the first timed call; at least one for the first call).
  int fitting(int wanted) {
    if (!options_.clock || !std::isfinite(options_.deadline)) return wanted;
    const double left = options_.deadline - options_.clock();
    if (summary_->objective_calls == 0 && seconds_per_evaluation_ <= 0.0) {
      if (left <= 0.0) summary_->deadline_hit = true;
      return wanted;  // the start points: an incumbent is needed
    }
    if (left <= 0.0) {
      summary_->deadline_hit = true;
      return summary_->objective_calls == 0 ? 1 : 0;
    }
    const double fit = std::floor(left / seconds_per_evaluation_);
    if (fit < double(wanted)) {
      summary_->deadline_hit = true;
      return int(std::max(summary_->objective_calls == 0 ? 1.0 : 0.0, fit));
    }
    return wanted;
  }

  // Values of `points` (NaN where the budget ran out), one objective call for
  // the points that are neither cached nor duplicates of each other.
  std::vector<double> evaluate(const std::vector<VectorXd>& points) {
    std::vector<double> f(points.size(), std::numeric_limits<double>::quiet_NaN());
    std::vector<VectorXd> to_evaluate;
    std::vector<std::size_t> where;
    for (std::size_t i = 0; i < points.size(); ++i) {
      if (options_.cache) {
        if (const double* hit = lookup(points[i])) {
          f[i] = *hit;
          ++summary_->cache_hits;
          continue;
        }
      }
      if (int(to_evaluate.size()) >= remaining()) continue;
      to_evaluate.push_back(points[i]);
      where.push_back(i);
    }
    if (!to_evaluate.empty()) {
      const int fit = fitting(int(to_evaluate.size()));
      to_evaluate.resize(std::size_t(fit));
      where.resize(std::size_t(fit));
    }
    if (!to_evaluate.empty()) {
      std::vector<double> values(to_evaluate.size(), std::numeric_limits<double>::quiet_NaN());
      const double before = options_.clock ? options_.clock() : 0.0;
      objective_(to_evaluate, values);
      if (options_.clock) {
        // The slowest rate seen: a batch's fixed overhead is charged to its points.
        const double rate = (options_.clock() - before) / double(to_evaluate.size());
        seconds_per_evaluation_ = std::max(seconds_per_evaluation_, rate);
      }
      ++summary_->objective_calls;
      summary_->function_evaluations += int(to_evaluate.size());
      for (std::size_t j = 0; j < to_evaluate.size(); ++j) {
        // A NaN objective value (a failed evaluation) never improves.
        const double v = std::isnan(values[j]) ? std::numeric_limits<double>::infinity() : values[j];
        f[where[j]] = v;
        if (options_.cache) cache_.push_back({to_evaluate[j], v});
      }
    }
    return f;
  }

 private:
  const double* lookup(const VectorXd& x) const {
    for (const auto& [point, value] : cache_)
      if ((point - x).lpNorm<Eigen::Infinity>() <= options_.cache_tolerance) return &value;
    return nullptr;
  }
  const BatchObjective& objective_;
  const PatternSearchOptions& options_;
  int budget_;
  PatternSearchSummary* summary_;
  double seconds_per_evaluation_ = 0.0;
  std::vector<std::pair<VectorXd, double>> cache_;
};

struct Trial {
  bool improved = false;
  std::size_t index = 0;  // into the trial points
  VectorXd x;
  double f = 0.0;
};

// Evaluates `points` (in order, in batches of options.max_batch for an
// incomplete pass) and picks the first improving (incomplete) or the best
// (complete) point over f_best.
Trial try_points(Evaluator& evaluator, const std::vector<VectorXd>& points, double f_best,
                 bool complete, int max_batch) {
  Trial trial;
  const std::size_t batch = complete || max_batch <= 0 ? points.size() : std::size_t(max_batch);
  for (std::size_t begin = 0; begin < points.size() && evaluator.remaining() > 0; begin += batch) {
    const std::size_t end = std::min(points.size(), begin + batch);
    const std::vector<VectorXd> chunk(points.begin() + std::ptrdiff_t(begin),
                                      points.begin() + std::ptrdiff_t(end));
    const std::vector<double> f = evaluator.evaluate(chunk);
    for (std::size_t i = 0; i < chunk.size(); ++i) {
      if (std::isnan(f[i])) continue;  // not evaluated: over budget
      const double best = trial.improved ? trial.f : f_best;
      if (f[i] < best) {
        trial = {true, begin + i, chunk[i], f[i]};
        if (!complete) return trial;
      }
    }
  }
  return trial;
}

VectorXd project(const VectorXd& x, const VectorXd& lower, const VectorXd& upper) {
  return x.cwiseMax(lower).cwiseMin(upper);
}

// Trial points around x, projected onto the bounds; the ones that the
// projection maps back onto x (a face of the box) are dropped. `dirs` gets
// each kept point's direction index.
std::vector<VectorXd> pattern_points(const VectorXd& x, const std::vector<VectorXd>& directions,
                                     const std::vector<std::size_t>& order, double step,
                                     const VectorXd& scale, const VectorXd& lower,
                                     const VectorXd& upper, std::vector<std::size_t>* dirs) {
  std::vector<VectorXd> points;
  dirs->clear();
  for (std::size_t i : order) {
    VectorXd p = project(x + step * directions[i].cwiseProduct(scale), lower, upper);
    if (p == x) continue;
    points.push_back(std::move(p));
    dirs->push_back(i);
  }
  return points;
}

std::vector<VectorXd> larger_pattern(Eigen::Index n) {
  // All c in {-1, 0, 1}^n except 0, in lexicographic order.
  std::vector<VectorXd> d;
  const long total = long(std::pow(3.0, double(n)));
  for (long code = 0; code < total; ++code) {
    VectorXd c(n);
    long rest = code;
    for (Eigen::Index i = 0; i < n; ++i, rest /= 3) c[i] = double(rest % 3) - 1.0;
    if (c.isZero()) continue;
    d.push_back(c);
  }
  return d;
}

std::vector<VectorXd> latin_hypercube(int count, const VectorXd& lower, const VectorXd& upper,
                                      std::mt19937_64& rng) {
  const Eigen::Index n = lower.size();
  std::vector<VectorXd> points(static_cast<std::size_t>(count), VectorXd(n));
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<int> strata(static_cast<std::size_t>(count));
  for (Eigen::Index i = 0; i < n; ++i) {
    std::iota(strata.begin(), strata.end(), 0);
    std::shuffle(strata.begin(), strata.end(), rng);
    for (int c = 0; c < count; ++c) {
      const double u = (strata[std::size_t(c)] + unit(rng)) / count;
      points[std::size_t(c)][i] = lower[i] + u * (upper[i] - lower[i]);
    }
  }
  return points;
}

}  // namespace

const char* to_string(PatternSearchSummary::Termination t) {
  switch (t) {
    case Termination::kMeshTolerance: return "mesh size below tol_mesh";
    case Termination::kStepTolerance: return "mesh size and step below tol_x";
    case Termination::kFunctionTolerance: return "mesh size and change of f below tol_fun";
    case Termination::kMaxIterations: return "max_iterations reached";
    case Termination::kMaxFunctionEvaluations: return "max_function_evaluations reached";
    case Termination::kInvalidInput: return "invalid input";
    case Termination::kDeadline: return "deadline reached (best point so far)";
  }
  return "?";
}

PatternSearchSummary pattern_search(const BatchObjective& objective, const VectorXd& x0,
                                    const VectorXd& lower, const VectorXd& upper,
                                    const PatternSearchOptions& options,
                                    std::span<const VectorXd> starts) {
  PatternSearchSummary summary;
  const Eigen::Index n = x0.size();
  auto invalid = [&](const char* why) {
    summary.termination = Termination::kInvalidInput;
    summary.message = why;
    summary.x = x0;
    return summary;
  };
  if (n == 0) return invalid("x0 is empty");
  if (lower.size() != n || upper.size() != n) return invalid("bounds and x0 differ in size");
  if ((lower.array() > upper.array()).any()) return invalid("a lower bound exceeds its upper bound");
  if (!(options.initial_mesh_size > 0.0) || !(options.mesh_expansion >= 1.0) ||
      !(options.mesh_contraction > 0.0 && options.mesh_contraction < 1.0))
    return invalid("mesh sizes: need initial_mesh_size > 0, expansion >= 1, 0 < contraction < 1");
  const VectorXd scale = options.scale.size() == n ? options.scale : VectorXd::Ones(n);
  if (!(scale.array() > 0.0).all()) return invalid("scale must be positive");
  if (options.search_method == SearchMethod::kLatinHypercube && !(lower.allFinite() && upper.allFinite()))
    return invalid("a Latin-hypercube search needs finite bounds");

  const int max_iterations = options.max_iterations > 0 ? options.max_iterations : int(100 * n);
  const int budget =
      options.max_function_evaluations > 0 ? options.max_function_evaluations : int(2000 * n);
  Evaluator evaluator(objective, options, budget, &summary);
  std::mt19937_64 rng(options.seed);

  // The first incumbent: the best of x0 and the extra starts.
  std::vector<VectorXd> first{project(x0, lower, upper)};
  for (const VectorXd& s : starts)
    if (s.size() == n) first.push_back(project(s, lower, upper));
  const std::vector<double> f0 = evaluator.evaluate(first);
  VectorXd x = first[0];
  double f = f0[0];
  for (std::size_t i = 1; i < first.size(); ++i)
    if (!std::isnan(f0[i]) && f0[i] < f) {
      x = first[i];
      f = f0[i];
    }
  summary.x = x;
  summary.f = f;

  const std::vector<VectorXd> basis = poll_basis(options.poll_method, n);
  const std::vector<VectorXd> wide = larger_pattern(n);
  std::vector<std::size_t> order(basis.size());
  std::iota(order.begin(), order.end(), 0);
  std::vector<std::size_t> wide_order(wide.size());
  std::iota(wide_order.begin(), wide_order.end(), 0);

  // A trial's improvement becomes the incumbent.
  auto accept = [&x, &f](const Trial& t, int* successes) {
    if (!t.improved) return false;
    x = t.x;
    f = t.f;
    ++*successes;
    return true;
  };

  double mesh = std::min(options.initial_mesh_size, options.max_mesh_size);
  summary.termination = Termination::kMaxIterations;
  auto out_of_evaluations = [&summary] {
    return summary.deadline_hit ? Termination::kDeadline : Termination::kMaxFunctionEvaluations;
  };
  for (int it = 0; it < max_iterations; ++it) {
    if (evaluator.remaining() <= 0) {
      summary.termination = out_of_evaluations();
      break;
    }
    const VectorXd x_before = x;
    const double f_before = f;
    bool success = false;

    // 1. Search.
    if (options.search_method != SearchMethod::kNone &&
        (!options.search_first_iteration_only || it == 0)) {
      std::vector<VectorXd> points;
      if (options.search_method == SearchMethod::kLargerPattern) {
        std::vector<std::size_t> unused;
        points = pattern_points(x, wide, wide_order, options.search_scale * mesh, scale, lower,
                                upper, &unused);
      } else {
        const int count = options.search_points > 0 ? options.search_points : int(15 * n);
        points = latin_hypercube(count, lower, upper, rng);
      }
      success = accept(try_points(evaluator, points, f, options.complete_search, options.max_batch),
                       &summary.successful_searches);
    }

    // 2. Poll.
    if (!success && evaluator.remaining() > 0) {
      std::vector<std::size_t> dirs;
      const std::vector<VectorXd> points =
          pattern_points(x, basis, order, mesh, scale, lower, upper, &dirs);
      const Trial t = try_points(evaluator, points, f, options.complete_poll, options.max_batch);
      success = accept(t, &summary.successful_polls);
      if (success && options.poll_order == PollOrder::kSuccess) {
        // The successful direction first, then the basis order.
        const std::size_t d = dirs[t.index];
        order.erase(std::find(order.begin(), order.end(), d));
        std::sort(order.begin(), order.end());
        order.insert(order.begin(), d);
      }
    }

    // 3. Mesh update.
    mesh = success ? std::min(mesh * options.mesh_expansion, options.max_mesh_size)
                   : mesh * options.mesh_contraction;
    summary.iterations = it + 1;
    summary.x = x;
    summary.f = f;

    const double step = (x - x_before).norm();
    if (mesh < options.tol_mesh) {
      summary.termination = Termination::kMeshTolerance;
      break;
    }
    if (mesh < options.tol_x && step < options.tol_x) {
      summary.termination = Termination::kStepTolerance;
      break;
    }
    if (mesh < options.tol_fun && std::abs(f - f_before) < options.tol_fun) {
      summary.termination = Termination::kFunctionTolerance;
      break;
    }
    if (evaluator.remaining() <= 0) {
      summary.termination = out_of_evaluations();
      break;
    }
  }
  summary.mesh_size = mesh;
  summary.message = to_string(summary.termination);
  return summary;
}

}  // namespace marangoni::mpc
