// Subnormal numbers off the hot paths (issue 11, "Hardening").
//
// A double below DBL_MIN = 2^-1022 ~ 2.2e-308 K (or K m, K/m) in magnitude is
// subnormal. Intel cores handle an SSE/AVX operation that reads one (or rounds
// to one) in a microcode assist of ~100-150 cycles; AMD Zen cores mostly do
// not. Decaying quantities (modal coefficients after the laser is off, the FE
// solve's Green's function far from the spot, the exp of far pulses) pass
// through that range, and then one addpd costs what a whole step should: the
// spectral step on the Tab. 4.5 mesh measured 31 us instead of 3.5 us on a Xeon.
//
// Two remedies, used together:
//  * an explicit cut-off where the code owns the loop (the spectral model's
//    modal state, the pulse kernels): the result does not depend on the MXCSR;
//  * flush-to-zero (FTZ: tiny results become 0) and denormals-are-zero (DAZ:
//    subnormal operands read as 0) for the threads that run the hot loops
//    (Plant::step, the MPC predictor, the workers of ParallelFor), for code we
//    do not own (CHOLMOD's triangular solves, libm). Both bits live in the
//    per-thread MXCSR; the guards below set them and restore the caller's bits.
//
// x86-64 only; elsewhere the guards do nothing and denormal_mode() is 0.
#pragma once

#include <bit>
#include <cstddef>
#include <cstdint>
#include <span>

#if defined(__SSE2__) || defined(_M_X64)
#include <xmmintrin.h>
#define MARANGONI_HAS_MXCSR 1
#else
#define MARANGONI_HAS_MXCSR 0
#endif

namespace marangoni::kernels {

// MXCSR bits: FTZ (bit 15) and DAZ (bit 6); DE (bit 1) is the sticky
// "denormal operand" flag, set by any SSE/AVX instruction that read a
// subnormal operand while DAZ was off (the event that costs the assist).
inline constexpr unsigned kFlushToZero = 1u << 15;
inline constexpr unsigned kDenormalsAreZero = 1u << 6;
inline constexpr unsigned kFlushDenormals = kFlushToZero | kDenormalsAreZero;
inline constexpr unsigned kDenormalOperandFlag = 1u << 1;

// Whether the guards can act on this build and machine.
inline constexpr bool kDenormalModeSupported = MARANGONI_HAS_MXCSR != 0;

// The calling thread's FTZ and DAZ bits (0: subnormals are computed exactly).
inline unsigned denormal_mode() {
#if MARANGONI_HAS_MXCSR
  return _mm_getcsr() & kFlushDenormals;
#else
  return 0;
#endif
}

// Sets the calling thread's FTZ/DAZ bits to `mode` (kFlushDenormals, 0, or one
// of the two) for the guard's lifetime and then restores the previous two bits
// only: the exception flags raised meanwhile stay raised. Costs one or two
// MXCSR reads where the mode already matches (7 ns on this AMD EPYC), and two
// writes more otherwise (27 ns).
class ScopedDenormalMode {
 public:
  explicit ScopedDenormalMode(unsigned mode = kFlushDenormals) {
#if MARANGONI_HAS_MXCSR
    const unsigned csr = _mm_getcsr();
    previous_ = csr & kFlushDenormals;
    mode &= kFlushDenormals;
    if (mode != previous_) _mm_setcsr((csr & ~kFlushDenormals) | mode);
    changed_ = mode != previous_;
#else
    (void)mode;
#endif
  }
  ~ScopedDenormalMode() {
#if MARANGONI_HAS_MXCSR
    if (changed_) _mm_setcsr((_mm_getcsr() & ~kFlushDenormals) | previous_);
#endif
  }
  ScopedDenormalMode(const ScopedDenormalMode&) = delete;
  ScopedDenormalMode& operator=(const ScopedDenormalMode&) = delete;

 private:
  unsigned previous_ = 0;
  bool changed_ = false;
};

// The sticky DE flag of the calling thread (false where there is no MXCSR),
// and clearing it: the vendor-independent witness, for tests and diagnostics,
// that some SSE/AVX operation consumed a subnormal since the last clear.
inline bool denormal_operand_seen() {
#if MARANGONI_HAS_MXCSR
  return (_mm_getcsr() & kDenormalOperandFlag) != 0;
#else
  return false;
#endif
}
inline void clear_denormal_operand_flag() {
#if MARANGONI_HAS_MXCSR
  _mm_setcsr(_mm_getcsr() & ~kDenormalOperandFlag);
#endif
}

// Whether x is subnormal (std::fpclassify(x) == FP_SUBNORMAL), read from its
// bits: a zero exponent field and a non-zero mantissa. (fpclassify compiles to
// comparisons, which DAZ makes read a subnormal as 0.)
inline bool is_subnormal(double x) {
  const auto bits = std::bit_cast<std::uint64_t>(x);
  return (bits & 0x7ff0000000000000ull) == 0 && (bits & 0x000fffffffffffffull) != 0;
}
inline std::size_t count_subnormal(std::span<const double> v) {
  std::size_t n = 0;
  for (double x : v) n += is_subnormal(x);
  return n;
}

}  // namespace marangoni::kernels
