#include "marangoni/mpc/path_library.h"

#include <fmt/format.h>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>

namespace marangoni::mpc {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double mm = 1e-3;

Vec2 direction(double heading) { return {std::cos(heading), std::sin(heading)}; }

// Shifts the points so that the centre of their bounding box is the box's.
std::vector<Vec2> centred(std::vector<Vec2> pts, const solvers::Box& box) {
  Vec2 lo = pts.front(), hi = pts.front();
  for (const Vec2& p : pts) lo = lo.cwiseMin(p), hi = hi.cwiseMax(p);
  const Vec2 shift = 0.5 * (box.lower + box.upper) - 0.5 * (lo + hi);
  for (Vec2& p : pts) p += shift;
  return pts;
}

// The case with its start at the path's s = 0 (the first waypoint when the
// path cannot be built, which the tests report).
PathCase make_case(std::string name, std::string path_class, std::vector<Vec2> waypoints,
                   double fillet) {
  PathCase c{std::move(name), std::move(path_class), std::move(waypoints), fillet, Vec2::Zero()};
  ReferencePath path;
  std::string error;
  c.start = ReferencePath::Create(c.waypoints, fillet, &path, &error) ? path.point_at(0.0)
                                                                      : c.waypoints.front();
  return c;
}

// The vertices of the regular 24-gon circumscribed about the circle of
// `radius` around the origin, vertex k at angle -pi/2 + (k - 1/2) 15 degrees,
// so that side k (from vertex k to k + 1) touches the circle at -pi/2 + k 15 deg.
constexpr int kCircleSides = 24;
Vec2 circle_vertex(double radius, int k) {
  const double half = kPi / kCircleSides;
  return radius / std::cos(half) * direction(-0.5 * kPi + (2 * k - 1) * half);
}
Vec2 circle_tangent_point(double radius, int k) {
  return radius * direction(-0.5 * kPi + 2 * k * kPi / kCircleSides);
}

using internal::uniform01;

}  // namespace

PathCase s_curve(const solvers::Box& box) {
  return make_case(
      "s_curve", "s_curve",
      centred({{-6.5 * mm, -4 * mm}, {0, -4 * mm}, {0, 4 * mm}, {6.5 * mm, 4 * mm}}, box), 3 * mm);
}

PathCase circle(const solvers::Box& box, double radius) {
  // From the tangent point of side 0 round to it: the joint is straight, and
  // a fillet of the inradius uses up every side (tangent length = half a side).
  std::vector<Vec2> pts{circle_tangent_point(radius, 0)};
  for (int k = 1; k <= kCircleSides; ++k) pts.push_back(circle_vertex(radius, k));
  pts.push_back(pts.front());
  return make_case(fmt::format("circle_r{:g}mm", radius / mm), "circle",
                   centred(std::move(pts), box), radius);
}

PathCase circle_arc(const solvers::Box& box, double radius, double sweep_deg) {
  const int sides =
      std::clamp(int(std::lround(sweep_deg / (360.0 / kCircleSides))), 1, kCircleSides - 1);
  std::vector<Vec2> pts{circle_tangent_point(radius, 0)};
  for (int k = 1; k <= sides; ++k) pts.push_back(circle_vertex(radius, k));
  pts.push_back(circle_tangent_point(radius, sides));
  // Centred on the circle's centre (the box of an arc is not the circle's).
  for (Vec2& p : pts) p += 0.5 * (box.lower + box.upper);
  return make_case(fmt::format("circle_arc_{}deg_r{:g}mm", sides * 360 / kCircleSides, radius / mm),
                   "circle", std::move(pts), radius);
}

PathCase rounded_rectangle(const solvers::Box& box, double corner_radius) {
  const double w = 5.5 * mm, h = 3.5 * mm;  // half sides
  return make_case("rounded_rectangle", "closed_loop",
                   centred({{0, -h}, {w, -h}, {w, h}, {-w, h}, {-w, -h}, {0, -h}}, box),
                   corner_radius);
}

PathCase lissajous(const solvers::Box& box) {
  const double a = 6.5 * mm, b = 2.5 * mm;
  const int vertices = 40;
  std::vector<Vec2> pts;
  for (int k = 0; k < vertices; ++k) {
    const double t = 0.5 * kPi + 2.0 * kPi * k / vertices;
    pts.emplace_back(a * std::sin(t), b * std::sin(2.0 * t));
  }
  pts.push_back(pts.front());
  return make_case("lissajous", "lissajous", centred(std::move(pts), box), kMinFilletRadius);
}

PathCase corner(const solvers::Box& box, double turn_deg, double fillet) {
  // Legs of equal length, as long as the box less its margins allows: the
  // incoming leg spans the width, the outgoing one rises by leg sin(phi).
  const double phi = turn_deg * kPi / 180.0;
  const Vec2 inner = box.upper - box.lower - Vec2::Constant(2.0 * kPathMargin);
  const double leg =
      std::min(inner.x() / std::max(1.0, 1.0 + std::cos(phi)), inner.y() / std::sin(phi));
  const std::string kind = fillet > 0.0 ? fmt::format("fillet_{:g}mm", fillet / mm) : "sharp";
  return make_case(fmt::format("corner_{:g}_{}", turn_deg, kind), "corner",
                   centred({{-leg, 0}, {0, 0}, leg * direction(phi)}, box), fillet);
}

PathCase line_near_wall(const solvers::Box& box) {
  const double d = kNearWallDistance;
  const Vec2 start(box.lower.x() + kPathMargin, box.lower.y() + d);
  const Vec2 turn(box.upper.x() - d, box.lower.y() + d),
      end(box.upper.x() - d, box.upper.y() - kPathMargin);
  return make_case("line_near_wall", "near_wall", {start, turn, end}, 2 * mm);
}

PathCase spiral(const solvers::Box& box, bool inward) {
  // r = r0 + b theta; the radius of curvature (r^2 + b^2)^(3/2) / (r^2 + 2 b^2)
  // stays above r0 for b << r0, and the 15 degree polygon's fillets fit.
  const double r0 = 2.2 * mm, r1 = 4.4 * mm, sweep = 3.5 * kPi, b = (r1 - r0) / sweep;
  const int steps = int(std::lround(sweep / (kPi / 12)));
  std::vector<Vec2> pts;
  for (int k = 0; k <= steps; ++k) {
    const double theta = sweep * k / steps;
    pts.push_back((r0 + b * theta) * direction(theta));
  }
  if (inward) std::reverse(pts.begin(), pts.end());
  // Centred on the spiral's pole.
  for (Vec2& p : pts) p += 0.5 * (box.lower + box.upper);
  return make_case(inward ? "spiral_inward" : "spiral_outward", "spiral", std::move(pts),
                   kMinFilletRadius);
}

namespace {

// One walk of random_smooth; empty when it is boxed in before `target` m.
std::vector<Vec2> random_walk(const solvers::Box& inner, double target, std::mt19937_64& rng) {
  constexpr double kMaxTurn = kPi / 3, kMinStep = 2.5 * mm, kMaxStep = 4 * mm;
  const Vec2 size = inner.upper - inner.lower, centre = 0.5 * (inner.lower + inner.upper);
  std::vector<Vec2> pts{inner.lower + Vec2(uniform01(rng) * size.x(), uniform01(rng) * size.y())};
  double heading = 2.0 * kPi * uniform01(rng), length = 0.0;
  while (length < target) {
    // A uniform turn plus half the turn towards the centre, within +-60 deg.
    const Vec2 to_centre = centre - pts.back();
    const double pull =
        pts.size() == 1
            ? 0.0
            : std::remainder(std::atan2(to_centre.y(), to_centre.x()) - heading, 2.0 * kPi);
    const double turn =
        std::clamp((2.0 * uniform01(rng) - 1.0) * kMaxTurn + 0.5 * pull, -kMaxTurn, kMaxTurn);
    const double step = kMinStep + (kMaxStep - kMinStep) * uniform01(rng);
    const Vec2 next = pts.back() + step * direction(heading + turn);
    if (!inner.contains(next)) return {};
    pts.push_back(next);
    heading += turn;
    length += step;
  }
  return pts;
}

}  // namespace

PathCase random_smooth(const solvers::Box& box, std::uint64_t seed) {
  // Whole walks are drawn until one stays in the box: rejection keeps the
  // steps' law and the result a function of the seed alone. Turns of at most
  // 60 degrees keep the fillet's tangent length below 1.5 mm tan(30 deg) =
  // 0.87 mm, so two fit on the shortest step of 2.5 mm; the fillets lie inside
  // the polygon's hull and so inside the box.
  std::mt19937_64 rng(seed);
  const solvers::Box inner{box.lower + Vec2::Constant(kPathMargin),
                           box.upper - Vec2::Constant(kPathMargin)};
  const double target = (20.0 + 15.0 * uniform01(rng)) * mm;  // polygon length
  std::vector<Vec2> pts;
  for (int attempt = 0; attempt < 10000 && pts.empty(); ++attempt)
    pts = random_walk(inner, target, rng);
  if (pts.empty()) pts = {inner.lower, inner.upper};  // unreachable in a box of the dish's size
  return make_case(fmt::format("random_smooth_{}", seed), "random_smooth", std::move(pts),
                   kMinFilletRadius);
}

PathCase with_start_offset(PathCase c, double lateral) {
  ReferencePath path;
  std::string error;
  if (ReferencePath::Create(c.waypoints, c.fillet_radius, &path, &error)) {
    const double th = path.heading_at(0.0);
    c.start = path.point_at(0.0) + lateral * Vec2(-std::sin(th), std::cos(th));
  }
  c.name += fmt::format("_offset_{:+.2f}mm", lateral / mm);
  return c;
}

std::vector<PathCase> path_suite(const solvers::Box& box, std::uint64_t seed) {
  std::vector<PathCase> suite{s_curve(box), with_start_offset(s_curve(box), 1 * mm)};
  // Left of a counter-clockwise circle is its inside.
  suite.push_back(circle(box, 4 * mm));
  suite.push_back(circle(box, 3 * mm));
  suite.push_back(with_start_offset(circle(box, 4 * mm), 2 * mm));
  suite.push_back(circle_arc(box, 4 * mm, 330.0));
  suite.push_back(rounded_rectangle(box));
  suite.push_back(lissajous(box));
  // The figure starts at its right extreme heading down: right is inwards.
  suite.push_back(with_start_offset(lissajous(box), -1.5 * mm));
  for (double turn : {90.0, 120.0, 150.0})
    for (double fillet : {0.0, 2 * mm}) suite.push_back(corner(box, turn, fillet));
  suite.push_back(with_start_offset(corner(box, 120.0, 2 * mm), 1 * mm));
  suite.push_back(line_near_wall(box));
  suite.push_back(with_start_offset(line_near_wall(box), 1.5 * mm));  // away from the wall
  suite.push_back(spiral(box, true));
  suite.push_back(spiral(box, false));
  std::mt19937_64 rng(seed);
  for (int i = 0; i < 3; ++i) suite.push_back(random_smooth(box, rng()));
  // One random start offset of up to 2 mm, on the side that keeps a 1 mm
  // droplet inside the box.
  const double lateral = (4.0 * uniform01(rng) - 2.0) * mm;
  const solvers::Box droplet_box{box.lower + Vec2::Constant(1 * mm),
                                 box.upper - Vec2::Constant(1 * mm)};
  PathCase shifted = with_start_offset(suite.back(), lateral);
  if (!droplet_box.contains(shifted.start)) shifted = with_start_offset(suite.back(), -lateral);
  suite.push_back(shifted);
  return suite;
}

}  // namespace marangoni::mpc
