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

// A beam at rest firing with constant power p (W) over an interval, observed
// when the interval's youngest heat has age a_young >= 0 and its oldest
// a_old > a_young (s): the pulse kernel above integrated over the emission
// time exactly (s = 8 alpha a + r_L^2, ds = 8 alpha da, c = 2 r^2, k = alpha rho c_p):
//   w    = beta p / (4 pi k) [E1(c / s_old) - E1(c / s_young)]                   (K)
//   grad = -beta p / (pi k) (x - x_L) [exp(-c / s_old) - exp(-c / s_young)] / c  (K/m)
// E1 the exponential integral; at r = 0 the bracket of w is ln(s_old / s_young)
// and that of grad 1/s_young - 1/s_old (both limits are taken continuously:
// a series for small c/s, expm1 for the exponentials). This is the response
// the FE model's Crank-Nicolson forecast approximates for a load held over a
// step ("dt/2 (f p + f p)"), in an unbounded layer (no wall). The point source
// (r_L = 0) observed at its youngest heat (a_young = 0) is 0 at its spot (where it is infinite).
FieldSample beam_interval_field(const PulseConstants& c, double power, double age_young, double age_old,
                                double dx, double dy);

// A power schedule: powers[j] (W) over [j h, (j + 1) h) from the schedule's
// start, nothing after, observed `elapsed` seconds after the start (steps not
// yet begun do not count; a step under way counts up to now). Consecutive
// equal powers are one interval.
FieldSample beam_schedule_field(const PulseConstants& c, std::span<const double> powers, double step,
                                double elapsed, double dx, double dy);

}  // namespace marangoni::kernels
