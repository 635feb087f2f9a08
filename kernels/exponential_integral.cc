#include "marangoni/kernels/exponential_integral.h"

#include <array>
#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>

namespace marangoni::kernels {
namespace {

// Segments of [1/2, 1024): the octave [2^(e-1), 2^e) of x = m 2^(e-1),
// m in [1, 2), in quarters of m: [1, 5/4), [5/4, 3/2), [3/2, 7/4), [7/4, 2).
constexpr int kOctaves = 11;
constexpr int kQuarters = 4;
constexpr int kTerms = 14;  // polynomial coefficients per segment (degree 13)

// g(x) = x e^x E1(x) from the naive twin, and from the asymptotic series
// 1 - 1/x + 2/x^2 - 6/x^3 + ... (A&S 5.1.51) from 700 (e^x overflows near
// 710), where its 12 terms are exact to rounding (the 13th is 12!/700^12 < 4e-26).
double g_reference(double x) {
  if (x < 700.0) return x * std::exp(x) * exponential_integral_e1_naive(x);
  double sum = 0.0, term = 1.0;
  for (int n = 0; n < 12; ++n) {
    sum += term;
    term *= -double(n + 1) / x;
  }
  return sum;
}

// Per segment the interpolant of g at kTerms Chebyshev points of t in
// [-1, 1] (x = 2^(e-1) (1 + (q + 1/2 + t/2) / 4)), as monomials in t: the
// Chebyshev coefficients decay as rho^-j, rho = 9 + sqrt 80 ~ 17.9 on the
// worst segment (its centre 9 half-widths from g's branch point at 0), so
// the 14th is ~5e-18 and the monomials' (~ 2^j c_j) decay too, no cancellation.
struct Table {
  std::array<std::array<double, kTerms>, kOctaves * kQuarters> p{};
  Table() {
    for (int e = 0; e < kOctaves; ++e)
      for (int q = 0; q < kQuarters; ++q) {
        const double a = std::ldexp(1.0, e - 1);
        std::array<long double, kTerms> g{}, cheb{};
        for (int k = 0; k < kTerms; ++k) {
          const double t = std::cos(std::numbers::pi * (k + 0.5) / kTerms);
          g[std::size_t(k)] = g_reference(a * (1.0 + (q + 0.5 + 0.5 * t) / kQuarters));
        }
        for (int j = 0; j < kTerms; ++j) {
          long double s = 0.0L;
          for (int k = 0; k < kTerms; ++k)
            s += g[std::size_t(k)] * std::cos(std::numbers::pi_v<long double> * j * (k + 0.5L) / kTerms);
          cheb[std::size_t(j)] = 2.0L * s / kTerms;
        }
        cheb[0] *= 0.5L;
        // sum_j cheb_j T_j(t) as monomials, T_{j+1} = 2 t T_j - T_{j-1}.
        std::array<long double, kTerms> mono{}, t_prev{}, t_cur{}, t_next{};
        t_prev[0] = 1.0L;  // T_0
        t_cur[1] = 1.0L;   // T_1
        for (int i = 0; i < kTerms; ++i) mono[std::size_t(i)] += cheb[0] * t_prev[std::size_t(i)];
        for (int j = 1; j < kTerms; ++j) {
          for (int i = 0; i < kTerms; ++i) mono[std::size_t(i)] += cheb[std::size_t(j)] * t_cur[std::size_t(i)];
          t_next.fill(0.0L);
          for (int i = 0; i + 1 < kTerms; ++i) t_next[std::size_t(i + 1)] = 2.0L * t_cur[std::size_t(i)];
          for (int i = 0; i < kTerms; ++i) t_next[std::size_t(i)] -= t_prev[std::size_t(i)];
          t_prev = t_cur;
          t_cur = t_next;
        }
        for (int i = 0; i < kTerms; ++i) p[std::size_t(e * kQuarters + q)][std::size_t(i)] = double(mono[std::size_t(i)]);
      }
  }
};

const Table& table() {
  static const Table t;
  return t;
}

}  // namespace

double exponential_integral_e1_naive(double x) {
  if (x < 100.0) return -std::expint(-x);
  // libstdc++'s std::expint returns e^-x / x alone from 100 on (1% off
  // there): the asymptotic series A&S 5.1.51 instead, 40 terms (the 41st is
  // < 40!/100^40 ~ 8e-33 of the sum).
  double sum = 0.0, term = 1.0;
  for (int n = 0; n < 40; ++n) {
    sum += term;
    term *= -double(n + 1) / x;
  }
  return sum * std::exp(-x) / x;
}

double exponential_integral_e1(double x) {
  if (!(x > 0.0)) return x == 0.0 ? std::numeric_limits<double>::infinity() : std::numeric_limits<double>::quiet_NaN();
  if (x < 0.5) {
    // A&S 5.1.11: -gamma - ln x + x - x^2/4 + x^3/18 - ...
    double sum = 0.0, power = 1.0, factorial = 1.0;
    for (int n = 1; n <= 16; ++n) {
      power *= x;
      factorial *= n;
      const double term = power / (n * factorial);
      sum += (n % 2 == 1) ? term : -term;
    }
    return -std::numbers::egamma - std::log(x) + sum;
  }
  if (x >= 700.0) return 0.0;
  // x = m 2^(e-1), m in [1, 2): m from the bits (exponent set to 0), the
  // quarter q from m's two leading fraction bits, t = 8 m - 9 - 2 q in [-1, 1).
  const std::uint64_t bits = std::bit_cast<std::uint64_t>(x);
  const int e = int((bits >> 52) & 0x7ff) - 1022;
  const int q = int((bits >> 50) & 3);
  const double m = std::bit_cast<double>((bits & 0x000fffffffffffffULL) | 0x3ff0000000000000ULL);
  const double t = 8.0 * m - double(9 + 2 * q);
  const auto& c = table().p[std::size_t(e * kQuarters + q)];
  // Estrin's scheme (degree 13): four levels instead of Horner's 13-long chain.
  const double t2 = t * t, t4 = t2 * t2, t8 = t4 * t4;
  auto pair = [&](int i) { return c[std::size_t(i)] + c[std::size_t(i + 1)] * t; };
  const double q0 = pair(0) + pair(2) * t2, q1 = pair(4) + pair(6) * t2;
  const double q2 = pair(8) + pair(10) * t2, q3 = pair(12);
  const double g = (q0 + q1 * t4) + (q2 + q3 * t4) * t8;
  return g * std::exp(-x) / x;
}

}  // namespace marangoni::kernels
