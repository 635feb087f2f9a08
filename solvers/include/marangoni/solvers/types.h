// Small value types shared by the models. SI units throughout (m, s, W, K, kg).
#pragma once

#include <Eigen/Core>
#include <cstddef>

namespace marangoni::solvers {

using Vec2 = Eigen::Vector2d;

// Axis-aligned rectangle [lower, upper], m.
struct Box {
  Vec2 lower = Vec2::Zero();
  Vec2 upper = Vec2::Zero();
  bool contains(const Vec2& p) const {
    return (p.array() >= lower.array()).all() && (p.array() <= upper.array()).all();
  }
  Vec2 clamp(const Vec2& p) const { return p.cwiseMax(lower).cwiseMin(upper); }
  bool operator==(const Box& o) const { return lower == o.lower && upper == o.upper; }
};

// A regular grid of nx by ny points covering `box` (end points included).
struct Grid {
  Box box;
  std::size_t nx = 0;
  std::size_t ny = 0;
  double dx() const { return nx > 1 ? (box.upper.x() - box.lower.x()) / double(nx - 1) : 0.0; }
  double dy() const { return ny > 1 ? (box.upper.y() - box.lower.y()) / double(ny - 1) : 0.0; }
  Vec2 point(std::size_t i, std::size_t j) const {
    return {box.lower.x() + double(i) * dx(), box.lower.y() + double(j) * dy()};
  }
};

// Thermal properties of the liquid layer (Tab. 3.2).
struct LiquidProperties {
  double density = 997.0;        // rho, kg/m^3
  double specific_heat = 4186.0; // c_p, J/(kg K)
  double conductivity = 0.6;     // k, W/(m K)
  double thickness = 1.4e-3;     // l_z, m
  double absorption = 70.7;      // beta, 1/m (2.11)
  double heat_capacity() const { return density * specific_heat; }           // J/(m^3 K)
  double diffusivity() const { return conductivity / heat_capacity(); }      // alpha, m^2/s
  bool operator==(const LiquidProperties&) const = default;
};

// Gaussian beam (2.13); radius 0 is the point source (2.14).
struct LaserBeam {
  double radius = 1.02e-3;  // r_L, m (Tab. 3.4)
  // Incident intensity I_0 (2.13) at distance r for power p, W/m^2.
  double intensity(double r, double power) const;
  bool operator==(const LaserBeam&) const = default;
};

}  // namespace marangoni::solvers
