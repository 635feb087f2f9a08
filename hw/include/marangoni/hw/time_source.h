// Where the gantry drivers and emulators read the time: the wall clock
// (steady_clock, the default, threads and a pty between them) or a simulated
// clock that only its owner moves (SimulatedGantry: one thread, no sleeps,
// bit-reproducible runs).
#pragma once

#include <chrono>

#include "marangoni/hw/port.h"

namespace marangoni::hw {

class TimeSource {
 public:
  virtual ~TimeSource() = default;
  virtual Clock::time_point now() const = 0;
};

// Clock::now().
const TimeSource& wall_clock();

// A clock that stands still until advance_to(). It starts at
// Clock::time_point{} + 1 s, never at the zero time_point (which the drivers
// read as "never").
class SimulatedTime final : public TimeSource {
 public:
  Clock::time_point now() const override { return now_; }
  // now() = max(now(), t): time never runs backwards.
  void advance_to(Clock::time_point t) {
    if (t > now_) now_ = t;
  }

 private:
  Clock::time_point now_ = Clock::time_point{} + std::chrono::seconds(1);
};

}  // namespace marangoni::hw
