// The pattern search on problems whose minimisers are known in closed form.
#include "marangoni/mpc/pattern_search.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "marangoni/kernels/parallel_for.h"

namespace marangoni::mpc {
namespace {

using Eigen::Vector2d;
using Eigen::VectorXd;

// A scalar function as a batch objective that records every batch.
struct Recorder {
  explicit Recorder(std::function<double(const VectorXd&)> fn) : f(std::move(fn)) {}
  std::function<double(const VectorXd&)> f;
  std::vector<std::vector<VectorXd>> batches;
  int evaluations = 0;
  BatchObjective objective() {
    return [this](std::span<const VectorXd> x, std::span<double> out) {
      batches.emplace_back(x.begin(), x.end());
      for (std::size_t i = 0; i < x.size(); ++i) out[i] = f(x[i]);
      evaluations += int(x.size());
    };
  }
};

VectorXd v2(double a, double b) { return Vector2d(a, b); }
const VectorXd kFree = v2(-1e300, -1e300), kFreeUp = v2(1e300, 1e300);

TEST(PatternSearch, BoundedQuadraticWithinTolX) {
  // f = 3 (x - 0.3)^2 + (y + 0.7)^2: for an axis-aligned quadratic a failed
  // poll at mesh D leaves |x_i - a_i| <= D / 2, and the search stops with the
  // last failed mesh below 2 tol_x.
  Recorder r{[](const VectorXd& x) { return 3 * std::pow(x[0] - 0.3, 2) + std::pow(x[1] + 0.7, 2); }};
  PatternSearchOptions o;
  o.tol_x = 1e-6;
  o.tol_mesh = 1e-9;
  o.tol_fun = 0.0;
  const auto s = pattern_search(r.objective(), v2(2.0, 2.0), v2(-5, -5), v2(5, 5), o);
  EXPECT_EQ(s.termination, PatternSearchSummary::Termination::kStepTolerance);
  EXPECT_NEAR(s.x[0], 0.3, o.tol_x);
  EXPECT_NEAR(s.x[1], -0.7, o.tol_x);
  EXPECT_EQ(s.function_evaluations, r.evaluations);
  EXPECT_EQ(s.objective_calls, int(r.batches.size()));
}

TEST(PatternSearch, Rosenbrock) {
  // Minimum 0 at (1, 1); the classic start (-1.2, 1).
  Recorder r{[](const VectorXd& x) {
    return 100 * std::pow(x[1] - x[0] * x[0], 2) + std::pow(1 - x[0], 2);
  }};
  PatternSearchOptions o;
  o.tol_x = 1e-9;
  o.tol_mesh = 1e-10;
  o.tol_fun = 0.0;
  o.max_iterations = 100000;
  o.max_function_evaluations = 200000;
  o.complete_poll = true;
  const auto s = pattern_search(r.objective(), v2(-1.2, 1.0), v2(-2, -2), v2(2, 2), o);
  EXPECT_TRUE(s.converged()) << s.message;
  EXPECT_NEAR(s.x[0], 1.0, 1e-3);
  EXPECT_NEAR(s.x[1], 1.0, 2e-3);
  EXPECT_LT(s.f, 1e-6);
}

TEST(PatternSearch, MinimumOnABound) {
  // f = (x - 3)^2 + (y + 0.5)^2 on [-1, 1]^2: the minimiser (1, -0.5) lies on
  // the face x = 1, reached exactly by projection.
  Recorder r{[](const VectorXd& x) { return std::pow(x[0] - 3, 2) + std::pow(x[1] + 0.5, 2); }};
  PatternSearchOptions o;
  o.tol_x = 1e-7;
  o.tol_mesh = 1e-9;
  o.tol_fun = 0.0;
  o.initial_mesh_size = 0.3;
  const auto s = pattern_search(r.objective(), v2(0.0, 0.9), v2(-1, -1), v2(1, 1), o);
  EXPECT_TRUE(s.converged());
  EXPECT_EQ(s.x[0], 1.0);
  EXPECT_NEAR(s.x[1], -0.5, o.tol_x);
  for (const auto& b : r.batches)
    for (const auto& x : b) EXPECT_TRUE((x.array() >= -1).all() && (x.array() <= 1).all());
}

TEST(PatternSearch, NeverExceedsMaxFunEvals) {
  for (int budget : {1, 2, 7, 37, 200}) {
    Recorder r{[](const VectorXd& x) { return std::pow(x[0] - 50, 2) + std::pow(x[1] - 20, 2); }};
    PatternSearchOptions o;
    o.max_function_evaluations = budget;
    o.complete_poll = budget % 2 == 0;
    o.search_method = SearchMethod::kLargerPattern;
    const auto s = pattern_search(r.objective(), v2(0, 0), kFree, kFreeUp, o);
    EXPECT_LE(r.evaluations, budget);
    EXPECT_EQ(s.function_evaluations, r.evaluations);
    EXPECT_EQ(s.termination, PatternSearchSummary::Termination::kMaxFunctionEvaluations);
  }
}

TEST(PatternSearch, PollOrderAsDocumented) {
  Recorder r{[](const VectorXd& x) { return x.squaredNorm(); }};
  PatternSearchOptions o;
  o.initial_mesh_size = 0.5;
  o.max_iterations = 1;
  pattern_search(r.objective(), v2(1, 2), kFree, kFreeUp, o);
  ASSERT_EQ(r.batches.size(), 2u);  // the start, then one poll
  const std::vector<VectorXd> gps2n{v2(1.5, 2), v2(1, 2.5), v2(0.5, 2), v2(1, 1.5)};
  EXPECT_EQ(r.batches[1], gps2n);

  Recorder q{[](const VectorXd& x) { return x.squaredNorm(); }};
  o.poll_method = PollMethod::kGpsPositiveBasisNp1;
  pattern_search(q.objective(), v2(1, 2), kFree, kFreeUp, o);
  const std::vector<VectorXd> np1{v2(1.5, 2), v2(1, 2.5), v2(0.5, 1.5)};
  EXPECT_EQ(q.batches[1], np1);
}

TEST(PatternSearch, CompleteAndIncompletePoll) {
  // From (0, 0) at mesh 1, +e2 improves a little and -e1 a lot: an incomplete
  // poll takes +e2 (first in poll order), a complete one -e1 (the best).
  auto f = [](const VectorXd& x) { return std::pow(x[0] + 3, 2) + std::pow(x[1] - 0.6, 2) - 9.0 * (x[0] < -0.5); };
  for (bool complete : {false, true}) {
    Recorder r{f};
    PatternSearchOptions o;
    o.complete_poll = complete;
    o.max_iterations = 1;
    const auto s = pattern_search(r.objective(), v2(0, 0), kFree, kFreeUp, o);
    EXPECT_EQ(s.x, complete ? v2(-1, 0) : v2(0, 1)) << complete;
  }
  // max_batch = 1: the incomplete poll stops evaluating at the first improvement.
  Recorder r{f};
  PatternSearchOptions o;
  o.max_batch = 1;
  o.max_iterations = 1;
  const auto s = pattern_search(r.objective(), v2(0, 0), kFree, kFreeUp, o);
  EXPECT_EQ(s.x, v2(0, 1));
  EXPECT_EQ(r.evaluations, 1 + 2);  // the start, +e1 (worse), +e2 (better)
}

TEST(PatternSearch, BatchSizeDoesNotChangeTheIterates) {
  // An incomplete poll accepts the first improvement in poll order whether the
  // poll is one batch or one point per batch: same iterates, fewer evaluations.
  auto f = [](const VectorXd& x) { return std::pow(x[0] - 1.234, 2) + 2 * std::pow(x[1] + 0.5, 2) + x[0] * x[1]; };
  Recorder whole{f}, single{f};
  PatternSearchOptions o;
  o.tol_x = 1e-8;
  const auto a = pattern_search(whole.objective(), v2(3, 3), v2(-4, -4), v2(4, 4), o);
  o.max_batch = 1;
  const auto b = pattern_search(single.objective(), v2(3, 3), v2(-4, -4), v2(4, 4), o);
  EXPECT_EQ(a.x, b.x);
  EXPECT_EQ(a.iterations, b.iterations);
  EXPECT_LT(b.function_evaluations, a.function_evaluations);
}

TEST(PatternSearch, SameResultWithOneAndTwoThreads) {
  // A batch objective split over threads (as the MPC's is): bit-identical.
  auto run = [](int threads) {
    BatchObjective obj = [threads](std::span<const VectorXd> x, std::span<double> out) {
      kernels::ParallelFor(x.size(), 1, threads, [&](std::size_t, std::size_t b, std::size_t e) {
        for (std::size_t i = b; i < e; ++i)
          out[i] = std::sin(3 * x[i][0]) * std::cos(2 * x[i][1]) + 0.1 * x[i].squaredNorm();
      });
    };
    PatternSearchOptions o;
    o.complete_poll = true;
    o.search_method = SearchMethod::kLatinHypercube;
    o.search_first_iteration_only = true;
    return pattern_search(obj, v2(1, 1), v2(-3, -3), v2(3, 3), o);
  };
  const auto one = run(1), two = run(2);
  EXPECT_EQ(one.x, two.x);
  EXPECT_EQ(one.f, two.f);
  EXPECT_EQ(one.function_evaluations, two.function_evaluations);
}

TEST(PatternSearch, CacheSkipsRevisitedPoints) {
  auto f = [](const VectorXd& x) { return std::pow(x[0] - 0.77, 2) + std::pow(x[1] - 0.1, 2); };
  Recorder plain{f}, cached{f};
  PatternSearchOptions o;
  o.tol_x = 1e-6;
  const auto a = pattern_search(plain.objective(), v2(0, 0), kFree, kFreeUp, o);
  o.cache = true;
  o.cache_tolerance = 1e-12;
  const auto b = pattern_search(cached.objective(), v2(0, 0), kFree, kFreeUp, o);
  EXPECT_EQ(a.x, b.x);
  EXPECT_GT(b.cache_hits, 0);
  EXPECT_EQ(b.function_evaluations + b.cache_hits, a.function_evaluations);
}

TEST(PatternSearch, SearchEscapesALocalMinimum) {
  // Two basins: a shallow one at (-2, 0) around the start, the global one at (2, 1).
  auto f = [](const VectorXd& x) {
    return -std::exp(-(x - v2(-2, 0)).squaredNorm()) - 2 * std::exp(-(x - v2(2, 1)).squaredNorm());
  };
  Recorder poll_only{f}, lhs{f};
  PatternSearchOptions o;
  o.initial_mesh_size = 0.25;
  o.tol_x = 1e-6;
  const auto a = pattern_search(poll_only.objective(), v2(-2.2, 0.1), v2(-4, -4), v2(4, 4), o);
  EXPECT_NEAR(a.x[0], -2.0, 1e-2);
  o.search_method = SearchMethod::kLatinHypercube;
  o.search_points = 40;
  o.search_first_iteration_only = true;
  const auto b = pattern_search(lhs.objective(), v2(-2.2, 0.1), v2(-4, -4), v2(4, 4), o);
  EXPECT_NEAR(b.x[0], 2.0, 1e-4);
  EXPECT_NEAR(b.x[1], 1.0, 1e-4);
  EXPECT_EQ(b.successful_searches, 1);
}

TEST(PatternSearch, WarmStartPicksTheBestStart) {
  Recorder r{[](const VectorXd& x) { return (x - v2(5, 5)).squaredNorm(); }};
  PatternSearchOptions o;
  o.max_iterations = 1;
  const std::vector<VectorXd> starts{v2(4.9, 5.0), v2(-3, 0)};
  const auto s = pattern_search(r.objective(), v2(0, 0), kFree, kFreeUp, o, starts);
  EXPECT_EQ(r.batches[0].size(), 3u);  // x0 and both starts in one batch
  EXPECT_NEAR((s.x - v2(5, 5)).norm(), 0.1, 1e-12);
}

TEST(PatternSearch, RejectsBadInput) {
  Recorder r{[](const VectorXd& x) { return x.squaredNorm(); }};
  PatternSearchOptions o;
  EXPECT_EQ(pattern_search(r.objective(), v2(0, 0), v2(1, 1), v2(0, 0), o).termination,
            PatternSearchSummary::Termination::kInvalidInput);
  o.mesh_contraction = 1.5;
  EXPECT_EQ(pattern_search(r.objective(), v2(0, 0), kFree, kFreeUp, o).termination,
            PatternSearchSummary::Termination::kInvalidInput);
  EXPECT_EQ(r.evaluations, 0);
}

}  // namespace
}  // namespace marangoni::mpc

namespace marangoni::mpc {
namespace {

// A simulated clock: every evaluation costs `per_point` seconds and every
// objective call `per_call` more; no wall clock is read.
struct SimulatedClock {
  double now = 0.0, per_point = 0.37e-3, per_call = 0.1e-3;
};

TEST(PatternSearch, AnytimeStopHonoursTheDeadline) {
  // Rosenbrock from far away with a budget it cannot finish in 5 ms of
  // simulated time: the search must stop by the deadline (to 1 ms) with the
  // best point it evaluated.
  SimulatedClock clock;
  double best_seen = std::numeric_limits<double>::infinity();
  const BatchObjective objective = [&](std::span<const VectorXd> x, std::span<double> f) {
    clock.now += clock.per_call;
    for (std::size_t i = 0; i < x.size(); ++i) {
      f[i] = 100 * std::pow(x[i][1] - x[i][0] * x[i][0], 2) + std::pow(1 - x[i][0], 2);
      best_seen = std::min(best_seen, f[i]);
      clock.now += clock.per_point;
    }
  };
  PatternSearchOptions o;
  o.complete_poll = true;
  o.tol_mesh = 0.0;
  o.tol_x = 0.0;
  o.tol_fun = 0.0;
  o.max_function_evaluations = 100000;
  o.clock = [&clock] { return clock.now; };
  o.deadline = 5e-3;
  const auto s = pattern_search(objective, v2(-1.9, 2.5), v2(-5, -5), v2(5, 5), o);
  EXPECT_EQ(s.termination, PatternSearchSummary::Termination::kDeadline);
  EXPECT_TRUE(s.deadline_hit);
  EXPECT_LE(clock.now, o.deadline + 1e-3);
  // It used the time: within one batch (4 points and a call) of the deadline.
  EXPECT_GT(clock.now, o.deadline - 4 * clock.per_point - clock.per_call);
  EXPECT_EQ(s.f, best_seen);
  EXPECT_GT(s.function_evaluations, 5);
}

TEST(PatternSearch, DeadlineAlreadyPastStillGivesAnIncumbent) {
  SimulatedClock clock;
  clock.now = 1.0;
  Recorder r{[](const VectorXd& x) { return x.squaredNorm(); }};
  PatternSearchOptions o;
  o.clock = [&clock] { return clock.now; };
  o.deadline = 0.5;
  const std::vector<VectorXd> starts{v2(0.5, 0.5)};
  const auto s = pattern_search(r.objective(), v2(2, 2), v2(-5, -5), v2(5, 5), o, starts);
  EXPECT_EQ(s.termination, PatternSearchSummary::Termination::kDeadline);
  EXPECT_EQ(r.evaluations, 2);  // the start points only
  EXPECT_EQ(s.f, 0.5);
}

TEST(PatternSearch, KnownEvaluationTimeSizesTheFirstBatch) {
  // With 1 ms per point known beforehand and 2.5 ms left, a poll of 4 is cut to 2.
  SimulatedClock clock;
  clock.per_point = 1e-3;
  clock.per_call = 0.0;
  std::vector<std::size_t> sizes;
  const BatchObjective objective = [&](std::span<const VectorXd> x, std::span<double> f) {
    sizes.push_back(x.size());
    for (std::size_t i = 0; i < x.size(); ++i) {
      f[i] = std::pow(x[i][0] - 3, 2) + std::pow(x[i][1] - 3, 2);
      clock.now += clock.per_point;
    }
  };
  PatternSearchOptions o;
  o.complete_poll = true;
  o.clock = [&clock] { return clock.now; };
  o.deadline = 3.5e-3;
  o.evaluation_seconds = 1e-3;
  pattern_search(objective, v2(0, 0), v2(-5, -5), v2(5, 5), o);
  ASSERT_GE(sizes.size(), 2u);
  EXPECT_EQ(sizes[0], 1u);  // x0
  EXPECT_EQ(sizes[1], 2u);  // 2.5 ms left: two of the four poll points
  EXPECT_LE(clock.now, o.deadline + 1e-12);
}

}  // namespace
}  // namespace marangoni::mpc
