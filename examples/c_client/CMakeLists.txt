# lit-c-robot: a robot client in C that shares no code with lit-serve, only lit.idl (compiled here by Cyclone's
# idlc on its own) and Cyclone DDS's C API, so the wire contract is tested by something written from it alone.
add_custom_command(
  OUTPUT ${CMAKE_CURRENT_BINARY_DIR}/gen/lit.h ${CMAKE_CURRENT_BINARY_DIR}/gen/lit.c
  COMMAND ${CMAKE_COMMAND} -E make_directory ${CMAKE_CURRENT_BINARY_DIR}/gen
  COMMAND ${CMAKE_COMMAND} -E chdir ${CMAKE_CURRENT_BINARY_DIR}/gen idlc ${PROJECT_SOURCE_DIR}/idl/lit.idl
  DEPENDS ${PROJECT_SOURCE_DIR}/idl/lit.idl
  COMMENT "idlc lit.idl (C client)")
add_executable(lit-c-robot robot.c ${CMAKE_CURRENT_BINARY_DIR}/gen/lit.c)
set_source_files_properties(${CMAKE_CURRENT_BINARY_DIR}/gen/lit.c PROPERTIES COMPILE_OPTIONS "-w")
target_include_directories(lit-c-robot PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/gen)
target_link_libraries(lit-c-robot PRIVATE CycloneDDS::ddsc)
