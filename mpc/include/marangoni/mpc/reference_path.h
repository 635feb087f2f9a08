// Reference paths gamma and curvilinear coordinates xi = (s, n) (seed §4.4,
// Eqs 4.29-4.38): a chain of straight segments and circular arcs, built from
// waypoints whose corners are optionally rounded by fillets of a given radius.
//
//   x_D = x_gamma(s) - n sin theta(s),  y_D = y_gamma(s) + n cos theta(s)   (4.30)
//
// s is the arc length (m) of the closest point, n the signed distance (m,
// positive to the left of the direction of travel). Beyond the ends the path
// continues along its end tangents, so s < 0 before the start and s > L past
// the end (a droplet may overshoot).
#pragma once

#include <Eigen/Core>
#include <span>
#include <string>
#include <vector>

#include "marangoni/solvers/types.h"

namespace marangoni::mpc {

using solvers::Vec2;

struct Curvilinear {
  double s = 0.0;  // curvilinear abscissa, m
  double n = 0.0;  // lateral deviation, m (left positive)
};

// A line (curvature 0) or an arc of signed curvature (1/m, positive turning left).
struct PathSegment {
  Vec2 start = Vec2::Zero();
  double heading = 0.0;    // theta at the start, rad
  double curvature = 0.0;  // rho, 1/m
  double length = 0.0;     // m
  double s0 = 0.0;         // abscissa of the start, m
};

class ReferencePath {
 public:
  ReferencePath() = default;
  // From at least two distinct waypoints (m); every interior corner is replaced by
  // a tangent arc of `fillet_radius` (m; 0 keeps the sharp corner). Returns
  // false with a message when a fillet does not fit between its neighbours.
  static bool Create(std::span<const Vec2> waypoints, double fillet_radius, ReferencePath* path,
                     std::string* error);

  double length() const { return length_; }
  const std::vector<PathSegment>& segments() const { return segments_; }
  const std::vector<Vec2>& waypoints() const { return waypoints_; }
  double fillet_radius() const { return fillet_; }

  // (4.29): the point, heading and curvature at abscissa s (extended beyond the ends).
  Vec2 point_at(double s) const;
  double heading_at(double s) const;
  double curvature_at(double s) const;
  // (4.30) both ways: the Cartesian point of xi, and the closest-point projection.
  Vec2 to_cartesian(const Curvilinear& xi) const;
  Curvilinear project(const Vec2& x) const;
  // R_gamma of (4.33)-(4.34): (s', n') = R (x', y') for the droplet velocity.
  Eigen::Matrix2d velocity_map(const Curvilinear& xi) const;
  // Samples every `spacing` m (and at every segment end) for plots and archives.
  std::vector<Vec2> sample(double spacing) const;

 private:
  std::size_t segment_of(double s) const;
  std::vector<Vec2> waypoints_;
  double fillet_ = 0.0;
  std::vector<PathSegment> segments_;
  double length_ = 0.0;
};

// Heun's update of the curvilinear coordinates (4.37)-(4.38) over one step dt,
// from the droplet velocities at the start (v0) and the end (v1) of the step.
Curvilinear curvilinear_heun(const ReferencePath& path, const Curvilinear& xi, const Vec2& v0,
                             const Vec2& v1, double dt);

}  // namespace marangoni::mpc
