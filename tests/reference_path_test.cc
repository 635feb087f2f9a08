// Curvilinear coordinates (4.29)-(4.38) against closed forms on a line and an arc.
#include "marangoni/mpc/reference_path.h"

#include <gtest/gtest.h>

#include <cmath>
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

}  // namespace
}  // namespace marangoni::mpc
