// FFTW's planner (plan creation and destruction) is not thread-safe: every
// use in the solvers takes this lock (executing a plan needs none).
#pragma once

#include <mutex>

namespace marangoni::solvers::internal {

std::mutex& fftw_planner_mutex();

}  // namespace marangoni::solvers::internal
