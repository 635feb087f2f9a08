// The steady temperature field of a continuous point source moving at
// constant speed u along +xi (Lemma 3, Eq. 2.49) and its gradient (3.11):
//   w    = beta p / (2 pi k) K_0(sigma r) exp(-sigma xi),  sigma = u / (2 alpha)
//   dw/dxi  = -sigma A exp(-sigma xi) [K_1(sigma r) xi / r + K_0(sigma r)]
//   dw/deta = -sigma A exp(-sigma xi)  K_1(sigma r) eta / r,  A = beta p / (2 pi k)
// with (xi, eta) the position relative to the source, xi along the motion.
// Singular at the source (r = 0); defined for u > 0.
#pragma once

#include "marangoni/kernels/pulse_kernels.h"

namespace marangoni::kernels {

FieldSample moving_point_source(const PulseConstants& c, double power, double speed, double xi,
                                double eta);

// The same for the Gaussian beam (c.beam_radius_squared = r_L^2; 0 gives the
// point source), on the axis of motion: the pulse kernel (pulse_kernels.h)
// integrated over the age a of the heat,
//   dw/dxi = -(8/pi) (beta p / rho c_p) int_0^inf (xi + u a) / s^2 exp(-2 (xi + u a)^2 / s) da,
//   s = 8 alpha a + r_L^2,
// by 20-point Gauss-Legendre on geometrically growing age intervals, stopped
// where the rest lies below e^-80 and shrinks (|relative error| < 1e-10;
// scipy.integrate.quad agrees to 1e-9, identification's steady_state_test).
// K/m; u >= 0 (the gradient of a source at rest converges in 2-D, though its
// temperature does not), xi > 0 ahead of the spot. Used by the steady-state
// identification (seed 3.16) and the steady pushing optimum (paper Eq. 31).
double moving_gaussian_source_gradient(const PulseConstants& c, double power, double speed, double xi);

}  // namespace marangoni::kernels
