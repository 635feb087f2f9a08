// The pulse-sum kernels compiled for one ISA (flags set in CMakeLists.txt).
#include "internal/pulse_simd_impl.h"

namespace marangoni::kernels::internal {

const KernelTable& avx2_table() {
  static const KernelTable table = make_table<xsimd::fma3<xsimd::avx2>>();
  return table;
}

}  // namespace marangoni::kernels::internal
