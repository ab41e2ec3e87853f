# lit_client: the client library (client, broker) and the tools lit-client, lit-load, lit-admin.
add_library(lit_client client.cpp broker.cpp)
target_include_directories(lit_client PUBLIC include)
# the engine's headers only (Observation): clients do not link the engine
target_include_directories(lit_client PUBLIC $<TARGET_PROPERTY:lit_engine,INTERFACE_INCLUDE_DIRECTORIES>)
target_link_libraries(lit_client PUBLIC lit_wire nlohmann_json::nlohmann_json)

foreach(tool lit-client lit-load lit-admin lit-echo)
  string(REPLACE "-" "_" src ${tool})
  add_executable(${tool} tools/${src}.cpp)
  target_link_libraries(${tool} PRIVATE lit_client lit_cli)
endforeach()
target_link_libraries(lit-load PRIVATE lit_engine)  # --engine: the engine alone, for comparison
