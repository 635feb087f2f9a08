add_library(marangoni_io scenario.cc resources.cc csv.cc archive.cc tracking_suite.cc tracked_data.cc
  synthetic_experiment.cc estimate.cc estimate_dual.cc identification_io.cc ${MARANGONI_GENERATED_DIR}/git_commit.cc)
add_dependencies(marangoni_io marangoni_git_commit)
set_source_files_properties(${MARANGONI_GENERATED_DIR}/git_commit.cc PROPERTIES GENERATED TRUE)
add_library(marangoni::io ALIAS marangoni_io)
set_target_properties(marangoni_io PROPERTIES EXPORT_NAME io OUTPUT_NAME marangoni_io)
target_include_directories(marangoni_io PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(marangoni_io PUBLIC marangoni::mpc marangoni::estimation marangoni::identification
  PRIVATE hdf5::hdf5 tomlplusplus::tomlplusplus fmt::fmt $<BUILD_INTERFACE:marangoni_warnings>)
install(TARGETS marangoni_io EXPORT marangoniTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
