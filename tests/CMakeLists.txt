include(GoogleTest)
set(MARANGONI_TESTS kernels_test kernels_simd_test gantry_test droplet_test pulse_sum_model_test compression_test fe_test spectral_test scenario_test hardening_test archive_test
  subnormal_test thread_chooser_test
  estimation_test dual_estimation_test pattern_search_test reference_path_test path_library_test tracking_mpc_test spot_motion_test hw_test emulator_test tracker_test
  tracked_data_test simulated_gantry_test simulated_faults_test hw_realtime_test emulator_realtime_test
  identification_test steady_state_test mesh_test local_forecast_test)
# The closed-loop path suite: minutes of CPU, one ctest test per case (run in
# parallel); too slow under the sanitizers (the models are tested there).
add_executable(tracking_suite_test tracking_suite_test.cc)
target_link_libraries(tracking_suite_test PRIVATE marangoni::io GTest::gtest GTest::gtest_main marangoni_warnings)
target_compile_definitions(tracking_suite_test PRIVATE MARANGONI_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
gtest_discover_tests(tracking_suite_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS no_sanitize TIMEOUT 900)

# Identification over noisy replicates, FE data and the steady state: minutes
# of CPU, not under the sanitizers (identification_test runs the same code there).
add_executable(identification_coverage_test identification_coverage_test.cc)
target_link_libraries(identification_coverage_test PRIVATE marangoni::io GTest::gtest GTest::gtest_main marangoni_warnings)
target_compile_definitions(identification_coverage_test PRIVATE MARANGONI_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
gtest_discover_tests(identification_coverage_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS no_sanitize TIMEOUT 900)

foreach(t ${MARANGONI_TESTS})
  add_executable(${t} ${t}.cc)
  target_link_libraries(${t} PRIVATE marangoni::io marangoni::hw GTest::gtest GTest::gtest_main fmt::fmt marangoni_warnings)
  target_compile_definitions(${t} PRIVATE
    MARANGONI_SOURCE_DIR="${CMAKE_SOURCE_DIR}" MARANGONI_BINARY="$<TARGET_FILE:marangoni>")
  if(t STREQUAL "hw_realtime_test" OR t STREQUAL "emulator_realtime_test")
    # Latencies and durations asserted on the wall clock (laser off within
    # 100 ms): `./run realtime` only, alone, not beside a busy suite; their
    # simulated-time ports (simulated_faults_test) are part of the suite.
    gtest_discover_tests(${t} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "realtime;no_sanitize" RUN_SERIAL TRUE)
  elseif(t STREQUAL "hw_test" OR t STREQUAL "emulator_test")
    # Emulators on pseudo-terminals with threads: alone, so that a busy suite
    # cannot starve their waits (no latency is asserted here).
    gtest_discover_tests(${t} DISCOVERY_TIMEOUT 60 PROPERTIES RUN_SERIAL TRUE)
  else()
    gtest_discover_tests(${t} DISCOVERY_TIMEOUT 60)
  endif()
endforeach()

# The minimum-time OCP (seed §4.3): its library only (IPOPT; one solve at a time).
add_executable(ocp_test ocp_test.cc)
target_link_libraries(ocp_test PRIVATE marangoni::ocp GTest::gtest GTest::gtest_main marangoni_warnings)
gtest_discover_tests(ocp_test DISCOVERY_TIMEOUT 60)

# ---- End to end: the CLI, an independent NumPy/h5py check, the plots --------
set(E2E_DIR ${CMAKE_BINARY_DIR}/e2e)
add_test(NAME e2e_simulate_appA
  COMMAND $<TARGET_FILE:marangoni> simulate
          ${CMAKE_SOURCE_DIR}/scenarios/appA_moving_line.toml -o ${E2E_DIR}/appA.h5 --no-progress)
add_test(NAME e2e_simulate_csv
  COMMAND $<TARGET_FILE:marangoni> simulate ${CMAKE_SOURCE_DIR}/scenarios/exp1_tracked.toml
          -o ${E2E_DIR}/exp1.h5 --no-progress)
add_test(NAME e2e_simulate_gantry
  COMMAND $<TARGET_FILE:marangoni> simulate ${CMAKE_SOURCE_DIR}/scenarios/tab4_1_gantry_corner.toml
          -o ${E2E_DIR}/gantry.h5 --no-progress)
add_test(NAME e2e_simulate_fe
  COMMAND $<TARGET_FILE:marangoni> simulate ${CMAKE_SOURCE_DIR}/scenarios/appA_moving_line_fe.toml
          -o ${E2E_DIR}/fe.h5 --no-progress)
set_tests_properties(e2e_simulate_fe PROPERTIES FIXTURES_REQUIRED e2e_dir)
set_tests_properties(e2e_simulate_appA e2e_simulate_csv e2e_simulate_gantry PROPERTIES FIXTURES_SETUP e2e_archives)
add_test(NAME e2e_make_dir COMMAND ${CMAKE_COMMAND} -E make_directory ${E2E_DIR})
set_tests_properties(e2e_make_dir PROPERTIES FIXTURES_SETUP e2e_dir)
set_tests_properties(e2e_simulate_appA e2e_simulate_csv e2e_simulate_gantry PROPERTIES FIXTURES_REQUIRED e2e_dir)
add_test(NAME e2e_require_tracking
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_require_tracking.sh $<TARGET_FILE:marangoni> ${CMAKE_SOURCE_DIR}
          ${E2E_DIR}/require_tracking)
set_tests_properties(e2e_require_tracking PROPERTIES FIXTURES_REQUIRED e2e_dir LABELS no_sanitize TIMEOUT 600)
add_test(NAME e2e_identify
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_identify.sh $<TARGET_FILE:marangoni> ${CMAKE_SOURCE_DIR}/scenarios
          ${E2E_DIR}/identify)
set_tests_properties(e2e_identify PROPERTIES FIXTURES_REQUIRED e2e_dir LABELS no_sanitize TIMEOUT 600)
add_test(NAME h5py_archive_check
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_archive.py
          ${E2E_DIR}/appA.h5 ${E2E_DIR}/exp1.h5 ${E2E_DIR}/gantry.h5)
# marangoni ocp (seed §4.3): bad input, IPOPT failure, the free-velocity preset
# and its independent h5py check; the zero-velocity preset (N = 150, ~30 s).
add_test(NAME ocp_cli
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_ocp_cli.sh $<TARGET_FILE:marangoni> ${CMAKE_SOURCE_DIR}/scenarios)
add_test(NAME e2e_ocp_zero_velocity
  COMMAND $<TARGET_FILE:marangoni> ocp ${CMAKE_SOURCE_DIR}/scenarios/ocp_zero_velocity.toml
          -o ${E2E_DIR}/ocp_zero.h5 -q)
add_test(NAME h5py_ocp_zero_velocity
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_ocp_archive.py ${E2E_DIR}/ocp_zero.h5
          --max-final-speed 0.01e-3)
set_tests_properties(e2e_ocp_zero_velocity PROPERTIES FIXTURES_REQUIRED e2e_dir FIXTURES_SETUP ocp_zero)
set_tests_properties(h5py_ocp_zero_velocity PROPERTIES FIXTURES_REQUIRED ocp_zero)
set_tests_properties(ocp_cli e2e_ocp_zero_velocity h5py_ocp_zero_velocity PROPERTIES LABELS no_sanitize)
add_test(NAME hostile_cli
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_hostile_cli.sh $<TARGET_FILE:marangoni> ${CMAKE_SOURCE_DIR}/scenarios)
add_test(NAME plot_archive
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_plot.sh $<TARGET_FILE:marangoni> ${E2E_DIR}/appA.h5 ${E2E_DIR}/appA_plots)
set_tests_properties(h5py_archive_check plot_archive PROPERTIES FIXTURES_REQUIRED "e2e_archives;e2e_dir")

# ---- marangoni estimate: a committed tracked CSV, a filmed simulate archive ----
# tests/data/exp1_frames.csv was made by the synthetic camera (its first line says how):
#   marangoni simulate scenarios/exp1_tracked.toml -o exp1.h5
#   marangoni estimate exp1.h5 --drop 0.05 --seed 3 --frames-csv tests/data/exp1_frames.csv
add_test(NAME e2e_estimate_csv
  COMMAND $<TARGET_FILE:marangoni> estimate ${CMAKE_CURRENT_SOURCE_DIR}/data/exp1_frames.csv
          --scenario ${CMAKE_SOURCE_DIR}/scenarios/exp1_tracked.toml --gate 0.999 -o ${E2E_DIR}/estimate_csv.h5 --force)
add_test(NAME e2e_estimate_simulation
  COMMAND $<TARGET_FILE:marangoni> estimate ${E2E_DIR}/exp1.h5 --drop 0.05 --seed 3
          -o ${E2E_DIR}/estimate_sim.h5 --force)
add_test(NAME e2e_estimate_free_input
  COMMAND $<TARGET_FILE:marangoni> estimate ${E2E_DIR}/exp1.h5 --input-model free --seed 4
          -o ${E2E_DIR}/estimate_free.h5 --force)
add_test(NAME e2e_estimate_dual
  COMMAND $<TARGET_FILE:marangoni> estimate ${E2E_DIR}/exp1.h5 --estimator droplet-dual --seed 5
          -o ${E2E_DIR}/estimate_dual.h5 --force)
set_tests_properties(e2e_estimate_csv e2e_estimate_simulation e2e_estimate_free_input e2e_estimate_dual PROPERTIES
  FIXTURES_SETUP e2e_estimates FIXTURES_REQUIRED "e2e_archives;e2e_dir")
# A peer judges the droplet filter: SciPy's DARE solver against its steady covariance.
add_test(NAME scipy_estimate_dare
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_estimate_dare.py $<TARGET_FILE:marangoni>
          ${CMAKE_SOURCE_DIR}/scenarios/exp3_classical.toml ${E2E_DIR})
set_tests_properties(scipy_estimate_dare PROPERTIES FIXTURES_REQUIRED e2e_dir)
add_test(NAME h5py_estimate_check
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_estimate_archive.py --better-than-camera
          ${E2E_DIR}/estimate_sim.h5 ${E2E_DIR}/estimate_dual.h5)
add_test(NAME h5py_estimate_check_free
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_estimate_archive.py
          ${E2E_DIR}/estimate_csv.h5 ${E2E_DIR}/estimate_free.h5 --same-as ${E2E_DIR}/estimate_sim.h5)
add_test(NAME estimate_bad_input
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_estimate_bad.sh $<TARGET_FILE:marangoni>
          ${CMAKE_CURRENT_SOURCE_DIR}/data/exp1_frames.csv ${E2E_DIR}/exp1.h5 ${E2E_DIR}/estimate_bad)
add_test(NAME plot_estimate_archive
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_plot.sh $<TARGET_FILE:marangoni>
          ${E2E_DIR}/estimate_sim.h5 ${E2E_DIR}/estimate_plots estimation)
set_tests_properties(h5py_estimate_check h5py_estimate_check_free plot_estimate_archive PROPERTIES
  FIXTURES_REQUIRED "e2e_estimates;e2e_dir")
set_tests_properties(estimate_bad_input PROPERTIES FIXTURES_REQUIRED "e2e_archives;e2e_dir")
# gantry-dual (Alg. 2) and liquid-dual (Alg. 4 -> 5) on the Tab. 4.1 gantry archive
# (simulate tab4_1_gantry_corner: every plant step, gantry currents), and
# gantry-dual on the closed loop of sec4_5_fe_mpc_gantry (saturated currents).
add_test(NAME e2e_estimate_gantry_dual
  COMMAND $<TARGET_FILE:marangoni> estimate ${E2E_DIR}/gantry.h5 --estimator gantry-dual --prior-scale 1.5
          -o ${E2E_DIR}/estimate_gantry.h5 --force)
add_test(NAME e2e_estimate_gantry_dual_separate
  COMMAND $<TARGET_FILE:marangoni> estimate ${E2E_DIR}/gantry.h5 --estimator gantry-dual --dual-mode separate
          --prior-scale 0.6 --report-noise 2e-6 --seed 7 -o ${E2E_DIR}/estimate_gantry_separate.h5 --force)
add_test(NAME e2e_estimate_gantry_dual_mpc
  COMMAND $<TARGET_FILE:marangoni> estimate ${E2E_DIR}/sec4_5_fe_mpc_gantry.h5 --estimator gantry-dual
          --prior-scale 1.5 -o ${E2E_DIR}/estimate_gantry_mpc.h5 --force)
# liquid-dual on the FE closed loop (its model is the basis's, all but the
# truncation to 32 x 32 modes) through a 20 um camera, the liquid 1.5x off.
add_test(NAME e2e_estimate_liquid_dual
  COMMAND $<TARGET_FILE:marangoni> estimate ${E2E_DIR}/sec4_5_fe_mpc_gantry.h5 --estimator liquid-dual
          --prior-scale 1.5 --camera-noise 2e-5 --seed 6 -o ${E2E_DIR}/estimate_liquid.h5 --force)
set_tests_properties(e2e_estimate_gantry_dual_mpc e2e_estimate_liquid_dual PROPERTIES
  FIXTURES_SETUP e2e_dual_estimates_mpc FIXTURES_REQUIRED "e2e_mpc;e2e_dir")
set_tests_properties(e2e_estimate_gantry_dual e2e_estimate_gantry_dual_separate PROPERTIES
  FIXTURES_SETUP e2e_dual_estimates FIXTURES_REQUIRED "e2e_archives;e2e_dir")
add_test(NAME h5py_estimate_check_dual
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_estimate_archive.py --truth-within-2sigma
          ${E2E_DIR}/estimate_gantry.h5 ${E2E_DIR}/estimate_gantry_separate.h5)
# The closed loop excites the gantry: both ratios learnt to 1 % of the prior's
# sigma; the liquid's heating gain to half of it (alpha hardly: 2 s of data).
add_test(NAME h5py_estimate_check_dual_mpc
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_estimate_archive.py --truth-within-2sigma
          --learned gantry_drag_ratio=0.01 --learned gantry_gain_ratio=0.01 --learned liquid_heating_gain=0.5
          ${E2E_DIR}/estimate_gantry_mpc.h5 ${E2E_DIR}/estimate_liquid.h5)
set_tests_properties(h5py_estimate_check_dual_mpc PROPERTIES FIXTURES_REQUIRED "e2e_dual_estimates_mpc;e2e_dir")
add_test(NAME plot_estimate_gantry
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_plot.sh $<TARGET_FILE:marangoni>
          ${E2E_DIR}/estimate_gantry.h5 ${E2E_DIR}/estimate_gantry_plots gantry)
add_test(NAME plot_estimate_liquid
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_plot.sh $<TARGET_FILE:marangoni>
          ${E2E_DIR}/estimate_liquid.h5 ${E2E_DIR}/estimate_liquid_plots liquid)
set_tests_properties(h5py_estimate_check_dual plot_estimate_gantry PROPERTIES
  FIXTURES_REQUIRED "e2e_dual_estimates;e2e_dir")
set_tests_properties(plot_estimate_liquid PROPERTIES FIXTURES_REQUIRED "e2e_dual_estimates_mpc;e2e_dir")

# ---- The closed loop: marangoni mpc on the presets, checked independently ------
foreach(preset sec4_4_pulse_sum_mpc sec4_5_spectral_mpc sec4_5_fe_mpc_gantry)
  add_test(NAME e2e_mpc_${preset}
    COMMAND $<TARGET_FILE:marangoni> mpc ${CMAKE_SOURCE_DIR}/scenarios/${preset}.toml
            -o ${E2E_DIR}/${preset}.h5 --no-progress)
  set_tests_properties(e2e_mpc_${preset} PROPERTIES FIXTURES_SETUP e2e_mpc FIXTURES_REQUIRED e2e_dir)
endforeach()
add_test(NAME h5py_mpc_archive_check
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/check_mpc_archive.py --max-n 1e-3
          ${E2E_DIR}/sec4_4_pulse_sum_mpc.h5 ${E2E_DIR}/sec4_5_spectral_mpc.h5
          ${E2E_DIR}/sec4_5_fe_mpc_gantry.h5)
add_test(NAME plot_mpc_archive
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_plot.sh $<TARGET_FILE:marangoni>
          ${E2E_DIR}/sec4_5_fe_mpc_gantry.h5 ${E2E_DIR}/mpc_plots mpc)
add_test(NAME budget_sec4_5_spectral
  COMMAND $<TARGET_FILE:marangoni> budget ${CMAKE_SOURCE_DIR}/scenarios/sec4_5_spectral_mpc.toml
          --warmup 0.3 --repeats 3)
set_tests_properties(budget_sec4_5_spectral PROPERTIES
  PASS_REGULAR_EXPRESSION "seed example, N_max = 50 \\| 50 \\| 10 \\| 2 \\| 200")
set_tests_properties(h5py_mpc_archive_check plot_mpc_archive PROPERTIES FIXTURES_REQUIRED "e2e_mpc;e2e_dir")

# ---- An embedder's build against the installed package ----------------------
add_test(NAME install_and_find_package
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/consumer/check.sh ${CMAKE_BINARY_DIR} ${CMAKE_SOURCE_DIR})
set_tests_properties(install_and_find_package PROPERTIES LABELS no_sanitize TIMEOUT 600)

# ---- marangoni verify (App. A T1) passes its own checks ------------------------
add_test(NAME verify_t1 COMMAND $<TARGET_FILE:marangoni> verify -q -o ${CMAKE_BINARY_DIR}/verify)

# ---- The live loop against the emulated gantries (software in the loop) ---------
# In simulated time (deterministic, part of the suite) and on the wall clock
# (label realtime: `./run realtime`, not in `./run test`: no test of the suite
# depends on wall-clock timing).
add_executable(live_loop_test live_loop_test.cc)
target_link_libraries(live_loop_test PRIVATE marangoni::live GTest::gtest GTest::gtest_main marangoni_warnings)
target_compile_definitions(live_loop_test PRIVATE MARANGONI_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
if(MARANGONI_SANITIZE)
  # Under the sanitizers the loop's own tests (every code path: the solver's
  # timing, the exits, the estimator); the closed-loop path cases (minutes
  # each there) run in the normal build.
  gtest_discover_tests(live_loop_test DISCOVERY_TIMEOUT 60 TEST_FILTER "LiveLoop.*" PROPERTIES TIMEOUT 900)
else()
  gtest_discover_tests(live_loop_test DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 900)
endif()
foreach(dialect grbl marlin)
  add_test(NAME e2e_gantry_run_simulated_${dialect}
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_gantry_sim.sh $<TARGET_FILE:marangoni> ${dialect}
            ${CMAKE_SOURCE_DIR}/scenarios/sec4_5_rig.toml ${E2E_DIR}/gantry_sim_${dialect})
  # Three closed-loop runs of the CLI: the normal build (the loop's code is
  # under the sanitizers in live_loop_test).
  set_tests_properties(e2e_gantry_run_simulated_${dialect} PROPERTIES FIXTURES_REQUIRED e2e_dir LABELS no_sanitize)
  add_test(NAME e2e_gantry_run_${dialect}
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_gantry.sh $<TARGET_FILE:marangoni> ${dialect}
            ${CMAKE_SOURCE_DIR}/scenarios/sec4_5_rig.toml ${E2E_DIR}/gantry_${dialect}.h5)
  set_tests_properties(e2e_gantry_run_${dialect} PROPERTIES FIXTURES_REQUIRED e2e_dir RUN_SERIAL TRUE
                       LABELS "realtime;no_sanitize")
endforeach()

# ---- Hostile inputs: ~850 malformed or extreme scenarios through the CLI ---------
# tests/hostile_corpus.py (README "Scenario format" is its contract). Each case
# runs under 10 s and a 2 GB address-space limit, which ASan cannot live with:
# not in the sanitizer run. Alone, so that a busy suite cannot push a case past 10 s.
add_test(NAME hostile_corpus
  COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/hostile_corpus.py $<TARGET_FILE:marangoni> --jobs 2)
set_tests_properties(hostile_corpus PROPERTIES LABELS "no_sanitize;hostile" TIMEOUT 600 RUN_SERIAL TRUE)

# ---- Liquid dual estimation (Algorithm 5) on the modal and nodal bases ---------
add_executable(liquid_dual_test liquid_dual_test.cc)
target_link_libraries(liquid_dual_test PRIVATE marangoni::estimation GTest::gtest GTest::gtest_main marangoni_warnings)
gtest_discover_tests(liquid_dual_test DISCOVERY_TIMEOUT 60)

# The real dish (issue 17): malformed meshes and points outside the mesh exit 2
# naming file, line and reason; the open-loop dish preset runs; the §4.5 MPC
# on the Gmsh dish (FE plant, local forecast) follows its paths, around the
# centre and 3 mm from the wall.
add_test(NAME dish_cli
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_dish_cli.sh $<TARGET_FILE:marangoni> ${CMAKE_SOURCE_DIR})
add_test(NAME e2e_dish_mpc
  COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_dish_mpc.sh $<TARGET_FILE:marangoni> ${CMAKE_SOURCE_DIR}
          ${CMAKE_BINARY_DIR})
set_tests_properties(e2e_dish_mpc PROPERTIES TIMEOUT 900)
# The path suite on the real dish (dish_suite_track.toml: FE plant, local
# forecast, the suite's MPC): the first random_smooth, corner and circle cases,
# nominal, pass; no --box on a mesh domain is refused.
if(TARGET marangoni_bench_tracking)
  add_test(NAME e2e_dish_suite
    COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/check_dish_suite.sh $<TARGET_FILE:marangoni_bench_tracking> ${CMAKE_SOURCE_DIR})
  set_tests_properties(e2e_dish_suite PROPERTIES LABELS no_sanitize TIMEOUT 600)
endif()
# The modal model at the presets' mode counts on the Gmsh dish against CHOLMOD
# (two Lanczos eigensolves on 14k unknowns, cached beside e2e_dish_mpc's).
add_executable(dish_test dish_test.cc)
target_link_libraries(dish_test PRIVATE marangoni::solvers GTest::gtest GTest::gtest_main marangoni_warnings)
target_compile_definitions(dish_test PRIVATE MARANGONI_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
gtest_discover_tests(dish_test DISCOVERY_TIMEOUT 60 PROPERTIES LABELS no_sanitize TIMEOUT 900
  ENVIRONMENT "MARANGONI_CACHE=${CMAKE_BINARY_DIR}/modal-cache")
