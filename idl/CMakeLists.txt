# lit_wire: the types generated from lit.idl for both vendors and the transport interface with its two adapters.
set(LIT_IDL ${CMAKE_CURRENT_SOURCE_DIR}/lit.idl)
set(GEN ${CMAKE_CURRENT_BINARY_DIR}/gen)

# Fast DDS: C++ classes (the interface types) and their TopicDataTypes. No -typeobject: Cyclone rejects it.
set(GEN_FAST ${GEN}/fastdds/lit.h ${GEN}/fastdds/lit.cxx ${GEN}/fastdds/litPubSubTypes.h ${GEN}/fastdds/litPubSubTypes.cxx)
add_custom_command(
  OUTPUT ${GEN_FAST}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${GEN}/fastdds
  COMMAND fastddsgen -replace -d ${GEN}/fastdds ${LIT_IDL}
  DEPENDS ${LIT_IDL}
  COMMENT "fastddsgen lit.idl")

# Cyclone DDS: C structs and topic descriptors.
set(GEN_CYC ${GEN}/cyclone/lit.h ${GEN}/cyclone/lit.c)
add_custom_command(
  OUTPUT ${GEN_CYC}
  COMMAND ${CMAKE_COMMAND} -E make_directory ${GEN}/cyclone
  COMMAND ${CMAKE_COMMAND} -E chdir ${GEN}/cyclone idlc ${LIT_IDL}
  DEPENDS ${LIT_IDL}
  COMMENT "idlc lit.idl")

enable_language(C)
add_library(lit_wire
  src/wire.cpp
  src/fastdds_transport.cpp
  src/fastdds_types.cpp
  src/cyclone_transport.cpp
  ${GEN_FAST} ${GEN_CYC})
# generated code is not ours to warn about
set_source_files_properties(${GEN_FAST} ${GEN_CYC} PROPERTIES COMPILE_OPTIONS "-w")
target_include_directories(lit_wire PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<BUILD_INTERFACE:${GEN}>
  $<INSTALL_INTERFACE:include>)
# shipped configs (QoS profiles) are found from any working directory (resolve_shipped_path): the source tree,
# then the share folder of the prefix the executable is installed in (cmake --install, the .debs)
target_compile_definitions(lit_wire PRIVATE LIT_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(lit_wire
  PUBLIC fastcdr
  PRIVATE lit_image fastrtps CycloneDDS::ddsc spdlog::spdlog)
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

# lit_openpi: openpi's WebSocket policy protocol as data (msgpack frames <-> Request / Reply), both directions:
# the server's front end (server/websocket.h) and the client (lit/openpi_client.h)
add_library(lit_openpi src/openpi.cpp)
target_include_directories(lit_openpi PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
target_link_libraries(lit_openpi PUBLIC lit_wire PRIVATE msgpackc-cxx)
