add_library(marangoni_mpc polyline.cc laser_program.cc simulation.cc pattern_search.cc
  reference_path.cc path_library.cc spot_motion.cc tracking_mpc.cc observed_controller.cc)
add_library(marangoni::mpc ALIAS marangoni_mpc)
set_target_properties(marangoni_mpc PROPERTIES EXPORT_NAME mpc OUTPUT_NAME marangoni_mpc)
target_include_directories(marangoni_mpc PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(marangoni_mpc PUBLIC marangoni::solvers PRIVATE fmt::fmt $<BUILD_INTERFACE:marangoni_warnings>)
install(TARGETS marangoni_mpc EXPORT marangoniTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
