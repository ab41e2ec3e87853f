# lit_cli: what every command-line tool shares (cli.h: CLI11 with suggestions for mistyped flags;
# observation_files.h: an observation from image files, an instruction and a state).
add_library(lit_cli INTERFACE)
target_include_directories(lit_cli INTERFACE include)
target_link_libraries(lit_cli INTERFACE CLI11::CLI11)
