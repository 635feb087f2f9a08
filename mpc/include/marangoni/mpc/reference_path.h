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
//
// A path whose last waypoint is its first is closed: the joint corner is
// filleted like the others and s = 0 lies where the first segment leaves the
// joint fillet (the first waypoint itself when the joint is straight or sharp);
// the joint arc is the last piece, ending at s = L on the point of s = 0.
// Beyond [0, L] a closed path too continues along its end tangents (s does not
// wrap). project() is the global closest point, which on a loop or a
// self-crossing path can jump between branches; project_near() and
// ProgressTracker follow the droplet's progress instead.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <algorithm>
#include <limits>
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
  // a tangent arc of `fillet_radius` (m; 0 keeps the sharp corner), and so is the
  // joint of a closed path (last waypoint within kClosureTolerance of the first).
  // Returns false with a message when a fillet does not fit between its
  // neighbours or the path reverses (a 180 degree turn, the joint included).
  static bool Create(std::span<const Vec2> waypoints, double fillet_radius, ReferencePath* path,
                     std::string* error);

  double length() const { return length_; }
  const std::vector<PathSegment>& segments() const { return segments_; }
  const std::vector<Vec2>& waypoints() const { return waypoints_; }
  double fillet_radius() const { return fillet_; }
  // The first and last waypoints coincide to within kClosureTolerance (m).
  bool closed() const { return closed_; }
  static constexpr double kClosureTolerance = 1e-9;

  // (4.29): the point, heading and curvature at abscissa s (extended beyond the ends).
  Vec2 point_at(double s) const;
  double heading_at(double s) const;
  double curvature_at(double s) const;
  // (4.30) both ways: the Cartesian point of xi, and the closest-point projection.
  Vec2 to_cartesian(const Curvilinear& xi) const;
  Curvilinear project(const Vec2& x) const;
  // The closest point among the path points of abscissa s in
  // [s_hint - window, s_hint + window] (m; the tangent extensions included
  // where the interval leaves [0, L]), n signed as in project(). With the
  // droplet's last abscissa as the hint it follows the progress through the
  // crossings of figure eights and the joint of loops.
  Curvilinear project_near(const Vec2& x, double s_hint, double window) const;
  // R_gamma of (4.33)-(4.34): (s', n') = R (x', y') for the droplet velocity.
  Eigen::Matrix2d velocity_map(const Curvilinear& xi) const;
  // Samples every `spacing` m (and at every segment end) for plots and archives.
  std::vector<Vec2> sample(double spacing) const;

 private:
  std::size_t segment_of(double s) const;
  Curvilinear closest_in(const Vec2& x, double lo, double hi) const;
  std::vector<Vec2> waypoints_;
  double fillet_ = 0.0;
  bool closed_ = false;
  std::vector<PathSegment> segments_;
  double length_ = 0.0;
};

// Follows a droplet's progress along a path: each update() projects near the
// last abscissa, project_near(x, s(), window). The window (m) must exceed the
// distance the droplet moves along the path between two updates, and stay below
// the shortest arc length between two branches that come close in the plane
// (a figure eight's crossing, a loop's joint), else the tracker can lose the
// droplet or jump branches. The first update is the global projection, except
// that on a closed path a projection within `window` of s = L is taken near
// s = 0 instead (the droplet starts its lap rather than finishing it). The path
// must outlive the tracker.
class ProgressTracker {
 public:
  // `backtrack` (m): how far below the furthest abscissa reached the search may
  // go. At an acute corner (or where two branches run close) a droplet that
  // overshoots and comes back stays nearer the branch it came along; without
  // this floor the tracker would follow it back there. Infinite: no floor.
  explicit ProgressTracker(const ReferencePath& path, double window = 2e-3,
                           double backtrack = std::numeric_limits<double>::infinity());
  Curvilinear update(const Vec2& x);
  double s() const { return s_; }  // the last abscissa, m (0 before the first update)
  double furthest() const { return s_max_; }  // the furthest abscissa reached, m
  bool started() const { return started_; }
  // The search interval [lo, hi] of the next update (after the first).
  double lower() const { return std::max(s_ - window_, s_max_ - backtrack_); }
  double upper() const { return s_ + window_; }

 private:
  const ReferencePath* path_;
  double window_;
  double backtrack_;
  double s_ = 0.0;
  double s_max_ = -std::numeric_limits<double>::infinity();
  bool started_ = false;
};

// Speed reference v_ref(s) (m/s) of a contouring controller that slows down
// before bends: the lateral acceleration v^2 kappa stays below a_lat, and the
// speed changes along the path by at most a_brake:
//   v_curve(s) = min(v_max, sqrt(a_lat / kappa(s)))
//   v_ref(s)   = min over s' >= s of sqrt(v_curve(s')^2 + 2 a_brake (s' - s))   (backward)
//   v_ref(s)  <= sqrt(v_ref(s0)^2 + 2 a_brake (s - s0)) for s > s0              (forward)
// kappa is the smoothed |curvature|: that of the arcs, plus at every sharp
// corner of turn angle phi (rad) the value phi / corner_window over the
// corner_window centred on it. The forward pass starts from v_ref(0) as the
// backward pass leaves it (v_max on a straight start), not from rest: the
// reference says how fast the path may be run, the droplet's own acceleration
// from rest is the controller's business.
struct SpeedProfileOptions {
  double max_speed = 2e-3;             // v_max, m/s
  double lateral_acceleration = 1e-3;  // a_lat, m/s^2
  double braking = 1e-3;               // a_brake, m/s^2 (deceleration and acceleration)
  // Largest distance between the abscissae of the sample grid, m; the grid
  // also holds every segment end and every corner window's edges.
  double spacing = 0.05e-3;
  double corner_window = 1e-3;  // m, the length a sharp corner's turn is spread over
  // v_ref(L) <= end_speed (m/s) on an open path: 0 stops at the end; negative or
  // infinite sets no constraint. A closed path has none: it is periodic, the
  // backward and forward passes run over two laps so that v_ref(L) = v_ref(0).
  double end_speed = 0.0;
  bool operator==(const SpeedProfileOptions&) const = default;
};

class SpeedProfile {
 public:
  SpeedProfile() = default;
  // Returns false with a message unless max_speed, lateral_acceleration,
  // braking, spacing and corner_window are finite and > 0 and the path is built.
  static bool Create(const ReferencePath& path, const SpeedProfileOptions& options,
                     SpeedProfile* profile, std::string* error);

  // v_ref(s), m/s, linear between the grid's samples; v(0) for s < 0, v(L) for s > L.
  double speed(double s) const;
  // The smoothed |kappa(s)| (1/m) of v_curve, piecewise constant; at a segment
  // end the larger of its two neighbours; 0 outside [0, L].
  double curvature(double s) const;
  const std::vector<double>& abscissae() const { return s_; }  // the grid, m
  const std::vector<double>& speeds() const { return v_; }     // v_ref on it, m/s

 private:
  struct Corner {
    double s = 0.0;     // abscissa of the corner, m
    double turn = 0.0;  // |phi|, rad
  };
  double corner_curvature(double s) const;
  void backward_pass();
  void forward_pass();
  ReferencePath path_;
  SpeedProfileOptions options_;
  std::vector<Corner> corners_;
  std::vector<double> s_, v_curve_, v_;
};

// Heun's update of the curvilinear coordinates (4.37)-(4.38) over one step dt,
// from the droplet velocities at the start (v0) and the end (v1) of the step.
Curvilinear curvilinear_heun(const ReferencePath& path, const Curvilinear& xi, const Vec2& v0,
                             const Vec2& v1, double dt);

}  // namespace marangoni::mpc
