# bench_engine: engine ms/request and GFLOP/s beside OpenBLAS sgemm, oneDNN fp32/bf16 products and (with the trainer) the same checkpoint
# through LibTorch, measured in the same run.
find_library(OPENBLAS_LIBRARY NAMES openblas REQUIRED)
find_path(OPENBLAS_INCLUDE_DIR cblas.h PATH_SUFFIXES x86_64-linux-gnu/openblas-pthread openblas REQUIRED)

add_executable(bench_engine bench_engine.cpp)
# models/src: the engine's attention kernel (layers.h), timed on its own beside batched products
target_include_directories(bench_engine PRIVATE ${OPENBLAS_INCLUDE_DIR} ${PROJECT_SOURCE_DIR}/models/src)
target_link_libraries(bench_engine PRIVATE lit_engine benchmark::benchmark ${OPENBLAS_LIBRARY})
find_package(dnnl CONFIG QUIET)  # libdnnl-dev: the bf16 products of issue 12, measured beside Eigen
if(dnnl_FOUND)
  target_link_libraries(bench_engine PRIVATE DNNL::dnnl)
  target_compile_definitions(bench_engine PRIVATE LIT_BENCH_DNNL=1)
endif()
if(LIT_WITH_TORCH)
  # the trainer's LibTorch model of the same checkpoint, beside the engine
  target_link_libraries(bench_engine PRIVATE lit_train)
  target_compile_definitions(bench_engine PRIVATE LIT_BENCH_TORCH=1)
endif()
