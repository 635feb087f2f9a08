// The live loop's time: seconds since the run started, on the wall clock (a
// rig, or the emulators on their own threads) or on a simulated clock that
// advances the simulated world instead of sleeping (deterministic tests: the
// same seed gives the same run, bit for bit, whatever the host is doing).
#pragma once

#include <chrono>
#include <functional>

namespace marangoni::live {

class LoopClock {
 public:
  virtual ~LoopClock() = default;
  // s since the run's start; safe to call from any thread.
  virtual double now() const = 0;
  // Returns at t (s) or later: the wall clock sleeps; the simulated clock
  // advances the world (emulated gantry, link) to t and sets now() = t.
  virtual void wait_until(double t) = 0;
  virtual bool simulated() const = 0;
};

// std::chrono::steady_clock from construction.
class WallClock final : public LoopClock {
 public:
  WallClock() : start_(std::chrono::steady_clock::now()) {}
  double now() const override;
  void wait_until(double t) override;
  bool simulated() const override { return false; }
  std::chrono::steady_clock::time_point start() const { return start_; }

 private:
  std::chrono::steady_clock::time_point start_;
};

// Simulated seconds: wait_until(t) calls advance(t) (the world's step to t,
// e.g. hw::SimulatedGantry::advance_to) and then reads t.
class SimulatedClock final : public LoopClock {
 public:
  explicit SimulatedClock(std::function<void(double)> advance = {}) : advance_(std::move(advance)) {}
  double now() const override { return now_; }
  void wait_until(double t) override;
  bool simulated() const override { return true; }

 private:
  std::function<void(double)> advance_;
  double now_ = 0.0;
};

}  // namespace marangoni::live
