pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)
add_executable(rig_logger rig_logger.cpp)
target_link_libraries(rig_logger PRIVATE rig_common lcm PkgConfig::ZSTD Threads::Threads)
