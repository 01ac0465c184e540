# vision_proc: the LED tracker (I/O-free detector library + LCM process), a
# cv::VideoCapture camera source, and the stereo calibration tool.
find_package(OpenCV REQUIRED COMPONENTS core imgproc calib3d videoio imgcodecs)
find_package(Threads REQUIRED)

# I/O-free core: detector, image checks, stereo pairing. Only OpenCV-free C++.
add_library(vision_core STATIC
  src/detector.cpp)
target_include_directories(vision_core PUBLIC include)
target_compile_features(vision_core PUBLIC cxx_std_17)
set_target_properties(vision_core PROPERTIES POSITION_INDEPENDENT_CODE ON)

add_executable(vision_core_tests
  tests/test_detector.cpp)
target_link_libraries(vision_core_tests PRIVATE vision_core GTest::gtest_main)
gtest_discover_tests(vision_core_tests DISCOVERY_TIMEOUT 30)

add_executable(bench_tracker bench/bench_tracker.cpp)
target_include_directories(bench_tracker PRIVATE tests)
target_link_libraries(bench_tracker PRIVATE vision_core)
set_target_properties(bench_tracker PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bench)

# Tracker core over LCM types and the rig description (still no I/O).
add_library(vision_tracker STATIC
  src/image_check.cpp
  src/stereo_pairer.cpp
  src/tracker.cpp
  src/status_report.cpp
  src/vision_config.cpp)
target_include_directories(vision_tracker PUBLIC include ${OpenCV_INCLUDE_DIRS})
target_link_libraries(vision_tracker PUBLIC vision_core rig_common rig_lcmtypes ${OpenCV_LIBS})

add_executable(vision_proc src/vision_proc_main.cpp)
target_link_libraries(vision_proc PRIVATE vision_tracker lcm)

add_executable(vision_tracker_tests
  tests/test_pairing.cpp
  tests/test_tracker.cpp)
target_include_directories(vision_tracker_tests PRIVATE tests)
target_link_libraries(vision_tracker_tests PRIVATE vision_tracker GTest::gtest_main)
target_compile_definitions(vision_tracker_tests PRIVATE RIG_SOURCE_DIR="${RIG_SOURCE_DIR}")
gtest_discover_tests(vision_tracker_tests DISCOVERY_TIMEOUT 30)

# Real cameras: cv::VideoCapture → image_t.
add_library(vision_camera_core STATIC src/video_source.cpp)
target_include_directories(vision_camera_core PUBLIC include ${OpenCV_INCLUDE_DIRS})
target_link_libraries(vision_camera_core PUBLIC vision_core rig_lcmtypes lcm ${OpenCV_LIBS})
add_executable(vision_camera src/vision_camera_main.cpp)
target_link_libraries(vision_camera PRIVATE vision_camera_core rig_common)
add_executable(vision_camera_tests tests/test_video_source.cpp)
target_include_directories(vision_camera_tests PRIVATE tests)
target_link_libraries(vision_camera_tests PRIVATE vision_camera_core vision_tracker GTest::gtest_main)
gtest_discover_tests(vision_camera_tests DISCOVERY_TIMEOUT 30)

# Stereo calibration tool.
add_executable(vision_calibrate src/vision_calibrate_main.cpp)
target_include_directories(vision_calibrate PRIVATE ${OpenCV_INCLUDE_DIRS})
target_link_libraries(vision_calibrate PRIVATE rig_common ${OpenCV_LIBS})
