#include "marangoni/kernels/pulse_kernels.h"

#include <cmath>
#include <numbers>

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
