# libFuzzer targets (clang only): configure with CXX=clang++ -DLIT_BUILD_FUZZ=ON; scripts/fuzz.sh runs them.
foreach(target fuzz_checkpoint fuzz_image)
  add_executable(${target} ${target}.cpp)
  target_include_directories(${target} PRIVATE ${PROJECT_SOURCE_DIR}/models/src)
  target_link_libraries(${target} PRIVATE lit_engine)
  target_compile_options(${target} PRIVATE -fsanitize=fuzzer)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()
