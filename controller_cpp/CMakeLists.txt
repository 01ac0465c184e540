# controller_cpp: KSOM training/analysis tools, the servo laws and the controller process.
add_library(controller_core
  src/ksom.cpp
  src/stereo_model.cpp
  src/training.cpp
  src/laws.cpp
  src/law_names.cpp
  src/arm_laws.cpp
  src/planar_laws.cpp
  src/analysis.cpp
  src/model_file.cpp
  src/settings.cpp
  src/target_memory.cpp
  src/joint_history.cpp
  src/controller_core.cpp)
target_include_directories(controller_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(controller_core PUBLIC rig_common rig_lcmtypes Eigen3::Eigen)
target_compile_options(controller_core PRIVATE -O3 -fno-math-errno)

add_executable(controller_tests
  tests/test_ksom.cpp
  tests/test_training.cpp
  tests/test_laws.cpp
  tests/test_model_file.cpp
  tests/test_controller_core.cpp
  tests/test_ksom_servo.cpp
  tests/test_ksom_refine.cpp
  tests/test_settings.cpp)
target_link_libraries(controller_tests PRIVATE controller_core GTest::gtest_main)
gtest_discover_tests(controller_tests TEST_PREFIX "controller." DISCOVERY_TIMEOUT 30)


add_executable(ksom_train src/ksom_train_main.cpp)
target_link_libraries(ksom_train PRIVATE controller_core)

add_executable(controller src/controller_main.cpp)
target_link_libraries(controller PRIVATE controller_core lcm)

add_executable(ksom_analyze src/ksom_analyze_main.cpp)
target_link_libraries(ksom_analyze PRIVATE controller_core)

# Benchmarks (not tests): see bench/run_bench.sh.
add_executable(controller_bench bench/servo_step_bench.cpp)
target_link_libraries(controller_bench PRIVATE controller_core)
target_compile_options(controller_bench PRIVATE -O3)
add_executable(ksom_tasks_bench bench/ksom_tasks_bench.cpp)
target_link_libraries(ksom_tasks_bench PRIVATE controller_core)
# Training-setup study over seeds: ksom_training_study LATTICE PATTERNS SEEDS [W3] [mid|home]
add_executable(ksom_training_study bench/ksom_training_study.cpp)
target_link_libraries(ksom_training_study PRIVATE controller_core)
# Issue 14's kinematic study: laws × maps × tasks over training seeds (bench/RESULTS.md).
add_executable(ksom_experiment bench/ksom_experiment.cpp)
target_link_libraries(ksom_experiment PRIVATE controller_core)
