add_executable(marangoni_bench bench_pulse_sum.cc)
target_link_libraries(marangoni_bench PRIVATE marangoni::io benchmark::benchmark marangoni_warnings)
add_executable(marangoni_bench_fe bench_fe.cc)
target_link_libraries(marangoni_bench_fe PRIVATE marangoni::solvers benchmark::benchmark marangoni_warnings)
