cmake_minimum_required(VERSION 3.16)
project(lcm_servo_rig LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()
add_compile_options(-Wall -Wextra -Wpedantic)

# LCM comes from the venv's `lcm` wheel; the Makefile passes lcm_DIR.
find_package(lcm REQUIRED)
include(${LCM_USE_FILE})
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(PkgConfig REQUIRED)
pkg_check_modules(YAMLCPP REQUIRED IMPORTED_TARGET yaml-cpp)
find_package(GTest REQUIRED)
find_package(Java COMPONENTS Development)
find_package(Threads REQUIRED)
enable_testing()
include(GoogleTest)

# Where C++ processes find config/ and the repository at run time.
set(RIG_SOURCE_DIR ${CMAKE_SOURCE_DIR})

add_subdirectory(lcmtypes)
add_subdirectory(common/cpp)
add_subdirectory(tools/logger)
foreach(part vision_proc controller_cpp)
  if(EXISTS ${CMAKE_SOURCE_DIR}/${part}/CMakeLists.txt)
    add_subdirectory(${part})
  endif()
endforeach()
