# cmake --install: the client library and its headers (find_package(lit_serve COMPONENTS client) and the
# pkg-config file lit-serve-client.pc), the IDL, the shipped QoS profiles and server config, lit-server and the
# client tools. examples/robot/ is an out-of-tree project built against the installed tree (tests/install_package.sh).
include(CMakePackageConfigHelpers)
set(LIT_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/lit_serve)

# the client and what it links (static libraries: their private dependencies are the user's link line too)
install(TARGETS lit_client lit_wire lit_openpi lit_image lit_types EXPORT lit_serve_targets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(FILES client/include/lit/client.h client/include/lit/broker.h client/include/lit/openpi_client.h
  idl/include/lit/wire.h idl/include/lit/openpi.h models/include/lit/observation.h models/include/lit/error.h
  DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/lit)
# lit/wire.h names the messages by their fastddsgen classes
install(FILES ${PROJECT_BINARY_DIR}/idl/gen/fastdds/lit.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/fastdds)
install(EXPORT lit_serve_targets NAMESPACE lit_serve:: DESTINATION ${LIT_CMAKE_DIR})
configure_package_config_file(cmake/lit_serveConfig.cmake.in ${PROJECT_BINARY_DIR}/lit_serveConfig.cmake
  INSTALL_DESTINATION ${LIT_CMAKE_DIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/lit_serveConfigVersion.cmake COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/lit_serveConfig.cmake ${PROJECT_BINARY_DIR}/lit_serveConfigVersion.cmake
  DESTINATION ${LIT_CMAKE_DIR})
file(RELATIVE_PATH LIT_PC_TO_PREFIX /prefix/${CMAKE_INSTALL_LIBDIR}/pkgconfig /prefix)  # ../.. (relocatable .pc)
configure_file(cmake/lit-serve-client.pc.in ${PROJECT_BINARY_DIR}/lit-serve-client.pc @ONLY)
install(FILES ${PROJECT_BINARY_DIR}/lit-serve-client.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)

# the wire contract and the configs the tools find by their shipped relative paths (resolve_shipped_path)
install(FILES idl/lit.idl DESTINATION ${CMAKE_INSTALL_DATADIR}/lit-serve/idl)
install(DIRECTORY configs/qos DESTINATION ${CMAKE_INSTALL_DATADIR}/lit-serve/configs)
install(FILES configs/server.yaml DESTINATION ${CMAKE_INSTALL_DATADIR}/lit-serve/configs)
install(TARGETS lit-server lit-client lit-load lit-admin RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
