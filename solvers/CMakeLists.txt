add_library(marangoni_solvers gantry.cc droplet.cc pulse_sum_model.cc plant.cc
  fe_mesh.cc fe_model.cc sparse_cholesky_cholmod.cc spectral_model.cc
  mesh2d.cc mesh_fe_model.cc modal_model.cc heat_window.cc local_forecast.cc)
find_path(SPECTRA_INCLUDE_DIR Spectra/SymGEigsShiftSolver.h REQUIRED)
find_library(FFTW3_LIBRARY fftw3 REQUIRED)
find_path(FFTW3_INCLUDE_DIR fftw3.h REQUIRED)
add_library(marangoni::solvers ALIAS marangoni_solvers)
set_target_properties(marangoni_solvers PROPERTIES EXPORT_NAME solvers OUTPUT_NAME marangoni_solvers)
target_include_directories(marangoni_solvers PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
# `omp simd` loops (the spectral step's max reduction) vectorise with or without OpenMP threads.
target_compile_options(marangoni_solvers PRIVATE -fopenmp-simd)
target_include_directories(marangoni_solvers PRIVATE ${SPECTRA_INCLUDE_DIR})
target_link_libraries(marangoni_solvers PUBLIC marangoni::kernels Eigen3::Eigen
  PRIVATE cholmod ${FFTW3_LIBRARY} fmt::fmt $<BUILD_INTERFACE:marangoni_warnings>)
install(TARGETS marangoni_solvers EXPORT marangoniTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
