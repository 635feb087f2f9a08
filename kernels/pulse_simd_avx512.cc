// The pulse-sum kernels compiled for one ISA (flags set in CMakeLists.txt).
#include "internal/pulse_simd_impl.h"

namespace marangoni::kernels::internal {

const KernelTable& avx512_table() {
  static const KernelTable table = make_table<xsimd::avx512f>();
  return table;
}

}  // namespace marangoni::kernels::internal
