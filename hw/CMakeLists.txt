add_library(marangoni_hw port.cc port_baud.cc protocol.cc gantry_driver.cc grbl_driver.cc
  marlin_driver.cc emulator.cc grbl_emulator.cc simulated_gantry.cc time_source.cc tracker.cc)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio)
add_library(marangoni::hw ALIAS marangoni_hw)
set_target_properties(marangoni_hw PROPERTIES EXPORT_NAME hw OUTPUT_NAME marangoni_hw)
target_include_directories(marangoni_hw PUBLIC
  $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include>
  $<INSTALL_INTERFACE:${CMAKE_INSTALL_INCLUDEDIR}>)
target_link_libraries(marangoni_hw PUBLIC marangoni::solvers Threads::Threads
  PRIVATE fmt::fmt util ${OpenCV_LIBS} $<BUILD_INTERFACE:marangoni_warnings>)
target_include_directories(marangoni_hw SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS})
install(TARGETS marangoni_hw EXPORT marangoniTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(DIRECTORY include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
