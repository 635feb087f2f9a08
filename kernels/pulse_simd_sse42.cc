// The pulse-sum kernels compiled for one ISA (flags set in CMakeLists.txt).
#include "internal/pulse_simd_impl.h"

namespace marangoni::kernels::internal {

const KernelTable& sse42_table() {
  static const KernelTable table = make_table<xsimd::sse4_2>();
  return table;
}

}  // namespace marangoni::kernels::internal
