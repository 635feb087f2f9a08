#include "marangoni/live/clock.h"

#include <thread>

namespace marangoni::live {

double WallClock::now() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
}

void WallClock::wait_until(double t) {
  std::this_thread::sleep_until(start_ + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                             std::chrono::duration<double>(t)));
}

void SimulatedClock::wait_until(double t) {
  if (t <= now_) return;
  if (advance_) advance_(t);
  now_ = t;
}

}  // namespace marangoni::live
