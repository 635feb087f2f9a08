# An embedder's project: finds the installed marangoni package and links it.
cmake_minimum_required(VERSION 3.25)
project(marangoni_consumer LANGUAGES C CXX)
find_package(marangoni 0.1 REQUIRED)
add_executable(consumer main.cc)
target_link_libraries(consumer PRIVATE marangoni::io)
