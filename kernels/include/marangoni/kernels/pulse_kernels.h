// Temperature rise and gradient of instantaneous laser pulses (seed §2.3.1).
//
// One pulse of absorbed energy E (J) emitted at time t_j at x_j, observed at
// age a = t - t_j > 0 and distance r = |x - x_j|:
//
//   s    = 8 alpha a + r_L^2                               (m^2)
//   w    = (2/pi) (beta E / (rho c_p)) / s * exp(-2 r^2 / s)        (K)
//   grad = -(8/pi) (beta E / (rho c_p)) / s^2 * exp(-2 r^2 / s) (x - x_j)  (K/m)
//
// This is Lemma 2 (2.32) with DESIGN.md erratum 1 applied (the exponent is
// -2 r^2 / s, as in 2.42-2.45, not -r^2 / s as printed in 2.32): only then does
// rho c_p * integral(w dA) equal beta E at every age. With r_L = 0 it is exactly
// Lemma 1 (2.20): w = beta E / (4 pi k a) exp(-r^2 / (4 alpha a)), the point source.
// A pulse acts only at positive age (erratum 3): pulses with a <= 0 contribute 0.
//
// Kernels here are pure: spans in, no allocation, no I/O.
#pragma once

#include <cstddef>
#include <span>

namespace marangoni::kernels {

// Constants shared by every pulse of one laser on one liquid.
struct PulseConstants {
  double diffusivity = 0.0;         // alpha = k / (rho c_p), m^2/s
  double heat_capacity = 0.0;       // rho c_p, J/(m^3 K)
  double absorption = 0.0;          // beta, 1/m (2.11)
  double beam_radius_squared = 0.0; // r_L^2, m^2; 0 for the point source (2.14)
};

// Pulses as structure of arrays; all spans have the same length.
struct PulseView {
  std::span<const double> x;       // emission position, m
  std::span<const double> y;       // emission position, m
  std::span<const double> energy;  // emitted energy E_j = p_j dt_j (2.46), J
  std::span<const double> time;    // emission time t_j, s
  std::size_t size() const { return x.size(); }
};

// Temperature rise (K) and its gradient (K/m) at one point.
struct FieldSample {
  double temperature = 0.0;
  double gradient_x = 0.0;
  double gradient_y = 0.0;
};

// One Gaussian (or, with r_L = 0, point) pulse: its contribution at offset
// (dx, dy) = x - x_j and age > 0. Returns zeros for age <= 0, and where
// 2 r^2 / s > 700 (the term is below e^-700 ~ 1e-304 of its amplitude, and
// exp would turn subnormal past 708).
FieldSample pulse_field(const PulseConstants& c, double energy, double age, double dx, double dy);

// Sum over all pulses (2.44)-(2.45) at one point and time t: the scalar
// reference, one term after the other.
FieldSample pulse_sum_naive(const PulseView& pulses, const PulseConstants& c, double t, double x,
                            double y);

// The temperature rise (2.44) on a regular grid, row-major: out[j * nx + i] at
// (x0 + i dx, y0 + j dy). Threads over rows when OpenMP is on.
void pulse_sum_temperature_grid(const PulseView& pulses, const PulseConstants& c, double t,
                                double x0, double dx, std::size_t nx, double y0, double dy,
                                std::size_t ny, std::span<double> out);

}  // namespace marangoni::kernels
