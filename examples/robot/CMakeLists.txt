# A robot loop built against an installed lit-serve (cmake --install), outside this source tree:
#   cmake -S examples/robot -B build-robot -DCMAKE_PREFIX_PATH=<prefix> && cmake --build build-robot
cmake_minimum_required(VERSION 3.25)
project(lit_robot LANGUAGES C CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
find_package(lit_serve REQUIRED COMPONENTS client)
add_executable(robot robot.cpp)
target_link_libraries(robot PRIVATE lit_serve::lit_client)
