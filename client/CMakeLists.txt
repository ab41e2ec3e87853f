# lit_client: the client library (client, broker, openpi client) and the tools lit-client, lit-load, lit-admin.
add_library(lit_client client.cpp broker.cpp openpi_client.cpp)
target_include_directories(lit_client PUBLIC include)
# the engine's headers only (Observation): clients do not link the engine
target_include_directories(lit_client PUBLIC $<TARGET_PROPERTY:lit_engine,INTERFACE_INCLUDE_DIRECTORIES>)
target_link_libraries(lit_client PUBLIC lit_wire lit_openpi nlohmann_json::nlohmann_json PRIVATE Boost::boost Threads::Threads)

foreach(tool lit-client lit-load lit-admin lit-echo)
  string(REPLACE "-" "_" src ${tool})
  add_executable(${tool} tools/${src}.cpp)
  target_link_libraries(${tool} PRIVATE lit_client lit_cli)
endforeach()
target_link_libraries(lit-load PRIVATE lit_engine opencv_core opencv_imgcodecs opencv_imgproc)  # --engine: the engine alone; --openpi: raw images
