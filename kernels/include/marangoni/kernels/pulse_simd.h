// Fast pulse sums (seed §2.3.1, Eqs 2.44-2.45): vectorised with xsimd, with
// runtime dispatch over SSE4.2 / AVX2+FMA / AVX-512F, threads through
// ParallelFor. The scalar references are pulse_sum_naive and
// pulse_sum_prepared_naive; tests compare every ISA the machine can run.
//
// Two evaluation strategies, for the two ways the engine asks:
//
//  * direct: raw pulses, SIMD lanes over pulses, one query point at a time.
//    Per term: one division (1/s) and one exp. For the plant, which asks at
//    one or two points per step.
//
//  * prepared: the pulses of one evaluation time t with the amplitude folded
//    into the exponent (as ORNL's 3DThesis does),
//        w_j(x)    = exp(l_j + m_j |x - x_j|^2),
//        grad_j(x) = 2 m_j w_j(x) (x - x_j),
//        m_j = -2 / s_j,  l_j = ln((2/pi) beta E_j / (rho c_p s_j)),
//    so that a term costs one exp and no division; SIMD lanes over query
//    points (one broadcast pulse against K candidates' droplet positions),
//    threads over blocks of queries. Preparing costs one division and one
//    log per pulse; it is paid once per evaluation time and shared by every
//    query at that time (every candidate of an MPC solve at horizon step k).
//
// Cost model (measured, results/pulse-sum.md): T(K, N) ~ c_prep N + c_term K N
// with c_term the ns per pulse-term of the prepared kernel.
#pragma once

#include <span>
#include <vector>

#include "marangoni/kernels/pulse_kernels.h"

namespace marangoni::kernels {

enum class Isa { kScalar, kSse42, kAvx2, kAvx512 };
const char* isa_name(Isa isa);
bool isa_available(Isa isa);  // compiled in and supported by this CPU
Isa best_isa();
std::vector<Isa> available_isas();

// Which vector exp (and log): glibc's libmvec or xsimd's own.
enum class ExpKind { kLibmvec, kXsimd };

struct KernelOptions {
  Isa isa = best_isa();
  ExpKind exp = ExpKind::kLibmvec;
  int threads = 1;
};

// Pulses prepared for one evaluation time (structure of arrays). Pulses of
// age <= 0 or zero energy are left out (erratum 3).
struct PreparedPulses {
  double time = 0.0;
  std::vector<double> x, y;  // m
  std::vector<double> m;     // -2 / s_j, 1/m^2
  std::vector<double> l;     // ln of the amplitude (2/pi) beta E_j / (rho c_p s_j), ln K
  std::size_t size() const { return x.size(); }
};

// Output of a batch: one entry per query point.
struct FieldOut {
  std::span<double> temperature;  // K
  std::span<double> gradient_x;   // K/m
  std::span<double> gradient_y;   // K/m
};

void prepare_pulses(const PulseView& pulses, const PulseConstants& c, double t,
                    PreparedPulses* out, const KernelOptions& options = {});

// The field at query points (qx[i], qy[i]) at time t.
void pulse_sum_direct(const PulseView& pulses, const PulseConstants& c, double t,
                      std::span<const double> qx, std::span<const double> qy, FieldOut out,
                      const KernelOptions& options = {});
void pulse_sum_prepared(const PreparedPulses& pulses, std::span<const double> qx,
                        std::span<const double> qy, FieldOut out,
                        const KernelOptions& options = {});
// Scalar reference of the prepared form (std::exp, one term after the other).
void pulse_sum_prepared_naive(const PreparedPulses& pulses, std::span<const double> qx,
                              std::span<const double> qy, FieldOut out);

}  // namespace marangoni::kernels
