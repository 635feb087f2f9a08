# xsimd is header-only; its CMake package drags in xtl, which we do not use.
find_path(XSIMD_INCLUDE_DIR xsimd/xsimd.hpp REQUIRED)
add_library(marangoni_kernels parallel_for.cc pulse_kernels.cc distance_transform.cc exponential_integral.cc pulse_simd.cc moving_source.cc
  pulse_simd_sse42.cc pulse_simd_avx2.cc pulse_simd_avx512.cc)
add_library(marangoni::kernels ALIAS marangoni_kernels)
set_target_properties(marangoni_kernels PROPERTIES EXPORT_NAME kernels OUTPUT_NAME marangoni_kernels)
# One translation unit per ISA; the dispatcher picks at run time, so the same
# binary runs on machines without AVX-512 (or AVX2).
set_source_files_properties(pulse_simd_sse42.cc PROPERTIES COMPILE_OPTIONS "-msse4.2")
set_source_files_properties(pulse_simd_avx2.cc PROPERTIES COMPILE_OPTIONS "-mavx2;-mfma")
# GCC 12 warns about _mm512_undefined_pd inside its own intrinsics headers.
set_source_files_properties(pulse_simd_avx512.cc PROPERTIES COMPILE_OPTIONS
  "-mavx512f;-mfma;-Wno-uninitialized;$<$<CXX_COMPILER_ID:GNU>:-Wno-maybe-uninitialized>")
target_include_directories(marangoni_kernels PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${MARANGONI_GENERATED_DIR}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR} ${XSIMD_INCLUDE_DIR})
target_compile_features(marangoni_kernels PUBLIC cxx_std_20)
# libmvec: glibc's vector exp and log.
target_link_libraries(marangoni_kernels PRIVATE mvec m $<BUILD_INTERFACE:marangoni_warnings>)
if(MARANGONI_WITH_OPENMP)
  target_link_libraries(marangoni_kernels PUBLIC OpenMP::OpenMP_CXX)
endif()
install(TARGETS marangoni_kernels EXPORT marangoniTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
