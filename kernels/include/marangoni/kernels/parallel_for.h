// The one threading wrapper: ParallelFor over OpenMP (serial without it).
#pragma once

#include <cstddef>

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
  const std::size_t parts = chunks_total < std::size_t(threads) ? chunks_total : std::size_t(threads);
  const std::size_t per = (chunks_total + parts - 1) / parts;  // grains per part
  const unsigned denormals = denormal_mode();
  // Threads pinned one per core (proc_bind): unpinned, the OS stacked both
  // on one core often enough to cost a third of the speedup here.
#pragma omp parallel for num_threads(int(parts)) schedule(static, 1) proc_bind(spread)
  for (long part = 0; part < long(parts); ++part) {
    const ScopedDenormalMode as_the_caller(denormals);
    const std::size_t begin = std::size_t(part) * per * grain;
    const std::size_t end = begin + per * grain < n ? begin + per * grain : n;
    if (begin < end) fn(std::size_t(part), begin, end);
  }
}

}  // namespace marangoni::kernels
