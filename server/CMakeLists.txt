# lit-server: registry, repository, prepare pool, batcher, service, control; DDS only through lit_wire.
add_library(lit_server request.cpp dedup.cpp registry.cpp repository.cpp stats.cpp control.cpp service.cpp config.cpp metrics.cpp http.cpp
  websocket.cpp)
target_include_directories(lit_server PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(lit_server PUBLIC lit_engine lit_wire lit_openpi spdlog::spdlog prometheus-cpp::core
  PRIVATE yaml-cpp PkgConfig::HTTPLIB Boost::boost Threads::Threads)

add_executable(lit-server main.cpp)
target_link_libraries(lit-server PRIVATE lit_server lit_cli)
