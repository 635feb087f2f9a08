#include "marangoni/mpc/laser_program.h"

#include <algorithm>

namespace marangoni::mpc {

solvers::LaserCommand StraightLineProgram::command(double t, const solvers::PlantState&) {
  return {start_ + velocity_ * std::min(t, stop_), power_.at(t)};
}

solvers::LaserCommand WaypointProgram::command(double t, const solvers::PlantState&) {
  return {path_.point_at(speed_ * std::max(0.0, t - start_)), power_.at(t)};
}

solvers::LaserCommand TableProgram::command(double t, const solvers::PlantState&) {
  if (t <= samples_.front().time) return {samples_.front().position, samples_.front().power};
  if (t >= samples_.back().time) return {samples_.back().position, samples_.back().power};
  const auto it = std::upper_bound(samples_.begin(), samples_.end(), t,
                                   [](double v, const LaserSample& s) { return v < s.time; });
  const LaserSample& b = *it;
  const LaserSample& a = *(it - 1);
  const double u = (t - a.time) / (b.time - a.time);
  return {a.position + u * (b.position - a.position), a.power + u * (b.power - a.power)};
}

}  // namespace marangoni::mpc
