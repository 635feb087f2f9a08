#include "marangoni/kernels/moving_source.h"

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

}  // namespace marangoni::kernels
