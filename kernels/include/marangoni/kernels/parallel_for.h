// The one threading wrapper: ParallelFor over OpenMP (serial without it), and
// ThreadChooser, which picks its thread count from the timings of past batches.
//
// Why a chooser (results/threads.md): on a 2-core host the MPC's batches (4
// candidates, 0.1-0.5 ms) ran 1.3-20x slower on two threads than on one while
// another CPU-bound process was busy, up to 0.5 s per solve: a worker waits
// for a time slice (CFS: milliseconds) while the others spin at the join
// (libgomp's active wait). Which count is faster depends on the host's load,
// which this process cannot see in advance, so it is measured.
#pragma once

#include <chrono>
#include <cstddef>
#include <vector>

#include "marangoni/kernels/float_env.h"

namespace marangoni::kernels {

// Threads this process may use (OpenMP's limit, 1 without OpenMP).
int max_threads();

// Calls fn(part, begin, end) on disjoint ranges covering [0, n), each a multiple
// of `grain` long except the last, over at most `threads` threads.
// part < threads indexes per-thread scratch; fn must be safe to call concurrently.
// The workers run in the caller's FTZ/DAZ mode (float_env.h): MXCSR is per
// thread and OpenMP's pool threads start with subnormals on, so a caller's
// ScopedDenormalMode would otherwise stop at the parallel region.
template <class Fn>
void ParallelFor(std::size_t n, std::size_t grain, int threads, Fn&& fn) {
  if (grain == 0) grain = 1;
  const std::size_t chunks_total = (n + grain - 1) / grain;
  if (threads <= 1 || chunks_total <= 1) {
    if (n > 0) fn(std::size_t{0}, std::size_t{0}, n);
    return;
  }
  const std::size_t parts =
      chunks_total < std::size_t(threads) ? chunks_total : std::size_t(threads);
  const std::size_t per = (chunks_total + parts - 1) / parts;  // grains per part
  const unsigned denormals = denormal_mode();
  // Not pinned (no proc_bind): a worker bound to the core that another
  // process keeps busy cannot move off it and stalls every join.
#pragma omp parallel for num_threads(int(parts)) schedule(static, 1)
  for (long part = 0; part < long(parts); ++part) {
    const ScopedDenormalMode as_the_caller(denormals);
    const std::size_t begin = std::size_t(part) * per * grain;
    const std::size_t end = begin + per * grain < n ? begin + per * grain : n;
    if (begin < end) fn(std::size_t(part), begin, end);
  }
}

struct ThreadChooserOptions {
  // The counts tried: 1, 2, 4, ... below max_threads, and max_threads.
  int max_threads = 1;
  // k threads are tried only for work >= k * min_work_per_thread (the
  // caller's units): on smaller batches fork and join cost what they save.
  double min_work_per_thread = 0.0;
  // Per count k, the cost of a unit of work, r_k in s, is the exponentially
  // weighted mean of the recorded batches (the first sets it):
  //   r_k <- r_k + smoothing * (seconds / work - r_k).
  // A mean, not a median: rare stalls of a loaded host are what it must see.
  double smoothing = 0.25;
  // Counts are taken in increasing order; k replaces the best fewer, b, only where
  //   r_k < (1 - margin) * r_b,
  // so equal costs keep fewer threads (they leave cores to other processes).
  double margin = 0.1;
  // Exploring: now and then a count k other than the best b runs a batch, so
  // that a host whose load changes is followed. What it costs beyond b,
  //   extra = max(0, seconds - r_b * work),
  // is a debt D (D <- D + extra), repaid by explore_fraction * seconds of
  // every other batch (D <- max(0, D - explore_fraction * seconds)); k is
  // explored (the least recently run first) once D = 0 and min_explore_interval
  // batches have passed since the last exploration. Paid for with measured,
  // not predicted, time: exploring costs about explore_fraction of the time
  // (a count 40x slower runs one batch in ~2000), and a count that has become
  // as fast as b costs nothing and is retried every min_explore_interval.
  // The price of a small fraction: the 12 ms debt of one exploration on a
  // busy host (results/threads.md) takes 0.6 s of batches to repay, ~4 s of
  // closed loop at 5 ms of solving per T_MPC = 30 ms, before a host that has
  // become quiet gets its second thread back.
  double explore_fraction = 0.02;
  int min_explore_interval = 8;  // batches between two explorations, at least
};

// Picks the thread count of each batch from the timings the caller records
// (typically ParallelFor's chooser overload below). Deterministic: the choices
// depend only on the sequence of calls and the recorded seconds, never on a
// clock of its own. Not thread-safe: one per caller.
class ThreadChooser {
 public:
  explicit ThreadChooser(const ThreadChooserOptions& options = {});

  // The thread count for a batch of `work` units (>= 1). A count that has no
  // timing yet is tried first, fewest threads first.
  int threads_for(double work);
  // The batch run on `threads` threads took `seconds` (ignored for work <= 0,
  // seconds < 0 or a count threads_for never returns).
  void record(int threads, double work, double seconds);

  // The count chosen when not exploring (1 before any timing).
  int best() const;
  // r_k in s per unit of work (negative: no timing yet).
  double seconds_per_work(int threads) const;
  const std::vector<int>& candidates() const { return counts_; }
  const ThreadChooserOptions& options() const { return options_; }

 private:
  struct Estimate {
    double rate = -1.0;    // r_k, s per unit of work; < 0 before the first batch
    long last_batch = -1;  // the recorded batch that last ran k threads
  };
  static constexpr std::size_t kNone = std::size_t(-1);
  bool eligible(std::size_t index, double work) const;
  std::size_t best_index(double work) const;
  int explore(std::size_t k, std::size_t b, double work);

  ThreadChooserOptions options_;
  std::vector<int> counts_;  // increasing, counts_[0] = 1
  std::vector<Estimate> estimates_;
  long batches_ = 0;               // recorded batches
  long last_exploration_ = 0;      // batches_ when the last exploration was chosen
  double debt_ = 0.0;              // D, s
  std::size_t exploring_ = kNone;  // the count of the exploration chosen last
  double best_seconds_ = -1.0;     // r_b * work then (< 0: no best timed yet)
};

// ParallelFor over chooser.threads_for(work) threads, timed (steady clock)
// and recorded into the chooser. Returns the threads it used.
template <class Fn>
int ParallelFor(std::size_t n, std::size_t grain, ThreadChooser& chooser, double work, Fn&& fn) {
  const int threads = chooser.threads_for(work);
  const auto start = std::chrono::steady_clock::now();
  ParallelFor(n, grain, threads, fn);
  chooser.record(threads, work,
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  return threads;
}

}  // namespace marangoni::kernels
