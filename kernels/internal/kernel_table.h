// Function pointers of one ISA's kernels, indexed by ExpKind.
#pragma once

#include <cstddef>

#include "marangoni/kernels/pulse_kernels.h"

namespace marangoni::kernels {
enum class ExpKind;
}
namespace marangoni::kernels::internal {

struct KernelTable {
  // Raw pointers only: the ISA translation units must not instantiate any
  // inline library function (the linker could pick their copy for all).
  struct Pulses {  // raw pulses (x, y, energy, time), n of them
    const double *x, *y, *energy, *time;
  };
  struct Prepared4 {  // prepared pulses (x, y, m, l), n of them
    const double *x, *y, *m, *l;
    std::size_t n;
  };
  using Direct = void (*)(Pulses, PulseConstants, double t, double qx, double qy,
                          std::size_t begin, std::size_t end, double* w, double* gx, double* gy);
  using Prepared = void (*)(Prepared4, const double* qx, const double* qy, std::size_t qbegin,
                            std::size_t qend, double* w, double* gx, double* gy);
  using Log = void (*)(double*, std::size_t);
  Direct direct[2] = {nullptr, nullptr};
  Prepared prepared[2] = {nullptr, nullptr};
  Log log[2] = {nullptr, nullptr};
  std::size_t lanes = 1;
};

// Defined in pulse_simd_<isa>.cc, each compiled for its ISA.
const KernelTable& sse42_table();
const KernelTable& avx2_table();
const KernelTable& avx512_table();

}  // namespace marangoni::kernels::internal
