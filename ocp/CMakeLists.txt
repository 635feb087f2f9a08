# The minimum-time OCP (seed §4.3) on IPOPT; IPOPT stays private.
find_package(PkgConfig REQUIRED)
pkg_check_modules(IPOPT REQUIRED IMPORTED_TARGET ipopt)
add_library(marangoni_ocp min_time.cc solve_ipopt.cc trajectory.cc)
add_library(marangoni::ocp ALIAS marangoni_ocp)
set_target_properties(marangoni_ocp PROPERTIES EXPORT_NAME ocp OUTPUT_NAME marangoni_ocp)
target_include_directories(marangoni_ocp PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(marangoni_ocp PUBLIC marangoni::mpc marangoni::solvers marangoni::kernels
  PRIVATE PkgConfig::IPOPT fmt::fmt $<BUILD_INTERFACE:marangoni_warnings>)
install(TARGETS marangoni_ocp EXPORT marangoniTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
