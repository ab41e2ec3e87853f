# lit_client: the client library (client, broker, openpi client) and the tools lit-client, lit-load, lit-admin.
add_library(lit_client client.cpp broker.cpp openpi_client.cpp)
target_include_directories(lit_client PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>)
# Observation and Error (lit_types), not the engine: clients do not link it; openpi_client.cpp reads the engine's
# config header for its camera names only
target_include_directories(lit_client PRIVATE $<TARGET_PROPERTY:lit_engine,INTERFACE_INCLUDE_DIRECTORIES>)
target_link_libraries(lit_client PUBLIC lit_types lit_wire lit_openpi nlohmann_json::nlohmann_json PRIVATE Boost::boost Threads::Threads)

foreach(tool lit-client lit-load lit-admin lit-echo)
  string(REPLACE "-" "_" src ${tool})
  add_executable(${tool} tools/${src}.cpp)
  target_link_libraries(${tool} PRIVATE lit_client lit_cli)
endforeach()
target_link_libraries(lit-load PRIVATE lit_engine opencv_core opencv_imgcodecs opencv_imgproc)  # --engine: the engine alone; --openpi: raw images
