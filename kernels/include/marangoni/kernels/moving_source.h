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

}  // namespace marangoni::kernels
