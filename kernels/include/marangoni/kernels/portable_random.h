// Random numbers that are the same on every standard library (unlike
// std::normal_distribution): std::mt19937_64, uniform deviates from its top
// 53 bits, standard normal deviates by Box-Muller, one per call. Used by the
// synthetic camera (io), the mismatch observer (mpc) and the gantry reports.
#pragma once

#include <cmath>
#include <cstdint>
#include <numbers>
#include <random>

namespace marangoni::kernels {

class PortableRandom {
 public:
  explicit PortableRandom(std::uint64_t seed) : engine_(seed) {}
  // Uniform on the open interval (0, 1): (top 53 bits + 1/2) 2^-53.
  double uniform() { return (double(engine_() >> 11) + 0.5) * 0x1.0p-53; }
  // Standard normal: z = sqrt(-2 ln u1) cos(2 pi u2), u1 drawn first.
  double normal() {
    const double u = uniform(), v = uniform();
    return std::sqrt(-2.0 * std::log(u)) * std::cos(2.0 * std::numbers::pi * v);
  }

 private:
  std::mt19937_64 engine_;
};

}  // namespace marangoni::kernels
