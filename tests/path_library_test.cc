// The path library against its promises: every case builds, fits the dish of
// scenarios/sec4_4_pulse_sum_mpc.toml with the margin, has a length of 15 to
// 40 mm and arcs of radius >= 1.5 mm, and the shapes' closed forms (circle
// radii and lengths, corner and rectangle lengths, the wall distance, the
// Lissajous crossing at the centre, the random walk's uniform doubles from an
// independent mt19937_64).
#include "marangoni/mpc/path_library.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <optional>
#include <random>
#include <set>

namespace marangoni::mpc {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr double mm = 1e-3;
const solvers::Box kDish{{0.0, 0.0}, {16 * mm, 12 * mm}};
const Vec2 kCentre(8 * mm, 6 * mm);

ReferencePath build(const PathCase& c) {
  ReferencePath p;
  std::string error;
  EXPECT_TRUE(ReferencePath::Create(c.waypoints, c.fillet_radius, &p, &error))
      << c.name << ": " << error;
  return p;
}

// The smallest distance of the path's samples (every 0.05 mm) to the walls.
double wall_clearance(const ReferencePath& p, const solvers::Box& box) {
  double d = std::numeric_limits<double>::infinity();
  for (const Vec2& x : p.sample(0.05 * mm))
    d = std::min({d, x.x() - box.lower.x(), box.upper.x() - x.x(), x.y() - box.lower.y(),
                  box.upper.y() - x.y()});
  return d;
}

void expect_valid(const PathCase& c) {
  const ReferencePath p = build(c);
  if (p.segments().empty()) return;
  EXPECT_GE(p.length(), 15 * mm) << c.name;
  EXPECT_LE(p.length(), 40 * mm) << c.name;
  EXPECT_GE(wall_clearance(p, kDish), kPathMargin - 1e-12) << c.name;
  for (const PathSegment& g : p.segments())
    if (g.curvature != 0.0) {
      EXPECT_GE(1.0 / std::abs(g.curvature), kMinFilletRadius * (1 - 1e-12)) << c.name;
    }
  // The start: at most 2 mm off the path's s = 0, and a 1 mm droplet inside the dish.
  EXPECT_LE((c.start - p.point_at(0.0)).norm(), 2 * mm * (1 + 1e-12)) << c.name;
  EXPECT_TRUE(kDish.contains(c.start.array() - 1 * mm) && kDish.contains(c.start.array() + 1 * mm))
      << c.name;
}

// The first crossing of two pieces of the sampled path more than `apart` m of
// arc length apart both ways round (a loop's joint is no crossing), if any.
std::optional<Vec2> self_crossing(const ReferencePath& p, double apart) {
  const double h = 0.05 * mm;
  const int n = int(std::ceil(p.length() / h));
  std::vector<Vec2> x;
  for (int i = 0; i <= n; ++i) x.push_back(p.point_at(p.length() * i / n));
  const auto cross = [](const Vec2& a, const Vec2& b) { return a.x() * b.y() - a.y() * b.x(); };
  for (int i = 0; i < n; ++i)
    for (int j = i + int(apart / h) + 2; j < std::min(n, n + i - int(apart / h) - 2); ++j) {
      const Vec2 r = x[i + 1] - x[i], q = x[j + 1] - x[j], d = x[j] - x[i];
      const double den = cross(r, q);
      if (den == 0.0) continue;
      const double t = cross(d, q) / den, u = cross(d, r) / den;
      if (t >= 0 && t <= 1 && u >= 0 && u <= 1) return x[i] + t * r;
    }
  return std::nullopt;
}

TEST(PathLibrary, EverySuiteCaseIsValidAndEveryClassIsThere) {
  const std::vector<PathCase> suite = path_suite(kDish, 7);
  std::set<std::string> names, classes;
  int offsets = 0;
  for (const PathCase& c : suite) {
    expect_valid(c);
    names.insert(c.name);
    classes.insert(c.path_class);
    if ((c.start - build(c).point_at(0.0)).norm() > 0.1 * mm) ++offsets;
  }
  EXPECT_EQ(names.size(), suite.size());  // unique names
  EXPECT_EQ(classes, (std::set<std::string>{"s_curve", "circle", "closed_loop", "lissajous",
                                            "corner", "near_wall", "spiral", "random_smooth"}));
  EXPECT_GE(offsets, 4);
  for (const char* name :
       {"corner_90_sharp", "corner_120_sharp", "corner_150_sharp", "corner_90_fillet_2mm",
        "corner_120_fillet_2mm", "corner_150_fillet_2mm"})
    EXPECT_EQ(names.count(name), 1u) << name;
}

TEST(PathLibrary, SuiteIsDeterministicForASeed) {
  const std::vector<PathCase> a = path_suite(kDish, 7), b = path_suite(kDish, 7),
                              c = path_suite(kDish, 8);
  ASSERT_EQ(a.size(), b.size());
  ASSERT_EQ(a.size(), c.size());
  int differ = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].name, b[i].name);
    EXPECT_EQ(a[i].waypoints, b[i].waypoints);
    EXPECT_EQ(a[i].start, b[i].start);
    if (a[i].waypoints != c[i].waypoints) ++differ;
  }
  EXPECT_GE(differ, 3);  // the random smooth paths
}

TEST(PathLibrary, CirclesAreCirclesAndClosed) {
  for (double r : {3 * mm, 4 * mm}) {
    const ReferencePath p = build(circle(kDish, r));
    EXPECT_TRUE(p.closed());
    EXPECT_NEAR(p.length(), 2 * kPi * r, 1e-12);
    for (const Vec2& x : p.sample(0.05 * mm)) EXPECT_NEAR((x - kCentre).norm(), r, 1e-12);
    EXPECT_NEAR((p.point_at(0.0) - (kCentre - Vec2(0, r))).norm(), 0.0, 1e-15);  // the bottom
  }
  const ReferencePath arc = build(circle_arc(kDish, 4 * mm, 330.0));
  EXPECT_FALSE(arc.closed());
  EXPECT_NEAR(arc.length(), 330.0 / 360.0 * 2 * kPi * 4 * mm, 1e-12);
  for (const Vec2& x : arc.sample(0.05 * mm)) EXPECT_NEAR((x - kCentre).norm(), 4 * mm, 1e-12);
  const double end = -kPi / 2 + 330.0 * kPi / 180;
  EXPECT_NEAR(
      (arc.point_at(arc.length()) - (kCentre + 4 * mm * Vec2(std::cos(end), std::sin(end)))).norm(),
      0.0, 1e-12);
}

TEST(PathLibrary, ClosedLoopsAndCornersHaveTheirLengths) {
  // The rounded rectangle: L = 2 (11 + 7) mm - 8 r + 2 pi r.
  const double r = 2 * mm;
  const ReferencePath rectangle = build(rounded_rectangle(kDish, r));
  EXPECT_TRUE(rectangle.closed());
  EXPECT_NEAR(rectangle.length(), 36 * mm - 8 * r + 2 * kPi * r, 1e-12);
  // Corners: legs l = min(13 mm, 9 mm / sin phi) inside the dish less its
  // margins; L = 2 l - 2 R tan(phi / 2) + R phi.
  for (double degrees : {90.0, 120.0, 150.0})
    for (double fillet : {0.0, 2 * mm}) {
      const double phi = degrees * kPi / 180, leg = std::min(13 * mm, 9 * mm / std::sin(phi));
      const ReferencePath p = build(corner(kDish, degrees, fillet));
      EXPECT_NEAR(p.length(), 2 * leg - 2 * fillet * std::tan(phi / 2) + fillet * phi, 1e-12)
          << degrees;
      EXPECT_NEAR(std::remainder(p.heading_at(p.length()) - p.heading_at(0.0) - phi, 2 * kPi), 0.0,
                  1e-12);
      EXPECT_EQ(p.segments().size(), fillet > 0.0 ? 3u : 2u);
    }
}

TEST(PathLibrary, NearWallRunsTwoMillimetresFromTheWalls) {
  const ReferencePath p = build(line_near_wall(kDish));
  EXPECT_GE(wall_clearance(p, kDish), kPathMargin - 1e-12);
  double bottom = 1.0, right = 1.0;
  for (const Vec2& x : p.sample(0.05 * mm))
    bottom = std::min(bottom, x.y() - kDish.lower.y()),
    right = std::min(right, kDish.upper.x() - x.x());
  EXPECT_NEAR(bottom, kNearWallDistance, 1e-15);
  EXPECT_NEAR(right, kNearWallDistance, 1e-15);
  // Along the bottom wall from x = 1.5 mm to the fillet at x = 12 mm, at y = 2 mm.
  for (double s : {0.0, 5 * mm, 10.5 * mm}) EXPECT_NEAR(p.point_at(s).y(), 2 * mm, 1e-15);
  EXPECT_NEAR(p.length(), (12.5 + 8.5 - 4) * mm + kPi * mm, 1e-12);
}

TEST(PathLibrary, LissajousCrossesItselfAtTheCentre) {
  const PathCase c = lissajous(kDish);
  const ReferencePath p = build(c);
  EXPECT_TRUE(p.closed());
  const std::optional<Vec2> crossing = self_crossing(p, 5 * mm);
  ASSERT_TRUE(crossing.has_value());
  EXPECT_NEAR((*crossing - kCentre).norm(), 0.0,
              0.05 * mm);  // x = A sin t = 0 = B sin 2t at t = pi
  // Its length: the curve's ∫ |(A cos t, 2B cos 2t)| dt by the midpoint rule,
  // which the inscribed 40-gon and its fillets undercut by < 1 %.
  double curve = 0.0;
  const int n = 100000;
  for (int i = 0; i < n; ++i) {
    const double t = 2 * kPi * (i + 0.5) / n;
    curve += std::hypot(6.5 * mm * std::cos(t), 5 * mm * std::cos(2 * t)) * 2 * kPi / n;
  }
  EXPECT_LT(p.length(), curve);
  EXPECT_GT(p.length(), 0.99 * curve);
  // The other shapes do not cross themselves.
  for (const PathCase& other :
       {circle(kDish), rounded_rectangle(kDish), s_curve(kDish), spiral(kDish, true)})
    EXPECT_FALSE(self_crossing(build(other), 1 * mm).has_value()) << other.name;
}

TEST(PathLibrary, SpiralsRunBetweenTheirRadii) {
  // r = 2.2 mm + b theta out to 4.4 mm about the dish's centre.
  const ReferencePath out = build(spiral(kDish, false)), in = build(spiral(kDish, true));
  EXPECT_NEAR((out.point_at(0.0) - kCentre).norm(), 2.2 * mm, 1e-15);
  EXPECT_NEAR((out.point_at(out.length()) - kCentre).norm(), 4.4 * mm, 1e-15);
  EXPECT_NEAR((in.point_at(0.0) - kCentre).norm(), 4.4 * mm, 1e-15);
  EXPECT_NEAR(in.length(), out.length(), 1e-12);
  double last = 0.0;
  for (double s = 0.0; s <= out.length(); s += 0.5 * mm) {  // the distance to the pole grows
    const double r = (out.point_at(s) - kCentre).norm();
    EXPECT_GT(r, last - 0.02 * mm) << s;
    last = r;
  }
}

TEST(PathLibrary, RandomSmoothPathsForManySeeds) {
  for (std::uint64_t seed = 0; seed < 200; ++seed) {
    const PathCase c = random_smooth(kDish, seed);
    expect_valid(c);
    for (std::size_t i = 1; i + 1 < c.waypoints.size(); ++i) {
      const Vec2 a = c.waypoints[i] - c.waypoints[i - 1], b = c.waypoints[i + 1] - c.waypoints[i];
      EXPECT_LE(std::acos(std::clamp(a.dot(b) / (a.norm() * b.norm()), -1.0, 1.0)),
                kPi / 3 + 1e-12);
    }
  }
  // The portable uniform doubles of std::mt19937_64(42), (u >> 11) 2^-53, by an
  // independent Python mt19937_64 (which reproduces the standard's 10000th
  // output 9981545732273789042 of the default seed).
  std::mt19937_64 rng(42);
  EXPECT_EQ(internal::uniform01(rng), 0.755155532954539);
  EXPECT_EQ(internal::uniform01(rng), 0.6390313938546974);
  EXPECT_EQ(internal::uniform01(rng), 0.7521452007480266);
  const PathCase c = random_smooth(kDish, 42);
  EXPECT_EQ(random_smooth(kDish, 42).waypoints, c.waypoints);
}

TEST(PathLibrary, ProgressTrackerFollowsTheFigureEight) {
  // Along the library's Lissajous path at a 0.3 mm lateral offset the tracked
  // s is the walked one through both passes of the crossing.
  const ReferencePath p = build(lissajous(kDish));
  ProgressTracker tracker(p, 1 * mm);
  const int steps = 3000;
  for (int k = 0; k <= steps; ++k) {
    const double s = p.length() * k / steps;
    EXPECT_NEAR(tracker.update(p.to_cartesian({s, 0.3 * mm})).s, s, 1e-11) << k;
  }
}

}  // namespace
}  // namespace marangoni::mpc
