// Curvilinear coordinates (4.29)-(4.38) against closed forms on a line and an
// arc; closed paths, progress-following projection and the speed reference
// against closed forms on circles, polygons and corners.
#include "marangoni/mpc/reference_path.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <numbers>
#include <random>

#include "test_util.h"

namespace marangoni::mpc {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double mm = 1e-3;

ReferencePath make(std::vector<Vec2> pts, double fillet) {
  ReferencePath p;
  std::string error;
  EXPECT_TRUE(ReferencePath::Create(pts, fillet, &p, &error)) << error;
  return p;
}

TEST(ReferencePath, LineIsExact) {
  // A line at 30 degrees: s = (x - a) . t, n = (x - a) x t, also beyond the ends.
  const Vec2 a(1 * mm, 2 * mm), t(std::cos(kPi / 6), std::sin(kPi / 6)), nrm(-t.y(), t.x());
  const ReferencePath p = make({a, a + 10 * mm * t}, 0.0);
  EXPECT_NEAR(p.length(), 10 * mm, 1e-15);
  for (double s : {-2.0, 0.0, 3.3, 10.0, 12.5})
    for (double n : {-1.5, 0.0, 0.7}) {
      const Vec2 x = a + s * mm * t + n * mm * nrm;
      const Curvilinear xi = p.project(x);
      EXPECT_NEAR(xi.s, s * mm, 1e-15);
      EXPECT_NEAR(xi.n, n * mm, 1e-15);
      EXPECT_NEAR((p.to_cartesian(xi) - x).norm(), 0.0, 1e-15);
    }
}

TEST(ReferencePath, ArcIsExact) {
  // (0,0) -> (10,0) -> (10,10) mm with a 2 mm fillet: a left turn on the
  // circle of centre (8, 2) mm from angle -pi/2 to 0; length 16 + pi mm.
  const ReferencePath p = make({{0, 0}, {10 * mm, 0}, {10 * mm, 10 * mm}}, 2 * mm);
  EXPECT_NEAR(p.length(), (16 + kPi) * mm, 1e-15);
  ASSERT_EQ(p.segments().size(), 3u);
  EXPECT_NEAR(p.segments()[1].curvature, 1.0 / (2 * mm), 1e-9);
  const Vec2 c(8 * mm, 2 * mm);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> angle(-kPi / 2, 0.0), radius(0.8 * mm, 3.2 * mm);
  for (int i = 0; i < 200; ++i) {
    const double phi = angle(rng), r = radius(rng);
    const Vec2 x = c + r * Vec2(std::cos(phi), std::sin(phi));
    const Curvilinear xi = p.project(x);
    EXPECT_NEAR(xi.s, 8 * mm + 2 * mm * (phi + kPi / 2), 1e-12);
    EXPECT_NEAR(xi.n, 2 * mm - r, 1e-12);  // left (towards the centre) positive
    EXPECT_NEAR(p.curvature_at(xi.s), 500.0, 1e-9);
    EXPECT_NEAR(p.heading_at(xi.s), phi + kPi / 2, 1e-12);
  }
  // The second leg: s = 8 + pi + (y - 2), n = 10 - x (left of travelling +y is -x).
  const Curvilinear xi = p.project({9 * mm, 6 * mm});
  EXPECT_NEAR(xi.s, (8 + kPi / 2 * 2 + 4) * mm, 1e-12);
  EXPECT_NEAR(xi.n, 1 * mm, 1e-12);
}

TEST(ReferencePath, VelocityMapInvertsCartesianKinematics) {
  // (4.33) is the inverse of (4.32), and (4.32) is d/dt of (4.30).
  const ReferencePath p = make({{0, 0}, {10 * mm, 0}, {10 * mm, 10 * mm}}, 2 * mm);
  for (double s : {3.0, 8.5, 9.7, 12.0})
    for (double n : {-0.4, 0.0, 0.6}) {
      const Curvilinear xi{s * mm, n * mm};
      const double th = p.heading_at(xi.s), rho = p.curvature_at(xi.s);
      Eigen::Matrix2d forward;  // (4.32)
      forward << std::cos(th) * (1 - xi.n * rho), -std::sin(th), std::sin(th) * (1 - xi.n * rho),
          std::cos(th);
      EXPECT_NEAR((p.velocity_map(xi) * forward - Eigen::Matrix2d::Identity()).norm(), 0.0, 1e-12);
      // d/dt (4.30) along (s', n') = (2, -1) mm/s by central differences.
      const Eigen::Vector2d rate(2 * mm, -1 * mm);
      const double e = 1e-4;
      const Vec2 v = (p.to_cartesian({xi.s + e * rate.x(), xi.n + e * rate.y()}) -
                      p.to_cartesian({xi.s - e * rate.x(), xi.n - e * rate.y()})) / (2 * e);
      EXPECT_NEAR((v - forward * rate).norm(), 0.0, 1e-7 * rate.norm());
    }
}

TEST(ReferencePath, HeunFollowsTheProjectionAtSecondOrder) {
  // Integrate (4.37)-(4.38) along a Cartesian motion around the arc (a spiral
  // about its centre), against the exact projection of its end point: error
  // O(dt^2). (Across a line-arc junction the curvature jumps and the order drops.)
  const ReferencePath p = make({{0, 0}, {10 * mm, 0}, {10 * mm, 10 * mm}}, 2 * mm);
  const Vec2 c(8 * mm, 2 * mm);
  auto radius = [](double t) { return 1.7 * mm + 0.2 * mm * std::sin(3 * t); };
  auto angle = [](double t) { return -kPi / 3 + 0.8 * t + 0.3 * t * t; };
  auto position = [&](double t) { return Vec2(c + radius(t) * Vec2(std::cos(angle(t)), std::sin(angle(t)))); };
  auto velocity = [&](double t) {
    const Vec2 e(std::cos(angle(t)), std::sin(angle(t))), f(-e.y(), e.x());
    return Vec2(0.6 * mm * std::cos(3 * t) * e + radius(t) * (0.8 + 0.6 * t) * f);
  };
  const double T = 0.7;  // the angle stays within the arc's quarter
  const Curvilinear exact = p.project(position(T));
  std::vector<double> errors;
  for (int n : {20, 40, 80, 160}) {
    const double dt = T / n;
    Curvilinear xi = p.project(position(0));
    for (int k = 0; k < n; ++k) xi = curvilinear_heun(p, xi, velocity(k * dt), velocity((k + 1) * dt), dt);
    errors.push_back(std::hypot(xi.s - exact.s, xi.n - exact.n));
  }
  for (std::size_t i = 1; i < errors.size(); ++i)
    EXPECT_NEAR(testing::observed_order(errors[i - 1], errors[i]), 2.0, 0.2) << i;
}

TEST(ReferencePath, RejectsFilletsThatDoNotFit) {
  ReferencePath p;
  std::string error;
  EXPECT_FALSE(ReferencePath::Create(std::vector<Vec2>{{0, 0}, {1 * mm, 0}, {1 * mm, 10 * mm}}, 2 * mm, &p, &error));
  EXPECT_NE(error.find("does not fit"), std::string::npos) << error;
  EXPECT_FALSE(ReferencePath::Create(std::vector<Vec2>{{0, 0}}, 0.0, &p, &error));
}

// ---- Closed paths ---------------------------------------------------------------

TEST(ReferencePath, ClosedSquareWithInscribedFilletIsACircle) {
  // A square of side 2a with fillets of radius a: every side is used up by its
  // two fillets, the loop is the inscribed circle (centre (a, a), length 2 pi a),
  // and s = 0 is the tangent point (a, 0) of the first side, heading +x.
  const double a = 3 * mm;
  const Vec2 c(a, a);
  const ReferencePath p = make({{0, 0}, {2 * a, 0}, {2 * a, 2 * a}, {0, 2 * a}, {0, 0}}, a);
  EXPECT_TRUE(p.closed());
  EXPECT_NEAR(p.length(), 2 * kPi * a, 1e-15);
  EXPECT_NEAR((p.point_at(0.0) - Vec2(a, 0)).norm(), 0.0, 1e-15);
  EXPECT_NEAR((p.point_at(p.length()) - Vec2(a, 0)).norm(), 0.0, 1e-15);
  EXPECT_NEAR(p.heading_at(0.0), 0.0, 1e-15);
  EXPECT_NEAR(std::remainder(p.heading_at(p.length()), 2 * kPi), 0.0, 1e-12);  // smooth joint
  for (const Vec2& x : p.sample(0.05 * mm)) EXPECT_NEAR((x - c).norm(), a, 1e-15);
  for (double phi : {-0.4, 0.3, 1.9, 3.0, 4.5}) {  // s = a (phi + pi/2) from the bottom
    const Vec2 x = c + 0.8 * a * Vec2(std::cos(phi), std::sin(phi));
    EXPECT_NEAR(p.project(x).s, a * (phi + kPi / 2), 1e-12) << phi;
    EXPECT_NEAR(p.project(x).n, 0.2 * a, 1e-12);
  }
}

TEST(ReferencePath, ClosedPolygonFilletsItsJoint) {
  // A 10 mm square with 2 mm fillets at all four corners, the joint (0, 0)
  // included: L = 4 (10 - 2 * 2) + 4 (pi/2) 2 mm; s = 0 at (2, 0) mm and the
  // joint arc of centre (2, 2) mm is the last piece.
  const ReferencePath p =
      make({{0, 0}, {10 * mm, 0}, {10 * mm, 10 * mm}, {0, 10 * mm}, {0, 0}}, 2 * mm);
  EXPECT_TRUE(p.closed());
  EXPECT_NEAR(p.length(), (24 + 4 * kPi) * mm, 1e-15);
  ASSERT_EQ(p.segments().size(), 8u);
  EXPECT_NEAR((p.point_at(0.0) - Vec2(2 * mm, 0)).norm(), 0.0, 1e-15);
  EXPECT_NEAR((p.point_at(p.length()) - Vec2(2 * mm, 0)).norm(), 0.0, 1e-15);
  const double mid_joint = p.length() - kPi / 2 * mm;  // the middle of the joint arc
  EXPECT_NEAR(p.curvature_at(mid_joint), 500.0, 1e-9);
  const Vec2 expected = Vec2(2 * mm, 2 * mm) + 2 * mm * Vec2(-std::sqrt(0.5), -std::sqrt(0.5));
  EXPECT_NEAR((p.point_at(mid_joint) - expected).norm(), 0.0, 1e-15);
  // An open copy keeps its sharp end points and has no joint arc.
  const ReferencePath open =
      make({{0, 0}, {10 * mm, 0}, {10 * mm, 10 * mm}, {0, 10 * mm}, {0, 1 * mm}}, 2 * mm);
  EXPECT_FALSE(open.closed());
  EXPECT_NEAR(open.length(), (8 + 6 + 6 + 7 + 3 * kPi) * mm, 1e-15);
}

TEST(ReferencePath, ClosureToleranceIsOneNanometre) {
  const double off = 0.5 * ReferencePath::kClosureTolerance;
  EXPECT_TRUE(make({{0, 0}, {5 * mm, 0}, {0, 5 * mm}, {off, 0}}, 0.0).closed());
  EXPECT_FALSE(make({{0, 0}, {5 * mm, 0}, {0, 5 * mm}, {1e-6, 0}}, 0.0).closed());
}

TEST(ReferencePath, RejectsAReversalAtTheClosingJoint) {
  // Interior turns 90, 135 and -45 degrees; the joint turns from 180 to 0 degrees.
  ReferencePath p;
  std::string error;
  EXPECT_FALSE(ReferencePath::Create(
      std::vector<Vec2>{{0, 0}, {2 * mm, 0}, {2 * mm, 1 * mm}, {1 * mm, 0}, {0, 0}}, 0.0, &p,
      &error));
  EXPECT_NE(error.find("closing joint"), std::string::npos) << error;
  EXPECT_FALSE(
      ReferencePath::Create(std::vector<Vec2>{{0, 0}, {2 * mm, 0}, {0, 0}}, 0.0, &p, &error));
}

// ---- Progress-following projection -------------------------------------------------

TEST(ReferencePath, ProjectNearKeepsToItsWindow) {
  const ReferencePath line = make({{0, 0}, {10 * mm, 0}}, 0.0);
  const Vec2 x(7 * mm, 1 * mm);
  Curvilinear xi = line.project_near(x, 2 * mm, 1 * mm);  // s in [1, 3] mm: the end s = 3 mm
  EXPECT_NEAR(xi.s, 3 * mm, 1e-15);
  EXPECT_NEAR(xi.n, std::sqrt(17.0) * mm, 1e-15);
  xi = line.project_near(x, -3 * mm, 1 * mm);  // on the extension before the start
  EXPECT_NEAR(xi.s, -2 * mm, 1e-15);
  EXPECT_NEAR(xi.n, std::sqrt(82.0) * mm, 1e-15);
  xi = line.project_near(x, 6.5 * mm, 1 * mm);  // the free closest point lies inside
  EXPECT_NEAR(xi.s, 7 * mm, 1e-15);
  EXPECT_NEAR(xi.n, 1 * mm, 1e-15);
  xi = line.project_near({14 * mm, -1 * mm}, 12 * mm, 1 * mm);  // past the end
  EXPECT_NEAR(xi.s, 13 * mm, 1e-15);
  EXPECT_NEAR(xi.n, -std::sqrt(2.0) * mm, 1e-15);

  // On the arc of centre (8, 2) mm, radius 2 mm (s = 8 mm + 2 mm (psi + pi/2)):
  // a point at psi = -pi/4 and 1.5 mm from the centre, with the window ending
  // at s = 8.5 mm, i.e. psi = -pi/2 + 0.25.
  const ReferencePath arc = make({{0, 0}, {10 * mm, 0}, {10 * mm, 10 * mm}}, 2 * mm);
  const Vec2 c(8 * mm, 2 * mm), y = c + 1.5 * mm * Vec2(std::cos(-kPi / 4), std::sin(-kPi / 4));
  xi = arc.project_near(y, 8.2 * mm, 0.3 * mm);
  EXPECT_NEAR(xi.s, 8.5 * mm, 1e-15);
  const double psi = -kPi / 2 + 0.25;
  EXPECT_NEAR(std::abs(xi.n), (c + 2 * mm * Vec2(std::cos(psi), std::sin(psi)) - y).norm(), 1e-15);
  xi = arc.project_near(y, 9 * mm, 1 * mm);
  EXPECT_NEAR(xi.s, (8 + kPi / 2) * mm, 1e-12);
  EXPECT_NEAR(xi.n, 0.5 * mm, 1e-12);
  EXPECT_NEAR(arc.project_near(y, 9 * mm, 0.0).s, 9 * mm, 1e-15);
}

TEST(ProgressTracker, FollowsAFigureEightThroughItsCrossing) {
  // The polyline (0,0) -> (10,10) -> (10,0) -> (0,10) mm crosses itself at
  // (5, 5) mm, at s = 5 sqrt 2 and s = 15 sqrt 2 + 10 mm. Walking along it in
  // 0.1 mm steps the tracked s is the walked arc length; the global projection
  // jumps back to the first branch at the second pass.
  const std::vector<Vec2> corners{{0, 0}, {10 * mm, 10 * mm}, {10 * mm, 0}, {0, 10 * mm}};
  const ReferencePath p = make(corners, 0.0);
  ProgressTracker tracker(p, 0.5 * mm);
  double walked = 0.0, last = -1.0;
  for (std::size_t leg = 0; leg + 1 < corners.size(); ++leg) {
    const Vec2 d = corners[leg + 1] - corners[leg];
    const int steps = int(std::round(d.norm() / (0.1 * mm)));
    for (int k = leg == 0 ? 0 : 1; k <= steps; ++k) {
      const double u = d.norm() * k / steps;
      const Curvilinear xi = tracker.update(corners[leg] + u * d.normalized());
      EXPECT_NEAR(xi.s, walked + u, 1e-12);
      EXPECT_NEAR(xi.n, 0.0, 1e-12);
      EXPECT_GT(xi.s, last);
      last = xi.s;
    }
    walked += d.norm();
  }
  EXPECT_NEAR(tracker.s(), p.length(), 1e-12);
  const double second_pass = (15 * std::sqrt(2.0) + 10) * mm;
  EXPECT_NEAR((p.point_at(second_pass) - Vec2(5 * mm, 5 * mm)).norm(), 0.0, 1e-15);
  EXPECT_NEAR(p.project({5 * mm, 5 * mm}).s, 5 * std::sqrt(2.0) * mm, 1e-12);
}

TEST(ProgressTracker, FollowsAFilletedClosedFigureEight) {
  // The same figure closed and filleted at 1 mm: its four turns, the joint's
  // included, are of 135 degrees, each cutting 2 tan(67.5 deg) mm of straight
  // for an arc of 1 mm * 3 pi / 4:
  //   L = (2 * 10 sqrt 2 + 2 * 10) - 8 tan(3 pi / 8) + 4 * 3 pi / 4  mm.
  // The walk is the path's own (s, n) at n = 0.3 mm sin(s / 2 mm), which the
  // arcs of radius 1 mm and the lines project back to exactly.
  const ReferencePath p =
      make({{0, 0}, {10 * mm, 10 * mm}, {10 * mm, 0}, {0, 10 * mm}, {0, 0}}, 1 * mm);
  ASSERT_TRUE(p.closed());
  EXPECT_NEAR(p.length(), (20 * std::sqrt(2.0) + 20 - 8 * std::tan(3 * kPi / 8) + 3 * kPi) * mm,
              1e-14);
  ProgressTracker tracker(p);  // the default 2 mm window
  const int steps = 2000;
  double last = -1.0;
  bool global_jumps = false;
  for (int k = 0; k <= steps; ++k) {
    const double s = p.length() * k / steps, n = 0.3 * mm * std::sin(s / (2 * mm));
    const Vec2 x = p.to_cartesian({s, n});
    const Curvilinear xi = tracker.update(x);
    EXPECT_NEAR(xi.s, s, 1e-11) << k;
    EXPECT_NEAR(xi.n, n, 1e-11) << k;
    EXPECT_GT(xi.s, last);
    last = xi.s;
    global_jumps = global_jumps || std::abs(p.project(x).s - s) > 1 * mm;
  }
  EXPECT_TRUE(global_jumps);  // the global projection alone would jump branches
}

TEST(ProgressTracker, StartsALoopAtZeroAndEndsItAtItsLength) {
  // The inscribed circle of radius a from a square: s = a (phi + pi/2) along
  // the lap phi = -pi/2 ... 3 pi/2, starting on the joint itself.
  const double a = 3 * mm;
  const Vec2 c(a, a);
  const ReferencePath p = make({{0, 0}, {2 * a, 0}, {2 * a, 2 * a}, {0, 2 * a}, {0, 0}}, a);
  for (double r : {a, 0.9 * a, 1.1 * a}) {
    ProgressTracker tracker(p);
    const int steps = 720;
    for (int k = 0; k <= steps; ++k) {
      const double phi = -kPi / 2 + 2 * kPi * k / steps;
      const Curvilinear xi = tracker.update(c + r * Vec2(std::cos(phi), std::sin(phi)));
      EXPECT_NEAR(xi.s, a * (phi + kPi / 2), 1e-12) << r << " " << k;
      EXPECT_NEAR(xi.n, a - r, 1e-12);
    }
    EXPECT_NEAR(tracker.s(), p.length(), 1e-12);
  }
}

// ---- Speed reference ------------------------------------------------------------------

SpeedProfile make_profile(const ReferencePath& path, const SpeedProfileOptions& options) {
  SpeedProfile profile;
  std::string error;
  EXPECT_TRUE(SpeedProfile::Create(path, options, &profile, &error)) << error;
  return profile;
}

TEST(SpeedProfile, SlowsDownBeforeAnArcAndStopsAtTheEnd) {
  // (0,0) -> (10,0) -> (10,10) mm, 2 mm fillet: the arc s in [8, 8 + pi] mm has
  // kappa = 1/R exactly. v_max 3 mm/s, a_lat 1 mm/s^2, a_brake 0.5 mm/s^2:
  //   in the arc              v = sqrt(a_lat R)                       = 1.414 mm/s
  //   d before the arc        v = min(v_max, sqrt(a_lat R + 2 a_brake d))
  //   d after the arc         v = min(sqrt(a_lat R + 2 a_brake d),   (accelerating)
  //                                   sqrt(2 a_brake (L - s)))          (stopping at L)
  const double R = 2 * mm;
  const ReferencePath p = make({{0, 0}, {10 * mm, 0}, {10 * mm, 10 * mm}}, R);
  SpeedProfileOptions o;
  o.max_speed = 3e-3;
  o.lateral_acceleration = 1e-3;
  o.braking = 0.5e-3;
  const SpeedProfile v = make_profile(p, o);
  const double arc_start = 8 * mm, arc_end = (8 + kPi) * mm, L = p.length();
  const double v_arc = std::sqrt(o.lateral_acceleration * R);
  for (double s : {8.0, 8.1, 9.0, 10.5, 11.0}) {
    EXPECT_NEAR(v.speed(s * mm), v_arc, 1e-3 * v_arc) << s;
    EXPECT_NEAR(v.curvature(s * mm), 1 / R, 1e-9);
  }
  EXPECT_NEAR(v.curvature(4 * mm), 0.0, 0.0);
  for (double d : {0.0, 0.5, 1.0, 3.0, 6.9, 7.5, 8.0}) {
    const double expected =
        std::min(o.max_speed, std::sqrt(v_arc * v_arc + 2 * o.braking * d * mm));
    EXPECT_NEAR(v.speed(arc_start - d * mm), expected, 1e-3 * expected) << d;
  }
  for (double d : {0.5, 2.0, 4.0, 6.0, 7.5}) {
    const double s = arc_end + d * mm;
    const double expected = std::min(std::sqrt(v_arc * v_arc + 2 * o.braking * d * mm),
                                     std::sqrt(2 * o.braking * (L - s)));
    EXPECT_NEAR(v.speed(s), expected, 1e-3 * expected) << d;
  }
  EXPECT_EQ(v.speed(L), 0.0);
  EXPECT_EQ(v.speed(L + 1 * mm), 0.0);
  EXPECT_EQ(v.speed(-1 * mm), o.max_speed);
  for (std::size_t i = 1; i < v.abscissae().size(); ++i)
    EXPECT_LE(v.abscissae()[i] - v.abscissae()[i - 1], o.spacing * (1 + 1e-12));

  // Without an end constraint the last straight accelerates up to v_max.
  o.end_speed = std::numeric_limits<double>::infinity();
  const SpeedProfile free_end = make_profile(p, o);
  EXPECT_NEAR(free_end.speed(L), o.max_speed, 1e-15);
  EXPECT_NEAR(free_end.speed(arc_end + 4 * mm), std::sqrt(v_arc * v_arc + 2 * o.braking * 4 * mm),
              1e-6 * mm);
  o.end_speed = 1e-3;
  EXPECT_NEAR(make_profile(p, o).speed(L), 1e-3, 1e-15);
}

TEST(SpeedProfile, SpreadsASharpCornerOverItsWindow) {
  // A sharp corner of turn phi at s = 10 mm has kappa = phi / w over the window
  // w = 1 mm centred on it: v = sqrt(a_lat w / phi) there and
  // sqrt(a_lat w / phi + 2 a_brake d) at d before or after the window.
  SpeedProfileOptions o;
  o.max_speed = 3e-3;
  o.lateral_acceleration = 1e-3;
  o.braking = 0.5e-3;
  o.end_speed = -1.0;
  for (double degrees : {90.0, 120.0, 150.0}) {
    const double phi = degrees * kPi / 180;
    const ReferencePath p =
        make({{0, 0},
              {10 * mm, 0},
              Vec2(Vec2(10 * mm, 0) + 10 * mm * Vec2(std::cos(phi), std::sin(phi)))},
             0.0);
    const SpeedProfile v = make_profile(p, o);
    const double w = o.corner_window, v_corner = std::sqrt(o.lateral_acceleration * w / phi);
    for (double s : {9.5, 9.8, 10.0, 10.3, 10.5}) {
      EXPECT_NEAR(v.speed(s * mm), v_corner, 1e-3 * v_corner) << degrees << " " << s;
      EXPECT_NEAR(v.curvature(s * mm), phi / w, 1e-9);
    }
    EXPECT_EQ(v.curvature(9.4 * mm), 0.0);
    EXPECT_EQ(v.curvature(10.6 * mm), 0.0);
    for (double d : {0.2, 1.0, 3.0}) {
      const double expected =
          std::min(o.max_speed, std::sqrt(v_corner * v_corner + 2 * o.braking * d * mm));
      EXPECT_NEAR(v.speed(9.5 * mm - d * mm), expected, 1e-3 * expected) << degrees << " " << d;
      EXPECT_NEAR(v.speed(10.5 * mm + d * mm), expected, 1e-3 * expected) << degrees << " " << d;
    }
  }
}

TEST(SpeedProfile, IsPeriodicOnALoop) {
  // The 10 mm square with 2 mm fillets, closed: s = 0 leaves the joint arc, so
  // v(0) = v(L) = sqrt(a_lat R), and on the first side (6 mm of straight
  // between two arcs) v = min(sqrt(a_lat R + 2 a_brake s), sqrt(a_lat R + 2 a_brake (6 mm - s))).
  const double R = 2 * mm;
  const ReferencePath p = make({{0, 0}, {10 * mm, 0}, {10 * mm, 10 * mm}, {0, 10 * mm}, {0, 0}}, R);
  SpeedProfileOptions o;
  o.max_speed = 3e-3;
  o.lateral_acceleration = 1e-3;
  o.braking = 0.5e-3;
  const SpeedProfile v = make_profile(p, o);
  const double v_arc = std::sqrt(o.lateral_acceleration * R);
  EXPECT_NEAR(v.speed(0.0), v_arc, 1e-15);
  EXPECT_NEAR(v.speed(p.length()), v_arc, 1e-15);  // the end speed does not apply to a loop
  for (double s : {1.0, 2.0, 4.0, 5.0}) {
    const double expected = std::sqrt(v_arc * v_arc + 2 * o.braking * std::min(s, 6 - s) * mm);
    EXPECT_NEAR(v.speed(s * mm), expected, 1e-3 * expected) << s;
  }
  EXPECT_NEAR(v.speed(p.length() - 0.5 * mm), v_arc, 1e-15);  // on the joint arc
  // Sharp, the joint is a 90 degree corner split between the two ends:
  // v(0) = v(L) = sqrt(a_lat w / (pi / 2)).
  const ReferencePath sharp =
      make({{0, 0}, {10 * mm, 0}, {10 * mm, 10 * mm}, {0, 10 * mm}, {0, 0}}, 0.0);
  const SpeedProfile w = make_profile(sharp, o);
  const double v_corner = std::sqrt(o.lateral_acceleration * o.corner_window / (kPi / 2));
  EXPECT_NEAR(w.speed(0.0), v_corner, 1e-15);
  EXPECT_NEAR(w.speed(sharp.length()), v_corner, 1e-15);
  EXPECT_NEAR(w.curvature(0.4 * mm), kPi / 2 / o.corner_window, 1e-9);
  EXPECT_NEAR(w.curvature(sharp.length() - 0.4 * mm), kPi / 2 / o.corner_window, 1e-9);
  EXPECT_NEAR(w.speed(2 * mm), std::sqrt(v_corner * v_corner + 2 * o.braking * 1.5 * mm),
              1e-3 * v_corner);
}

TEST(SpeedProfile, RejectsInvalidOptions) {
  const ReferencePath p = make({{0, 0}, {10 * mm, 0}}, 0.0);
  SpeedProfile v;
  std::string error;
  SpeedProfileOptions o;
  o.braking = 0.0;
  EXPECT_FALSE(SpeedProfile::Create(p, o, &v, &error));
  o = {};
  o.corner_window = std::numeric_limits<double>::quiet_NaN();
  EXPECT_FALSE(SpeedProfile::Create(p, o, &v, &error));
  EXPECT_FALSE(SpeedProfile::Create(ReferencePath(), SpeedProfileOptions(), &v, &error));
}

}  // namespace
}  // namespace marangoni::mpc

namespace marangoni::mpc {
namespace {

// At an acute corner (a 150 degree turn) a droplet that overshoots and comes
// back along the branch it came by is on that branch (|n| ~ 0) for a tracker
// without a floor; with backtrack = 1 mm the abscissa never drops more than
// 1 mm below the furthest reached, and the droplet is reported off the path.
TEST(ProgressTracker, BacktrackFloorAtAnAcuteCorner) {
  const double turn = 150.0 * M_PI / 180.0;
  const Vec2 corner(10 * mm, 3 * mm);
  const Vec2 leg2 = corner + 8 * mm * Vec2(std::cos(turn), std::sin(turn));
  ReferencePath path;
  std::string error;
  ASSERT_TRUE(ReferencePath::Create(std::vector<Vec2>{{2 * mm, 3 * mm}, corner, leg2}, 0.0, &path, &error));
  ProgressTracker free(path, 2 * mm), floored(path, 2 * mm, 1 * mm);
  auto walk = [&](const Vec2& x) {
    free.update(x);
    return floored.update(x);
  };
  for (int i = 0; i <= 170; ++i) walk({(2 + 0.05 * i) * mm, 3 * mm});  // to 0.5 mm past the corner
  Curvilinear a{}, b{};
  for (int i = 0; i <= 90; ++i) {
    b = walk({(10.5 - 0.05 * i) * mm, 3 * mm});  // back to x = 6 mm
    EXPECT_GE(floored.s(), floored.furthest() - 1 * mm - 1e-12);
  }
  a = path.project_near({6 * mm, 3 * mm}, free.s(), 0.0);
  EXPECT_NEAR(free.s(), 4 * mm, 1e-9);  // followed back down the first leg
  EXPECT_NEAR(std::abs(a.n), 0.0, 1e-12);
  // Floored: 4 mm before the corner the admissible points are the first leg
  // from s = 7 mm (3 mm away) and the second leg (4 sin 30 deg = 2 mm away).
  EXPECT_GE(std::abs(b.n), 2 * mm - 1e-9);
  EXPECT_LE(std::abs(b.n), 3 * mm + 1e-9);
  EXPECT_GE(floored.s(), 7 * mm - 1e-9);
}

}  // namespace
}  // namespace marangoni::mpc
