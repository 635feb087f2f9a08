// A polyline parametrised by arc length s (m): the waypoint laser program
// and, later, the MPC's reference paths.
#pragma once

#include <span>
#include <vector>

#include "marangoni/solvers/types.h"

namespace marangoni::mpc {

using solvers::Vec2;

class Polyline {
 public:
  Polyline() = default;
  explicit Polyline(std::span<const Vec2> points);  // at least one point
  double length() const { return cumulative_.empty() ? 0.0 : cumulative_.back(); }
  // The point at arc length s, clamped to [0, length()].
  Vec2 point_at(double s) const;
  // The unit tangent at arc length s (of the segment that contains it).
  Vec2 tangent_at(double s) const;
  const std::vector<Vec2>& points() const { return points_; }

 private:
  std::size_t segment_of(double s) const;
  std::vector<Vec2> points_;
  std::vector<double> cumulative_;  // arc length at each point
};

}  // namespace marangoni::mpc
