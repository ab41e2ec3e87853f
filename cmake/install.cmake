# cmake --install: the client library and its headers (find_package(lit_serve COMPONENTS client) and the
# pkg-config file lit-serve-client.pc), the IDL, the shipped QoS profiles and server config, lit-server and the
# client tools. examples/robot/ is an out-of-tree project built against the installed tree (tests/install_package.sh).
# Three install components, one Debian package each (cpack -G DEB, tests/debian_packages.sh):
#   client  lit-client, lit-load, lit-admin, the IDL and the QoS profiles      -> lit-serve-client
#   server  lit-server and its config                                           -> lit-serve-server
#   dev     headers, static libraries, CMake package and pkg-config file        -> lit-serve-dev
#   python  the Python binding (import lit_serve), where LIT_WITH_PYTHON         -> python3-lit-serve
include(CMakePackageConfigHelpers)
set(LIT_CMAKE_DIR ${CMAKE_INSTALL_LIBDIR}/cmake/lit_serve)

# the client and what it links (static libraries: their private dependencies are the user's link line too)
install(TARGETS lit_client lit_wire lit_openpi lit_image lit_types EXPORT lit_serve_targets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR} COMPONENT dev INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(FILES client/include/lit/client.h client/include/lit/broker.h client/include/lit/openpi_client.h
  idl/include/lit/wire.h idl/include/lit/msg.h idl/include/lit/openpi.h models/include/lit/observation.h
  models/include/lit/error.h DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/lit COMPONENT dev)
# the vendors this build has: what the CMake config finds, the .pc file requires and the -dev package depends on
set(LIT_FIND_VENDORS)
set(LIT_PC_REQUIRES)
set(LIT_PC_VENDOR_LIBS)
set(LIT_DEB_VENDOR_DEV)
if(LIT_WITH_FASTDDS)
  string(APPEND LIT_FIND_VENDORS "find_dependency(fastcdr)\nfind_dependency(fastrtps)\n")
  string(APPEND LIT_PC_VENDOR_LIBS " -lfastrtps -lfastcdr")
  string(APPEND LIT_DEB_VENDOR_DEV ", libfastrtps-dev, libfastcdr-dev")
endif()
if(LIT_WITH_CYCLONE)
  string(APPEND LIT_FIND_VENDORS "find_dependency(CycloneDDS)\n")
  string(APPEND LIT_PC_REQUIRES " CycloneDDS")
  string(APPEND LIT_DEB_VENDOR_DEV ", cyclonedds-dev")
endif()
install(EXPORT lit_serve_targets NAMESPACE lit_serve:: DESTINATION ${LIT_CMAKE_DIR} COMPONENT dev)
configure_package_config_file(cmake/lit_serveConfig.cmake.in ${PROJECT_BINARY_DIR}/lit_serveConfig.cmake
  INSTALL_DESTINATION ${LIT_CMAKE_DIR})
write_basic_package_version_file(${PROJECT_BINARY_DIR}/lit_serveConfigVersion.cmake COMPATIBILITY SameMinorVersion)
install(FILES ${PROJECT_BINARY_DIR}/lit_serveConfig.cmake ${PROJECT_BINARY_DIR}/lit_serveConfigVersion.cmake
  DESTINATION ${LIT_CMAKE_DIR} COMPONENT dev)
file(RELATIVE_PATH LIT_PC_TO_PREFIX /prefix/${CMAKE_INSTALL_LIBDIR}/pkgconfig /prefix)  # ../.. (relocatable .pc)
configure_file(cmake/lit-serve-client.pc.in ${PROJECT_BINARY_DIR}/lit-serve-client.pc @ONLY)
install(FILES ${PROJECT_BINARY_DIR}/lit-serve-client.pc DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig COMPONENT dev)

# the wire contract and the configs the tools find by their shipped relative paths (resolve_shipped_path)
install(FILES idl/lit.idl DESTINATION ${CMAKE_INSTALL_DATADIR}/lit-serve/idl COMPONENT client)
install(DIRECTORY configs/qos DESTINATION ${CMAKE_INSTALL_DATADIR}/lit-serve/configs COMPONENT client)
install(TARGETS lit-client lit-load lit-admin RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT client)
install(FILES configs/server.yaml DESTINATION ${CMAKE_INSTALL_DATADIR}/lit-serve/configs COMPONENT server)
install(TARGETS lit-server RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR} COMPONENT server)

# manual pages, section 1, from each tool's --help (help2man, where installed; a sanitizer build's tools are
# not run at build time)
find_program(LIT_HELP2MAN help2man)
if(LIT_HELP2MAN AND NOT LIT_SANITIZE)
  set(lit_man_pages)
  foreach(entry "lit-client|client|ask a lit-server for one action chunk"
                "lit-load|client|load-test a lit-server from many simulated robots"
                "lit-admin|client|list, load, swap and unload the models of lit-servers"
                "lit-server|server|serve LIT robot policies to robots over DDS")
    string(REPLACE "|" ";" entry "${entry}")
    list(GET entry 0 tool)
    list(GET entry 1 component)
    list(GET entry 2 name)
    set(page ${PROJECT_BINARY_DIR}/man/${tool}.1.gz)
    add_custom_command(OUTPUT ${page}
      COMMAND ${CMAKE_COMMAND} -E make_directory ${PROJECT_BINARY_DIR}/man
      COMMAND sh -c "'${LIT_HELP2MAN}' --no-info --no-discard-stderr --version-string=${PROJECT_VERSION} --name='${name}' '$<TARGET_FILE:${tool}>' | gzip -9n > '${page}'"
      DEPENDS ${tool} VERBATIM COMMENT "help2man ${tool}")
    list(APPEND lit_man_pages ${page})
    install(FILES ${page} DESTINATION ${CMAKE_INSTALL_MANDIR}/man1 COMPONENT ${component})
  endforeach()
  add_custom_target(lit_man_pages ALL DEPENDS ${lit_man_pages})
else()
  message(STATUS "help2man not found (or a sanitizer build): no manual pages in the packages")
endif()

# Debian packages: dpkg-shlibdeps derives the binaries' library dependencies; the -dev package names the
# development packages its CMake config finds. Each package carries what Debian policy asks of it (lintian finds
# no error, tests/debian_packages.sh): the copyright file (cmake/debian/copyright), a native changelog
# compressed with gzip -9n, stripped binaries, and a maintainer a packager sets with -DLIT_DEB_MAINTAINER.
set(LIT_DEB_MAINTAINER "lit-serve maintainers <maintainers@lit-serve.org>" CACHE STRING
  "the Maintainer of the Debian packages (name <email>)")
set(lit_deb_components client server dev)
if(LIT_WITH_PYTHON)
  list(APPEND lit_deb_components python)
endif()
configure_file(cmake/debian/changelog.in ${PROJECT_BINARY_DIR}/debian/changelog @ONLY)
execute_process(COMMAND gzip -9nf ${PROJECT_BINARY_DIR}/debian/changelog RESULT_VARIABLE lit_gzip)
if(NOT lit_gzip EQUAL 0)
  message(FATAL_ERROR "gzip of the Debian changelog failed")
endif()
foreach(component IN LISTS lit_deb_components)
  if(component STREQUAL python)
    set(package python3-lit-serve)
  else()
    set(package lit-serve-${component})
  endif()
  install(FILES cmake/debian/copyright ${PROJECT_BINARY_DIR}/debian/changelog.gz
    DESTINATION ${CMAKE_INSTALL_DATADIR}/doc/${package} COMPONENT ${component})
endforeach()
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME lit-serve)
set(CPACK_PACKAGE_VENDOR "lit-serve")
# each package's Description is its CPACK_DEBIAN_<COMPONENT>_DESCRIPTION (first line the synopsis): no summary is set
# for the whole, which CPack would prepend to every one
set(CPACK_PACKAGE_CONTACT "${LIT_DEB_MAINTAINER}")
set(CPACK_STRIP_FILES ON)
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_DEB_COMPONENT_INSTALL ON)
set(CPACK_COMPONENTS_ALL ${lit_deb_components})  # python/CMakeLists.txt installs the python one's module
if(LIT_WITH_PYTHON)
  set(CPACK_DEBIAN_PYTHON_PACKAGE_NAME python3-lit-serve)
  set(CPACK_DEBIAN_PYTHON_DESCRIPTION "lit-serve's Python client: action chunks as numpy arrays
import lit_serve: a Client that asks a lit-server for action chunks over DDS
(Fast DDS or Cyclone DDS) and returns them as numpy arrays, with the server's
timings; errors raise with the server's message; an action broker.")
  # the module is built for one interpreter version (its ABI tag); the shipped QoS profiles come with the client
  math(EXPR lit_python_next "${Python3_VERSION_MINOR} + 1")
  set(CPACK_DEBIAN_PYTHON_PACKAGE_DEPENDS "python3 (>= 3.${Python3_VERSION_MINOR}), python3 (<< 3.${lit_python_next}), python3-numpy, lit-serve-client (= ${PROJECT_VERSION})")
endif()
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_CLIENT_PACKAGE_NAME lit-serve-client)
set(CPACK_DEBIAN_SERVER_PACKAGE_NAME lit-serve-server)
set(CPACK_DEBIAN_DEV_PACKAGE_NAME lit-serve-dev)
set(CPACK_DEBIAN_CLIENT_DESCRIPTION "lit-serve client tools, the wire IDL and QoS profiles
lit-client (one request), lit-load (open- and closed-loop load from many
robots) and lit-admin (list, load, swap and unload models), with the IDL of
the wire messages and the Fast DDS and Cyclone DDS QoS profiles they use.")
set(CPACK_DEBIAN_SERVER_DESCRIPTION "lit-server: LIT robot policies served over DDS
A long-running server that answers robots' requests for action chunks over
Fast DDS or Cyclone DDS: dynamic batching across clients, several models,
hot checkpoint swaps, Prometheus metrics.")
set(CPACK_DEBIAN_DEV_DESCRIPTION "lit-serve client library: headers, CMake package, pkg-config
The C++ client library robots build against: headers, static libraries, the
CMake package (find_package(lit_serve COMPONENTS client)) and the pkg-config
file lit-serve-client.pc.")
# the server reads the QoS profiles the client package ships; -dev builds against the vendors' development files
set(CPACK_DEBIAN_SERVER_PACKAGE_DEPENDS "lit-serve-client (= ${PROJECT_VERSION})")
set(CPACK_DEBIAN_DEV_PACKAGE_DEPENDS "lit-serve-client (= ${PROJECT_VERSION})${LIT_DEB_VENDOR_DEV}, libspdlog-dev, nlohmann-json3-dev, libmsgpack-cxx-dev, libboost-dev")
include(CPack)
