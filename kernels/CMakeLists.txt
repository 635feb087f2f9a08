add_library(marangoni_kernels pulse_kernels.cc)
add_library(marangoni::kernels ALIAS marangoni_kernels)
set_target_properties(marangoni_kernels PROPERTIES EXPORT_NAME kernels OUTPUT_NAME marangoni_kernels)
target_include_directories(marangoni_kernels PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<BUILD_INTERFACE:${MARANGONI_GENERATED_DIR}>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_compile_features(marangoni_kernels PUBLIC cxx_std_20)
target_link_libraries(marangoni_kernels PRIVATE $<BUILD_INTERFACE:marangoni_warnings>)
if(MARANGONI_WITH_OPENMP)
  target_link_libraries(marangoni_kernels PUBLIC OpenMP::OpenMP_CXX)
endif()
install(TARGETS marangoni_kernels EXPORT marangoniTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
