add_executable(marangoni main.cc simulate_command.cc estimate_command.cc identify_command.cc budget_command.cc gantry_command.cc plot_command.cc
  verify_command.cc ocp_command.cc progress.cc)
target_link_libraries(marangoni PRIVATE marangoni::io marangoni::hw marangoni::live marangoni::ocp CLI11::CLI11 fmt::fmt marangoni_warnings)
# The plot script sits beside the executable in the build tree and under
# share/marangoni once installed.
foreach(script plot_archive.py plot_verify.py)
  configure_file(${script} ${CMAKE_CURRENT_BINARY_DIR}/${script} COPYONLY)
endforeach()
install(TARGETS marangoni RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(FILES plot_archive.py plot_verify.py DESTINATION ${CMAKE_INSTALL_DATADIR}/marangoni)
