// Open-loop laser programs (seed §3.1 EXP1-3, App. A): controllers that
// ignore the plant state.
#pragma once

#include <vector>

#include "marangoni/mpc/controller.h"
#include "marangoni/mpc/polyline.h"

namespace marangoni::mpc {

// A power switched on during [on, off) s and zero outside.
struct PowerWindow {
  double power = 0.0;  // W
  double on = 0.0;     // s
  double off = 1e300;  // s
  double at(double t) const { return t >= on && t < off ? power : 0.0; }
};

// EXP3: the laser stays at one spot.
class FixedSpotProgram final : public Controller {
 public:
  FixedSpotProgram(const Vec2& position, const PowerWindow& power)
      : position_(position), power_(power) {}
  solvers::LaserCommand command(double t, const solvers::PlantState&) override {
    return {position_, power_.at(t)};
  }

 private:
  Vec2 position_;
  PowerWindow power_;
};

// App. A: x_L(t) = start + velocity t (then it stops at `stop`, if given).
class StraightLineProgram final : public Controller {
 public:
  StraightLineProgram(const Vec2& start, const Vec2& velocity, double stop_time,
                      const PowerWindow& power)
      : start_(start), velocity_(velocity), stop_(stop_time), power_(power) {}
  solvers::LaserCommand command(double t, const solvers::PlantState&) override;

 private:
  Vec2 start_, velocity_;
  double stop_;
  PowerWindow power_;
};

// Waypoints visited in order at constant speed along the polyline.
class WaypointProgram final : public Controller {
 public:
  WaypointProgram(const Polyline& path, double speed, double start_time, const PowerWindow& power)
      : path_(path), speed_(speed), start_(start_time), power_(power) {}
  solvers::LaserCommand command(double t, const solvers::PlantState&) override;
  double end_time() const { return start_ + path_.length() / speed_; }

 private:
  Polyline path_;
  double speed_, start_;
  PowerWindow power_;
};

// A table of (t, x, y, power) samples, e.g. a tracked experiment, linearly
// interpolated; held at its ends.
struct LaserSample {
  double time = 0.0;
  Vec2 position = Vec2::Zero();
  double power = 0.0;
};
class TableProgram final : public Controller {
 public:
  explicit TableProgram(std::vector<LaserSample> samples) : samples_(std::move(samples)) {}
  solvers::LaserCommand command(double t, const solvers::PlantState&) override;

 private:
  std::vector<LaserSample> samples_;  // strictly increasing time
};

}  // namespace marangoni::mpc
