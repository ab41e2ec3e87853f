# lit_wire: the IDL's C++ mapping (include/lit/msg.h), the transport interface and an adapter for each vendor
# built (LIT_WITH_FASTDDS, LIT_WITH_CYCLONE); a build with one vendor links nothing of the other.
set(LIT_IDL ${CMAKE_CURRENT_SOURCE_DIR}/lit.idl)
set(wire_sources src/wire.cpp)
if(LIT_WITH_FASTDDS)
  # Fast CDR encodes lit/msg.h's classes in the IDL's order (src/fastdds_types.cpp): no generated code
  list(APPEND wire_sources src/fastdds_transport.cpp src/fastdds_types.cpp)
endif()
if(LIT_WITH_CYCLONE)
  # Cyclone DDS: idlc's C structs and topic descriptors, which the adapter converts to and from lit/msg.h
  set(GEN_CYC ${CMAKE_CURRENT_BINARY_DIR}/gen/cyclone/lit.h ${CMAKE_CURRENT_BINARY_DIR}/gen/cyclone/lit.c)
  add_custom_command(
    OUTPUT ${GEN_CYC}
    COMMAND ${CMAKE_COMMAND} -E make_directory ${CMAKE_CURRENT_BINARY_DIR}/gen/cyclone
    COMMAND ${CMAKE_COMMAND} -E chdir ${CMAKE_CURRENT_BINARY_DIR}/gen/cyclone idlc ${LIT_IDL}
    DEPENDS ${LIT_IDL}
    COMMENT "idlc lit.idl")
  set_source_files_properties(${GEN_CYC} PROPERTIES COMPILE_OPTIONS "-w")  # generated code is not ours to warn about
  list(APPEND wire_sources src/cyclone_transport.cpp ${GEN_CYC})
endif()
add_library(lit_wire ${wire_sources})
target_include_directories(lit_wire PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>
  PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/gen)
# shipped configs (QoS profiles) are found from any working directory (resolve_shipped_path): the source tree,
# then the share folder of the prefix the executable is installed in (cmake --install, the .debs)
target_compile_definitions(lit_wire PRIVATE LIT_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  LIT_WITH_FASTDDS=$<BOOL:${LIT_WITH_FASTDDS}> LIT_WITH_CYCLONE=$<BOOL:${LIT_WITH_CYCLONE}>)
target_link_libraries(lit_wire PRIVATE lit_image lit_types spdlog::spdlog)
if(LIT_WITH_FASTDDS)
  target_link_libraries(lit_wire PRIVATE fastrtps fastcdr)
endif()
if(LIT_WITH_CYCLONE)
  target_link_libraries(lit_wire PRIVATE CycloneDDS::ddsc)
  # Cyclone loads its DDS Security plugins by path at run time; Debian puts them in a private folder.
  find_library(LIT_CYCLONE_SECURITY_AUTH dds_security_auth PATH_SUFFIXES libddsc0debian)
  if(LIT_CYCLONE_SECURITY_AUTH)
    get_filename_component(LIT_CYCLONE_SECURITY_DIR ${LIT_CYCLONE_SECURITY_AUTH} DIRECTORY)
    set(LIT_CYCLONE_SECURITY_DIR ${LIT_CYCLONE_SECURITY_DIR}/)
  else()
    message(STATUS "Cyclone DDS Security plugins not found: secure mode relies on the dynamic linker's path")
  endif()
  set_source_files_properties(src/cyclone_transport.cpp PROPERTIES
    COMPILE_DEFINITIONS "LIT_CYCLONE_SECURITY_DIR=\"${LIT_CYCLONE_SECURITY_DIR}\"")
endif()

# lit_openpi: openpi's WebSocket policy protocol as data (msgpack frames <-> Request / Reply), both directions:
# the server's front end (server/websocket.h) and the client (lit/openpi_client.h)
add_library(lit_openpi src/openpi.cpp)
target_include_directories(lit_openpi PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
target_link_libraries(lit_openpi PUBLIC lit_wire PRIVATE msgpackc-cxx)
