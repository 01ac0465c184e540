# Generates the `rig` message types for C++ (headers), Python (package under
# build/lcmtypes/python, on the venv's path through a .pth file) and Java (a jar
# for the real lcm-spy). Nothing generated is committed.
file(GLOB RIG_LCM_FILES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.lcm)

lcm_wrap_types(
  CPP_HEADERS rig_cpp_headers
  DESTINATION ${CMAKE_CURRENT_BINARY_DIR}/cpp
  ${RIG_LCM_FILES})
lcm_wrap_types(
  PYTHON_SOURCES rig_python_sources
  DESTINATION ${CMAKE_CURRENT_BINARY_DIR}/python
  ${RIG_LCM_FILES})
lcm_wrap_types(
  JAVA_SOURCES rig_java_sources
  DESTINATION ${CMAKE_CURRENT_BINARY_DIR}/java
  ${RIG_LCM_FILES})

lcm_add_library(rig_lcmtypes CPP ${rig_cpp_headers})
target_include_directories(rig_lcmtypes INTERFACE ${CMAKE_CURRENT_BINARY_DIR}/cpp)
add_custom_target(rig_lcmtypes_python ALL DEPENDS ${rig_python_sources})

if(Java_FOUND)
  include(UseJava)
  get_target_property(LCM_JAR lcm-java JAR_FILE)
  add_jar(rig_lcmtypes_java
    SOURCES ${rig_java_sources}
    INCLUDE_JARS ${LCM_JAR}
    OUTPUT_NAME rig_lcmtypes
    OUTPUT_DIR ${CMAKE_BINARY_DIR})
else()
  message(WARNING "No JDK found: the Java types jar for lcm-spy will not be built")
endif()
