cmake_minimum_required(VERSION 3.25)
project(marangoni VERSION 0.1.0 LANGUAGES C CXX
        DESCRIPTION "Laser-driven thermocapillary droplet manipulation: models, MPC, gantry drivers")

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

# ---- Options: one per optional backend ---------------------------------------
option(MARANGONI_WITH_OPENMP "Use OpenMP threads in the kernels" ON)
include(CheckLanguage)
check_language(CUDA)
if(CMAKE_CUDA_COMPILER)
  set(_cuda_default ON)
else()
  set(_cuda_default OFF)
endif()
option(MARANGONI_WITH_CUDA "Build the CUDA kernels (default: on only where nvcc is found)" ${_cuda_default})
option(MARANGONI_WERROR "Treat compiler warnings as errors (the CI build sets this)" OFF)
option(MARANGONI_BUILD_TESTS "Build the GoogleTest suite" ON)
option(MARANGONI_BUILD_BENCH "Build the Google Benchmark binaries" ON)
option(MARANGONI_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
# The libFuzzer harnesses of tests/fuzz (clang only; ./run fuzz). Our targets get
# ASan + UBSan + coverage, and toml++ is compiled into them from its headers
# (not Debian's prebuilt libtomlplusplus.so), so the TOML parser is fuzzed too.
option(MARANGONI_FUZZ "Build the libFuzzer harnesses (clang; implies the sanitizers)" OFF)
if(MARANGONI_FUZZ AND NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "MARANGONI_FUZZ needs clang (libFuzzer): configure with "
                      "-DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++")
endif()

# ---- Dependencies (Debian packages; ./run installs them) ---------------------
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(HDF5 REQUIRED COMPONENTS C)
if(MARANGONI_FUZZ)
  # Defined before find_package so that its config keeps this target.
  find_path(TOMLPLUSPLUS_INCLUDE_DIR toml++/toml.h REQUIRED)
  add_library(tomlplusplus::tomlplusplus INTERFACE IMPORTED)
  set_target_properties(tomlplusplus::tomlplusplus PROPERTIES
    INTERFACE_INCLUDE_DIRECTORIES ${TOMLPLUSPLUS_INCLUDE_DIR}
    INTERFACE_COMPILE_DEFINITIONS TOML_HEADER_ONLY=1)
endif()
find_package(tomlplusplus REQUIRED)
find_package(CLI11 REQUIRED)
find_package(fmt REQUIRED)
find_package(Threads REQUIRED)
if(MARANGONI_WITH_OPENMP)
  find_package(OpenMP REQUIRED COMPONENTS CXX)
endif()
if(MARANGONI_WITH_CUDA)
  enable_language(CUDA)
endif()

# ---- Warnings and sanitizers, for our targets only ---------------------------
add_library(marangoni_warnings INTERFACE)
target_compile_options(marangoni_warnings INTERFACE
  -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion
  $<$<BOOL:${MARANGONI_WERROR}>:-Werror>
  # clang reports an `omp simd` hint it did not vectorise (the sanitizers' checks
  # prevent it) as a warning; the loop is still correct.
  $<$<CXX_COMPILER_ID:Clang>:-Wno-pass-failed>)
if(MARANGONI_SANITIZE OR MARANGONI_FUZZ)
  target_compile_options(marangoni_warnings INTERFACE -fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  target_link_options(marangoni_warnings INTERFACE -fsanitize=address,undefined)
endif()
if(MARANGONI_FUZZ)
  # Coverage feedback for libFuzzer; the harnesses link -fsanitize=fuzzer.
  target_compile_options(marangoni_warnings INTERFACE -fsanitize=fuzzer-no-link)
endif()
install(TARGETS marangoni_warnings EXPORT marangoniTargets)

# ---- Generated configuration header and provenance ---------------------------
set(MARANGONI_GENERATED_DIR ${CMAKE_BINARY_DIR}/generated)
configure_file(cmake/config.h.in ${MARANGONI_GENERATED_DIR}/marangoni/config.h @ONLY)
# The git commit is refreshed on every build (not only at configure time).
add_custom_target(marangoni_git_commit ALL
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${CMAKE_SOURCE_DIR}
          -DOUTPUT=${MARANGONI_GENERATED_DIR}/git_commit.cc -P ${CMAKE_SOURCE_DIR}/cmake/git_commit.cmake
  BYPRODUCTS ${MARANGONI_GENERATED_DIR}/git_commit.cc
  COMMENT "Recording the git commit")

include(GNUInstallDirs)
add_subdirectory(kernels)
add_subdirectory(solvers)
add_subdirectory(estimation)
add_subdirectory(mpc)
add_subdirectory(identification)
add_subdirectory(ocp)
add_subdirectory(io)
add_subdirectory(hw)
add_subdirectory(live)
add_subdirectory(app)
if(MARANGONI_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
if(MARANGONI_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(MARANGONI_FUZZ)
  add_subdirectory(tests/fuzz)
endif()

# ---- Install rules and the exported package ----------------------------------
include(CMakePackageConfigHelpers)
install(FILES ${MARANGONI_GENERATED_DIR}/marangoni/config.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/marangoni)
install(EXPORT marangoniTargets NAMESPACE marangoni:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/marangoni)
configure_package_config_file(cmake/marangoniConfig.cmake.in
  ${CMAKE_BINARY_DIR}/marangoniConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/marangoni)
write_basic_package_version_file(${CMAKE_BINARY_DIR}/marangoniConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_BINARY_DIR}/marangoniConfig.cmake ${CMAKE_BINARY_DIR}/marangoniConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/marangoni)
