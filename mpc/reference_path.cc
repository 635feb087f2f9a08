#include "marangoni/mpc/reference_path.h"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>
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

// The closest point of segment g to x: distance along it (clamped to the
// segment unless `open_before` / `open_after` extends it) and squared distance.
void closest_on_segment(const PathSegment& g, const Vec2& x, bool open_before, bool open_after,
                        double* u, double* dist2) {
  double t;
  if (g.curvature == 0.0) {
    t = (x - g.start).dot(direction(g.heading));
  } else {
    const Vec2 centre = g.start + left_normal(g.heading) / g.curvature;
    const Vec2 r = x - centre;
    // The heading at the circle point in the direction of r.
    const double psi = std::atan2(r.y(), r.x());
    const double th = g.curvature > 0.0 ? psi + 0.5 * kPi : psi - 0.5 * kPi;
    // u = (th - heading) / k, with th taken in the branch centred on the arc's middle.
    const double mid = g.heading + 0.5 * g.curvature * g.length;
    const double th_near = th - 2.0 * kPi * std::round((th - mid) / (2.0 * kPi));
    t = (th_near - g.heading) / g.curvature;
  }
  const double lo = open_before && g.curvature == 0.0 ? -std::numeric_limits<double>::infinity() : 0.0;
  const double hi = open_after && g.curvature == 0.0 ? std::numeric_limits<double>::infinity() : g.length;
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
  if (!(fillet_radius >= 0.0) || !std::isfinite(fillet_radius)) {
    *error = "the fillet radius must be finite and >= 0";
    return false;
  }
  ReferencePath out;
  out.waypoints_ = pts;
  out.fillet_ = fillet_radius;
  // Tangent lengths of the fillets at the interior points.
  std::vector<double> cut(pts.size(), 0.0), turn(pts.size(), 0.0);
  for (std::size_t i = 1; i + 1 < pts.size(); ++i) {
    const Vec2 a = (pts[i] - pts[i - 1]).normalized(), b = (pts[i + 1] - pts[i]).normalized();
    turn[i] = std::atan2(cross(a, b), a.dot(b));  // signed, (-pi, pi]
    if (std::abs(turn[i]) > kPi - 1e-9) {
      *error = fmt::format("the path reverses at point {} (a 180 degree turn)", i + 1);
      return false;
    }
    cut[i] = fillet_radius * std::tan(0.5 * std::abs(turn[i]));
  }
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
  double best = std::numeric_limits<double>::infinity(), best_s = 0.0;
  std::size_t best_i = 0;
  for (std::size_t i = 0; i < segments_.size(); ++i) {
    double u, d2;
    closest_on_segment(segments_[i], x, i == 0, i + 1 == segments_.size(), &u, &d2);
    if (d2 < best) {
      best = d2;
      best_s = segments_[i].s0 + u;
      best_i = i;
    }
  }
  // The extension past an arc at either end is a line along the end tangent.
  const PathSegment& first = segments_.front();
  if (first.curvature != 0.0) {
    const double u = std::min(0.0, (x - first.start).dot(direction(first.heading)));
    const double d2 = (first.start + u * direction(first.heading) - x).squaredNorm();
    if (d2 < best) best = d2, best_s = u, best_i = 0;
  }
  const PathSegment& last = segments_.back();
  if (last.curvature != 0.0) {
    const double th = last.heading + last.curvature * last.length;
    const Vec2 end = segment_point(last, last.length);
    const double u = std::max(0.0, (x - end).dot(direction(th)));
    const double d2 = (end + u * direction(th) - x).squaredNorm();
    if (d2 < best) best = d2, best_s = length_ + u, best_i = segments_.size() - 1;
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

Curvilinear curvilinear_heun(const ReferencePath& path, const Curvilinear& xi, const Vec2& v0,
                             const Vec2& v1, double dt) {
  // (4.37): the Euler predictor; (4.38): the trapezoidal corrector.
  const Eigen::Vector2d r0 = path.velocity_map(xi) * v0;
  const Curvilinear pred{xi.s + dt * r0.x(), xi.n + dt * r0.y()};
  const Eigen::Vector2d r1 = path.velocity_map(pred) * v1;
  return {xi.s + 0.5 * dt * (r0.x() + r1.x()), xi.n + 0.5 * dt * (r0.y() + r1.y())};
}

}  // namespace marangoni::mpc
