add_library(marangoni_estimation kalman.cc unknown_input.cc droplet_filter.cc gantry_dual.cc
  droplet_dual.cc)
add_library(marangoni::estimation ALIAS marangoni_estimation)
set_target_properties(marangoni_estimation PROPERTIES EXPORT_NAME estimation OUTPUT_NAME marangoni_estimation)
target_include_directories(marangoni_estimation PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(marangoni_estimation PUBLIC marangoni::solvers PRIVATE $<BUILD_INTERFACE:marangoni_warnings>)
install(TARGETS marangoni_estimation EXPORT marangoniTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
