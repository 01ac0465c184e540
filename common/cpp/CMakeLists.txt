# rig_common: the C++ side of the one robot/camera description (config/),
# kinematics, camera models and the transport guard. No I/O but reading config.
add_library(rig_common
  src/config.cpp
  src/kinematics.cpp
  src/netns.cpp)
target_include_directories(rig_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(rig_common PUBLIC Eigen3::Eigen PkgConfig::YAMLCPP)
target_compile_definitions(rig_common PRIVATE RIG_SOURCE_DIR="${RIG_SOURCE_DIR}")
set_target_properties(rig_common PROPERTIES POSITION_INDEPENDENT_CODE ON)

find_package(OpenCV REQUIRED COMPONENTS core calib3d)
add_executable(rig_common_tests tests/test_kinematics.cpp tests/test_config.cpp)
target_link_libraries(rig_common_tests PRIVATE rig_common GTest::gtest_main ${OpenCV_LIBS})
target_include_directories(rig_common_tests PRIVATE ${OpenCV_INCLUDE_DIRS})
target_compile_definitions(rig_common_tests PRIVATE RIG_SOURCE_DIR="${RIG_SOURCE_DIR}")
gtest_discover_tests(rig_common_tests)

# Transport smoke test peers (driven by tests/test_transport_smoke.py).
add_executable(lcm_smoke tests/lcm_smoke.cpp)
target_link_libraries(lcm_smoke PRIVATE rig_common rig_lcmtypes lcm)
