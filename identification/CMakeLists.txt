# Offline parameter identification (seed §3.2): the reduced Problem (3.4) on
# pattern search and Ceres, validation (§3.2.2), steady state (§3.2.3).
find_package(Ceres REQUIRED)
add_library(marangoni_identification identification.cc steady_state.cc)
add_library(marangoni::identification ALIAS marangoni_identification)
set_target_properties(marangoni_identification PROPERTIES EXPORT_NAME identification
  OUTPUT_NAME marangoni_identification)
target_include_directories(marangoni_identification PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(marangoni_identification PUBLIC marangoni::mpc
  PRIVATE Ceres::ceres fmt::fmt $<BUILD_INTERFACE:marangoni_warnings>)
install(TARGETS marangoni_identification EXPORT marangoniTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
