# lit-server: registry, repository, prepare pool, batcher, service, control; DDS only through lit_wire.
# What runs a batch is a backend per model (backend.h): the LIT engine, or TorchScript through LibTorch when
# LIT_WITH_TORCH found it (else a TorchScript file is refused by name).
add_library(lit_server request.cpp dedup.cpp registry.cpp repository.cpp stats.cpp control.cpp service.cpp config.cpp metrics.cpp http.cpp
  websocket.cpp backend.cpp backends/lit.cpp)
target_include_directories(lit_server PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(lit_server PUBLIC lit_engine lit_wire lit_openpi spdlog::spdlog prometheus-cpp::core
  PRIVATE yaml-cpp PkgConfig::HTTPLIB Boost::boost Threads::Threads)
if(LIT_WITH_TORCHSCRIPT)
  # its own library: only this translation unit sees LibTorch's headers
  add_library(lit_torchscript backends/torchscript.cpp)
  target_include_directories(lit_torchscript PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_link_libraries(lit_torchscript PUBLIC lit_engine PRIVATE ${TORCH_LIBRARIES} nlohmann_json::nlohmann_json)
  target_link_libraries(lit_server PUBLIC lit_torchscript)
  target_compile_definitions(lit_server PUBLIC LIT_WITH_TORCHSCRIPT=1)
else()
  target_sources(lit_server PRIVATE backends/torchscript_off.cpp)
endif()

add_executable(lit-server main.cpp)
target_link_libraries(lit-server PRIVATE lit_server lit_cli)
