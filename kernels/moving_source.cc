#include "marangoni/kernels/moving_source.h"

#include <algorithm>
#include <cmath>
#include <numbers>

namespace marangoni::kernels {

FieldSample moving_point_source(const PulseConstants& c, double power, double speed, double xi,
                                double eta) {
  const double conductivity = c.diffusivity * c.heat_capacity;  // k = alpha rho c_p
  const double a = c.absorption * power / (2.0 * std::numbers::pi * conductivity);
  const double sigma = speed / (2.0 * c.diffusivity);  // 1/m
  const double r = std::hypot(xi, eta);
  const double sr = sigma * r;
  const double decay = std::exp(-sigma * xi);
  const double k0 = std::cyl_bessel_k(0.0, sr), k1 = std::cyl_bessel_k(1.0, sr);
  FieldSample f;
  f.temperature = a * k0 * decay;                                 // (2.49)
  f.gradient_x = -sigma * a * decay * (k1 * xi / r + k0);         // (3.11)
  f.gradient_y = -sigma * a * decay * k1 * eta / r;
  return f;
}

namespace {

// 20-point Gauss-Legendre on [-1, 1]: nodes and weights by Newton on P_20.
struct GaussLegendre {
  static constexpr int kN = 20;
  double x[kN], w[kN];
  GaussLegendre() {
    for (int i = 0; i < kN; ++i) {
      double z = std::cos(std::numbers::pi * (i + 0.75) / (kN + 0.5));
      for (int it = 0; it < 100; ++it) {
        double p0 = 1.0, p1 = 0.0;
        for (int j = 1; j <= kN; ++j) {
          const double p2 = p1;
          p1 = p0;
          p0 = ((2.0 * j - 1.0) * z * p1 - (j - 1.0) * p2) / j;
        }
        const double dp = kN * (z * p0 - p1) / (z * z - 1.0);
        const double dz = p0 / dp;
        z -= dz;
        if (std::abs(dz) < 1e-16) {
          x[i] = z;
          w[i] = 2.0 / ((1.0 - z * z) * dp * dp);
          break;
        }
        x[i] = z;
        w[i] = 2.0 / ((1.0 - z * z) * dp * dp);
      }
    }
  }
};

const GaussLegendre& gauss_legendre() {
  static const GaussLegendre rule;
  return rule;
}

}  // namespace

double moving_gaussian_source_gradient(const PulseConstants& c, double power, double v, double xi) {
  const double alpha = c.diffusivity;
  const double r2 = c.beam_radius_squared;
  auto f = [&](double a) {
    const double off = xi + v * a, s = 8.0 * alpha * a + r2;
    return off / (s * s) * std::exp(-2.0 * off * off / s);
  };
  const GaussLegendre& gl = gauss_legendre();
  // Geometric intervals from a tenth of the beam's diffusion time.
  double a0 = 0.0, h = std::max(r2, 1e-12) / (8.0 * alpha) * 0.1;
  double sum = 0.0;
  const double turn = std::abs(xi) / v;  // where the offset xi + v a stops shrinking
  for (int interval = 0; interval < 1000; ++interval) {
    const double a1 = a0 + h, mid = 0.5 * (a0 + a1), half = 0.5 * h;
    double part = 0.0;
    for (int i = 0; i < GaussLegendre::kN; ++i) part += gl.w[i] * f(mid + half * gl.x[i]);
    sum += half * part;
    a0 = a1;
    const double off = xi + v * a0, s = 8.0 * alpha * a0 + r2;
    if (a0 > turn && 2.0 * off * off / s > 80.0) break;  // the rest is below e^-80 and shrinking
    // A source at rest (u = 0): the integrand decays like 1/a^2, the rest like 1/a.
    if (v == 0.0 && std::abs(f(a0)) * a0 < 1e-13 * std::abs(sum)) break;
    h *= 1.5;
  }
  return -(8.0 / std::numbers::pi) * (c.absorption * power / c.heat_capacity) * sum;
}

}  // namespace marangoni::kernels
