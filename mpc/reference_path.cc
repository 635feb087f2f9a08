#include "marangoni/mpc/reference_path.h"

#include <fmt/format.h>
#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <numbers>

namespace marangoni::mpc {
namespace {

constexpr double kPi = std::numbers::pi;

Vec2 direction(double heading) { return {std::cos(heading), std::sin(heading)}; }
Vec2 left_normal(double heading) { return {-std::sin(heading), std::cos(heading)}; }
double cross(const Vec2& a, const Vec2& b) { return a.x() * b.y() - a.y() * b.x(); }

// The point at distance u along a segment (u may leave [0, length] on lines).
Vec2 segment_point(const PathSegment& g, double u) {
  if (g.curvature == 0.0) return g.start + u * direction(g.heading);
  const double k = g.curvature, th = g.heading + k * u;
  return g.start + Vec2(std::sin(th) - std::sin(g.heading), std::cos(g.heading) - std::cos(th)) / k;
}

// The closest point to x of segment g restricted to distances u in [lo, hi]
// along it (lo, hi finite on arcs; a line may extend to +-infinity): u and the
// squared distance. The distance to a circle point falls with the angle between
// it and x, so on an arc the free minimiser, taken in the branch of angles
// centred on the interval's middle, clamps to the constrained one.
void closest_on_segment(const PathSegment& g, const Vec2& x, double lo, double hi, double* u,
                        double* dist2) {
  double t;
  if (g.curvature == 0.0) {
    t = (x - g.start).dot(direction(g.heading));
  } else {
    const Vec2 centre = g.start + left_normal(g.heading) / g.curvature;
    const Vec2 r = x - centre;
    // The heading at the circle point in the direction of r.
    const double psi = std::atan2(r.y(), r.x());
    const double th = g.curvature > 0.0 ? psi + 0.5 * kPi : psi - 0.5 * kPi;
    // u = (th - heading) / k, with th taken in the branch centred on the interval's middle.
    const double mid = g.heading + 0.5 * g.curvature * (lo + hi);
    const double th_near = th - 2.0 * kPi * std::round((th - mid) / (2.0 * kPi));
    t = (th_near - g.heading) / g.curvature;
  }
  t = std::clamp(t, lo, hi);
  *u = t;
  *dist2 = (segment_point(g, t) - x).squaredNorm();
}

}  // namespace

bool ReferencePath::Create(std::span<const Vec2> waypoints, double fillet_radius,
                           ReferencePath* path, std::string* error) {
  std::vector<Vec2> pts;
  for (const Vec2& p : waypoints)
    if (pts.empty() || (p - pts.back()).norm() > 0.0) pts.push_back(p);
  if (pts.size() < 2) {
    *error = "a reference path needs at least two distinct points";
    return false;
  }
  const std::size_t n = pts.size();
  const bool closed = n >= 3 && (pts.back() - pts.front()).norm() <= kClosureTolerance;
  if (closed) {
    if (n < 4) {
      *error = "a closed reference path needs at least three distinct points";
      return false;
    }
    pts.back() = pts.front();
  }
  if (!(fillet_radius >= 0.0) || !std::isfinite(fillet_radius)) {
    *error = "the fillet radius must be finite and >= 0";
    return false;
  }
  ReferencePath out;
  out.waypoints_ = pts;
  out.fillet_ = fillet_radius;
  out.closed_ = closed;
  // Signed turns (-pi, pi] and tangent lengths of the fillets at the interior
  // points and, on a closed path, at the joint (stored at both 0 and n - 1).
  std::vector<double> cut(n, 0.0), turn(n, 0.0);
  for (std::size_t i = closed ? 0 : 1; i + 1 < n; ++i) {
    const Vec2& before = i == 0 ? pts[n - 2] : pts[i - 1];
    const Vec2 a = (pts[i] - before).normalized(), b = (pts[i + 1] - pts[i]).normalized();
    turn[i] = std::atan2(cross(a, b), a.dot(b));
    if (std::abs(turn[i]) > kPi - 1e-9) {
      *error =
          i == 0
              ? std::string("the path reverses at its closing joint, point 1 (a 180 degree turn)")
              : fmt::format("the path reverses at point {} (a 180 degree turn)", i + 1);
      return false;
    }
    cut[i] = fillet_radius * std::tan(0.5 * std::abs(turn[i]));
  }
  if (closed) turn[n - 1] = turn[0], cut[n - 1] = cut[0];
  for (std::size_t i = 0; i + 1 < pts.size(); ++i) {
    const double len = (pts[i + 1] - pts[i]).norm();
    if (cut[i] + cut[i + 1] > len * (1.0 + 1e-12)) {
      const double fit = len / (std::tan(0.5 * std::abs(turn[i])) + std::tan(0.5 * std::abs(turn[i + 1])));
      *error = fmt::format(
          "a fillet radius of {:.6g} m does not fit between points {} and {} ({:.6g} m apart); "
          "at most {:.6g} m",
          fillet_radius, i + 1, i + 2, len, fit);
      return false;
    }
  }
  double s = 0.0;
  for (std::size_t i = 0; i + 1 < pts.size(); ++i) {
    const Vec2 d = pts[i + 1] - pts[i];
    const double heading = std::atan2(d.y(), d.x());
    const double len = d.norm() - cut[i] - cut[i + 1];
    const Vec2 start = pts[i] + cut[i] * direction(heading);
    if (len > 0.0) {
      out.segments_.push_back({start, heading, 0.0, len, s});
      s += len;
    }
    if (i + 2 < pts.size() && cut[i + 1] > 0.0) {
      const double arc = fillet_radius * std::abs(turn[i + 1]);
      const double k = (turn[i + 1] > 0.0 ? 1.0 : -1.0) / fillet_radius;
      out.segments_.push_back({pts[i + 1] - cut[i + 1] * direction(heading), heading, k, arc, s});
      s += arc;
    }
  }
  if (closed && cut[0] > 0.0) {
    // The joint fillet closes the loop onto the start of the first segment.
    const Vec2 d = pts[n - 1] - pts[n - 2];
    const double heading = std::atan2(d.y(), d.x());
    const double k = (turn[0] > 0.0 ? 1.0 : -1.0) / fillet_radius;
    out.segments_.push_back({pts[n - 1] - cut[0] * direction(heading), heading, k,
                             fillet_radius * std::abs(turn[0]), s});
    s += out.segments_.back().length;
  }
  out.length_ = s;
  *path = std::move(out);
  return true;
}

std::size_t ReferencePath::segment_of(double s) const {
  std::size_t i = 0;
  while (i + 1 < segments_.size() && s >= segments_[i + 1].s0) ++i;
  return i;
}

Vec2 ReferencePath::point_at(double s) const {
  if (s < 0.0) return segments_.front().start + s * direction(segments_.front().heading);
  if (s > length_) {
    const PathSegment& g = segments_.back();
    const double end_heading = g.heading + g.curvature * g.length;
    return segment_point(g, g.length) + (s - length_) * direction(end_heading);
  }
  const PathSegment& g = segments_[segment_of(s)];
  return segment_point(g, s - g.s0);
}

double ReferencePath::heading_at(double s) const {
  if (s <= 0.0) return segments_.front().heading;
  const PathSegment& g = segments_[segment_of(std::min(s, length_))];
  return g.heading + g.curvature * (std::min(s, length_) - g.s0);
}

double ReferencePath::curvature_at(double s) const {
  if (s < 0.0 || s > length_) return 0.0;
  return segments_[segment_of(s)].curvature;
}

Vec2 ReferencePath::to_cartesian(const Curvilinear& xi) const {
  return point_at(xi.s) + xi.n * left_normal(heading_at(xi.s));
}

Curvilinear ReferencePath::project(const Vec2& x) const {
  return closest_in(x, -std::numeric_limits<double>::infinity(),
                    std::numeric_limits<double>::infinity());
}

Curvilinear ReferencePath::project_near(const Vec2& x, double s_hint, double window) const {
  assert(window >= 0.0 && std::isfinite(s_hint));
  return closest_in(x, s_hint - window, s_hint + window);
}

// (4.30) inverted: the closest point with abscissa in [lo, hi] (lo <= hi), the
// tangent extensions before s = 0 and after s = L included.
Curvilinear ReferencePath::closest_in(const Vec2& x, double lo, double hi) const {
  double best = std::numeric_limits<double>::infinity(), best_s = 0.0;
  std::size_t best_i = 0;
  auto consider = [&](double d2, double s, std::size_t i) {
    if (d2 < best) best = d2, best_s = s, best_i = i;
  };
  for (std::size_t i = 0; i < segments_.size(); ++i) {
    const PathSegment& g = segments_[i];
    const double a = std::max(0.0, lo - g.s0), b = std::min(g.length, hi - g.s0);
    if (a > b) continue;
    double u, d2;
    closest_on_segment(g, x, a, b, &u, &d2);
    consider(d2, g.s0 + u, i);
  }
  if (lo < 0.0) {  // the line before the start
    const PathSegment& first = segments_.front();
    const Vec2 t = direction(first.heading);
    const double u = std::clamp((x - first.start).dot(t), lo, std::min(hi, 0.0));
    consider((first.start + u * t - x).squaredNorm(), u, 0);
  }
  if (hi > length_) {  // the line past the end
    const PathSegment& last = segments_.back();
    const Vec2 end = segment_point(last, last.length);
    const Vec2 t = direction(last.heading + last.curvature * last.length);
    const double u = std::clamp((x - end).dot(t), std::max(lo, length_) - length_, hi - length_);
    consider((end + u * t - x).squaredNorm(), length_ + u, segments_.size() - 1);
  }
  // The sign: left of the heading at the closest point; at a sharp corner the
  // closest point is the corner itself for a whole fan of points, and the
  // mean of the two headings decides.
  const Vec2 r = x - point_at(best_s);
  double heading = heading_at(best_s);
  if (best_i + 1 < segments_.size() && std::abs(best_s - segments_[best_i + 1].s0) < 1e-15 &&
      segments_[best_i].curvature == 0.0 && segments_[best_i + 1].curvature == 0.0) {
    const Vec2 t = direction(segments_[best_i].heading) + direction(segments_[best_i + 1].heading);
    heading = std::atan2(t.y(), t.x());
  }
  const double side = cross(direction(heading), r);
  return {best_s, (side >= 0.0 ? 1.0 : -1.0) * std::sqrt(best)};
}

Eigen::Matrix2d ReferencePath::velocity_map(const Curvilinear& xi) const {
  // (4.33): the inverse of (4.32), defined while n rho != 1.
  const double th = heading_at(xi.s), rho = curvature_at(xi.s);
  const double c = std::cos(th), s = std::sin(th), stretch = 1.0 - xi.n * rho;
  Eigen::Matrix2d r;
  r << c / stretch, s / stretch, -s, c;
  return r;
}

std::vector<Vec2> ReferencePath::sample(double spacing) const {
  std::vector<Vec2> out;
  for (const PathSegment& g : segments_) {
    const int pieces = std::max(1, int(std::ceil(g.length / spacing)));
    for (int i = 0; i < pieces; ++i) out.push_back(segment_point(g, g.length * i / pieces));
  }
  const PathSegment& g = segments_.back();
  out.push_back(segment_point(g, g.length));
  return out;
}

ProgressTracker::ProgressTracker(const ReferencePath& path, double window, double backtrack)
    : path_(&path), window_(window), backtrack_(backtrack) {
  assert(window >= 0.0 && backtrack >= 0.0);
}

Curvilinear ProgressTracker::update(const Vec2& x) {
  Curvilinear xi;
  if (!started_) {
    xi = path_->project(x);
    // On a loop the start and the end are one point: begin the lap.
    if (path_->closed() && xi.s > path_->length() - window_)
      xi = path_->project_near(x, 0.0, window_);
    started_ = true;
  } else {
    const double lo = std::min(lower(), s_), hi = upper();
    xi = path_->project_near(x, 0.5 * (lo + hi), 0.5 * (hi - lo));
  }
  s_ = xi.s;
  s_max_ = std::max(s_max_, s_);
  return xi;
}

bool SpeedProfile::Create(const ReferencePath& path, const SpeedProfileOptions& options,
                          SpeedProfile* profile, std::string* error) {
  const auto positive = [](double v) { return std::isfinite(v) && v > 0.0; };
  if (!positive(options.max_speed) || !positive(options.lateral_acceleration) ||
      !positive(options.braking) || !positive(options.spacing) ||
      !positive(options.corner_window)) {
    *error =
        "max_speed, lateral_acceleration, braking, spacing and corner_window must be finite and > "
        "0";
    return false;
  }
  if (path.segments().empty()) {
    *error = "the speed profile needs a reference path that was built";
    return false;
  }
  SpeedProfile out;
  out.path_ = path;
  out.options_ = options;
  const std::vector<PathSegment>& segs = path.segments();
  const double length = path.length();
  // Sharp corners: heading jumps between consecutive segments (and, on a loop,
  // at the joint, listed at s = 0 and at s = L so that each end holds its half).
  auto add_corner = [&](const PathSegment& before, const PathSegment& after, double s) {
    const double jump = std::remainder(
        after.heading - (before.heading + before.curvature * before.length), 2.0 * kPi);
    if (std::abs(jump) > 1e-9) out.corners_.push_back({s, std::abs(jump)});
  };
  for (std::size_t i = 0; i + 1 < segs.size(); ++i)
    add_corner(segs[i], segs[i + 1], segs[i + 1].s0);
  if (path.closed()) {
    add_corner(segs.back(), segs.front(), 0.0);
    add_corner(segs.back(), segs.front(), length);
  }
  // The grid: every segment cut into pieces of at most `spacing`, plus the edges
  // of every corner window, so that the piecewise constant v_curve jumps on it.
  std::vector<double>& grid = out.s_;
  for (const PathSegment& g : segs) {
    const int pieces = std::max(1, int(std::ceil(g.length / options.spacing)));
    for (int j = 0; j < pieces; ++j) grid.push_back(g.s0 + g.length * double(j) / double(pieces));
  }
  grid.push_back(length);
  for (const Corner& c : out.corners_)
    for (double edge : {c.s - 0.5 * options.corner_window, c.s + 0.5 * options.corner_window})
      if (edge > 0.0 && edge < length) grid.push_back(edge);
  std::sort(grid.begin(), grid.end());
  grid.erase(
      std::unique(grid.begin(), grid.end(), [](double a, double b) { return b - a < 1e-12; }),
      grid.end());
  grid.back() = length;
  for (double s : grid) {
    const double kappa = out.curvature(s);
    out.v_curve_.push_back(
        kappa > 0.0 ? std::min(options.max_speed, std::sqrt(options.lateral_acceleration / kappa))
                    : options.max_speed);
  }
  out.v_ = out.v_curve_;
  if (!path.closed() && options.end_speed >= 0.0 && std::isfinite(options.end_speed))
    out.v_.back() = std::min(out.v_.back(), options.end_speed);
  // On a loop v(L) = v(0): a second lap of each pass carries the constraints
  // across the joint.
  out.backward_pass();
  if (path.closed()) out.v_.back() = std::min(out.v_.back(), out.v_.front()), out.backward_pass();
  out.forward_pass();
  if (path.closed()) out.v_.front() = std::min(out.v_.front(), out.v_.back()), out.forward_pass();
  *profile = std::move(out);
  return true;
}

void SpeedProfile::backward_pass() {
  // v_i = min(v_i, sqrt(v_{i+1}^2 + 2 a_brake (s_{i+1} - s_i))): by induction the
  // min over the grid points s' >= s_i of sqrt(v_curve(s')^2 + 2 a_brake (s' - s_i)).
  for (std::size_t i = v_.size() - 1; i-- > 0;)
    v_[i] = std::min(
        v_[i], std::sqrt(v_[i + 1] * v_[i + 1] + 2.0 * options_.braking * (s_[i + 1] - s_[i])));
}

void SpeedProfile::forward_pass() {
  for (std::size_t i = 1; i < v_.size(); ++i)
    v_[i] = std::min(
        v_[i], std::sqrt(v_[i - 1] * v_[i - 1] + 2.0 * options_.braking * (s_[i] - s_[i - 1])));
}

double SpeedProfile::corner_curvature(double s) const {
  const double half = 0.5 * options_.corner_window * (1.0 + 1e-12);
  double kappa = 0.0;
  for (const Corner& c : corners_)
    if (std::abs(s - c.s) <= half) kappa += c.turn / options_.corner_window;
  return kappa;
}

double SpeedProfile::curvature(double s) const {
  const double length = path_.length();
  if (!(s >= 0.0 && s <= length)) return 0.0;
  const std::vector<PathSegment>& segs = path_.segments();
  // Every segment whose closed interval holds s (two at a segment end).
  double arc = 0.0;
  for (const PathSegment& g : segs)
    if (s >= g.s0 - 1e-12 && s <= g.s0 + g.length + 1e-12)
      arc = std::max(arc, std::abs(g.curvature));
  if (path_.closed() && (s <= 1e-12 || s >= length - 1e-12))
    arc = std::max({arc, std::abs(segs.front().curvature), std::abs(segs.back().curvature)});
  return arc + corner_curvature(s);
}

double SpeedProfile::speed(double s) const {
  if (v_.empty()) return 0.0;
  if (!(s > s_.front())) return v_.front();
  if (s >= s_.back()) return v_.back();
  const std::size_t i = std::size_t(std::upper_bound(s_.begin(), s_.end(), s) - s_.begin());
  const double w = (s - s_[i - 1]) / (s_[i] - s_[i - 1]);
  return (1.0 - w) * v_[i - 1] + w * v_[i];
}

Curvilinear curvilinear_heun(const ReferencePath& path, const Curvilinear& xi, const Vec2& v0,
                             const Vec2& v1, double dt) {
  // (4.37): the Euler predictor; (4.38): the trapezoidal corrector.
  const Eigen::Vector2d r0 = path.velocity_map(xi) * v0;
  const Curvilinear pred{xi.s + dt * r0.x(), xi.n + dt * r0.y()};
  const Eigen::Vector2d r1 = path.velocity_map(pred) * v1;
  return {xi.s + 0.5 * dt * (r0.x() + r1.x()), xi.n + 0.5 * dt * (r0.y() + r1.y())};
}

}  // namespace marangoni::mpc
