// The exponential integral E1(x) = integral_x^inf e^-t / t dt (A&S 5.1.1),
// which the beam's closed form over an interval of constant power needs
// (kernels::beam_interval_field: the time integral of the corrected Lemma 2).
// The MPC's local forecast evaluates it twice per candidate and probe, so it
// is fast here: std::expint (libstdc++: a series below 1, a continued
// fraction of up to ~1000 terms above) was a quarter of a dish solve
// (results/fe.md).
//
// The fast version, for x > 0:
//   x < 1/2:       the series -gamma - ln x + sum_{n>=1} (-1)^(n+1) x^n / (n n!)
//                  (A&S 5.1.11), 16 terms (the 17th is < 1.3e-21);
//   1/2 <= x < 700: E1(x) = g(x) e^-x / x with g(x) = x e^x E1(x) in (0.4, 1),
//                  a smooth function interpolated on each quarter of an octave,
//                  x in 2^(e-1) [1 + q/4, 1 + (q+1)/4), by the polynomial of
//                  degree 13 through the reference at 14 Chebyshev points. g is
//                  analytic but for the branch point at 0, 9 half-widths left of
//                  the worst segment's centre: the interpolant converges as
//                  (9 + sqrt 80)^-n, ~5e-18 at n = 14;
//   x >= 700:      0 (E1 < e^-700 / 700, ~1e-307: no subnormals, issue 11).
// Relative error < 3e-14 against an independent long-double evaluation
// (tests/kernels_test.cc; ~1e-14 where the series cancels, near x = 1), as
// the naive twin's: -std::expint(-x) below 100, the asymptotic series above
// (libstdc++ returns e^-x / x alone from 100 on, 1% off there).
#pragma once

namespace marangoni::kernels {

// E1(x); +inf at 0, NaN below 0 or for NaN; 0 from x = 700.
double exponential_integral_e1(double x);
// The naive twin: -std::expint(-x) below 100, A&S 5.1.51's asymptotic series
// above (no cut-off at 700).
double exponential_integral_e1_naive(double x);

}  // namespace marangoni::kernels
