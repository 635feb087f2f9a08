// ThreadChooser's decisions on fed timings (no clock), and ParallelFor's
// cover of [0, n) with any thread count. The expected sequences are worked
// out by hand from the rules in parallel_for.h; the timings are dyadic so
// that every sum is exact.
#include <gtest/gtest.h>

#include <atomic>
#include <vector>

#include "marangoni/kernels/parallel_for.h"

namespace {

using marangoni::kernels::ParallelFor;
using marangoni::kernels::ThreadChooser;
using marangoni::kernels::ThreadChooserOptions;

ThreadChooserOptions two_threads() {
  ThreadChooserOptions o;
  o.max_threads = 2;
  o.explore_fraction = 0.25;
  o.min_explore_interval = 8;
  return o;
}

// Runs `batches` batches of `work` through the chooser, each taking
// seconds_per_work[threads] * work; returns the thread counts used.
std::vector<int> run(ThreadChooser& chooser, int batches, double work,
                     const std::vector<double>& seconds_per_work) {
  std::vector<int> used;
  for (int b = 0; b < batches; ++b) {
    const int t = chooser.threads_for(work);
    chooser.record(t, work, seconds_per_work[std::size_t(t)] * work);
    used.push_back(t);
  }
  return used;
}

TEST(ThreadChooser, CandidatesArePowersOfTwoAndTheMaximum) {
  ThreadChooserOptions o;
  o.max_threads = 6;
  EXPECT_EQ(ThreadChooser(o).candidates(), (std::vector<int>{1, 2, 4, 6}));
  o.max_threads = 4;
  EXPECT_EQ(ThreadChooser(o).candidates(), (std::vector<int>{1, 2, 4}));
  o.max_threads = 0;
  EXPECT_EQ(ThreadChooser(o).candidates(), (std::vector<int>{1}));
}

TEST(ThreadChooser, OneThreadOnlyAlwaysChoosesOne) {
  ThreadChooser chooser;  // max_threads = 1
  EXPECT_EQ(run(chooser, 20, 4.0, {0.0, 1.0}), std::vector<int>(20, 1));
}

TEST(ThreadChooser, TriesEachCountOnceFewestFirst) {
  ThreadChooser chooser(two_threads());
  EXPECT_EQ(chooser.best(), 1);
  EXPECT_EQ(chooser.threads_for(1.0), 1);
  chooser.record(1, 1.0, 1.0);
  EXPECT_EQ(chooser.threads_for(1.0), 2);
  chooser.record(2, 1.0, 0.5);
  EXPECT_EQ(chooser.seconds_per_work(1), 1.0);
  EXPECT_EQ(chooser.seconds_per_work(2), 0.5);
  EXPECT_EQ(chooser.best(), 2);
}

TEST(ThreadChooser, TenTimesSlowerTwoThreadsChoosesOne) {
  ThreadChooser chooser(two_threads());
  const std::vector<int> used = run(chooser, 6, 1.0, {0.0, 1.0, 10.0});
  EXPECT_EQ(used, (std::vector<int>{1, 2, 1, 1, 1, 1}));
  EXPECT_EQ(chooser.best(), 1);
}

TEST(ThreadChooser, TwiceFasterTwoThreadsChoosesTwo) {
  ThreadChooser chooser(two_threads());
  const std::vector<int> used = run(chooser, 6, 1.0, {0.0, 1.0, 0.5});
  EXPECT_EQ(used, (std::vector<int>{1, 2, 2, 2, 2, 2}));
}

TEST(ThreadChooser, EqualCostsOrWithinTheMarginKeepOneThread) {
  for (double r2 : {1.0, 0.9375}) {  // 0.9375 > (1 - 0.1) * 1
    ThreadChooser chooser(two_threads());
    run(chooser, 2, 1.0, {0.0, 1.0, r2});
    EXPECT_EQ(chooser.best(), 1) << r2;
  }
  ThreadChooser chooser(two_threads());
  run(chooser, 2, 1.0, {0.0, 1.0, 0.875});  // < 0.9: more than the margin faster
  EXPECT_EQ(chooser.best(), 2);
}

TEST(ThreadChooser, ReExploresOnceTheCreditCoversTheExtraCost) {
  // r_1 = 1, r_2 = 4 s per unit; batches of 1 unit. Each exploration of two
  // threads leaves a debt of 4 - 1 = 3 s, which 1-thread batches repay at
  // 0.25 * 1 s each: 12 of them, then the next batch explores (13 >= 8
  // batches apart). So batches 1, 14 and 27 run two threads.
  ThreadChooser chooser(two_threads());
  const std::vector<int> used = run(chooser, 30, 1.0, {0.0, 1.0, 4.0});
  std::vector<int> expected(used.size(), 1);
  for (std::size_t i : {1u, 14u, 27u}) expected[i] = 2;
  EXPECT_EQ(used, expected);
}

TEST(ThreadChooser, AnExplorationSlowerThanItsEstimateIsPaidInFull) {
  // r_2 is 0.5 s per unit from the first batches, then the host gets busy:
  // the exploration takes 9 s, a debt of 9 - 1 = 8 s whatever r_2 said, so
  // the next exploration waits for 32 batches of 1 s (0.25 * 32 = 8).
  ThreadChooser chooser(two_threads());
  run(chooser, 2, 1.0, {0.0, 1.0, 0.5});
  chooser.record(2, 1.0, 9.0);  // r_2 = 0.5 + 0.25 * 8.5 = 2.625: one thread is best
  ASSERT_EQ(chooser.best(), 1);
  std::vector<int> used;
  for (int b = 0; b < 40; ++b) {
    const int t = chooser.threads_for(1.0);
    chooser.record(t, 1.0, t == 1 ? 1.0 : 9.0);
    used.push_back(t);
  }
  // The 9 s batch was not an exploration (the chooser was not asked for it):
  // no debt, so exploring waits only for 8 batches since the last (batch 1):
  // the 7th call here (batch 9). Its 8 s debt then takes 32 more batches.
  std::vector<int> expected(used.size(), 1);
  expected[6] = 2;
  expected[39] = 2;
  EXPECT_EQ(used, expected);
}

TEST(ThreadChooser, EqualCostsAreReExploredEveryMinInterval) {
  ThreadChooser chooser(two_threads());
  const std::vector<int> used = run(chooser, 2 + 3 * 9, 1.0, {0.0, 1.0, 1.0});
  // Extra cost 0: explorations only keep min_explore_interval = 8 batches apart.
  std::vector<int> expected(used.size(), 1);
  for (std::size_t i : {1u, 9u, 17u, 25u}) expected[i] = 2;
  EXPECT_EQ(used, expected);
}

TEST(ThreadChooser, FollowsAHostThatBecomesBusy) {
  ThreadChooser chooser(two_threads());
  run(chooser, 4, 1.0, {0.0, 1.0, 0.5});
  ASSERT_EQ(chooser.best(), 2);
  // Another process takes a core: two threads now cost 4 s per unit. One such
  // batch moves r_2 to 0.5 + 0.25 * (4 - 0.5) = 1.375 > 0.9 * 1: back to one.
  EXPECT_EQ(chooser.threads_for(1.0), 2);
  chooser.record(2, 1.0, 4.0);
  EXPECT_EQ(chooser.seconds_per_work(2), 1.375);
  EXPECT_EQ(chooser.best(), 1);
  EXPECT_EQ(chooser.threads_for(1.0), 1);
}

TEST(ThreadChooser, FollowsAHostThatBecomesIdle) {
  ThreadChooser chooser(two_threads());
  run(chooser, 2, 1.0, {0.0, 1.0, 4.0});
  ASSERT_EQ(chooser.best(), 1);
  // Idle again (r_2 = 0.5): the explorations pull r_2 down by a quarter of the
  // gap each, 4 -> 3.125 -> 2.46875 -> ... until r_2 < 0.9; from then on 2.
  const std::vector<int> used = run(chooser, 400, 1.0, {0.0, 1.0, 0.5});
  EXPECT_EQ(used.back(), 2);
  EXPECT_EQ(chooser.best(), 2);
  EXPECT_LT(chooser.seconds_per_work(2), 0.9);
}

TEST(ThreadChooser, SmallBatchesStayOnOneThread) {
  ThreadChooserOptions o = two_threads();
  o.min_work_per_thread = 8.0;
  ThreadChooser chooser(o);
  // 2 threads need work >= 16: never tried below it, not even to explore.
  EXPECT_EQ(run(chooser, 30, 15.0, {0.0, 1.0, 0.5}), std::vector<int>(30, 1));
  EXPECT_EQ(chooser.seconds_per_work(2), -1.0);
  EXPECT_EQ(chooser.threads_for(16.0), 2);
}

TEST(ThreadChooser, IgnoresMeaninglessRecords) {
  ThreadChooser chooser(two_threads());
  chooser.record(3, 1.0, 1.0);   // never a candidate
  chooser.record(1, 0.0, 1.0);   // no work
  chooser.record(1, 1.0, -1.0);  // negative time
  EXPECT_EQ(chooser.seconds_per_work(1), -1.0);
  EXPECT_EQ(chooser.threads_for(1.0), 1);
}

TEST(ThreadChooser, SameTimingsSameChoices) {
  // A deterministic noisy sequence: both choosers see the same one.
  auto noisy = [](ThreadChooser& c) {
    std::vector<int> used;
    for (int b = 0; b < 500; ++b) {
      const int t = c.threads_for(4.0);
      const double slow = (b * 7919) % 13 == 0 ? 30.0 : 1.0;
      c.record(t, 4.0, t == 1 ? 4.0 : 2.5 * slow);
      used.push_back(t);
    }
    return used;
  };
  ThreadChooser a(two_threads()), b(two_threads());
  EXPECT_EQ(noisy(a), noisy(b));
}

class ParallelForCover : public testing::TestWithParam<int> {};

TEST_P(ParallelForCover, EveryIndexOnceWithAnyThreads) {
  const int threads = GetParam();
  for (std::size_t n : {0u, 1u, 2u, 3u, 7u, 64u, 1000u}) {
    for (std::size_t grain : {0u, 1u, 3u, 16u}) {
      std::vector<std::atomic<int>> hits(n);
      std::atomic<bool> part_in_range{true};
      ParallelFor(n, grain, threads, [&](std::size_t part, std::size_t b, std::size_t e) {
        if (part >= std::size_t(std::max(1, threads))) part_in_range = false;
        for (std::size_t i = b; i < e; ++i) ++hits[i];
      });
      for (std::size_t i = 0; i < n; ++i) ASSERT_EQ(hits[i], 1) << n << " " << grain << " " << i;
      EXPECT_TRUE(part_in_range);
    }
  }
}

TEST_P(ParallelForCover, ThroughTheChooser) {
  ThreadChooserOptions o;
  o.max_threads = GetParam();
  ThreadChooser chooser(o);
  for (int batch = 0; batch < 12; ++batch) {
    std::vector<std::atomic<int>> hits(37);
    const int used = ParallelFor(hits.size(), 1, chooser, double(hits.size()),
                                 [&](std::size_t, std::size_t b, std::size_t e) {
                                   for (std::size_t i = b; i < e; ++i) ++hits[i];
                                 });
    EXPECT_GE(used, 1);
    EXPECT_LE(used, std::max(1, GetParam()));
    for (auto& h : hits) ASSERT_EQ(h, 1);
  }
}

INSTANTIATE_TEST_SUITE_P(Threads, ParallelForCover, testing::Values(0, 1, 2, 3, 4, 8));

}  // namespace
