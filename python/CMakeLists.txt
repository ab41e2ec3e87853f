# lit_serve: the Python binding of the client library (pybind11); import it with PYTHONPATH=build/python.
pybind11_add_module(lit_serve lit_serve.cpp)
target_link_libraries(lit_serve PRIVATE lit_client)
set_target_properties(lit_serve PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR})
# where Debian's python3 finds modules of packages (python3-lit-serve): <prefix>/lib/python3/dist-packages
install(TARGETS lit_serve LIBRARY DESTINATION lib/python3/dist-packages COMPONENT python)
