# lit_serve: the Python binding of the client library (pybind11); import it with PYTHONPATH=build/python.
pybind11_add_module(lit_serve lit_serve.cpp)
target_link_libraries(lit_serve PRIVATE lit_client)
set_target_properties(lit_serve PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
