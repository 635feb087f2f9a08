#include "marangoni/kernels/pulse_kernels.h"

#include <cmath>
#include <limits>
#include <numbers>

#include "marangoni/kernels/exponential_integral.h"
#include "marangoni/kernels/parallel_for.h"

namespace marangoni::kernels {

FieldSample pulse_field(const PulseConstants& c, double energy, double age, double dx,
                        double dy) {
  if (!(age > 0.0)) return {};  // erratum 3: a pulse acts only after it is emitted
  const double s = 8.0 * c.diffusivity * age + c.beam_radius_squared;  // m^2
  const double amplitude = (2.0 / std::numbers::pi) * c.absorption * energy / c.heat_capacity;
  const double r2 = dx * dx + dy * dy;
  const double arg = -2.0 * r2 / s;
  // Terms that would be subnormal are dropped (issue 11): arg < -700 (exp
  // turns subnormal past -708; the vector kernels clamp at -700), and any
  // w < 2^-1022 K, told from 2^512 w (an exact scaling, normal down to
  // amplitudes of 2e-158 K) before the subnormal is formed.
  if (arg < -700.0) return {};
  const double scaled = 0x1p512 * amplitude / s * std::exp(arg);
  if (std::abs(scaled) < 0x1p-510) return {};
  const double w = 0x1p-512 * scaled;  // (2.44), corrected Lemma 2
  const double g = -4.0 * w / s;       // (2.45): -(8/pi) ... / s^2
  return {w, g * dx, g * dy};
}

FieldSample pulse_sum_naive(const PulseView& pulses, const PulseConstants& c, double t, double x,
                            double y) {
  FieldSample sum;
  for (std::size_t j = 0; j < pulses.size(); ++j) {
    const FieldSample f =
        pulse_field(c, pulses.energy[j], t - pulses.time[j], x - pulses.x[j], y - pulses.y[j]);
    sum.temperature += f.temperature;
    sum.gradient_x += f.gradient_x;
    sum.gradient_y += f.gradient_y;
  }
  return sum;
}

namespace {

// E1(u_small) - E1(u_large), 0 <= u_small < u_large, with ln_ratio =
// ln(u_large / u_small) given (finite where u_small = 0 only through it: the
// caller passes ln(s_old / s_young), which is the limit at r = 0).
// E1(x) = -gamma - ln x + sum_{n>=1} (-1)^(n+1) x^n / (n n!)  (A&S 5.1.11).
double e1_difference(double u_small, double u_large, double ln_ratio) {
  if (u_large < 0.5) {
    double sum = 0.0, ps = 1.0, pl = 1.0, fact = 1.0;
    for (int n = 1; n <= 16; ++n) {
      ps *= u_small;
      pl *= u_large;
      fact *= n;
      const double term = (ps - pl) / (n * fact);
      sum += (n % 2 == 1) ? term : -term;
    }
    return ln_ratio + sum;
  }
  // Past u = 700, E1 < e^-700: 0 (no subnormals; exponential_integral.h).
  return exponential_integral_e1(u_small) - exponential_integral_e1(u_large);
}

}  // namespace

FieldSample beam_interval_field(const PulseConstants& c, double power, double age_young, double age_old,
                                double dx, double dy) {
  if (!(age_old > age_young) || !(age_young >= 0.0) || power == 0.0) return {};
  const double s_young = 8.0 * c.diffusivity * age_young + c.beam_radius_squared;  // m^2
  const double s_old = 8.0 * c.diffusivity * age_old + c.beam_radius_squared;
  const double r2 = dx * dx + dy * dy;
  const double cc = 2.0 * r2;
  const double conductivity = c.diffusivity * c.heat_capacity;                // k = alpha rho c_p
  const double a = c.absorption * power / (std::numbers::pi * conductivity);  // beta p / (pi k)
  if (!(s_young > 0.0)) {
    // The point source (r_L = 0) observed at its youngest heat (a_young = 0):
    // u_young = infinity, so E1(u_young) = 0 and exp(-u_young) = 0; infinite
    // at the spot itself.
    if (!(cc > 0.0) || !(s_old > 0.0)) return {};
    const double u = cc / s_old;
    if (u > 700.0) return {};
    const double w = 0.25 * a * exponential_integral_e1(u);
    const double g = -a * std::exp(-u) / cc;
    return {w, g * dx, g * dy};
  }
  const double u_young = cc / s_young, u_old = cc / s_old;  // u_old < u_young
  if (u_old > 700.0) return {};  // below e^-700 of the amplitude (issue 11)
  // ln(s_old / s_young) and 1/s_young - 1/s_old without cancellation:
  // s_old - s_young = 8 alpha (a_old - a_young).
  const double ds = 8.0 * c.diffusivity * (age_old - age_young);
  const double w = 0.25 * a * e1_difference(u_old, u_young, std::log1p(ds / s_young));
  // [e^-u_old - e^-u_young] / c = e^-u_old (1 - e^-(u_young - u_old)) / c and
  // u_young - u_old = c d, d = 1/s_young - 1/s_old: e^-u_old d (-expm1(-c d) / (c d)).
  const double d = ds / (s_young * s_old);
  const double cd = cc * d;
  const double ratio = cd > 1e-300 ? -std::expm1(-cd) / cd : 1.0;
  const double g = -a * std::exp(-u_old) * d * ratio;
  // Subnormal results are dropped (issue 11), as pulse_field does.
  if (std::abs(w) < 0x1p-1000 && std::abs(g) * std::sqrt(r2) < 0x1p-1000) return {};
  return {w, g * dx, g * dy};
}

FieldSample beam_schedule_field(const PulseConstants& c, std::span<const double> powers, double step,
                                double elapsed, double dx, double dy) {
  FieldSample sum;
  std::size_t j = 0;
  while (j < powers.size() && double(j) * step < elapsed) {
    std::size_t end = j + 1;  // [j, end): one interval of equal power
    while (end < powers.size() && powers[end] == powers[j] && double(end) * step < elapsed) ++end;
    if (powers[j] != 0.0) {
      const double age_old = elapsed - double(j) * step;
      const double age_young = std::max(0.0, elapsed - double(end) * step);
      const FieldSample f = beam_interval_field(c, powers[j], age_young, age_old, dx, dy);
      sum.temperature += f.temperature;
      sum.gradient_x += f.gradient_x;
      sum.gradient_y += f.gradient_y;
    }
    j = end;
  }
  return sum;
}

void pulse_sum_temperature_grid(const PulseView& pulses, const PulseConstants& c, double t,
                                double x0, double dx, std::size_t nx, double y0, double dy,
                                std::size_t ny, std::span<double> out) {
  ParallelFor(ny, 1, max_threads(), [&](std::size_t, std::size_t begin, std::size_t end) {
    for (std::size_t j = begin; j < end; ++j) {
      const double y = y0 + static_cast<double>(j) * dy;
      for (std::size_t i = 0; i < nx; ++i) {
        const double x = x0 + static_cast<double>(i) * dx;
        out[j * nx + i] = pulse_sum_naive(pulses, c, t, x, y).temperature;
      }
    }
  });
}

}  // namespace marangoni::kernels
