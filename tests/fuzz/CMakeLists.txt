# libFuzzer harnesses (MARANGONI_FUZZ=ON, clang): build them with
#   cmake --build build-fuzz --target fuzzers
# and run them with ./run fuzz [seconds] (tests/fuzz/run_fuzzers.sh).
set(MARANGONI_FUZZERS scenario_fuzzer csv_fuzzer archive_fuzzer)
foreach(f ${MARANGONI_FUZZERS})
  add_executable(${f} ${f}.cc)
  target_link_libraries(${f} PRIVATE marangoni::io marangoni_warnings)
  target_link_options(${f} PRIVATE -fsanitize=fuzzer)
endforeach()
target_compile_definitions(scenario_fuzzer PRIVATE MARANGONI_SCENARIO_DIR="${CMAKE_SOURCE_DIR}/scenarios")
add_custom_target(fuzzers DEPENDS ${MARANGONI_FUZZERS})
