add_library(marangoni_live clock.cc camera.cc solver_thread.cc loop.cc loop_archive.cc setup.cc)
add_library(marangoni::live ALIAS marangoni_live)
set_target_properties(marangoni_live PROPERTIES EXPORT_NAME live OUTPUT_NAME marangoni_live)
target_include_directories(marangoni_live PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(marangoni_live PUBLIC marangoni::hw marangoni::io marangoni::mpc marangoni::estimation
  Threads::Threads PRIVATE fmt::fmt $<BUILD_INTERFACE:marangoni_warnings>)
install(TARGETS marangoni_live EXPORT marangoniTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
